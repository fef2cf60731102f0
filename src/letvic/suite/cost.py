"""Cost stage: parameters, MACs per frame, inference time, peak memory, and bytes sent per frame.

- parameters: all parameters of the model; MACs: :func:`letvic.models.complexity.count_macs` on a
  synthetic cooperative frame (LET-VIC / LET-V); for PointPillars torch's FLOP counter around one
  ``detect`` (None when it cannot count it).
- inference ms per frame and peak memory: loading the model and running ``cost_frames`` consecutive
  real frames as the tracking stage runs them (LET-VIC: the model's step with its track state;
  PointPillars and LET-VIC detections + AB3DMOT: ``detect`` + AB3DMOT, the latter's ``detect``
  being LET-VIC's step). ms per frame: the median wall time of the frames after the
  first (a warm-up), model and tracker only, CUDA synchronised - measured here rather than taken
  from the tracking runs, so that the cost table can be re-measured on a quiet machine in seconds
  (delete ``OUT/cost``). Peak memory, CPU: in a fresh process (``spawn``, the suite's thread count),
  the growth of its peak resident set size (Linux ``VmHWM``) over the size after the imports -
  weights, activations and the allocator's pools, without what earlier stages of the suite left
  behind; the timing comes from the same run. CUDA: ``torch.cuda.max_memory_allocated`` over the
  frames (weights included), after a reset, in this process.
- bytes sent: what the vehicle receives per frame from the infrastructure. LET-VIC: the
  infrastructure side's multi-level BEV feature maps (``LETVIC.side_features``) that VIC
  cross-attention samples, at float32 and float16 (LET-VIC detections + AB3DMOT: the same model, the
  same bytes; its parameters and MACs are LET-VIC's too, AB3DMOT has no weights and is not counted in
  MACs, only in ms per frame); LET-V and PointPillars (vehicle): 0; early fusion:
  the raw points; intermediate fusion: the infrastructure's finest trunk level (what the detector
  warps and fuses); late fusion: the infrastructure side's decoded boxes x 9 values; FFNet and
  V2VNet: the length of the serialised message their detector fused (``last_message.to_bytes()``,
  tensors at float32 / float16, header and timestamps included; mean over the frames after the first
  that had one - FFNet's first frame has no earlier sweep, so no flow):
  FFNet's latent map + latent flow, V2VNet's infrastructure node state. MACs of these two: torch's
  FLOP counter around one ``detect`` of the second frame (so FFNet's flow generator is counted). The raw
  infrastructure point cloud (N x 4 float32) is the reference.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

from letvic.suite.cache import (CacheEntryError, StageLog, entry_number, entry_object, entry_text, is_fresh, mark_done,
                                read_cached, stage_key)
from letvic.suite.config import ModelEntry, ModelKind
from letvic.suite.datasets import SuiteDataset
from letvic.suite.rows import CostRow

COST_VERSION = 3
_BOX_VALUES = 9  # centre (3), size (3), yaw, score, class


def _rss_kib(field: str) -> int | None:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


class PeakMemory:
    """Context manager: growth (MiB) of this process's peak resident set size over the block (Linux
    ``VmHWM``, reset through ``/proc/self/clear_refs`` where allowed); ``.mib`` after, None without
    ``/proc``. In a long-lived process memory freed earlier is reused without growth: measure in a fresh
    one (:func:`measure_frames`)."""

    def __init__(self) -> None:
        self.mib: float | None = None

    def __enter__(self) -> PeakMemory:
        try:
            Path("/proc/self/clear_refs").write_text("5")  # resets VmHWM to the current RSS
        except OSError:
            pass
        self._base = _rss_kib("VmRSS")
        return self

    def __exit__(self, *exc) -> None:
        peak = _rss_kib("VmHWM")
        if peak is not None and self._base is not None:
            self.mib = max(0, peak - self._base) / 1024.0


def _frames(dataset: SuiteDataset, split: str, n: int) -> list:
    """Up to ``n`` frames of the split with an infrastructure sweep (fewer if the split has fewer)."""
    from letvic.data.formats import open_dataset

    ds = open_dataset(dataset.root, split=split)
    out = []
    for i in range(len(ds)):
        frame = ds[i]
        if frame.infrastructure is not None:
            out.append(frame)
        if len(out) >= n:
            break
    return out or [ds[0]]


def run_frames(entry: ModelEntry, model, frames: list) -> list[float]:
    """Inference over ``frames`` as the tracking stage runs it (LET-VIC: one track state through the
    frames; PointPillars, LET-VIC detections + AB3DMOT: ``reset``, then ``detect`` and one AB3DMOT
    tracker), without gradients.

    Returns:
        the wall seconds of each frame (model and tracker; CUDA synchronised).
    """
    import torch

    device = next(model.parameters()).device
    model.eval()
    if entry.kind.tracked_by_ab3dmot:
        from letvic.baselines.ab3dmot.tracker import AB3DMOT, AB3DMOTConfig
        from letvic.baselines.pipeline import DEFAULT_TRACKING_MIN_SCORE

        tracker = AB3DMOT(AB3DMOTConfig(min_score=DEFAULT_TRACKING_MIN_SCORE))
        model.reset()

        def step(frame) -> None:
            tracker.step(model.detect(frame), frame.vehicle.T_world_from_lidar)
    else:
        from letvic.models.lifecycle import Lifecycle

        state, lifecycle = model.initial_state(), Lifecycle(model.cfg.tracking)

        def step(frame) -> None:
            nonlocal state
            state = model.step(frame, state, lifecycle).state

    seconds = []
    with torch.no_grad():
        for frame in frames:
            start = time.perf_counter()
            step(frame)
            if device.type == "cuda":
                torch.cuda.synchronize(device)
            seconds.append(time.perf_counter() - start)
    return seconds


def ms_per_frame(seconds: list[float]) -> float | None:
    """Median milliseconds of the frames after the first (the warm-up); the only one if just one ran."""
    timed = sorted(seconds[1:] or seconds)
    return 1000.0 * timed[len(timed) // 2] if timed else None


@dataclass(frozen=True)
class FrameCost:
    """What running the frames cost: peak memory (MiB, None where not measurable) and the wall
    seconds of each frame."""

    peak_memory_mib: float | None
    seconds: list[float]


def _measure_child(entry: ModelEntry, checkpoint: str, frames: list, threads: int) -> FrameCost:
    """In a fresh process: peak RSS growth (MiB) from after the imports through load + inference."""
    import torch

    import letvic.baselines.letvic_detector  # noqa: F401 - imported before the baseline: its size is not the model's
    import letvic.baselines.pipeline  # noqa: F401
    import letvic.engine.trainer  # noqa: F401
    from letvic.suite.tracking import load_runner

    if threads > 0:
        torch.set_num_threads(threads)
    with PeakMemory() as mem:
        seconds = run_frames(entry, load_runner(entry, Path(checkpoint), "cpu"), frames)
    return FrameCost(mem.mib, seconds)


def measure_frames(entry: ModelEntry, checkpoint: Path, get_model, frames: list, device) -> FrameCost:
    """Peak memory and per-frame time of ``entry``'s model running ``frames`` (see the module
    docstring). Where no child process can be started or there is no ``/proc``, the frames run in
    this process and the memory is None."""
    import torch

    if device.type == "cpu" and _rss_kib("VmHWM") is not None:
        import concurrent.futures
        import multiprocessing

        try:
            with concurrent.futures.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
                return pool.submit(_measure_child, entry, str(checkpoint), frames, torch.get_num_threads()).result()
        except (OSError, concurrent.futures.process.BrokenProcessPool):
            pass
    model = get_model()
    if device.type != "cuda":
        return FrameCost(None, run_frames(entry, model, frames))
    torch.cuda.synchronize(device)
    torch.cuda.reset_peak_memory_stats(device)
    seconds = run_frames(entry, model, frames)
    return FrameCost(torch.cuda.max_memory_allocated(device) / 2**20, seconds)


def _letvic_cost(model, frames: list, row: CostRow) -> None:
    from letvic.models.complexity import count_macs, synthetic_frame

    row.macs = int(count_macs(model, synthetic_frame(model.cfg)).total)
    model.eval()
    import torch

    with torch.no_grad():
        sides = model.side_features(model.prepare(frames[0], model.initial_state(), with_gt=False))
        numel = sum(t.numel() for side in sides[1:] for t in side.levels)
    row.sent_bytes_fp32, row.sent_bytes_fp16 = 4.0 * numel, 2.0 * numel
    row.what_is_sent = (f"infrastructure BEV features, {len(sides[1].levels)} levels" if len(sides) > 1
                        else "nothing (vehicle only)")


def _late_infrastructure_boxes(detector, frames: list) -> float:
    """Mean number of boxes the infrastructure side of a late-fusion detector sends per frame (its own
    decoded detections; the infrastructure label count where the detector's outputs cannot be split)."""
    import torch

    from letvic.data.structures import AgentRole

    counts = []
    try:
        with torch.no_grad():
            for frame in frames:
                sides = detector.forward(detector.prepare(frame, with_gt=False))
                counts += [len(detector.decode_side(s)) for s in sides if s.role is AgentRole.INFRASTRUCTURE]
    except Exception:  # noqa: BLE001 - another detector API: estimate from the labels
        counts = [len(f.infrastructure.labels) for f in frames
                  if f.infrastructure is not None and f.infrastructure.labels is not None]
    return float(sum(counts)) / max(1, len(frames))


def _pointpillars_cost(entry: ModelEntry, detector, frames: list, row: CostRow) -> None:
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    from letvic.models.trunk import BEVTrunk

    detector.eval()
    outputs: list[tuple[int, ...]] = []
    # the finest trunk level of each call (B, C, H, W): what the PointPillars head reads (and intermediate
    # fusion warps); both sides may go through the trunk as one batch of two (vehicle first)
    hooks = [m.register_forward_hook(lambda _m, _i, out: outputs.append(
        tuple((out[0] if isinstance(out, (list, tuple)) else out).shape)))
        for m in detector.modules() if isinstance(m, BEVTrunk)]
    try:
        with torch.no_grad():
            try:
                counter = FlopCounterMode(display=False)
                with counter:
                    detector.detect(frames[0])
                row.macs = int(counter.get_total_flops() // 2)
            except Exception:  # noqa: BLE001 - a model the counter cannot trace: MACs unknown
                row.macs = None
            trunk_calls = list(outputs)
    finally:
        for h in hooks:
            h.remove()
    inf_points = float(sum(len(f.infrastructure.points) for f in frames if f.infrastructure is not None)
                       / max(1, len(frames)))
    match entry.fusion:
        case "early":
            sent, row.what_is_sent = 16.0 * inf_points, "raw infrastructure points"
            row.sent_bytes_fp32, row.sent_bytes_fp16 = sent, sent / 2
        case "intermediate":
            per_sample = [math.prod(shape[1:]) for shape in trunk_calls for _ in range(shape[0])]
            numel = float(sum(per_sample[1:]))  # every sample after the vehicle's
            row.sent_bytes_fp32, row.sent_bytes_fp16 = 4 * numel, 2 * numel
            row.what_is_sent = "infrastructure BEV features (finest trunk level)"
        case "late":
            boxes = _late_infrastructure_boxes(detector, frames)
            row.sent_bytes_fp32, row.sent_bytes_fp16 = 4.0 * _BOX_VALUES * boxes, 2.0 * _BOX_VALUES * boxes
            row.what_is_sent = f"infrastructure boxes ({_BOX_VALUES} values each)"
        case _:
            row.sent_bytes_fp32, row.sent_bytes_fp16, row.what_is_sent = 0.0, 0.0, "nothing (vehicle only)"


def _fused_cost(detector, frames: list, row: CostRow) -> None:
    """MACs and serialised message bytes of an FFNet / V2VNet detector (see the module docstring)."""
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    detector.eval()
    detector.reset()
    fp32, fp16, what = [], [], ""
    with torch.no_grad():
        for i, frame in enumerate(frames):
            if i == min(1, len(frames) - 1):
                counter = FlopCounterMode(display=False)
                with counter:
                    detector.detect(frame)
                row.macs = int(counter.get_total_flops() // 2)
            else:
                detector.detect(frame)
            message = detector.last_message
            if message is not None and (i > 0 or len(frames) == 1):  # the first frame is the warm-up, as for the time
                fp32.append(len(message.to_bytes(torch.float32)))
                fp16.append(len(message.to_bytes(torch.float16)))
                what = message.summary
    detector.reset()
    row.sent_bytes_fp32 = sum(fp32) / len(fp32) if fp32 else 0.0
    row.sent_bytes_fp16 = sum(fp16) / len(fp16) if fp16 else 0.0
    row.what_is_sent = f"{what}, serialised" if what else "nothing (no infrastructure sweep in the frames)"


def parse_cost_row(obj) -> CostRow:
    """A :class:`CostRow` from a ``cost.json`` this stage wrote: its fields and no others, names and
    descriptions strings, counts non-negative integers, sizes and times finite numbers >= 0 (any may be
    null where the row has none); :class:`CacheEntryError` otherwise."""
    row = entry_object(obj, ("model", "display"))
    known = {f.name for f in dataclasses.fields(CostRow)}
    unknown = sorted(set(row) - known)
    if unknown:
        raise CacheEntryError(f"unknown field(s) {unknown}")
    values = {}
    for f in dataclasses.fields(CostRow):
        if f.name not in row:
            continue
        if f.name in ("model", "display", "status", "device", "what_is_sent"):
            values[f.name] = entry_text(row, f.name)
        else:
            values[f.name] = entry_number(row, f.name, integer=f.name in ("parameters", "macs"), at_least=0,
                                          optional=True)
    return CostRow(**values)


def cost_stage(entry: ModelEntry, checkpoint: Path, checkpoint_sha256: str, get_model, dataset: SuiteDataset,
               split: str, out: Path, device, frames: int, log: StageLog) -> CostRow:
    """The :class:`CostRow` of ``entry`` (cached in ``out/cost/<name>/cost.json``); ``checkpoint`` is
    its weights file (the CPU measurement loads it in a fresh process)."""
    import torch

    folder = out / "cost" / entry.name
    key = stage_key("cost", COST_VERSION, checkpoint=checkpoint_sha256, data=dataset.key, split=split,
                    device=str(device), frames=int(frames), threads=torch.get_num_threads())
    path = folder / "cost.json"
    if is_fresh(folder, "cost", key, log) and (cached := read_cached(path, "cost", log, parse_cost_row)) is not None:
        log.cached("cost", entry.name)
        return cached
    start = time.perf_counter()
    model = get_model()
    row = CostRow(entry.name, entry.display, parameters=int(sum(p.numel() for p in model.parameters())),
                  device=str(device))
    sample = _frames(dataset, split, max(1, frames))
    row.raw_points_bytes = 16.0 * sum(len(f.infrastructure.points) for f in sample if f.infrastructure is not None) \
        / max(1, sum(f.infrastructure is not None for f in sample))
    if entry.kind is ModelKind.POINTPILLARS:
        _pointpillars_cost(entry, model, sample, row)
    elif entry.kind in (ModelKind.FFNET, ModelKind.V2VNET):
        _fused_cost(model, sample, row)
    elif entry.kind is ModelKind.LETVIC_AB3DMOT:
        _letvic_cost(model.model, sample, row)  # the wrapped LET-VIC: its MACs and what it is sent
    else:
        _letvic_cost(model, sample, row)
    measured = measure_frames(entry, checkpoint, get_model, sample, device)
    row.peak_memory_mb, row.ms_per_frame = measured.peak_memory_mib, ms_per_frame(measured.seconds)
    folder.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(row.to_json(), indent=2))
    mark_done(folder, "cost", key, checkpoint=checkpoint_sha256, device=str(device))
    log.ran("cost", entry.name, start)
    return row
