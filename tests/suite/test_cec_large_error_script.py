"""benchmarks/cec_large_error.sh with a stand-in ``letvic`` that records its arguments: each mode is
fine-tuned from its shipped checkpoint for the same steps, a finished run is skipped, the CEC suite
runs on the fine-tuned copies, and missing inputs stop it with a message."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "cec_large_error.sh"

# records each call as one line; `train` leaves a finished run behind, `simulate` a data root
STUB = """#!/usr/bin/env bash
echo "$*" >> "$CALLS"
if [[ "$1" == simulate ]]; then mkdir -p "$2" && echo '{}' > "$2/letvic_simulation.json"; exit 0; fi
out=""
while [[ $# -gt 0 ]]; do
    case "$1" in --out) out=$2; shift ;; esac
    shift
done
if [[ -n "$out" ]]; then mkdir -p "$out" && echo "trained $out" > "$out/final.safetensors"; fi
"""

pytestmark = pytest.mark.skipif(shutil.which("bash") is None, reason="needs bash")


@pytest.fixture
def env(tmp_path: Path, stub_letvic) -> dict[str, str]:
    assets = tmp_path / "assets"
    assets.mkdir()
    for mode in ("none", "global", "predicted"):
        (assets / f"letvic_small_cec_{mode}.safetensors").write_text("shipped")
    (tmp_path / "clean").mkdir()
    return dict(stub_letvic(STUB), RUNS=str(tmp_path / "runs"), ASSETS=str(assets), BIGERR=str(tmp_path / "bigerr"),
                CLEAN=str(tmp_path / "clean"), OUT=str(tmp_path / "out"))


def _run(env: dict[str, str], *args: str) -> subprocess.CompletedProcess:
    calls = Path(env["CALLS"])
    calls.unlink(missing_ok=True)
    return subprocess.run(["bash", str(SCRIPT), *args], env=env, capture_output=True, text=True)


def _calls(env: dict[str, str]) -> list[str]:
    calls = Path(env["CALLS"])
    return calls.read_text().splitlines() if calls.is_file() else []


def test_fine_tunes_every_mode_alike_then_runs_the_cec_suite_on_the_copies(env, tmp_path):
    done = _run(env, "300")
    assert done.returncode == 0, done.stderr
    calls = _calls(env)
    assert calls[0].startswith(f"simulate {tmp_path}/bigerr --preset benchmark --calib-error-m 3")
    trains = [c for c in calls if c.startswith("train")]
    assert len(trains) == 3
    for mode, call in zip(("none", "global", "predicted"), trains):
        assert f"--out {tmp_path}/runs/bigerr_letvic_small_cec_{mode} " in call
        assert f"model.encoder.cec={mode} " in call and "--set max_iters=300 " in call
        assert f"init_from={tmp_path}/assets/letvic_small_cec_{mode}.safetensors" in call
    copies = tmp_path / "runs" / "bigerr_assets"
    assert (copies / "letvic_small_cec_predicted.safetensors").read_text().startswith("trained")
    bench = calls[-1]
    assert bench.startswith(f"benchmark --suite cec --data {tmp_path}/bigerr --clean-data {tmp_path}/clean")
    assert "--models letvic_small_cec_none,letvic_small_cec_global,letvic_small_cec_predicted " in bench
    assert f"--assets {copies} " in bench and f"--out {tmp_path}/out " in bench

    again = _run(env)  # data present, runs finished: only the (cached) suite runs
    assert again.returncode == 0, again.stderr
    assert [c.split()[0] for c in _calls(env)] == ["benchmark"]


def test_modes_are_chosen_by_the_environment(env):
    env["MODES"] = "global"
    assert _run(env).returncode == 0
    trains = [c for c in _calls(env) if c.startswith("train")]
    assert len(trains) == 1 and "cec=global" in trains[0] and "max_iters=700" in trains[0]


def test_missing_inputs_stop_it_with_a_message(env, tmp_path):
    (tmp_path / "assets" / "letvic_small_cec_predicted.safetensors").unlink()
    done = _run(env)
    assert done.returncode == 2 and "letvic_small_cec_predicted.safetensors is missing" in done.stderr
    assert _calls(env) == []  # checked before any work
    shutil.rmtree(tmp_path / "clean")
    done = _run(env)
    assert done.returncode == 2 and "clean is missing" in done.stderr
