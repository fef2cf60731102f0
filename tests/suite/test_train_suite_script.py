"""benchmarks/train_suite_models.sh with a stand-in ``letvic`` that records its arguments: what each
lane starts, that a finished run is skipped, that an interrupted one is resumed."""

from __future__ import annotations

import fcntl
import shutil
import subprocess
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "train_suite_models.sh"

# records each call as one line; `train` leaves a finished run folder behind, `simulate` a data root
STUB = """#!/usr/bin/env bash
echo "$*" >> "$CALLS"
if [[ "$1" == simulate ]]; then mkdir -p "$2"; exit 0; fi
out=""
while [[ $# -gt 0 ]]; do
    case "$1" in --out) out=$2; shift ;; esac
    shift
done
if [[ -n "$out" ]]; then mkdir -p "$out" && touch "$out/final.safetensors"; fi
"""


def _run(tmp_path: Path, stub_letvic, *lanes: str) -> list[str]:
    env = dict(stub_letvic(STUB), RUNS=str(tmp_path / "runs"), DATA=str(tmp_path / "bench"),
               SPARSE_DATA=str(tmp_path / "sparse"))
    calls = Path(env["CALLS"])
    calls.unlink(missing_ok=True)
    subprocess.run(["bash", str(SCRIPT), *lanes], env=env, check=True, capture_output=True, text=True)
    return calls.read_text().splitlines() if calls.is_file() else []


pytestmark = pytest.mark.skipif(shutil.which("bash") is None or shutil.which("flock") is None,
                                reason="needs bash and flock")


def test_two_stage_lane_sizes_both_stages_in_steps(tmp_path, stub_letvic):
    calls = _run(tmp_path, stub_letvic, "cec-b")
    assert len(calls) == 2
    stage1, stage2 = calls
    runs = tmp_path / "runs"
    assert f"--out {runs}/letvic_small_cec_per_query " in stage1
    assert "--set max_iters=1667 --set time_budget_s=0" in stage1 and "model.encoder.cec=per_query" in stage1
    assert f"--out {runs}/letvic_small_cec_per_query_s2 " in stage2
    assert "--set max_iters=1515" in stage2 and "--set optim.lr=5e-4" in stage2
    assert f"init_from={runs}/letvic_small_cec_per_query/final.safetensors" in stage2
    assert all("--set threads=1" in c and "--preset small" in c for c in calls)


def test_letv_and_sparse_lanes(tmp_path, stub_letvic):
    calls = _run(tmp_path, stub_letvic, "sparse-b")
    assert calls[0].startswith(f"simulate {tmp_path}/sparse --preset sparse")
    assert (tmp_path / "sparse" / ".done").is_file()
    assert all(f"--data {tmp_path}/sparse " in c and "model.use_infrastructure=false" in c for c in calls[1:])
    assert "max_iters=2527" in calls[1] and "max_iters=2195" in calls[2]
    assert _run(tmp_path, stub_letvic, "sparse-b") == []  # data present, both runs finished: nothing to do


def test_finished_runs_are_skipped_and_interrupted_ones_resumed(tmp_path, stub_letvic):
    runs = tmp_path / "runs"
    (runs / "pointpillars_small_early").mkdir(parents=True)
    (runs / "pointpillars_small_early" / "final.safetensors").touch()
    late = runs / "pointpillars_small_late"
    late.mkdir()
    (late / "config.json").write_text("{}")
    (late / "last.safetensors").touch()
    calls = _run(tmp_path, stub_letvic, "pointpillars-b")
    assert calls == [f"train --data {tmp_path}/bench --out {late} --resume --no-progress"]


def test_unknown_lane_is_refused(tmp_path, stub_letvic):
    with pytest.raises(subprocess.CalledProcessError) as err:
        _run(tmp_path, stub_letvic, "cec")
    assert "unknown lane cec" in err.value.stderr


def test_a_model_another_lane_holds_is_skipped(tmp_path, stub_letvic):
    runs = tmp_path / "runs"
    runs.mkdir()
    with open(runs / "letvic_small_cec_per_query.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # what flock(1) in the other lane takes
        assert _run(tmp_path, stub_letvic, "cec-b") == []
    assert len(_run(tmp_path, stub_letvic, "cec-b")) == 2  # lock released: this lane trains it


def test_all_lane_trains_every_model_once(tmp_path, stub_letvic):
    calls = _run(tmp_path, stub_letvic, "all")
    outs = [c.split("--out ")[1].split()[0].rsplit("/", 1)[1] for c in calls if c.startswith("train")]
    assert len(outs) == len(set(outs)) == 4 + 2 * 7  # 4 PointPillars, 7 two-stage LET-VIC / LET-V models
    assert outs[:2] == ["letv_small", "letv_small_s2"]  # longest first
    assert {"letvic_small_cec_none_s2", "letvic_small_cec_predicted_s2", "letv_small_sparse_s2",
            "pointpillars_small_late"} <= set(outs)
