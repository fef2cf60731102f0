"""benchmarks/train_staged.sh with a stand-in ``letvic`` that records its arguments: LET-VIC and LET-V get
the same two stages (detection from the PointPillars backbone, then tracking from stage 1), a finished
stage is skipped, a started one resumed, and an unknown model is refused."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "train_staged.sh"

# records each call; leaves a finished run behind unless STOP names the run (then only a last checkpoint)
STUB = """#!/usr/bin/env bash
echo "$*" >> "$CALLS"
out=""
while [[ $# -gt 0 ]]; do
    case "$1" in --out) out=$2; shift ;; esac
    shift
done
mkdir -p "$out" && echo '{}' > "$out/config.json" && echo last > "$out/last.safetensors"
if [[ "$(basename "$out")" != "${STOP:-}" ]]; then echo done > "$out/final.safetensors"; fi
"""

pytestmark = pytest.mark.skipif(shutil.which("bash") is None, reason="needs bash")


@pytest.fixture
def env(tmp_path: Path, stub_letvic) -> dict[str, str]:
    return dict(stub_letvic(STUB), RUNS=str(tmp_path / "runs"), DATA="/data", DET_STEPS="7", TRK_STEPS="5")


def _run(env, *args):
    Path(env["CALLS"]).unlink(missing_ok=True)
    done = subprocess.run(["bash", str(SCRIPT), *args], env=env, capture_output=True, text=True)
    calls = Path(env["CALLS"])
    return done, calls.read_text().splitlines() if calls.is_file() else []


def test_both_models_get_the_same_two_stages(env):
    done, calls = _run(env, "letvic", "letv")
    assert done.returncode == 0, done.stderr
    assert len(calls) == 4
    det, trk, v_det, v_trk = calls
    runs = env["RUNS"]
    assert f"--out {runs}/letvic_small_det" in det and "clips.length=1" in det and "max_iters=7" in det
    assert "init_backbone_from=src/letvic/assets/models/pointpillars_small_vehicle.safetensors" in det
    assert f"init_from={runs}/letvic_small_det/final.safetensors" in trk and "max_iters=5" in trk
    assert "use_infrastructure" not in det + trk
    for key in ("fine_bev=true", "heatmap_offset=true", "refinement=cells"):  # the same model in both stages
        assert key in det and key in trk
    assert "intermediate_tracked_positives=true" in trk and "intermediate_tracked_positives" not in det
    assert "last_layer_tracked_positives=true" in trk and "last_layer_tracked_positives" not in det
    # LET-V: the same commands but for the vehicle-only switch and the run names
    assert v_det.replace("letv_small", "letvic_small").replace(" --set model.use_infrastructure=false", "") == det
    assert v_trk.replace("letv_small", "letvic_small").replace(" --set model.use_infrastructure=false", "") == trk


def test_finished_stages_are_skipped_and_a_started_one_resumed(env):
    env = dict(env, STOP="letvic_small_trk")
    _run(env, "letvic")
    done, calls = _run(env, "letvic")
    assert done.returncode == 0 and calls == [f"train --data /data --out {env['RUNS']}/letvic_small_trk --resume --no-progress"]
    assert "letvic_small_det: finished, skipped" in done.stdout


def test_unknown_model_is_refused(env):
    done, calls = _run(env, "pointpillars")
    assert done.returncode == 2 and "unknown model pointpillars" in done.stderr and calls == []
