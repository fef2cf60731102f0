"""The infrastructure message codec of LET-VIC (``model.message``): the roadside half's FPN maps -> what
the message carries (:meth:`MessageCodec.encode`) -> the maps the vehicle half reads
(:meth:`MessageCodec.decode`), and the same round trip inside the model for training and offline tracking
(:meth:`MessageCodec.forward`, differentiable through straight-through estimators).

Per sent level (``MessageConfig.levels``): the learned bottleneck C -> k (:mod:`letvic.models.codec_bottleneck`,
when ``bottleneck_channels`` > 0), the confidence-sparse cell selection (:mod:`letvic.models.codec_sparse`),
the quantiser (:mod:`letvic.models.codec_quantise`); a level not sent is rebuilt from the nearest sent
level's decoded map. The bytes (header, payload layout, the lossless zstandard stage) are
:mod:`letvic.runtime.codec_payload` and :mod:`letvic.runtime.message` (format version 2).

In eval mode ``forward(levels)`` is exactly ``decode(encode(levels), shapes)``.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from letvic.models.codec_bottleneck import ChannelBottleneck
from letvic.models.codec_config import MessageConfig
from letvic.models.codec_quantise import Quantised, dequantise, fake_quantise, quantise
from letvic.models.codec_sparse import gate, select_cells

#: bytes of a codec id (a digest of the codec's configuration and weights)
CODEC_ID_BYTES = 8


@dataclass
class CodedLevel:
    """What the message carries for one sent FPN level.

    Attributes:
        level: the FPN level index (finest = 0).
        shape: (rows, cols) of the level's map.
        mask: (rows, cols) bool cells sent, or None (dense: every cell).
        quantised: the k channels of the n cells sent (:class:`Quantised`, values (k, n), cells in row-major
            order).
    """

    level: int
    shape: tuple[int, int]
    mask: Tensor | None
    quantised: Quantised

    @property
    def channels(self) -> int:
        return int(self.quantised.values.shape[0])


class MessageCodec(nn.Module):
    """The codec of one model (one instance, used by both halves).

    Args:
        cfg: the codec's configuration (``enabled``).
        channels: C of the FPN maps. num_levels: the trunk's level count.
    """

    def __init__(self, cfg: MessageConfig, channels: int, num_levels: int) -> None:
        super().__init__()
        self.cfg = cfg
        self.channels = channels
        self.num_levels = num_levels
        self.sent = cfg.sent_levels(num_levels)
        self.bottleneck = (ChannelBottleneck(channels, cfg.bottleneck_channels, len(self.sent))
                           if cfg.bottleneck_channels else None)
        #: mean confidence of each sent level of each frame since :meth:`start_clip` (training only; the rate term)
        self.rate_terms: list[Tensor] = []

    @property
    def code_channels(self) -> int:
        return self.cfg.bottleneck_channels or self.channels

    def codec_id(self) -> bytes:
        """8-byte digest of the configuration and the weights: a vehicle refuses another codec's codes."""
        digest = hashlib.sha256(json.dumps([self.cfg.levels, self.cfg.bottleneck_channels, self.cfg.quantisation.value,
                                            self.cfg.sparsity_threshold, self.channels, self.num_levels]).encode())
        for name, tensor in sorted(self.state_dict().items()):
            digest.update(name.encode())
            digest.update(tensor.detach().to("cpu").float().contiguous().numpy().tobytes())
        return digest.digest()[:CODEC_ID_BYTES]

    def start_clip(self) -> None:
        self.rate_terms = []

    def rate(self) -> Tensor | None:
        """Mean confidence over the frames and levels since :meth:`start_clip` (None: none recorded)."""
        return torch.stack(self.rate_terms).mean() if self.rate_terms else None

    # ---------------------------------------------------------------------------------------------
    def _code(self, i: int, x: Tensor) -> tuple[Tensor, Tensor | None]:
        """Sent level i's map (1, C, H, W) -> its code (1, k, H, W) and confidence (H, W) (None without
        a bottleneck)."""
        if self.bottleneck is None:
            return x, None
        return self.bottleneck.encode(i, x), self.bottleneck.foreground(i, x)

    def _uncode(self, i: int, code: Tensor) -> Tensor:
        return code if self.bottleneck is None else self.bottleneck.decode(i, code)

    def _rebuild(self, decoded: dict[int, Tensor], shapes: list[tuple[int, int]]) -> list[Tensor]:
        """All levels from the decoded sent ones: a level not sent is the nearest sent level resized."""
        out = []
        for level, shape in enumerate(shapes):
            if level in decoded:
                out.append(decoded[level])
                continue
            source = decoded[min(decoded, key=lambda s: (abs(s - level), s))]
            if source.shape[-2] >= shape[0]:
                out.append(F.adaptive_avg_pool2d(source, shape))
            else:
                out.append(F.interpolate(source, size=shape, mode="bilinear", align_corners=False))
        return out

    @torch.no_grad()
    def encode(self, levels: list[Tensor]) -> list[CodedLevel]:
        """The roadside half's ``num_levels`` maps (1, C, H_l, W_l) -> the coded sent levels."""
        coded = []
        for i, level in enumerate(self.sent):
            x = levels[level].float()
            code, confidence = self._code(i, x)
            shape = (int(x.shape[-2]), int(x.shape[-1]))
            flat = code[0].reshape(code.shape[1], -1)
            mask = None
            if confidence is not None and self.cfg.sparsity_threshold > 0:
                mask = select_cells(confidence, self.cfg.sparsity_threshold)
                flat = flat[:, mask.reshape(-1)]
            coded.append(CodedLevel(level, shape, mask, quantise(flat, self.cfg.quantisation)))
        return coded

    @torch.no_grad()
    def decode(self, coded: list[CodedLevel], shapes: list[tuple[int, int]],
               device: torch.device | str = "cpu") -> list[Tensor]:
        """The coded sent levels and every level's (rows, cols) -> the ``num_levels`` maps (1, C, H_l, W_l)."""
        decoded = {}
        for item in coded:
            i = self.sent.index(item.level)
            rows, cols = item.shape
            values = dequantise(Quantised(item.quantised.values.to(device), None if item.quantised.scales is None
                                          else item.quantised.scales.to(device)))
            if item.mask is None:
                code = values.reshape(1, -1, rows, cols)
            else:
                code = values.new_zeros(values.shape[0], rows * cols)
                code[:, item.mask.to(device).reshape(-1)] = values
                code = code.reshape(1, -1, rows, cols)
            decoded[item.level] = self._uncode(i, code)
        return self._rebuild(decoded, shapes)

    def forward(self, levels: list[Tensor]) -> list[Tensor]:
        """The round trip of the maps (1, C, H_l, W_l) -> the maps the vehicle reads (same shapes).

        Training: differentiable (straight-through quantiser and gate) and the confidence recorded for the
        rate term. Eval: exactly ``decode(encode(levels))``.
        """
        shapes = [(int(lv.shape[-2]), int(lv.shape[-1])) for lv in levels]
        if not self.training:
            return [lv.to(levels[0].dtype) for lv in self.decode(self.encode(levels), shapes, levels[0].device)]
        decoded = {}
        for i, level in enumerate(self.sent):
            x = levels[level].float()
            code, confidence = self._code(i, x)
            k, (rows, cols) = code.shape[1], shapes[level]
            if confidence is not None:
                mask = select_cells(confidence, self.cfg.sparsity_threshold)
                self.rate_terms.append(confidence.mean())
                code = gate(code, confidence, mask)
                flat = code[0].reshape(k, -1)
                index = mask.reshape(-1).nonzero()[:, 0]
                sent = fake_quantise(flat[:, index], self.cfg.quantisation)
                flat = torch.zeros_like(flat).index_copy(1, index, sent)
            else:
                flat = fake_quantise(code[0].reshape(k, -1), self.cfg.quantisation)
            decoded[level] = self._uncode(i, flat.reshape(1, k, rows, cols))
        return [lv.to(levels[0].dtype) for lv in self._rebuild(decoded, shapes)]
