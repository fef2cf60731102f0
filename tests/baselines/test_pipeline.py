"""FFNet and V2VNet through the CLI on the fixture: ``letvic train --model ffnet`` (stage 1, then stage 2
from it) and ``--model v2vnet`` -> ``letvic baseline`` (AB3DMOT on their detections) -> ``letvic evaluate``;
their checkpoints' metadata; bad checkpoints and flags are one-line errors."""

import json
from pathlib import Path

import pytest

from letvic.baselines.ffnet import FFNet, FFNetStage
from letvic.baselines.pipeline import load_frame_detector
from letvic.baselines.v2vnet import V2VNet
from letvic.cli import main
from letvic.engine.checkpoint import load_weights, save_weights

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"
FAST = ["num_workers=0", "val_split=", "log_every=1", "checkpoint_every=1", "max_iters=2"]


def _train(out: Path, *args: str) -> Path:
    rc = main(["train", *args, "--preset", "tiny", "--data", str(FIXTURE), "--out", str(out), "--no-progress",
               *sum((["--set", s] for s in FAST), [])])
    assert rc == 0
    return out / "final.safetensors"


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    root = tmp_path_factory.mktemp("baselines")
    fusion = _train(root / "ffnet_fusion", "--model", "ffnet")
    flow = _train(root / "ffnet_flow", "--model", "ffnet", "--ffnet-stage", "flow", "--set", f"init_from={fusion}")
    v2v = _train(root / "v2vnet", "--model", "v2vnet")
    return {"fusion": fusion, "flow": flow, "v2vnet": v2v}


def test_checkpoints_carry_architecture_and_configuration(checkpoints):
    for name, arch in (("fusion", "ffnet"), ("flow", "ffnet"), ("v2vnet", "v2vnet")):
        _, meta = load_weights(checkpoints[name])
        assert meta["architecture"] == arch and meta["step"] == 2 and meta["preset"] == "tiny" and arch in meta
        assert "model" not in meta and "pointpillars" not in meta
    assert load_weights(checkpoints["flow"])[1]["ffnet"]["stage"] == "flow"
    assert load_weights(checkpoints["flow"])[1]["training"]["before"]["steps"] == 2  # stage 1's steps recorded
    ff = load_frame_detector(checkpoints["flow"])
    assert isinstance(ff, FFNet) and ff.cfg.stage is FFNetStage.FLOW and not ff.training
    assert isinstance(load_frame_detector(checkpoints["v2vnet"]), V2VNet)


def test_stage_two_trains_the_flow_generator_alone(checkpoints):
    before, _ = load_weights(checkpoints["fusion"])
    after, _ = load_weights(checkpoints["flow"])
    changed = {k for k in before if not (before[k] == after[k]).all()}
    assert changed and all(k.startswith("flow.") for k in changed), sorted(changed)[:5]


@pytest.mark.parametrize("name, printed", [("flow", "FFNet + AB3DMOT"), ("v2vnet", "V2VNet + AB3DMOT")])
def test_baseline_then_evaluate(checkpoints, name, printed, tmp_path, capsys):
    out = tmp_path / f"{name}.json"
    rc = main(["baseline", "--detector", str(checkpoints[name]), "--data", str(FIXTURE), "--split", "val",
               "--out", str(out), "--no-progress"])
    assert rc == 0
    text = capsys.readouterr().out
    # the fixture's val frame 000011 has no infrastructure sweep: detected from the vehicle alone
    assert printed in text and "3 frames of 1 sequences" in text and "vehicle-only frames (no infrastructure " \
        "sweep, or a vehicle-only detector): 1" in text
    for results in (out, out.with_name(f"{name}.detection.json")):
        rc = main(["evaluate", "--data", str(FIXTURE), "--split", "val", "--results", str(results), "--json",
                   "--workers", "1"])
        assert rc == 0
        assert 0.0 <= json.loads(capsys.readouterr().out.strip().splitlines()[-1])["mAP"] <= 1.0


def test_bad_checkpoint_and_flags_are_one_line_errors(checkpoints, tmp_path, capsys):
    tensors, meta = load_weights(checkpoints["v2vnet"])
    meta["v2vnet"]["rounds"] = 0
    bad = tmp_path / "bad.safetensors"
    save_weights(bad, tensors, meta)
    rc = main(["baseline", "--detector", str(bad), "--data", str(FIXTURE), "--out", str(tmp_path / "r.json"),
               "--no-progress"])
    err = capsys.readouterr().err
    assert rc != 0 and "v2vnet.rounds" in err and "Traceback" not in err
    for argv, words in ((["--model", "v2vnet", "--ffnet-stage", "flow"], "--ffnet-stage applies to --model ffnet"),
                        (["--model", "ffnet", "--fusion", "early"], "--fusion applies to --model pointpillars"),
                        (["--model", "ffnet", "--set", "ffnet.compressor.downsample=9"], "ffnet.compressor")):
        rc = main(["train", *argv, "--preset", "tiny", "--data", str(FIXTURE), "--out", str(tmp_path / "x"),
                   "--no-progress"])
        err = capsys.readouterr().err
        assert rc != 0 and words in err and "Traceback" not in err, err
