"""The runtime as real processes (slow: each loads torch): ``letvic cooperate`` from start to scored results, and
the roadside process killed (SIGKILL) mid-run and restarted while the vehicle keeps tracking every frame."""

import json
import re
import subprocess
import sys
import time

import pytest

from letvic.runtime.keys import write_key_pair
from letvic.runtime.launch import Child, free_loopback_port

pytestmark = pytest.mark.slow


def test_cooperate_runs_both_processes_and_scores_the_results(tiny_checkpoint, stream_root, tmp_path):
    out = tmp_path / "coop"
    proc = subprocess.run([sys.executable, "-m", "letvic", "cooperate", "--data", str(stream_root), "--out", str(out),
                           "--checkpoint", str(tiny_checkpoint), "--evaluate", "--drop", "0.1"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "frames tracked         40 of 40" in proc.stdout
    assert re.search(r"message age  p50/95/99 \d+", proc.stdout) and "msg/s" in proc.stdout
    assert "AMOTA" in proc.stdout and (out / "metrics.json").is_file()
    assert {p.name for p in out.iterdir()} >= {"tracking.json", "tracking.detection.json", "runtime.json", "keys"}


def test_the_roadside_process_killed_and_restarted(tiny_checkpoint, long_root, tmp_path):
    private, public = write_key_pair(tmp_path / "keys")
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    # 8 s at speed 0.4: 20 s, so that the restarted process has time to load torch and its model
    common = ["--checkpoint", str(tiny_checkpoint), "--data", str(long_root), "--threads", "1", "--speed", "0.4"]
    roadside_args = [*common, "--connect", endpoint, "--key", str(private)]
    vehicle = Child("vehicle", ["vehicle", *common, "--start-at", "stdin", "--listen", endpoint, "--trust",
                                str(public), "--out", str(tmp_path / "out")])
    children = [vehicle]
    try:
        vehicle.wait_ready(120)
        first = Child("roadside", ["roadside", *roadside_args, "--start-at", "stdin"])
        children.append(first)
        first.wait_ready(120)
        start = time.time() + 1.0
        vehicle.start(start)
        first.start(start)
        time.sleep(start + 2.0 - time.time())
        first.process.kill()  # SIGKILL mid-run: no goodbye on the link
        first.process.wait()
        second = Child("roadside", ["roadside", *roadside_args, "--start-at", repr(start)])
        children.append(second)
        assert second.finish(120) == 0
        assert vehicle.finish(120) == 0
    finally:
        for child in children:
            child.kill()
    figures = json.loads((tmp_path / "out" / "runtime.json").read_text())
    assert figures["frames"] == figures["expected_frames"] == 80
    sent = int(re.search(r"sent (\d+)/80", "\n".join(second.lines)).group(1))
    assert sent >= 5 and figures["accepted"] >= sent + 5  # before the kill and after the restart
    assert not any(figures["rejected"].values())  # the restarted unit's messages are not taken for replays
    assert figures["vehicle_only_frames"] >= 5  # the gap while it was down
