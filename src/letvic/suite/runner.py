"""``run_benchmark(cfg)``: the whole suite - datasets, checkpoints, tracking, evaluation, cost, plots,
visual comparison, results.json and results.md.

Stages and where they cache (each folder holds its stage key, see :mod:`letvic.suite.cache`):

==========  =====================================================  ==========================================
stage       output                                                 key
==========  =====================================================  ==========================================
simulate    out/data/{benchmark,benchmark_noerror,sparse}/          simulator config
train       out/train/<model>/ (trainer's run folder, resumable)    final.safetensors present
track       out/track/<dataset>/<model>/<ms>ms/{tracking,detection}  checkpoint sha256, data, split, latency
evaluate    .../metrics.json                                       track key, protocol
cost        out/cost/<model>/cost.json                             checkpoint sha256, data, device
visual      out/visual/*.png, tracks.gif                           the drawn runs' track keys
==========  =====================================================  ==========================================

results.json and results.md are rewritten on every run (cheap) from the stage outputs.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

from letvic.data.precision import fixed_tree
from letvic.engine.hardware import hardware_name
from letvic.errors import LetvicError
from letvic.suite.cache import StageLog
from letvic.suite.config import DataKind, ModelEntry, ModelKind, Suite, SuiteConfig
from letvic.suite.cost import cost_stage
from letvic.suite.datasets import SuiteDataset, prepare_datasets
from letvic.suite.evaluation import GroundTruthCache, evaluate_stage
from letvic.suite.models import model_entries, select_entries
from letvic.suite.plots import plot_metrics_vs_latency
from letvic.suite.rows import CostRow, ResultRow
from letvic.suite.tables import render_markdown
from letvic.suite.tracking import TrackOutput, load_runner, track_stage
from letvic.suite.training import CheckpointInfo, resolve_checkpoint
from letvic.suite.visual import VisualModel, visual_stage

#: datasets each suite evaluates on (the first is its primary one: cost, visual)
SUITE_DATA: dict[Suite, tuple[DataKind, ...]] = {
    Suite.LATENCY: (DataKind.MAIN,),
    Suite.CEC: (DataKind.MAIN, DataKind.CLEAN),
    Suite.SPARSE: (DataKind.SPARSE,),
}


class CheckpointLoadError(Exception):
    """A checkpoint that exists but does not load into its model (its message is the row status)."""


@dataclass
class SuiteReport:
    """What :func:`run_benchmark` produced."""

    rows: list[ResultRow]
    costs: list[CostRow]
    checkpoints: dict[str, CheckpointInfo]
    results_json: Path
    results_md: Path
    plots: dict[str, Path]
    visual: list[Path]
    gif: Path | None
    log: StageLog
    seconds: float = 0.0
    datasets: dict[str, SuiteDataset] = field(default_factory=dict)


def uses_infrastructure(entry: ModelEntry) -> bool:
    return "model.use_infrastructure=false" not in entry.train_overrides and entry.fusion != "vehicle"


def panel_title(entry: ModelEntry) -> str:
    """A short panel title (the panel adds frame id and counts): "PP+AB3DMOT early" for PointPillars,
    "LET-VIC det+AB3DMOT" for LET-VIC's detections tracked by AB3DMOT."""
    if entry.kind is ModelKind.LETVIC_AB3DMOT:
        return "LET-VIC det+AB3DMOT"
    return f"PP+AB3DMOT {entry.fusion}" if entry.fusion else entry.display


def _row(entry: ModelEntry, dataset: DataKind, ms: int, ckpt: CheckpointInfo, status: str = "ok") -> ResultRow:
    return ResultRow(entry.suite.value, entry.name, entry.display, dataset.value, int(ms), status,
                     checkpoint_sha256=ckpt.sha256, steps=ckpt.steps, budget_s=ckpt.budget_s, train_s=ckpt.train_s,
                     hardware=ckpt.hardware)


def run_benchmark(cfg: SuiteConfig, log: StageLog | None = None) -> SuiteReport:
    """Run the configured suites (see the module docstring); missing models give "not available" rows."""
    import torch
    from tqdm.auto import tqdm

    from letvic.engine.distributed import pick_device

    start = time.perf_counter()
    log = log or StageLog()
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    if cfg.threads > 0:
        torch.set_num_threads(cfg.threads)
    device = pick_device(cfg.device)
    entries = select_entries(model_entries(cfg.preset, cfg.assets), cfg.suites, cfg.models)
    needed = {d for e in entries for d in SUITE_DATA[e.suite]} | {e.train_data for e in entries}
    datasets = prepare_datasets(cfg, needed, log)

    checkpoints = {e.name: resolve_checkpoint(e, cfg, datasets, log) for e in entries}
    models: dict[str, object] = {}

    def getter(entry: ModelEntry):
        def get():
            if entry.name not in models:
                try:
                    models[entry.name] = load_runner(entry, checkpoints[entry.name].path, device)
                except (LetvicError, RuntimeError, KeyError, ValueError) as exc:  # stale or foreign weights
                    raise CheckpointLoadError(f"not available (checkpoint does not load: {exc})"[:300]) from exc
            return models[entry.name]
        return get

    rows: list[ResultRow] = []
    tracks: dict[tuple[str, DataKind, int], TrackOutput] = {}
    gts = GroundTruthCache()
    jobs = [(e, d, ms) for e in entries for d in SUITE_DATA[e.suite] for ms in cfg.latencies_ms]
    for entry, kind, ms in tqdm(jobs, desc="track+evaluate", unit="run", disable=not cfg.progress, dynamic_ncols=True):
        ckpt, data = checkpoints[entry.name], datasets[kind]
        if not ckpt.available:
            rows.append(_row(entry, kind, ms, ckpt, ckpt.status))
            continue
        if not data.available:
            rows.append(_row(entry, kind, ms, ckpt, f"not available ({data.reason})"))
            continue
        same = next((r for r in rows if r.model == entry.name and r.dataset == kind.value and r.ok), None)
        if same is not None and not uses_infrastructure(entry):
            # a vehicle-only model never reads the infrastructure: latency changes nothing of its run
            rows.append(replace(same, latency_ms=int(ms)))
            tracks[(entry.name, kind, ms)] = tracks[(entry.name, kind, same.latency_ms)]
            continue
        try:
            track = track_stage(entry, ckpt.sha256, getter(entry), data, cfg.split, ms, out, str(device), log,
                                cfg.progress)
        except CheckpointLoadError as exc:
            checkpoints[entry.name] = replace(ckpt, status=str(exc))
            rows.append(_row(entry, kind, ms, ckpt, str(exc)))
            continue
        tracks[(entry.name, kind, ms)] = track
        metrics = evaluate_stage(track, data.root, cfg.split, gts, log,
                                 f"{entry.name} on {kind.value} @ {ms} ms")
        row = _row(entry, kind, ms, ckpt)
        for k, v in metrics.items():
            setattr(row, k, v)
        row.ms_per_frame, row.frames, row.vehicle_only_frames = track.ms_per_frame, track.frames, track.vehicle_only_frames
        rows.append(row)

    first_ms = cfg.latencies_ms[0]
    costs: list[CostRow] = []
    for entry in entries:
        ckpt = checkpoints[entry.name]
        primary = SUITE_DATA[entry.suite][0]
        if not ckpt.available or not datasets[primary].available:
            costs.append(CostRow(entry.name, entry.display, status=ckpt.status or "not available (no data)"))
            continue
        try:
            costs.append(cost_stage(entry, ckpt.path, ckpt.sha256, getter(entry), datasets[primary], cfg.split,
                                    out, device, cfg.cost_frames, log))
        except CheckpointLoadError as exc:
            checkpoints[entry.name] = replace(ckpt, status=str(exc))
            costs.append(CostRow(entry.name, entry.display, status=str(exc)))

    plots: dict[str, Path] = {}
    for suite in cfg.suites:
        png = plot_metrics_vs_latency([r for r in rows if r.suite == suite.value], out / "plots" / f"{suite.value}.png",
                                      f"{suite.value} suite: metrics vs infrastructure latency")
        if png is not None:
            plots[suite.value] = png

    pngs, gif = [], None
    for suite in cfg.suites:
        primary = SUITE_DATA[suite][0]
        drawn = [VisualModel(panel_title(e), tracks[(e.name, primary, first_ms)], uses_infrastructure(e))
                 for e in entries if e.suite is suite and (e.name, primary, first_ms) in tracks]
        if drawn:
            pngs, gif = visual_stage(datasets[primary].root, cfg.split, first_ms, drawn, cfg.visual_frames, out, log)
            break

    hardware = hardware_name(cfg.device)
    header = {"hardware": hardware, "device": str(device),
              "training": (f"--train, {cfg.budget_min:g} min per missing model" if cfg.train
                           else "none here (the Checkpoints table says how each was trained)"),
              "split": cfg.split, "latencies (ms)": ", ".join(str(x) for x in cfg.latencies_ms)}
    for kind, d in datasets.items():
        header[f"data ({kind.value})"] = (str(d.root) + (" (simulated)" if d.simulated else f" ({d.data_format})")
                                          if d.root else d.reason)
    cec_none = next((e.name for e in entries if e.suite is Suite.CEC and e.name.endswith("_cec_none")), "")
    results_json = out / "results.json"
    results_json.write_text(json.dumps(fixed_tree({  # floats at the precision of letvic.data.precision
        "header": header, "hardware": hardware, "device": str(device), "budget_min": cfg.budget_min,
        "latencies_ms": list(cfg.latencies_ms), "split": cfg.split, "suites": [s.value for s in cfg.suites],
        "datasets": {k.value: {"root": str(d.root) if d.root else None, "key": d.key, "simulated": d.simulated,
                               "format": d.data_format, "status": d.reason or "ok"} for k, d in datasets.items()},
        "checkpoints": {n: c.to_json() for n, c in checkpoints.items()},
        "rows": [r.to_json() for r in rows], "cost": [c.to_json() for c in costs],
        "plots": {k: str(v) for k, v in plots.items()}, "visual": [str(p) for p in pngs],
        "gif": str(gif) if gif else None,
        "stages": [{"stage": r.stage, "what": r.what, "cached": r.cached, "seconds": r.seconds} for r in log.records],
        "recomputed_cache_entries": [{"stage": e.stage, "path": str(e.path), "why": e.why} for e in log.invalid],
    }), indent=2, default=str), encoding="utf-8")
    results_md = out / "results.md"
    results_md.write_text(render_markdown(rows, costs, {n: c.to_json() for n, c in checkpoints.items()},
                                          cfg.latencies_ms, header, plots, pngs, gif, out, cec_none), encoding="utf-8")
    return SuiteReport(rows, costs, checkpoints, results_json, results_md, plots, pngs, gif, log,
                       time.perf_counter() - start, {k.value: d for k, d in datasets.items()})

