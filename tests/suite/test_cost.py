"""The cost stage's measurements: CPU peak memory sees an allocation made inside the block; time per
frame is timed per frame and summarised after the warm-up."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from letvic.suite.cost import PeakMemory, ms_per_frame, run_frames

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"


@pytest.mark.skipif(not Path("/proc/self/status").is_file(), reason="peak memory is read from Linux's /proc")
def test_peak_memory_sees_a_64_mib_allocation():
    with PeakMemory() as mem:
        block = np.ones(64 * 2**20 // 8)  # 64 MiB, touched
        block[::512] += 1.0
    del block
    assert mem.mib is not None and mem.mib >= 48
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        return  # no peak reset here: only growth beyond the all-time peak is visible
    with PeakMemory() as idle:
        pass
    assert idle.mib is not None and idle.mib < 16  # the peak was reset: the earlier block does not count


def test_ms_per_frame_is_the_median_after_the_warm_up():
    assert ms_per_frame([5.0, 0.010, 0.030, 0.020]) == pytest.approx(20.0)  # the 5 s first frame is ignored
    assert ms_per_frame([0.25]) == pytest.approx(250.0)
    assert ms_per_frame([]) is None


def test_run_frames_times_each_frame_of_a_letvic_and_a_pointpillars_run(tmp_path):
    from letvic.baselines.pointpillars.config import FusionMode, preset
    from letvic.baselines.pointpillars.detector import PointPillars
    from letvic.data.spd_reader import SPDDataset
    from letvic.models.config import tiny
    from letvic.models.letvic import LETVIC
    from letvic.suite.models import model_entries

    frames = [SPDDataset(FIXTURE, split="val")[i] for i in range(3)]
    entries = {e.name: e for e in model_entries("tiny", tmp_path)}
    letvic_seconds = run_frames(entries["letvic_tiny"], LETVIC(tiny()), frames)
    pp = PointPillars(preset("tiny", FusionMode.EARLY))
    pp_seconds = run_frames(entries["pointpillars_tiny_early"], pp, frames)
    from letvic.baselines.letvic_detector import LETVICDetector

    detector = LETVICDetector(LETVIC(tiny()))
    diag_seconds = run_frames(entries["letvic_tiny_ab3dmot"], detector, frames)  # LET-VIC's step + AB3DMOT
    assert detector.state.timestamp is not None  # the model stepped through the frames (its state moved on)
    for seconds in (letvic_seconds, pp_seconds, diag_seconds):
        assert len(seconds) == 3 and all(s > 0 for s in seconds)


def test_a_cached_cost_row_is_checked_field_by_field():
    """issue 18: cost.json is read back only when it holds a CostRow; anything else is re-measured."""
    from letvic.suite.cost import parse_cost_row
    from letvic.suite.rows import CostRow

    row = CostRow("m", "M", parameters=10, macs=None, ms_per_frame=1.5, peak_memory_mb=2.0, sent_bytes_fp32=4.0,
                  device="cpu", what_is_sent="boxes")
    assert parse_cost_row(row.to_json()) == row
    assert parse_cost_row({"model": "m", "display": "M"}) == CostRow("m", "M")  # fields it lacks: defaults
    for change in ({"parameters": -1}, {"parameters": 1.5}, {"ms_per_frame": "fast"}, {"peak_memory_mb": -2.0},
                   {"display": 3}, {"colour": "red"}, {"ms_per_frame": float("nan")}):
        with pytest.raises(ValueError, match=next(iter(change))):
            parse_cost_row(row.to_json() | change)
    with pytest.raises(ValueError, match="missing 'display'"):
        parse_cost_row({"model": "m"})
    with pytest.raises(ValueError, match="JSON object"):
        parse_cost_row(["m", "M"])
