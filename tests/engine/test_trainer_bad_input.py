"""`letvic train` on bad input (issue 18): a worker's DataFormatError arrives as itself, a run folder
that cannot be resumed says why, a training state that does not match its weights is refused."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch

from letvic.cli import main
from letvic.engine.trainer import TrainConfig, train
from letvic.errors import ConfigError, DataFormatError
from letvic.overrides import to_dict

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures/spd_mini"
FAST = ["num_workers=0", "val_split=", "checkpoint_every=1", "log_every=1"]


def _cfg(extra=()):
    return TrainConfig.for_preset("tiny", FAST + list(extra))


@pytest.fixture
def broken_root(tmp_path) -> tuple[Path, Path]:
    """A copy of the fixture whose train-split vehicle PCD 000001 is garbage; (root, that file)."""
    root = tmp_path / "spd"
    shutil.copytree(FIXTURE, root)
    bad = root / "vehicle-side/velodyne/000001.pcd"
    bad.write_bytes(b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4\n garbage")
    return root, bad


@pytest.mark.parametrize("workers", [0, 1])
def test_a_bad_file_read_in_a_worker_arrives_as_itself(tmp_path, capsys, broken_root, workers):
    root, bad = broken_root
    rc = main(["train", "--preset", "tiny", "--data", str(root), "--out", str(tmp_path / "run"), "--no-progress",
               "--set", f"num_workers={workers}", "--set", "val_split=", "--set", "max_iters=4",
               "--set", "clips.length=2"])
    err = capsys.readouterr().err
    assert rc == 1 and "Traceback" not in err and "DataLoader worker" not in err
    assert str(bad) in err and len(err.strip().splitlines()) == 1


def test_resume_before_the_first_checkpoint_says_so(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.json").write_text(json.dumps(to_dict(_cfg())))
    with pytest.raises(ConfigError, match=r"no last\.safetensors / last\.state\.pt: the run stopped before its first "
                                          r"checkpoint"):
        train(FIXTURE, out, _cfg(), resume=True, progress=False)
    (out / "config.json").write_text("{not json")
    with pytest.raises(DataFormatError, match=r"config\.json: not a training configuration"):
        train(FIXTURE, out, _cfg(), resume=True, progress=False)


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_resume_refuses_a_state_that_does_not_match_its_weights(tmp_path):
    out = tmp_path / "run"
    train(FIXTURE, out, _cfg(["max_iters=3"]), progress=False, stop_after=1)
    state = torch.load(out / "last.state.pt", weights_only=True)
    state["step"] = 7  # as if the run died between writing the state and the weights of another step
    torch.save(state, out / "last.state.pt")
    with pytest.raises(DataFormatError, match=r"last\.state\.pt, field 'step': training state at step 7 does not match "
                                              r"last\.safetensors at step 1"):
        train(FIXTURE, out, _cfg(), resume=True, progress=False)
    (out / "last.state.pt").write_bytes(b"\x80\x04garbage")
    with pytest.raises(DataFormatError) as err:
        train(FIXTURE, out, _cfg(), resume=True, progress=False)
    assert "last.state.pt" in str(err.value) and "\n" not in str(err.value)
