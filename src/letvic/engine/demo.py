"""``letvic demo``: the whole system in a few minutes on a CPU.

1. Simulates the ``demo`` preset (unless ``--data`` names an SPD root, or it was simulated before).
2. Tracks its validation split with the shipped LET-VIC and LET-V models (``src/letvic/assets/models``,
   how they were trained: docs/training.md).
3. Evaluates both with the nuScenes protocol and prints one table.
4. Draws side-by-side BEV frames of both models' tracks (PNG) and an animation (GIF).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

from letvic.data.precision import fixed_tree
from letvic.errors import ConfigError

#: the shipped checkpoints (package data, so an installed letvic finds them)
ASSETS = Path(__file__).resolve().parents[1] / "assets" / "models"
SHIPPED = {"LET-VIC": ASSETS / "letvic_small.safetensors", "LET-V": ASSETS / "letv_small.safetensors"}


@dataclass(frozen=True)
class DemoConfig:
    """Attributes:
    out: output folder (data/, results, frames/, tracks.gif, metrics.json).
    data: an SPD root to use instead of simulating.
    split: the split to track and evaluate.
    models: display name -> checkpoint.
    latency_frames: infrastructure delay.
    draw_frames: how many frames of the first sequence to draw (0: none).
    seed: simulator seed.
    device: "auto", "cpu", "cuda".
    record: a 3-D recording (.rrd / .mcap) of the first model's run over the split, or None.
    """

    out: Path = Path("demo_out")
    data: Path | None = None
    split: str = "val"
    models: dict[str, Path] = field(default_factory=lambda: dict(SHIPPED))
    latency_frames: int = 0
    draw_frames: int = 30
    seed: int = 0
    device: str = "auto"
    record: Path | None = None


@dataclass
class DemoReport:
    """Metrics per model name, the folders written, and the time it took."""

    data: Path
    metrics: dict[str, dict]
    pngs: list[Path]
    gif: Path | None
    seconds: float
    recording: Path | None = None

    def table(self) -> str:
        keys = ("mAP", "AMOTA", "AMOTP", "MOTA", "IDS", "ms_per_frame")
        head = f"{'model':<10}" + "".join(f"{k:>14}" for k in keys)
        rows = [head, "-" * len(head)]
        for name, m in self.metrics.items():
            rows.append(f"{name:<10}" + "".join(
                f"{m[k]:>14.3f}" if isinstance(m.get(k), float) else f"{str(m.get(k)):>14}" for k in keys))
        return "\n".join(rows)


def _simulated_root(cfg: DemoConfig, progress: bool) -> Path:
    from letvic.sim.config import preset
    from letvic.sim.simulate import simulate

    root = cfg.out / "data"
    if (root / "cooperative" / "data_info.json").is_file():
        return root
    simulate(root, preset("demo").replace(seed=cfg.seed), progress=progress)
    return root


def run_demo(cfg: DemoConfig, progress: bool = True) -> DemoReport:
    """Run the demo (see the module docstring); raises ConfigError when a checkpoint is missing."""
    from letvic.data.formats import open_dataset
    from letvic.engine.distributed import pick_device
    from letvic.engine.inference import track_dataset
    from letvic.engine.trainer import load_model
    from letvic.eval.ground_truth import ground_truth_from_spd
    from letvic.eval.metrics import evaluate_detection, evaluate_tracking, summary_json
    from letvic.eval.results import results_from_predictions, write_results
    from letvic.viz.tracks import Panel, plot_panels, write_gif

    start = time.perf_counter()
    missing = [f"{name}: {path}" for name, path in cfg.models.items() if not Path(path).is_file()]
    if missing:
        raise ConfigError("checkpoint not found - " + "; ".join(missing)
                          + " (train one with `letvic train`, see docs/training.md)")
    cfg.out.mkdir(parents=True, exist_ok=True)
    root = Path(cfg.data) if cfg.data is not None else _simulated_root(cfg, progress)
    device = pick_device(cfg.device)
    dataset = open_dataset(root, split=cfg.split, latency_frames=cfg.latency_frames)
    if len(dataset) == 0:
        raise ConfigError(f"{root}: split {cfg.split!r} is empty")
    gt = ground_truth_from_spd(root, cfg.split)
    metrics, runs, uses_inf = {}, {}, {}
    for name, path in cfg.models.items():
        model = load_model(path, device)
        run = track_dataset(model, dataset, progress=progress)
        slug = name.lower().replace("-", "")
        tracking = results_from_predictions(run.tracking, "tracking")
        write_results(cfg.out / f"{slug}_tracking.json", tracking)
        detection = results_from_predictions(run.detection, "detection")
        write_results(cfg.out / f"{slug}_detection.json", detection)
        summary = summary_json(evaluate_detection(gt, detection), evaluate_tracking(gt, tracking))
        metrics[name] = {k: summary[k] for k in ("mAP", "AMOTA", "AMOTP", "MOTA", "IDS")} | {
            "ms_per_frame": run.ms_per_frame, "vehicle_only_frames": run.vehicle_only_frames}
        runs[name] = {p.frame_id: p for p in run.tracking}
        uses_inf[name] = model.cfg.use_infrastructure
    metrics = fixed_tree(metrics)  # the values written (and reported): letvic.data.precision
    (cfg.out / "metrics.json").write_text(json.dumps(metrics, indent=2), encoding="utf-8")

    pngs: list[Path] = []
    if cfg.draw_frames > 0:
        first_seq = next(iter(dataset.sequences().values()))
        for index in first_seq[: cfg.draw_frames]:
            frame = dataset[index]
            panels = [Panel(name, runs[name][frame.frame_id], uses_inf[name]) for name in cfg.models]
            pngs.append(plot_panels(frame, panels, cfg.out / "frames" / f"{frame.frame_id}.png"))
    gif = write_gif(pngs, cfg.out / "tracks.gif") if pngs else None
    recording = None
    if cfg.record is not None:
        from letvic.viz.record.recorder import record_run

        name = next(iter(cfg.models))
        recording = record_run(dataset, runs[name], cfg.record, progress=progress,
                               vehicle_only=lambda f: f.infrastructure is None or not uses_inf[name]).path
    return DemoReport(root, metrics, pngs, gif, time.perf_counter() - start, recording)
