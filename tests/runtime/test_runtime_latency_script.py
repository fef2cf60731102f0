"""benchmarks/runtime_latency.py: the offline latencies it matches the runtime's age against, and (slow) a whole run."""

import json

import pytest


def test_offline_latencies_follow_the_delay_in_frames(load_script, short_root):
    script = load_script("benchmarks/runtime_latency.py")
    latencies = script.offline_latencies_ms(str(short_root), "val")
    assert latencies[0] == pytest.approx(30.0, abs=1.0)  # the fixture's infrastructure sweeps are 30 ms early
    assert latencies[1] == pytest.approx(130.0, abs=1.0) and latencies[3] == pytest.approx(330.0, abs=1.0)


@pytest.mark.slow
def test_a_whole_run_reports_both_amotas(load_script, tiny_checkpoint, stream_root, tmp_path, capsys):
    script = load_script("benchmarks/runtime_latency.py")
    assert script.main(["--data", str(stream_root), "--checkpoint", str(tiny_checkpoint), "--out", str(tmp_path)]) == 0
    table = capsys.readouterr().out
    assert "| speed |" in table and "(k=0, 30 ms)" in table
    [run] = json.loads((tmp_path / "runtime_latency.json").read_text())["runs"]
    assert run["frames"] == 40 and 0.0 <= run["amota_runtime"] <= 1.0 and 0.0 <= run["amota_offline"] <= 1.0
