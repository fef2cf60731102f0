"""Table arithmetic: the CEC table's recovered share, cell formatting, and the tables themselves."""

from __future__ import annotations

import math

import pytest

from letvic.suite.rows import CostRow, ResultRow, find_row, recovered_share
from letvic.suite.tables import (best_of, cec_table, cost_table, fmt, margin, margin_table, render_markdown,
                                 summary_table)


def test_recovered_share():
    assert recovered_share(0.5, 0.3, 0.6) == pytest.approx(2 / 3)
    assert recovered_share(0.6, 0.3, 0.6) == pytest.approx(1.0)  # all of the cost recovered
    assert recovered_share(0.3, 0.3, 0.6) == pytest.approx(0.0)
    assert recovered_share(0.2, 0.3, 0.6) == pytest.approx(-1 / 3)  # worse than no compensation
    assert recovered_share(0.7, 0.3, 0.6) == pytest.approx(4 / 3)  # better than the error-free model
    assert recovered_share(0.5, 0.3, 0.3) is None  # the error costs nothing: undefined
    assert recovered_share(0.5, 0.4, 0.3) is None  # negative cost: undefined
    assert recovered_share(0.156, 0.160, 0.161) is None  # a cost under 1 point: the share would be noise
    assert recovered_share(0.165, 0.160, 0.170) == pytest.approx(0.5)  # 1 point: given
    assert recovered_share(None, 0.3, 0.6) is None and recovered_share(0.5, 0.3, None) is None
    assert recovered_share(math.nan, 0.3, 0.6) is None


def test_fmt():
    assert fmt(None) == "-" and fmt(math.nan) == "-"
    assert fmt(0.12345) == "0.123" and fmt(3) == "3" and fmt(4.0, 0) == "4" and fmt(0.5, 2) == "0.50"
    assert fmt(-0.04, 1) == "0.0" and fmt(-0.2, 0) == "0" and fmt(-0.06, 1) == "-0.1"


def _row(model, dataset, ms, mAP, AMOTA=0.1, suite="cec", status="ok"):
    return ResultRow(suite, model, model.replace("_", " "), dataset, ms, status, mAP=mAP, AMOTA=AMOTA)


def test_cec_table_uses_the_none_mode_with_and_without_error():
    rows = [_row("cec_none", "main", 0, 0.30, 0.10), _row("cec_none", "clean", 0, 0.60, 0.40),
            _row("cec_global", "main", 0, 0.45, 0.25), _row("cec_global", "clean", 0, 0.62, 0.41),
            _row("cec_predicted", "main", 0, None, None, status="not available (run with --train)"),
            _row("cec_per_query", "main", 0, 0.35, 0.15)]  # its error-free row is missing
    lines = cec_table(rows, [0], "cec_none")
    body = {line.split(" | ")[0].strip("| "): [c.strip() for c in line.strip("|").split("|")] for line in lines[2:]}
    assert body["cec none"][3:11] == ["0.300", "0.600", "30.0", "0.00", "0.100", "0.400", "30.0", "0.00"]
    assert body["cec global"][3:11] == ["0.450", "0.620", "17.0", "0.50", "0.250", "0.410", "16.0", "0.50"]
    assert body["cec predicted"][2] == "not available (run with --train)"
    assert body["cec per query"][3:7] == ["0.350", "-", "-", "0.17"]
    assert find_row(rows, "cec", "cec_global", "clean", 0).mAP == 0.62 and find_row(rows, "cec", "x", "main", 0) is None


def test_summary_table_one_cell_per_latency():
    rows = [_row("a", "main", 0, 0.5, 0.4, "latency"), _row("a", "main", 100, 0.4, 0.3, "latency"),
            _row("b", "main", 0, None, None, "latency", status="not available (run with --train)")]
    rows[0].AMOTP, rows[1].AMOTP = 1.0, 1.2
    lines = summary_table(rows, [0, 100], "main")
    assert lines[0] == "| model | 0 ms mAP / AMOTA / AMOTP | 100 ms mAP / AMOTA / AMOTP |"
    assert lines[2] == "| a | 0.500 / 0.400 / 1.000 | 0.400 / 0.300 / 1.200 |"
    assert lines[3] == "| b | not available (run with --train) | - |"


def test_cost_table_and_markdown(tmp_path):
    costs = [CostRow("m", "M", parameters=2_500_000, macs=3_000_000_000, ms_per_frame=12.34, peak_memory_mb=50.0,
                     sent_bytes_fp32=4096.0, sent_bytes_fp16=2048.0, raw_points_bytes=16384.0),
             CostRow("n", "N", status="not available (run with --train)")]
    lines = cost_table(costs)
    assert lines[2] == "| M | m | ok | 2.50 M | 3.00 G | 12.3 | 50 | 4.0 | 2.0 | 16.0 |"
    assert lines[3].startswith("| N | n | not available (run with --train) | -")
    md = render_markdown([_row("a", "main", 0, 0.5, 0.4, "latency")], costs, {}, [0], {"hardware": "CPU x"},
                         {"latency": tmp_path / "plots" / "latency.png"}, [], None, tmp_path, "")
    assert "- hardware: CPU x" in md and "## Table I" in md and "](plots/latency.png)" in md and "## Cost" in md


def test_margin_table_sets_ours_beside_the_papers():
    def row(display, ms, mAP, AMOTA, AMOTP, suite="latency", dataset="main"):
        r = ResultRow(suite, display.lower(), display, dataset, ms, mAP=mAP, AMOTA=AMOTA)
        r.AMOTP = AMOTP
        return r
    rows = [row("LET-VIC", 0, 0.30, 0.40, 1.2), row("LET-V", 0, 0.20, 0.45, 1.5),
            row("PointPillars (early) + AB3DMOT", 0, 0.35, 0.30, 1.0),
            row("PointPillars (late) + AB3DMOT", 0, 0.25, 0.38, 0.9),
            row("LET-VIC detections + AB3DMOT", 0, 0.30, 0.50, 0.8),  # a diagnostic: never the best baseline
            row("LET-VIC (CEC global)", 0, 0.30, 0.40, 1.2, "cec"), row("LET-VIC (CEC none)", 0, 0.28, 0.41, 1.3, "cec")]
    body = {tuple(c.strip() for c in line.strip("|").split("|")[:2]): [c.strip() for c in line.strip("|").split("|")[2:]]
            for line in margin_table(rows, [0, 100])[2:]}
    assert body[("LET-VIC - LET-V", "0")] == ["+10.0 / +15.0", "-5.0 / +17.3", "-0.300 / -0.413"]
    # the best baseline per metric: early's mAP, late's AMOTA and AMOTP
    assert body[("LET-VIC - best tracking-by-detection", "0")] == ["-5.0 / +13.7", "+2.0 / +13.1", "+0.300 / -0.122"]
    # ours only (the paper has no such row): LET-VIC's association against AB3DMOT's on its detections
    assert body[("LET-VIC - LET-VIC detections + AB3DMOT", "0")] == ["+0.0 / -", "-10.0 / -", "+0.400 / -"]
    assert ("LET-VIC - LET-VIC detections + AB3DMOT", "100") not in body
    assert body[("CEC global - CEC none", "0")] == ["+2.0 / +6.4", "-1.0 / +4.7", "-0.100 / -0.038"]
    assert body[("LET-VIC - LET-V", "100")] == ["- / +12.3", "- / +16.4", "- / -0.397"]  # no rows of ours at 100 ms
    assert body[("sparse: LET-VIC - LET-V", "0")] == ["- / +2.2", "- / +6.7", "- / -"]
    assert ("sparse: LET-VIC - LET-V", "100") not in body  # reported by neither
    assert margin(rows[0], None) is None and best_of([]) is None


def test_table_one_explains_the_diagnostic_row_when_it_is_there(tmp_path):
    from letvic.suite.tables import LETVIC_AB3DMOT_NOTE

    vic = _row("letvic", "main", 0, 0.5, 0.4, "latency")
    diag = ResultRow("latency", "letvic_ab3dmot", "LET-VIC detections + AB3DMOT", "main", 0, mAP=0.5, AMOTA=0.3)
    with_diag = render_markdown([vic, diag], [], {}, [0], {}, {}, [], None, tmp_path, "")
    table_one = with_diag.split("## Table I")[1].split("\n## ")[0]
    assert "| LET-VIC detections + AB3DMOT | 0.500 / 0.300 / - |" in table_one and LETVIC_AB3DMOT_NOTE in table_one
    assert LETVIC_AB3DMOT_NOTE not in render_markdown([vic], [], {}, [0], {}, {}, [], None, tmp_path, "")
