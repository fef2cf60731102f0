"""The typed configuration of the infrastructure message codec (``model.message``) and its named presets.

The codec (:mod:`letvic.models.codec`) sits at the message boundary of LET-VIC: the roadside half's FPN
maps go through it before the vehicle half reads them. It is on when any of ``levels``,
``bottleneck_channels``, ``quantisation`` or ``sparsity_threshold`` differs from its default; the default
(off) is the model as released, so old checkpoints and the ``paper`` preset are unchanged.

Which fields shape weights (``levels``, ``bottleneck_channels``) and which are inference settings of the
same weights (``quantisation``, ``sparsity_threshold``, ``zstd_level``) is :data:`WEIGHT_FIELDS`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, fields

from letvic.errors import ConfigError


class Quantisation(enum.Enum):
    """The number type of the code values in the message.

    FLOAT32: exact. FLOAT16: IEEE half (clamped to +-65504). INT8: symmetric, one float32 scale per
    channel and level (max |value| / 127 over the cells sent), round half to even; trained with a
    straight-through estimator.
    """

    FLOAT32 = "float32"
    FLOAT16 = "float16"
    INT8 = "int8"


#: the fields that change the codec's weights (a trained codec keeps them; the others may change at inference)
WEIGHT_FIELDS = ("levels", "bottleneck_channels")
#: the highest zstandard level
MAX_ZSTD_LEVEL = 22


@dataclass(frozen=True)
class MessageConfig:
    """The message codec (``model.message``; off by default).

    Attributes:
        levels: FPN level indices sent (finest = 0; empty: all). A level not sent is rebuilt at the vehicle
            from the nearest sent level's decoded map, resized (bilinear up, area down).
        bottleneck_channels: k, the channels of the learned bottleneck (a 1x1 conv C -> k on the
            infrastructure side per sent level, a 1x1 conv k -> C back on the vehicle side); 0: no
            bottleneck, the C feature channels are sent.
        quantisation: the values' number type (:class:`Quantisation`).
        sparsity_threshold: with a bottleneck, a cell is sent only when the infrastructure side's learned
            foreground confidence (a 1x1 conv C -> 1 and a sigmoid per sent level) reaches this; 0: every
            cell (dense). Cells not sent decode from a zero code.
        rate_weight: training only: this x the mean confidence is added to the loss, so that the confidence
            head learns to switch cells off (Where2comm's trade of bandwidth against accuracy).
        zstd_level: zstandard level of the lossless stage over the serialised payload (0: not compressed).
    """

    levels: tuple[int, ...] = ()
    bottleneck_channels: int = 0
    quantisation: Quantisation = Quantisation.FLOAT32
    sparsity_threshold: float = 0.0
    rate_weight: float = 0.01
    zstd_level: int = 3

    @property
    def enabled(self) -> bool:
        """Whether the codec changes anything (else the model has no codec module)."""
        return bool(self.levels or self.bottleneck_channels or self.quantisation is not Quantisation.FLOAT32
                    or self.sparsity_threshold > 0)

    def sent_levels(self, num_levels: int) -> tuple[int, ...]:
        """The level indices sent, ascending."""
        return tuple(sorted(self.levels)) if self.levels else tuple(range(num_levels))

    def check(self, num_levels: int, channels: int) -> None:
        """Refuse settings outside their meaning for a trunk of ``num_levels`` levels of ``channels``
        channels (ConfigError naming ``model.message.<field>``)."""
        if len(set(self.levels)) != len(self.levels) or any(not 0 <= lv < num_levels for lv in self.levels):
            raise ConfigError(f"model.message.levels: expected distinct level indices in 0..{num_levels - 1}, "
                              f"got {list(self.levels)}")
        if not 0 <= self.bottleneck_channels <= channels:
            raise ConfigError(f"model.message.bottleneck_channels: expected 0 (none) .. {channels} (the FPN "
                              f"channels), got {self.bottleneck_channels}")
        if not 0.0 <= self.sparsity_threshold < 1.0:
            raise ConfigError(f"model.message.sparsity_threshold: expected a value in [0, 1), got "
                              f"{self.sparsity_threshold!r}")
        if self.sparsity_threshold > 0 and not self.bottleneck_channels:
            raise ConfigError("model.message.sparsity_threshold needs model.message.bottleneck_channels > 0 "
                              "(the confidence head is part of the bottleneck)")
        if not self.rate_weight >= 0:
            raise ConfigError(f"model.message.rate_weight: expected a value >= 0, got {self.rate_weight!r}")
        if not 0 <= self.zstd_level <= MAX_ZSTD_LEVEL:
            raise ConfigError(f"model.message.zstd_level: expected 0 (off) .. {MAX_ZSTD_LEVEL}, got {self.zstd_level}")

    def same_weights(self, other: MessageConfig) -> bool:
        """Whether ``other`` uses the same codec weights (equal :data:`WEIGHT_FIELDS`)."""
        return all(getattr(self, f) == getattr(other, f) for f in WEIGHT_FIELDS)


def _k(k: int, threshold: float = 0.0) -> MessageConfig:
    return MessageConfig(bottleneck_channels=k, quantisation=Quantisation.INT8, sparsity_threshold=threshold)


#: the named codec presets of ``letvic track --message`` and the bandwidth table (docs/model.md)
MESSAGE_PRESETS: dict[str, MessageConfig] = {
    "none": MessageConfig(),
    "float16": MessageConfig(quantisation=Quantisation.FLOAT16),
    "int8": MessageConfig(quantisation=Quantisation.INT8),
    "k4": _k(4),
    "k8": _k(8),
    "k16": _k(16),
    "k8_sparse30": _k(8, 0.3),
    "k8_sparse50": _k(8, 0.5),
}


def message_preset(name: str) -> MessageConfig:
    """The named codec preset; ConfigError naming the valid ones on a typo."""
    try:
        return MESSAGE_PRESETS[name]
    except KeyError:
        raise ConfigError(f"unknown message preset {name!r}; expected one of {sorted(MESSAGE_PRESETS)}") from None


def describe(cfg: MessageConfig) -> str:
    """The name of the preset ``cfg`` is, else its non-default fields as ``key=value`` (``none``: no codec)."""
    for name, value in MESSAGE_PRESETS.items():
        if value == cfg:
            return name
    default = MessageConfig()
    parts = []
    for f in fields(cfg):
        value = getattr(cfg, f.name)
        if value != getattr(default, f.name):
            parts.append(f"{f.name}={value.value if isinstance(value, enum.Enum) else value}")
    return ",".join(parts)
