"""A real SIGKILL (issue 18): `letvic train` killed with kill -9 mid-run, then `--resume`d, ends with the
same weights as an uninterrupted run of the same seed (same machine, same process setup: bit for bit)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from letvic.engine.checkpoint import load_metadata, load_weights

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures/spd_mini"
STEPS = 8
ARGS = ["--preset", "tiny", "--data", str(FIXTURE), "--no-progress", "--set", "num_workers=0", "--set", "val_split=",
        "--set", f"max_iters={STEPS}", "--set", "checkpoint_every=1", "--set", "log_every=1",
        "--set", "clips.length=2", "--set", "threads=1"]


def _train(out: Path, *extra: str) -> subprocess.Popen:
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    return subprocess.Popen([sys.executable, "-m", "letvic", "train", "--out", str(out), *ARGS, *extra], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _last_step(out: Path) -> int:
    try:
        return int(load_metadata(out / "last.safetensors").get("step", -1))
    except Exception:  # not there yet, or being replaced
        return -1


@pytest.mark.slow
def test_sigkill_then_resume_matches_an_uninterrupted_run(tmp_path):
    whole = _train(tmp_path / "whole")
    assert whole.wait(timeout=600) == 0, whole.stderr.read()

    killed = _train(tmp_path / "killed")
    deadline = time.monotonic() + 600
    while _last_step(tmp_path / "killed") < 3 and killed.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert killed.poll() is None, "the run finished before it could be killed"
    os.kill(killed.pid, signal.SIGKILL)
    killed.wait(timeout=60)
    assert killed.returncode == -signal.SIGKILL
    assert not (tmp_path / "killed" / "final.safetensors").exists()
    assert 3 <= _last_step(tmp_path / "killed") < STEPS

    resumed = _train(tmp_path / "killed", "--resume")
    assert resumed.wait(timeout=600) == 0, resumed.stderr.read()
    a, meta_a = load_weights(tmp_path / "whole" / "final.safetensors")
    b, meta_b = load_weights(tmp_path / "killed" / "final.safetensors")
    assert meta_a["step"] == meta_b["step"] == STEPS
    assert a.keys() == b.keys()
    for name in a:
        assert a[name].equal(b[name]), name  # exact: a resumed run against an uninterrupted one, same machine
