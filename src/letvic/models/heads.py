"""Per-decoder-layer classification and box-regression heads (one pair per layer, unshared).

Classification: ``2 x [Linear, LayerNorm, ReLU] + Linear`` with the output bias set to the focal-loss
prior 0.01. Regression: ``2 x [Linear, ReLU] + Linear`` to the 10-value box code
(:mod:`letvic.models.box_coder`); its centre entries are offsets in inverse-sigmoid space that the
decoder adds to the reference point. The output layer starts at zero (Deformable DETR), so every
layer's first prediction is its reference point.
"""

from __future__ import annotations

import math

from torch import Tensor, nn

from letvic.models.box_coder import CODE_SIZE

#: focal-loss prior probability of the classification bias
PRIOR_PROB = 0.01


class ClassHead(nn.Module):
    """Query features (..., C) -> class logits (..., K)."""

    def __init__(self, embed_dims: int, num_classes: int) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        for _ in range(2):
            layers += [nn.Linear(embed_dims, embed_dims), nn.LayerNorm(embed_dims), nn.ReLU(inplace=True)]
        self.mlp = nn.Sequential(*layers)
        self.out = nn.Linear(embed_dims, num_classes)
        nn.init.constant_(self.out.bias, -math.log((1.0 - PRIOR_PROB) / PRIOR_PROB))

    def forward(self, x: Tensor) -> Tensor:
        return self.out(self.mlp(x))


class BoxHead(nn.Module):
    """Query features (..., C) -> raw box code (..., 10)."""

    def __init__(self, embed_dims: int, code_size: int = CODE_SIZE) -> None:
        super().__init__()
        self.mlp = nn.Sequential(nn.Linear(embed_dims, embed_dims), nn.ReLU(inplace=True),
                                 nn.Linear(embed_dims, embed_dims), nn.ReLU(inplace=True))
        self.out = nn.Linear(embed_dims, code_size)
        # Deformable DETR's init for iterative refinement: every layer starts at its reference point
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(self, x: Tensor) -> Tensor:
        return self.out(self.mlp(x))


class DetectionHeads(nn.Module):
    """One :class:`ClassHead` and one :class:`BoxHead` per decoder layer.

    Attributes:
        cls: ``num_layers`` class heads. box: ``num_layers`` box heads.
    """

    def __init__(self, embed_dims: int, num_classes: int, num_layers: int) -> None:
        super().__init__()
        self.cls = nn.ModuleList(ClassHead(embed_dims, num_classes) for _ in range(num_layers))
        self.box = nn.ModuleList(BoxHead(embed_dims) for _ in range(num_layers))

    def __len__(self) -> int:
        return len(self.cls)
