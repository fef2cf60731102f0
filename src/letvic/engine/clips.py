"""Training clips: windows of L consecutive cooperative frames, with latency and augmentation per clip.

Every window of ``length`` consecutive entries of a sequence is one sample (stride ``stride``). The
infrastructure delay of a clip is drawn from ``latency_frames`` (the release's "robust training"
union of k = 0..3) or fixed when the tuple has one value, and with ``infrastructure_dropout`` a clip
may come without its infrastructure sweeps; one reader per latency value
(:func:`letvic.data.formats.open_dataset`: V2X-Seq-SPD or V2X-Sim 2.0) pairs the frames. Randomness
(latency, augmentation) is a pure function of (seed, epoch, index), so a resumed run sees exactly the same clips.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch.utils.data

from letvic.data.classes import ClassMapping
from letvic.data.latency import LatencyConvention
from letvic.data.formats import open_dataset
from letvic.data.structures import Clip
from letvic.engine.augment import AugmentConfig, augment_clip
from letvic.errors import ConfigError, LetvicError


@dataclass(frozen=True)
class ClipConfig:
    """Attributes:
    length: frames per clip (the release trains on 5; 3 is cheaper).
    stride: step between clip starts within a sequence.
    latency_frames: the set the clip's delay k is drawn from (uniformly).
    latency_convention: pairing convention of the delayed infrastructure frame.
    augment: global per-clip augmentation (``AugmentConfig.off()`` for validation).
    infrastructure_dropout: probability that a clip is served without its infrastructure sweeps (every
        frame vehicle-only, as when the V2X link drops; the ground truth stays the cooperative one). 0 keeps
        every clip as read; the draw comes after the latency and augmentation draws, so the clips it keeps
        are the same as with 0.
    """

    length: int = 3
    stride: int = 1
    latency_frames: tuple[int, ...] = (0, 1, 2, 3)
    latency_convention: LatencyConvention = LatencyConvention.LETVIC
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    infrastructure_dropout: float = 0.0

    def __post_init__(self) -> None:
        if self.length < 1 or self.stride < 1:
            raise ConfigError(f"clip length and stride must be >= 1, got {self.length}, {self.stride}")
        if not 0.0 <= self.infrastructure_dropout <= 1.0:
            raise ConfigError(f"clips.infrastructure_dropout must be a probability in [0, 1], "
                              f"got {self.infrastructure_dropout}")
        if not self.latency_frames or min(self.latency_frames) < 0:
            raise ConfigError(f"latency_frames must be a non-empty set of k >= 0, got {self.latency_frames}")


class ClipDataset(torch.utils.data.Dataset):
    """Clips of an SPD root's split, as a map-style dataset of :class:`Clip` (numpy, not yet tensors).

    Args:
        root: SPD root. split: "train" / "val" / "test" / None.
        config: clip length, latency set, augmentation.
        class_mapping: SPD type -> class.
        seed: base seed of the per-clip randomness.
    """

    def __init__(self, root: str | Path, split: str | None, config: ClipConfig = ClipConfig(),
                 class_mapping: ClassMapping = ClassMapping(), seed: int = 0) -> None:
        self.config = config
        self.seed = seed
        self.epoch = 0
        self.readers = {
            k: open_dataset(root, split=split, latency_frames=k, latency_convention=config.latency_convention,
                            class_mapping=class_mapping)
            for k in sorted(set(config.latency_frames))
        }
        base = next(iter(self.readers.values()))
        self.windows: list[tuple[str, int]] = [
            (seq, start)
            for seq, idx in sorted(base.sequences().items())
            for start in range(0, len(idx) - config.length + 1, config.stride)
        ]

    def set_epoch(self, epoch: int) -> None:
        """Change the epoch (re-draws latency and augmentation deterministically)."""
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.windows)

    def __getitem__(self, index: int) -> Clip:
        seq, start = self.windows[index]
        rng = np.random.default_rng([self.seed, self.epoch, index])
        k = int(rng.choice(sorted(self.readers)))
        clip = augment_clip(self.readers[k].clip(seq, start, self.config.length), self.config.augment, rng)
        if self.config.infrastructure_dropout > 0 and rng.random() < self.config.infrastructure_dropout:
            clip = without_infrastructure(clip)
        return clip


def without_infrastructure(clip: Clip) -> Clip:
    """``clip`` with every frame's infrastructure sweep removed (vehicle-only; latency 0, GT unchanged)."""
    return Clip(clip.sequence_id, [f.vehicle_only() for f in clip.frames])


@dataclass(frozen=True)
class LoadFailure:
    """A clip that could not be read: the :class:`~letvic.errors.LetvicError` it raised, carried out of a
    DataLoader worker as data so that the main process re-raises it as itself (torch would wrap it in
    a worker traceback)."""

    error: LetvicError


class ReportingClips(torch.utils.data.Dataset):
    """``dataset`` with a bad-input error of a clip returned as a :class:`LoadFailure` instead of raised
    (anything else still raises); the training loop re-raises it with :func:`raise_failure`."""

    def __init__(self, dataset: ClipDataset) -> None:
        self.dataset = dataset

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, index: int) -> Clip | LoadFailure:
        try:
            return self.dataset[index]
        except LetvicError as exc:
            return LoadFailure(exc)


def raise_failure(item: Clip | LoadFailure) -> Clip:
    """``item``, or its error raised when it is a :class:`LoadFailure`."""
    if isinstance(item, LoadFailure):
        raise item.error
    return item


def first_item(batch: list[Clip]) -> Clip:
    """DataLoader collate for one clip per step (the release trains with 1 sample per GPU)."""
    return batch[0]
