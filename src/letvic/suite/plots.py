"""Plots of the suite: each metric against latency, one line per model (matplotlib, PNG)."""

from __future__ import annotations

from pathlib import Path

from letvic.suite.rows import METRICS, ResultRow

_TITLES = {"mAP": "mAP (mean)", "mAP_car": "mAP (car)", "AMOTA": "AMOTA (mean)", "AMOTA_car": "AMOTA (car)",
           "AMOTP": "AMOTP (mean, m)", "AMOTP_car": "AMOTP (car, m)", "MOTA": "MOTA (mean)", "IDS": "IDS"}


def plot_metrics_vs_latency(rows: list[ResultRow], out_png: str | Path, title: str) -> Path | None:
    """One subplot per metric (``METRICS``), x = latency (ms), one line per (model, dataset) series.

    Only rows with metrics are drawn; a model keeps its colour, its series on the "clean" dataset
    (no calibration error) is dashed. Returns None (and
    writes nothing) when no row has metrics.
    """
    ok = [r for r in rows if r.ok]
    if not ok:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series: dict[tuple[str, str], list[ResultRow]] = {}
    for r in ok:
        series.setdefault((r.display, r.dataset), []).append(r)
    displays = list(dict.fromkeys(d for d, _ in series))
    colours = {d: plt.get_cmap("tab10")(i % 10) for i, d in enumerate(displays)}  # one colour per model
    fig, axes = plt.subplots(2, 4, figsize=(18, 8), squeeze=False)
    for ax, metric in zip(axes.ravel(), METRICS):
        for (display, dataset), rs in series.items():
            pts = sorted((r.latency_ms, getattr(r, metric)) for r in rs if getattr(r, metric) is not None)
            if not pts:
                continue
            label = display + (" (no calib. error)" if dataset == "clean" else "")
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", color=colours[display],
                    linestyle="--" if dataset == "clean" else "-", label=label)
        ax.set_title(_TITLES[metric])
        ax.set_xlabel("latency (ms)")
        ax.grid(alpha=0.3)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="lower center", ncol=min(4, len(labels)), frameon=False)
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.08, 1, 0.96))
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out
