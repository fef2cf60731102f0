"""Markdown tables of the suite (results.md): Table I (latency), III (CEC), II (sparse), the margins
against the paper's, cost, checkpoints.

Rows without metrics keep their place and say why ("not available (run with --train)"). Table I's
diagnostic row "LET-VIC detections + AB3DMOT" (LET-VIC's detections, AB3DMOT's association) gets a
note under the table and its own margin against LET-VIC; it is not a tracking-by-detection baseline
(the "best tracking-by-detection" margin takes the PointPillars, FFNet and V2VNet rows). In the CEC
table, "recovered" is :func:`letvic.suite.rows.recovered_share` with ``none`` = the CEC-none model on
the data with calibration error and ``upper`` = the same model on the same scenes without error, at
the same latency.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from letvic.suite import paper
from letvic.suite.models import LETVIC_AB3DMOT_DISPLAY
from letvic.suite.paper import Margin
from letvic.suite.rows import CostRow, ResultRow, find_row, recovered_share

CEC_NONE = "none"
#: under Table I when its diagnostic row is there: what the row is and how to read it
LETVIC_AB3DMOT_NOTE = (
    f"{LETVIC_AB3DMOT_DISPLAY}: LET-VIC's own per-frame detections (the boxes of its detection file, so its mAP is "
    "LET-VIC's) tracked by AB3DMOT instead of by LET-VIC's query life cycle - a diagnostic, not a baseline. Its "
    "AMOTA / AMOTP against LET-VIC's is what end-to-end association adds on the same detections; against "
    "PointPillars + AB3DMOT, what LET-VIC's detections add under the same tracker.")


def fmt(value, digits: int = 3) -> str:
    """A table cell: "-" for None / NaN, integers without decimals, floats at ``digits`` (a value that
    rounds to zero without its sign)."""
    if value is None or (isinstance(value, float) and value != value):
        return "-"
    if isinstance(value, int) or (isinstance(value, float) and digits == 0):
        text = f"{value:.0f}"
    else:
        text = f"{value:.{digits}f}"
    return text.lstrip("-") if float(text) == 0 else text  # no "-0.0"


def _table(header: Sequence[str], body: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(cells) + " |" for cells in body]
    return lines


def _models(rows: list[ResultRow]) -> list[tuple[str, str]]:
    return list(dict.fromkeys((r.model, r.display) for r in rows))


def summary_table(rows: list[ResultRow], latencies: Sequence[int], dataset: str) -> list[str]:
    """Paper style: one row per model, one "mAP / AMOTA / AMOTP" cell (mean over classes) per latency."""
    body = []
    for model, display in _models([r for r in rows if r.dataset == dataset]):
        cells = [display]
        for ms in latencies:
            r = next((x for x in rows if x.model == model and x.dataset == dataset and x.latency_ms == ms), None)
            if r is None:
                cells.append("-")
            elif not r.ok:
                cells.append(r.status)
            else:
                cells.append(f"{fmt(r.mAP)} / {fmt(r.AMOTA)} / {fmt(r.AMOTP)}")
        body.append(cells)
    return _table(["model"] + [f"{ms} ms mAP / AMOTA / AMOTP" for ms in latencies], body)


def detail_table(rows: list[ResultRow], dataset: str) -> list[str]:
    """Every metric, one row per model and latency."""
    body = []
    for r in rows:
        if r.dataset != dataset:
            continue
        if not r.ok:
            body.append([r.display, str(r.latency_ms), r.status] + ["-"] * 9)
            continue
        body.append([r.display, str(r.latency_ms), "ok", fmt(r.mAP), fmt(r.mAP_car), fmt(r.AMOTA), fmt(r.AMOTA_car),
                     fmt(r.AMOTP), fmt(r.AMOTP_car), fmt(r.MOTA), fmt(r.IDS, 0), fmt(r.ms_per_frame, 1)])
    return _table(["model", "latency ms", "status", "mAP", "mAP car", "AMOTA", "AMOTA car", "AMOTP", "AMOTP car",
                   "MOTA", "IDS", "ms/frame"], body)


def cec_table(rows: list[ResultRow], latencies: Sequence[int], none_model: str) -> list[str]:
    """Per CEC mode and latency: mAP and AMOTA with / without calibration error, what the error costs
    the mode itself (points, without - with) and the recovered share (measured against ``none``)."""
    body = []
    for model, display in _models([r for r in rows if r.suite == "cec"]):
        for ms in latencies:
            err = find_row(rows, "cec", model, "main", ms)
            clean = find_row(rows, "cec", model, "clean", ms)
            base = find_row(rows, "cec", none_model, "main", ms)
            upper = find_row(rows, "cec", none_model, "clean", ms)
            if err is None or not err.ok:
                body.append([display, str(ms), err.status if err else "-"] + ["-"] * 8)
                continue

            def val(r, m):
                return getattr(r, m) if r is not None and r.ok else None

            def metric(m):
                mine, own = getattr(err, m), val(clean, m)
                cost = None if mine is None or own is None else 100.0 * (own - mine)
                return [fmt(mine), fmt(own), fmt(cost, 1), fmt(recovered_share(mine, val(base, m), val(upper, m)), 2)]
            body.append([display, str(ms), "ok"] + metric("mAP") + metric("AMOTA"))
    return _table(["model", "latency ms", "status", "mAP (calib. error)", "mAP (no error)", "mAP cost, points",
                   "recovered mAP", "AMOTA (calib. error)", "AMOTA (no error)", "AMOTA cost, points",
                   "recovered AMOTA"], body)


def cost_table(costs: list[CostRow]) -> list[str]:
    body = []
    for c in costs:
        if c.status != "ok":
            body.append([c.display, c.model, c.status] + ["-"] * 7)
            continue
        body.append([c.display, c.model, "ok", f"{c.parameters / 1e6:.2f} M" if c.parameters is not None else "-",
                     f"{c.macs / 1e9:.2f} G" if c.macs is not None else "-", fmt(c.ms_per_frame, 1),
                     fmt(c.peak_memory_mb, 0), _kib(c.sent_bytes_fp32), _kib(c.sent_bytes_fp16),
                     _kib(c.raw_points_bytes), ])
    return _table(["model", "checkpoint", "status", "parameters", "MACs / frame", "ms / frame", "peak memory MiB",
                   "sent KiB fp32", "sent KiB fp16", "raw inf. points KiB"], body)


def margin(a: ResultRow | None, b: ResultRow | None) -> Margin | None:
    """``a - b``: mAP and AMOTA in points, AMOTP as is; None when a row is missing or has no metrics."""
    if a is None or b is None or not a.ok or not b.ok:
        return None

    def diff(x, y, scale):
        return None if x is None or y is None else scale * (x - y)
    return Margin(diff(a.mAP, b.mAP, 100.0), diff(a.AMOTA, b.AMOTA, 100.0), diff(a.AMOTP, b.AMOTP, 1.0))


def best_of(rows: list[ResultRow]) -> ResultRow | None:
    """A row holding the best mAP, AMOTA and AMOTP (each from whichever row has it) of ``rows`` with
    metrics - the paper's "at least" margin is over the best baseline per metric."""
    ok = [r for r in rows if r.ok]
    if not ok:
        return None

    def best(name, pick):
        values = [getattr(r, name) for r in ok if getattr(r, name) is not None]
        return pick(values) if values else None
    return ResultRow(ok[0].suite, "best", "best", ok[0].dataset, ok[0].latency_ms, mAP=best("mAP", max),
                     AMOTA=best("AMOTA", max), AMOTP=best("AMOTP", min))


def _pair(ours: Margin | None, reported: Margin | None, name: str, digits: int) -> str:
    def cell(m):
        v = getattr(m, name) if m is not None else None
        return "-" if v is None else f"{v:+.{digits}f}"
    return f"{cell(ours)} / {cell(reported)}"


#: display-name prefixes of the paper's tracking-by-detection baselines (its "best" margin is over them)
TBD_BASELINES = ("PointPillars", "FFNet", "V2VNet")


def margin_table(rows: list[ResultRow], latencies: Sequence[int]) -> list[str]:
    """The paper's comparisons at each latency, ours beside the paper's (:mod:`letvic.suite.paper`):
    LET-VIC - LET-V, LET-VIC - the best tracking-by-detection row (PointPillars, FFNet, V2VNet + AB3DMOT;
    per metric), LET-VIC - LET-VIC
    detections + AB3DMOT (ours only: the paper has no such row), CEC global - none, and the sparse
    suite's LET-VIC - LET-V. Rows are found by suite and display name; missing ones give "-"."""
    def at(suite, display, dataset, ms):
        return next((r for r in rows if r.suite == suite and r.display == display and r.dataset == dataset
                     and r.latency_ms == ms), None)

    comparisons = [
        ("LET-VIC - LET-V", paper.LETVIC_OVER_LETV,
         lambda ms: margin(at("latency", "LET-VIC", "main", ms), at("latency", "LET-V", "main", ms))),
        ("LET-VIC - best tracking-by-detection", paper.LETVIC_OVER_BEST_TBD,
         lambda ms: margin(at("latency", "LET-VIC", "main", ms), best_of(
             [r for r in rows if r.suite == "latency" and r.dataset == "main" and r.latency_ms == ms
              and r.display.startswith(TBD_BASELINES)]))),
        # not in the paper: its association against AB3DMOT's on the same detections (mAP margin 0)
        (f"LET-VIC - {LETVIC_AB3DMOT_DISPLAY}", {},
         lambda ms: margin(at("latency", "LET-VIC", "main", ms), at("latency", LETVIC_AB3DMOT_DISPLAY, "main", ms))),
        ("CEC global - CEC none", paper.CEC_OVER_NONE,
         lambda ms: margin(at("cec", "LET-VIC (CEC global)", "main", ms), at("cec", "LET-VIC (CEC none)", "main", ms))),
        ("sparse: LET-VIC - LET-V", paper.SPARSE_LETVIC_OVER_LETV,
         lambda ms: margin(at("sparse", "LET-VIC", "sparse", ms), at("sparse", "LET-V", "sparse", ms))),
    ]
    body = []
    for title, reported, ours in comparisons:
        for ms in latencies:
            mine, theirs = ours(ms), reported.get(int(ms))
            if mine is None and theirs is None:
                continue
            body.append([title, str(ms), _pair(mine, theirs, "mAP", 1), _pair(mine, theirs, "AMOTA", 1),
                         _pair(mine, theirs, "AMOTP", 3)])
    return _table(["comparison", "latency ms", "mAP points (ours / paper)", "AMOTA points (ours / paper)",
                   "AMOTP (ours / paper)"], body)


def _kib(v) -> str:
    return "-" if v is None else f"{v / 1024:.1f}"


def checkpoint_table(checkpoints: dict[str, dict], displays: dict[str, str]) -> list[str]:
    def minutes(seconds):
        return fmt(seconds / 60.0 if seconds else None, 0)  # a 0 budget: the run was sized in steps

    body = [[displays.get(name, name), name, c["status"], c["source"] or "-", fmt(c["steps"], 0),
             minutes(c["budget_s"]), minutes(c.get("train_s")), c["hardware"] or "-", (c["sha256"] or "-")[:12]]
            for name, c in checkpoints.items()]
    return _table(["model", "checkpoint", "status", "source", "steps", "budget min", "trained min", "trained on",
                   "sha256"], body)


def render_markdown(rows: list[ResultRow], costs: list[CostRow], checkpoints: dict[str, dict],
                    latencies: Sequence[int], header: dict[str, str], plots: dict[str, Path], visual: list[Path],
                    gif: Path | None, out_dir: Path, cec_none_model: str) -> str:
    """The whole results.md (links relative to ``out_dir``)."""
    def rel(p: Path) -> str:
        try:
            return str(Path(p).resolve().relative_to(Path(out_dir).resolve()))
        except ValueError:
            return str(p)

    lines = ["# letvic benchmark results", ""]
    lines += [f"- {k}: {v}" for k, v in header.items()]
    suites = list(dict.fromkeys(r.suite for r in rows))
    titles = {"latency": "Table I - latency (main data)", "cec": "Table III - calibration error compensation",
              "sparse": "Table II - sparse cooperation (sparse preset)"}
    for suite in suites:
        rs = [r for r in rows if r.suite == suite]
        lines += ["", f"## {titles.get(suite, suite)}", ""]
        if suite == "cec":
            lines += cec_table(rows, latencies, cec_none_model)
            lines += ["", "cost = the mode without error - with error, in points (what the error costs this mode); "
                      "recovered = (mode - none) / (none without error - none), at the same latency; "
                      "'-' where the error costs `none` less than 1 point (the share would be noise) or a row is "
                      "missing. A mode that is better than `none` on both data sets scores a high share while the "
                      "error costs it as much: read the two columns together.", ""]
            lines += ["### with calibration error", ""] + detail_table(rs, "main")
            lines += ["", "### same scenes without calibration error", ""] + detail_table(rs, "clean")
        else:
            dataset = "sparse" if suite == "sparse" else "main"
            lines += summary_table(rs, latencies, dataset) + [""] + detail_table(rs, dataset)
            if any(r.display == LETVIC_AB3DMOT_DISPLAY for r in rs):
                lines += ["", LETVIC_AB3DMOT_NOTE]
        if suite in plots:
            lines += ["", f"![{suite} metrics vs latency]({rel(plots[suite])})"]
    margins = margin_table(rows, latencies)
    if len(margins) > 2:
        lines += ["", "## Margins against the paper", ""] + margins
        lines += ["", "mAP / AMOTA in points (x100), AMOTP as is (negative: better); paper: V2X-Seq-SPD (Table I), "
                  "V2X-Seq-SPD-2Hz with a 64-d model (CEC, Table III), V2X-Sim (sparse, no latency given); "
                  "'-': a row is missing or not reported."]
    if costs:
        lines += ["", "## Cost per frame", ""] + cost_table(costs)
        sent = {c.what_is_sent for c in costs if c.what_is_sent}
        if sent:
            lines += ["", "sent = " + "; ".join(sorted(sent)) + "."]
        lines += ["", "ms / frame here: the median over consecutive val frames after a warm-up frame, model and "
                  "tracker, measured by the cost stage; in the tables above: the mean of each tracking run, "
                  "under whatever else loaded the machine then."]
    if checkpoints:
        displays = {r.model: r.display for r in rows}
        lines += ["", "## Checkpoints", ""] + checkpoint_table(checkpoints, displays)
    if visual:
        lines += ["", "## Visual comparison", ""]
        if gif is not None:
            lines += [f"![tracks]({rel(gif)})", ""]
        lines += [f"- [{Path(p).stem}]({rel(p)})" for p in visual]
    return "\n".join(lines) + "\n"
