"""The bandwidth table of the benchmark suite: bytes per frame against mAP / AMOTA for LET-VIC's message codec
settings at 0 and 300 ms (``letvic benchmark --bandwidth``).

Each setting is a checkpoint and a codec preset (:data:`~letvic.models.codec_config.MESSAGE_PRESETS`): the
shipped ``letvic_small`` uncompressed (``none``: a version-1 float32 message), with float16 or int8 values, and
the codec checkpoints ``letvic_small_codec_k{4,8,16}`` (a learned k-channel bottleneck, int8, zstandard;
and ``letvic_small_codec_sparse``, a k = 8 codec fine-tuned with its cells gated at confidence 0.5, at two
sparsity thresholds). A setting is tracked on the suite's main dataset with
:func:`~letvic.engine.inference.track_dataset` while a :class:`~letvic.engine.message_settings.MessageMeter`
serialises the message of every infrastructure sweep; ``bytes_per_frame`` is the median of those ``len()``.
PointPillars late fusion (boxes) and early fusion (points), and FFNet (issue 19) when the run has it, come from
the same run's latency rows and cost rows (their bytes: the cost stage's float32 figure). Tracking and
evaluation are cached like the other stages (keys: checkpoint sha256, codec settings, data, split, latency).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from letvic.models.codec_config import describe, message_preset
from letvic.suite.cache import StageLog, file_sha256, is_fresh, mark_done, stage_key
from letvic.suite.evaluation import GroundTruthCache, evaluate_stage
from letvic.suite.tracking import TrackOutput

BANDWIDTH_VERSION = 1
#: the latencies of the table (ms)
LATENCIES_MS = (0, 300)
#: the fusion baselines beside the codec (model name in the latency suite, what they send)
BASELINES = (("pointpillars_small_late", "late fusion (boxes)"), ("pointpillars_small_early", "early fusion (points)"),
             ("ffnet_small", "FFNet (features + flow)"))


@dataclass(frozen=True)
class BandwidthSetting:
    """One row group of the table: ``checkpoint`` (a file name in the assets folder) run with ``preset``."""

    preset: str
    checkpoint: str


def bandwidth_settings() -> list[BandwidthSetting]:
    """The settings of the table, in the order they run (the table lists them by size)."""
    base, k8 = "letvic_small.safetensors", "letvic_small_codec.safetensors"
    sparse = "letvic_small_codec_sparse.safetensors"
    return [BandwidthSetting("none", base), BandwidthSetting("k8", k8), BandwidthSetting("k8_sparse30", sparse),
            BandwidthSetting("k8_sparse50", sparse), BandwidthSetting("float16", base), BandwidthSetting("int8", base),
            BandwidthSetting("k16", "letvic_small_codec_k16.safetensors"),
            BandwidthSetting("k4", "letvic_small_codec_k4.safetensors")]


@dataclass
class BandwidthRecord:
    """One row: a codec (or a fusion baseline) at one latency. ``bytes_per_frame``: median ``len()`` of the
    serialised message over the split's infrastructure sweeps (baselines: the cost stage's float32 figure)."""

    codec: str
    model: str
    latency_ms: int
    status: str = "ok"
    bytes_per_frame: float | None = None
    bytes_min: float | None = None
    bytes_max: float | None = None
    mAP: float | None = None
    AMOTA: float | None = None
    ms_per_frame: float | None = None
    frames: int | None = None


def _track(setting: BandwidthSetting, path: Path, root: Path, split: str, ms: int, out: Path, device,
           log: StageLog, progress: bool) -> tuple[TrackOutput, dict]:
    """Track one setting at ``ms`` (cached): its results files and its message sizes."""
    from letvic.data.formats import open_dataset
    from letvic.engine.inference import track_dataset
    from letvic.engine.message_settings import MessageMeter, with_message
    from letvic.engine.trainer import load_model
    from letvic.eval.results import results_from_predictions, write_results

    folder = out / "bandwidth" / setting.preset / f"{ms}ms"
    key = stage_key("bandwidth_track", BANDWIDTH_VERSION, checkpoint=file_sha256(path), preset=setting.preset,
                    codec=asdict(message_preset(setting.preset)), data=str(root), split=split, latency_ms=ms)
    tracking, detection, sizes_path = folder / "tracking.json", folder / "detection.json", folder / "message.json"
    what = f"{setting.preset} @ {ms} ms"
    if is_fresh(folder, "bandwidth_track", key, log) and sizes_path.is_file():
        log.cached("bandwidth_track", what)
        info = json.loads(sizes_path.read_text())
    else:
        start = time.perf_counter()
        model = with_message(load_model(path, device), setting.preset, [])
        dataset = open_dataset(root, split=split, latency_ms=ms)
        meter = MessageMeter(model)
        run = track_dataset(model, dataset, progress=progress, meter=meter)
        folder.mkdir(parents=True, exist_ok=True)
        write_results(tracking, results_from_predictions(run.tracking, "tracking"))
        write_results(detection, results_from_predictions(run.detection, "detection"))
        info = {"codec": describe(model.cfg.message), "bytes": meter.sizes, "frames": run.frames,
                "vehicle_only_frames": run.vehicle_only_frames, "ms_per_frame": run.ms_per_frame}
        sizes_path.write_text(json.dumps(info))
        mark_done(folder, "bandwidth_track", key, checkpoint=str(path), preset=setting.preset, latency_ms=ms)
        log.ran("bandwidth_track", what, start)
    return TrackOutput(folder, key, tracking, detection, info["frames"], info["vehicle_only_frames"],
                       info["ms_per_frame"]), info


def run_bandwidth(root: Path, split: str, assets: Path, out: Path, device, log: StageLog, rows=(), costs=(),
                  progress: bool = True, settings: list[BandwidthSetting] | None = None) -> list[BandwidthRecord]:
    """The table's records: every setting at :data:`LATENCIES_MS` (a missing checkpoint: a record saying how
    to make it), then the fusion baselines found in ``rows`` (ResultRow) / ``costs`` (CostRow) of the same run."""
    records: list[BandwidthRecord] = []
    gts = GroundTruthCache()
    for setting in settings if settings is not None else bandwidth_settings():
        path = Path(assets) / setting.checkpoint
        for ms in LATENCIES_MS:
            if not path.is_file():
                records.append(BandwidthRecord(setting.preset, path.stem, ms, status=(
                    f"not available ({path.name} missing: docs/training.md 'Codec stage' trains it)")))
                continue
            track, info = _track(setting, path, root, split, ms, out, device, log, progress)
            metrics = evaluate_stage(track, root, split, gts, log, f"bandwidth {setting.preset} @ {ms} ms")
            sizes = info["bytes"]
            records.append(BandwidthRecord(
                setting.preset, path.stem, ms, bytes_per_frame=float(np.median(sizes)) if sizes else None,
                bytes_min=float(min(sizes)) if sizes else None, bytes_max=float(max(sizes)) if sizes else None,
                mAP=metrics.get("mAP"), AMOTA=metrics.get("AMOTA"), ms_per_frame=track.ms_per_frame,
                frames=track.frames))
    for name, what in BASELINES:
        cost = next((c for c in costs if c.model == name and c.status == "ok"), None)
        for ms in LATENCIES_MS:
            row = next((r for r in rows if r.model == name and r.latency_ms == ms and r.ok), None)
            if row is None or cost is None:
                records.append(BandwidthRecord(what, name, ms, status="not in this run (--models / --latencies)"))
                continue
            records.append(BandwidthRecord(what, name, ms, bytes_per_frame=cost.sent_bytes_fp32, mAP=row.mAP,
                                           AMOTA=row.AMOTA, ms_per_frame=row.ms_per_frame, frames=row.frames))
    return records


def _fmt(value, digits: int = 3) -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def bandwidth_markdown(records: list[BandwidthRecord]) -> str:
    """The table: one line per codec (largest message first, unavailable ones last), bytes per frame and
    mAP / AMOTA at each latency."""
    lines = ["| codec | checkpoint | bytes / frame (median) | min - max | "
             + " | ".join(f"mAP {ms} ms | AMOTA {ms} ms" for ms in LATENCIES_MS) + " |",
             "|---|---|---|---|" + "---|---|" * len(LATENCIES_MS)]
    def size(codec: str) -> float:
        first = next(r for r in records if r.codec == codec)
        return -(first.bytes_per_frame or -math.inf)

    for codec in sorted(dict.fromkeys(r.codec for r in records), key=size):  # largest message first
        group = {r.latency_ms: r for r in records if r.codec == codec}
        first = group[LATENCIES_MS[0]]
        if first.status != "ok":
            lines.append(f"| {codec} | {first.model} | {first.status} | | " + " | ".join("" for _ in LATENCIES_MS * 2)
                         + " |")
            continue
        span = "-" if first.bytes_min is None else f"{first.bytes_min:.0f} - {first.bytes_max:.0f}"
        cells = " | ".join(f"{_fmt(group[ms].mAP)} | {_fmt(group[ms].AMOTA)}" if ms in group else "- | -"
                           for ms in LATENCIES_MS)
        lines.append(f"| {codec} | {first.model} | {_fmt(first.bytes_per_frame, 0)} | {span} | {cells} |")
    return "\n".join(lines) + "\n"


def plot_bandwidth(records: list[BandwidthRecord], out_png: Path) -> Path | None:
    """mAP and AMOTA against bytes per frame (log axis), one marker per setting, one colour per latency."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in records if r.status == "ok" and r.bytes_per_frame]
    if not ok:
        return None
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    markers = dict(zip(dict.fromkeys(r.codec for r in ok), "os^vD<>phX*P"))
    colours = dict(zip(LATENCIES_MS, ("tab:blue", "tab:red")))
    for ax, metric in zip(axes, ("mAP", "AMOTA")):
        for r in ok:
            value = getattr(r, metric)
            if value is None:
                continue
            ax.scatter(r.bytes_per_frame, value, marker=markers[r.codec], color=colours[r.latency_ms], s=50,
                       label=f"{r.codec} @ {r.latency_ms} ms")
        ax.set_xscale("log")
        ax.set_xlabel("bytes per frame (serialised message, median)")
        ax.set_ylabel(metric)
        ax.axvline(1.2e5, color="grey", linestyle="--", linewidth=1)
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="center right", fontsize=7)
    fig.suptitle("LET-VIC message codec: bandwidth vs accuracy (dashed: 1.2e5 B, FFNet's message)")
    fig.tight_layout(rect=(0, 0, 0.82, 1))
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return out_png


def write_bandwidth(records: list[BandwidthRecord], out: Path) -> tuple[Path, Path | None]:
    """``OUT/bandwidth.md`` (the table) and ``OUT/plots/bandwidth.png``; adds the list ``bandwidth`` to
    ``OUT/results.json`` when the suite wrote one."""
    from letvic.data.precision import fixed_tree

    md = out / "bandwidth.md"
    md.write_text("# Bandwidth: the message codec\n\n" + bandwidth_markdown(records), encoding="utf-8")
    png = plot_bandwidth(records, out / "plots" / "bandwidth.png")
    results = out / "results.json"
    if results.is_file():
        data = json.loads(results.read_text())
        data["bandwidth"] = fixed_tree([asdict(r) for r in records])
        results.write_text(json.dumps(data, indent=2))
    return md, png
