"""The codec stage: a codec fine-tuned on a trained model (``train_only_message``, PCA start, the rate term),
its checkpoint records it, old checkpoints still load, and bad settings are ConfigErrors."""

from pathlib import Path

import pytest
import torch

from letvic.cli import main
from letvic.engine.checkpoint import load_weights, save_weights
from letvic.engine.codec_init import init_codec_pca
from letvic.engine.trainer import TrainConfig, load_model, train
from letvic.errors import ConfigError
from letvic.models.codec_config import Quantisation
from letvic.models.config import preset
from letvic.models.letvic import LETVIC
from letvic.overrides import to_dict

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"
FAST = ["clips.length=2", "num_workers=0", "val_split=", "log_every=1", "checkpoint_every=100",
        "clips.latency_frames=0,1"]
CODEC = ["model.message.bottleneck_channels=4", "model.message.quantisation=int8", "model.message.rate_weight=0.1"]


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> Path:
    """A tiny model's weights file without a codec, as the shipped checkpoints are."""
    torch.manual_seed(0)
    model = LETVIC(preset("tiny"))
    path = tmp_path_factory.mktemp("codec_base") / "base.safetensors"
    save_weights(path, model.state_dict(), {"model": to_dict(model.cfg), "step": 0})
    return path


def test_codec_stage_trains_the_codec_only(base, tmp_path):
    cfg = TrainConfig.for_preset("tiny", FAST + CODEC + ["max_iters=2", "train_only_message=true",
                                                         f"init_from={base}", "message_init_frames=4"])
    result = train(FIXTURE, tmp_path / "ft", cfg, progress=False)
    assert len(result.losses) == 2 and all(torch.isfinite(torch.tensor(result.losses)))
    before, _ = load_weights(base)
    after, meta = load_weights(result.final_weights)
    assert all(torch.equal(before[k], after[k]) for k in before)  # everything but the codec is unchanged
    codec_keys = [k for k in after if k.startswith("message.")]
    assert codec_keys and meta["model"]["message"]["bottleneck_channels"] == 4
    model = load_model(result.final_weights)
    assert model.message is not None and model.cfg.message.quantisation is Quantisation.INT8
    start = LETVIC(cfg.model)  # the PCA start itself: training moved the codec away from it
    start.load_state_dict(before | {k: v for k, v in start.state_dict().items() if k.startswith("message.")})
    assert init_codec_pca(start, FIXTURE, "train", 4, cfg.seed)
    assert any(not torch.equal(start.state_dict()[k], after[k]) for k in codec_keys)


def test_an_old_checkpoint_without_the_section_loads(base, tmp_path):
    tensors, meta = load_weights(base)
    meta["model"].pop("message")
    old = tmp_path / "old.safetensors"
    save_weights(old, tensors, meta)
    model = load_model(old)
    assert model.message is None and not model.cfg.message.enabled


def test_train_only_message_needs_a_codec(base, tmp_path):
    with pytest.raises(ConfigError, match="train_only_message needs a codec"):
        train(FIXTURE, tmp_path / "x", TrainConfig.for_preset("tiny", FAST + ["max_iters=1", "train_only_message=true",
                                                                               f"init_from={base}"]), progress=False)


def test_bad_codec_settings_are_config_errors_without_traceback(tmp_path, capsys):
    rc = main(["train", "--preset", "tiny", "--data", str(FIXTURE), "--out", str(tmp_path / "bad"), "--no-progress",
               "--set", "model.message.bottleneck_channels=999"])
    err = capsys.readouterr().err
    assert rc != 0 and "bottleneck_channels" in err and "Traceback" not in err
    rc = main(["train", "--preset", "tiny", "--data", str(FIXTURE), "--out", str(tmp_path / "bad2"), "--no-progress",
               "--set", "model.message.quantisation=int4"])
    err = capsys.readouterr().err
    assert rc != 0 and "quantisation" in err and "Traceback" not in err


def test_track_with_a_message_preset_and_bytes(base, tmp_path, capsys):
    out = tmp_path / "t" / "tracking.json"
    rc = main(["track", "--checkpoint", str(base), "--data", str(FIXTURE), "--split", "all", "--out", str(out),
               "--message", "int8", "--message-bytes", "--no-progress", "--set", "message.zstd_level=0"])
    printed = capsys.readouterr().out
    assert rc == 0 and "message bytes per frame" in printed
    import json

    summary = json.loads(out.with_name("tracking.message.json").read_text())
    assert summary["codec"] == "quantisation=int8,zstd_level=0" and summary["frames"] > 0
    assert len(set(summary["bytes"])) == 1  # int8 without zstd: a fixed size for fixed shapes
    for bad, match in [(["--message", "k7"], "unknown message preset"),
                       (["--message", "k8"], "need codec weights"),
                       (["--set", "message.sparsity_threshold=2"], "sparsity_threshold"),
                       (["--set", "message.nope=1"], "unknown key")]:
        rc = main(["track", "--checkpoint", str(base), "--data", str(FIXTURE), "--out", str(tmp_path / "b.json"),
                   "--no-progress", *bad])
        err = capsys.readouterr().err
        assert rc != 0 and match in err and "Traceback" not in err, (bad, err)


def test_a_clip_without_infrastructure_takes_a_zero_step(base):
    from dataclasses import replace
    from types import SimpleNamespace

    from letvic.data.formats import open_dataset
    from letvic.engine.trainer import ClipForward, set_train_mode

    cfg = TrainConfig.for_preset("tiny", FAST + CODEC + ["train_only_message=true"])
    model = LETVIC(cfg.model)
    set_train_mode(model, cfg)
    frame = open_dataset(FIXTURE, split="train")[1]
    clip = SimpleNamespace(frames=[replace(frame, infrastructure=None, T_veh_from_inf=None)])
    loss, _ = ClipForward(model)(clip)
    assert loss.requires_grad and torch.isfinite(loss)
    loss.backward()
    assert all(p.grad is not None and not p.grad.any() for p in model.message.parameters())
