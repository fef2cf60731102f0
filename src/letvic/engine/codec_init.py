"""The start of a codec fine-tune: the bottleneck of a model's codec set to the principal components of the
roadside half's FPN maps over some training sweeps (the best linear k-channel reconstruction), so that
end-to-end training starts near the uncompressed model instead of from a random projection.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from letvic.models.letvic import LETVIC

#: cells drawn per sweep and level for the covariance (enough for 64 channels; bounded memory)
CELLS_PER_SWEEP = 512


@torch.no_grad()
def init_codec_pca(model: LETVIC, data: str | Path, split: str, sweeps: int, seed: int = 0) -> list[float]:
    """Fit ``model.message``'s bottleneck to ``sweeps`` infrastructure sweeps of ``split`` (evenly spread over
    the split). Returns, per sent level, the fraction of the feature variance the k components keep.
    No-op (empty list) for a codec without a bottleneck or for ``sweeps`` = 0."""
    from letvic.data.formats import open_dataset

    codec = model.message
    if codec is None or codec.bottleneck is None or sweeps <= 0:
        return []
    dataset = open_dataset(data, split=split)
    picks = np.unique(np.linspace(0, len(dataset) - 1, num=min(sweeps, len(dataset))).round().astype(int))
    rng = torch.Generator().manual_seed(seed)
    samples: list[list[torch.Tensor]] = [[] for _ in codec.sent]
    was_training = model.training
    model.eval()
    for index in picks.tolist():
        frame = dataset[index]
        if frame.infrastructure is None:
            continue
        points = torch.as_tensor(frame.infrastructure.points, dtype=torch.float32).reshape(-1, 4)
        levels = model.roadside_features(points)
        for i, level in enumerate(codec.sent):
            cells = levels[level][0].float().reshape(levels[level].shape[1], -1).T.cpu()  # (H * W, C)
            take = torch.randperm(cells.shape[0], generator=rng)[:CELLS_PER_SWEEP]
            samples[i].append(cells[take])
    model.train(was_training)
    if not samples[0]:
        return []
    return [codec.bottleneck.fit_pca(i, torch.cat(s)) for i, s in enumerate(samples)]
