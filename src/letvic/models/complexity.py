"""Model size and cost: parameters per module and multiply-accumulates (MACs) per frame.

MACs come from ``torch.utils.flop_counter.FlopCounterMode`` (FLOPs / 2: it counts a multiply-add as
two FLOPs) while one :meth:`LETVIC.step` runs at inference on a synthetic cooperative frame. The
counter has no formula for ``grid_sample``, the sampling core of deformable attention; it is given one
here (4 bilinear taps per output value and channel = 4 MACs) and reported separately as
``sampling_macs``. The CPU inference path samples with a weighted ``embedding_bag`` instead
(:func:`letvic.ops.deform_attn.ms_deform_attn_gather`: one row of D channels per bilinear corner), counted
as one MAC per row and channel - the same 4 MACs per sample and channel. Element-wise work (activations,
norms, softmax) is not counted, as in mmcv.

The paper reports 30.11 M parameters and 514.86 G "FLOPs" (mmcv's count, i.e. MACs) per frame.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.utils.flop_counter import FlopCounterMode

from letvic.data.structures import AgentFrame, AgentRole, CooperativeFrame, ObjectLabels
from letvic.geometry.transforms import make_transform, rotation_z
from letvic.models.config import ModelConfig

PAPER_PARAMS = 30.11e6
PAPER_MACS = 514.86e9

#: modules listed one level deeper in the parameter table (their children map to REFERENCE rows)
_EXPAND = ("trunk", "encoder", "heads", "query_interaction")


def count_parameters(model: nn.Module) -> OrderedDict[str, int]:
    """Parameters per module: top-level children, with those in ``_EXPAND`` split into their children.

    Returns an ordered ``{name: count}``; the values sum to the model's total.
    """
    out: OrderedDict[str, int] = OrderedDict()
    for name, child in model.named_children():
        if name in _EXPAND and list(child.named_children()):
            for sub, grandchild in child.named_children():
                n = sum(p.numel() for p in grandchild.parameters())
                if n:
                    out[f"{name}.{sub}"] = n
            own = sum(p.numel() for p in child.parameters(recurse=False))
            if own:
                out[f"{name}.<own>"] = own
        else:
            out[name] = sum(p.numel() for p in child.parameters())
    own = sum(p.numel() for p in model.parameters(recurse=False))
    if own:
        out["<own>"] = own
    return out


def _grid_sampler_macs(input_shape, grid_shape, *args, out_shape=None, **kwargs) -> int:
    """FLOPs (= 2 x MACs) of a bilinear grid_sample: 4 taps per output value and channel."""
    n, c = input_shape[0], input_shape[1]
    return 2 * 4 * n * c * int(np.prod(grid_shape[1:-1]))


def _embedding_bag_macs(weight_shape, indices_shape, *args, out_shape=None, **kwargs) -> int:
    """FLOPs (= 2 x MACs) of a weighted embedding_bag sum: one multiply-add per gathered row and channel."""
    return 2 * int(np.prod(indices_shape)) * weight_shape[1]


_SAMPLING_OPS = {torch.ops.aten.grid_sampler_2d: _grid_sampler_macs,
                 torch.ops.aten._embedding_bag: _embedding_bag_macs,
                 torch.ops.aten._embedding_bag_forward_only: _embedding_bag_macs}


@dataclass
class MacCount:
    """MACs of one frame.

    Attributes:
        total: all counted MACs (``counted + sampling``).
        counted: MACs of the ops torch's counter knows (matmuls, convolutions, ...).
        sampling: MACs of deformable attention's sampling (grid_sample or its embedding_bag gather),
            which the counter does not see.
        per_module: top-level module name -> MACs (sampling included); modules of one class are summed
            (``vehicle_pillars+infrastructure_pillars``; the trunk runs once per side).
    """

    total: int
    counted: int
    sampling: int
    per_module: dict[str, int]


def synthetic_frame(cfg: ModelConfig, points_per_side: int = 30000, seed: int = 0,
                    with_infrastructure: bool = True) -> CooperativeFrame:
    """A cooperative frame with uniformly random points inside each side's range and no GT.

    The infrastructure LiDAR sits 30 m ahead of the vehicle, looking back at it (yaw pi), so both
    ranges overlap.
    """
    rng = np.random.default_rng(seed)

    def cloud(r):
        lo, hi = np.array(r[:3]), np.array(r[3:])
        xyz = lo + rng.random((points_per_side, 3)) * (hi - lo)
        return np.concatenate([xyz, rng.random((points_per_side, 1)) * 255], 1).astype(np.float32)

    veh = AgentFrame(AgentRole.VEHICLE, "000000", "0000", 0.0, cloud(cfg.vehicle_pillars.point_cloud_range),
                     np.eye(4))
    if not with_infrastructure:
        return CooperativeFrame(veh, None, None, 0.0, ObjectLabels.empty())
    T_veh_from_inf = make_transform(rotation_z(np.pi), [30.0, 0.0, 0.0])
    inf = AgentFrame(AgentRole.INFRASTRUCTURE, "000000", "0000", -0.1,
                     cloud(cfg.infrastructure_pillars.point_cloud_range), T_veh_from_inf)
    return CooperativeFrame(veh, inf, T_veh_from_inf, 0.1, ObjectLabels.empty())


def count_macs(model: nn.Module, frame: CooperativeFrame) -> MacCount:
    """MACs of one inference step of ``model`` (a :class:`LETVIC`) on ``frame`` from an empty state."""
    from letvic.models.lifecycle import Lifecycle

    was_training = model.training
    grads = [p.requires_grad for p in model.parameters()]
    model.eval()
    # no tensor may require grad (instead of torch.no_grad(), whose parameter inputs the counter's
    # module tracker cannot hook)
    model.requires_grad_(False)
    counter = FlopCounterMode(display=False, custom_mapping=dict(_SAMPLING_OPS))
    try:
        with counter:
            state = model.initial_state()
            model.step(model.prepare(frame, state, with_gt=False), state, Lifecycle(model.cfg.tracking))
    finally:
        model.train(was_training)
        for p, g in zip(model.parameters(), grads):
            p.requires_grad_(g)
    counts = counter.get_flop_counts()
    root = "Global"
    total_flops = sum(counts.get(root, {}).values())
    sampling_names = {str(op).split(".")[-1] for op in _SAMPLING_OPS}
    sampling = sum(v for k, v in counts.get(root, {}).items() if str(k).split(".")[-1] in sampling_names)
    # step() is not forward(), so the counter names top-level modules by class: map back to attributes
    names: dict[str, list[str]] = {}
    for attr, child in model.named_children():
        names.setdefault(type(child).__name__, []).append(attr)
    per_module: dict[str, int] = {}
    for key, ops in counts.items():
        if key != root and "." not in key:
            label = "+".join(names.get(key, [key]))
            if key == "ClassHead":
                label = "heads.cls"
            elif key == "BoxHead":
                label = "heads.box"
            per_module[label] = per_module.get(label, 0) + sum(ops.values()) // 2
    return MacCount(total=total_flops // 2, counted=(total_flops - sampling) // 2, sampling=sampling // 2,
                    per_module=per_module)
