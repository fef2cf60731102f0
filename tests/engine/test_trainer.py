"""Training engine on the bundled fixture: CLI run, checkpoint round trip, exact resume, DDP on gloo."""

import os
from pathlib import Path

import pytest
import torch
import torch.multiprocessing as mp

from letvic.cli import main
from letvic.engine.checkpoint import load_weights, save_weights
from letvic.engine.distributed import shutdown_distributed
from letvic.engine.run_log import read_log
from letvic.engine.trainer import TrainConfig, load_model, train
from letvic.models.letvic import LETVIC
from letvic.models.lifecycle import Lifecycle
from letvic.runtime.launch import free_loopback_port
from letvic.data.spd_reader import SPDDataset

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"
FAST = ["clips.length=2", "num_workers=0", "val_split=", "log_every=1", "checkpoint_every=1",
        "clips.latency_frames=0,1"]


def _cfg(extra=()):
    return TrainConfig.for_preset("tiny", FAST + list(extra))


def test_cli_two_steps_writes_run_folder(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["train", "--preset", "tiny", "--data", str(FIXTURE), "--out", str(out), "--no-progress",
               *sum((["--set", s] for s in FAST + ["max_iters=2"]), [])])
    assert rc == 0
    assert "trained 2 steps" in capsys.readouterr().out
    for name in ("config.json", "last.safetensors", "last.state.pt", "final.safetensors", "log.jsonl"):
        assert (out / name).is_file(), name
    recs = [r for r in read_log(out / "log.jsonl") if r["kind"] == "train"]
    assert [r["step"] for r in recs] == [1, 2] and all(torch.isfinite(torch.tensor(r["loss"])) for r in recs)


def test_checkpoint_reload_gives_identical_outputs(tmp_path):
    result = train(FIXTURE, tmp_path / "run", _cfg(["max_iters=1"]), progress=False)
    reloaded = load_model(result.final_weights)
    _, meta = load_weights(result.final_weights)
    assert meta["preset"] == "tiny" and meta["step"] == 1
    frame = SPDDataset(FIXTURE)[0]
    outs = []
    for m in (result.model, reloaded):
        m.eval()
        with torch.no_grad():
            outs.append(m.step(frame, m.initial_state(), Lifecycle(m.cfg.tracking)))
    torch.testing.assert_close(outs[0].class_logits, outs[1].class_logits, rtol=0, atol=0)
    torch.testing.assert_close(outs[0].box_codes, outs[1].box_codes, rtol=0, atol=0)


def test_resume_continues_identically(tmp_path):
    full = train(FIXTURE, tmp_path / "full", _cfg(["max_iters=4"]), progress=False)
    part = train(FIXTURE, tmp_path / "part", _cfg(["max_iters=4"]), progress=False, stop_after=2)
    assert part.steps == 2 and not (tmp_path / "part" / "final.safetensors").exists()
    _, first = load_weights(tmp_path / "part" / "last.safetensors")
    resumed = train(FIXTURE, tmp_path / "part", _cfg(), resume=True, progress=False)
    assert resumed.steps == 4
    assert resumed.losses == pytest.approx(full.losses, rel=1e-6, abs=1e-6)
    a, b = full.model.state_dict(), resumed.model.state_dict()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=1e-5, atol=1e-6, msg=k)
    # provenance: what trained it, for how long over both calls, under which horizon
    _, final = load_weights(resumed.final_weights)
    assert final["step"] == 4 and final["training"]["horizon"] == 4 and final["training"]["max_iters"] == 4
    assert final["training"]["hardware"].startswith("CPU") and final["training"]["time_budget_s"] == 0.0
    assert first["step"] == 2 and first["training"]["seconds"] > 0
    assert final["training"]["seconds"] >= first["training"]["seconds"] + 0.9 * resumed.seconds - 0.1


def test_resume_without_run_is_a_clear_error(tmp_path):
    from letvic.errors import ConfigError

    with pytest.raises(ConfigError, match="nothing to resume"):
        train(FIXTURE, tmp_path / "none", _cfg(), resume=True, progress=False)


def _ddp_worker(rank: int, port: int, out: str, queue) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), WORLD_SIZE="2", RANK=str(rank),
                      LOCAL_RANK=str(rank))
    torch.set_num_threads(1)
    try:
        result = train(FIXTURE, out, _cfg(["max_iters=2", "device=cpu"]), progress=False)
        flat = torch.cat([p.detach().flatten() for p in result.model.parameters()])
        queue.put((rank, flat.numpy().copy(), result.losses))
    finally:
        shutdown_distributed()


def test_ddp_two_processes_train_the_same_weights(tmp_path):
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    port = free_loopback_port()
    procs = [ctx.Process(target=_ddp_worker, args=(r, port, str(tmp_path / "ddp"), queue)) for r in range(2)]
    for p in procs:
        p.start()
    got = dict((r, (w, l)) for r, w, l in (queue.get(timeout=600) for _ in procs))
    for p in procs:
        p.join(timeout=60)
        assert p.exitcode == 0
    torch.testing.assert_close(torch.from_numpy(got[0][0]), torch.from_numpy(got[1][0]), rtol=0, atol=0)
    assert got[0][1] == got[1][1]  # the logged (all-reduced) losses agree
    torch.manual_seed(0)  # the trainer seeds with cfg.seed (0) before building the model
    init = LETVIC(_cfg().model)
    flat0 = torch.cat([p.detach().flatten() for p in init.parameters()])
    assert not torch.equal(flat0, torch.from_numpy(got[0][0]))  # they did train
    assert (tmp_path / "ddp" / "final.safetensors").is_file()


def test_time_budget_shortens_the_horizon(tmp_path):
    result = train(FIXTURE, tmp_path / "b", _cfg(["max_iters=50", "time_budget_s=0.001", "budget_probe_steps=2"]),
                   progress=False)
    assert result.steps == 3  # fitted horizon = max(step + 1, budget / seconds per step)
    budget = [r for r in read_log(tmp_path / "b" / "log.jsonl") if r["kind"] == "budget"]
    assert budget and budget[0]["total_steps"] == 3


def test_init_from_starts_from_given_weights(tmp_path):
    first = train(FIXTURE, tmp_path / "a", _cfg(["max_iters=1"]), progress=False)
    second = train(FIXTURE, tmp_path / "b", _cfg(["max_iters=1", "optim.lr=0", "optim.warmup_iters=0",
                                                  f"init_from={first.final_weights}"]), progress=False)
    a, b = first.model.state_dict(), second.model.state_dict()
    for k in a:
        if "running" not in k and "num_batches" not in k:  # lr 0: only batch-norm statistics move
            torch.testing.assert_close(a[k], b[k], msg=k)
    _, meta = load_weights(second.final_weights)
    assert meta["training"]["init_from"] == "a/final.safetensors"  # the run it came from, not the local path
    _, first_meta = load_weights(first.final_weights)
    assert first_meta["training"]["before"] == {}
    assert meta["training"]["before"] == {"steps": 1, "seconds": first_meta["training"]["seconds"]}
    from letvic.errors import ConfigError

    with pytest.raises(ConfigError, match="do not fit"):
        train(FIXTURE, tmp_path / "c", _cfg(["max_iters=1", "model.decoder.num_queries=7",
                                             f"init_from={first.final_weights}"]), progress=False)
    # a resumed stage keeps the record of where it started, whether or not init_from is still there
    train(FIXTURE, tmp_path / "r", _cfg(["max_iters=2", f"init_from={first.final_weights}"]), progress=False,
          stop_after=1)
    first.final_weights.unlink()
    resumed = train(FIXTURE, tmp_path / "r", _cfg([]), resume=True, progress=False)
    assert load_weights(resumed.final_weights)[1]["training"]["before"] == meta["training"]["before"]
    # a stage whose last checkpoint predates the record gets it from init_from when it resumes
    first = train(FIXTURE, tmp_path / "a", _cfg(["max_iters=1"]), progress=False)
    train(FIXTURE, tmp_path / "o", _cfg(["max_iters=2", f"init_from={first.final_weights}"]), progress=False,
          stop_after=1)
    tensors, last_meta = load_weights(tmp_path / "o" / "last.safetensors")
    del last_meta["training"]["before"]
    save_weights(tmp_path / "o" / "last.safetensors", tensors, last_meta)
    resumed = train(FIXTURE, tmp_path / "o", _cfg([]), resume=True, progress=False)
    expected = {"steps": 1, "seconds": load_weights(first.final_weights)[1]["training"]["seconds"]}
    assert load_weights(resumed.final_weights)[1]["training"]["before"] == expected


def test_freeze_features_keeps_the_sampled_maps_fixed_and_trains_the_rest_of_the_encoder(tmp_path):
    from letvic.engine.trainer import frozen_modules

    first = train(FIXTURE, tmp_path / "a", _cfg(["max_iters=1"]), progress=False)
    run = train(FIXTURE, tmp_path / "f", _cfg(["max_iters=2", f"init_from={first.final_weights}",
                                               "freeze_features=true"]), progress=False)
    start, end = load_weights(first.final_weights)[0], run.model.state_dict()

    def frozen(k):
        return (k.startswith(("vehicle_pillars.", "infrastructure_pillars.", "trunk.", "encoder.side_embed",
                              "encoder.level_embed", "encoder.time_embed."))
                or (k.startswith("encoder.") and ".cross_attn.value_proj." in k))

    assert any(k.startswith("encoder.") and ".cross_attn.value_proj." in k for k in start) and any(k.startswith("trunk.neck.") for k in start)
    for k in start:
        if frozen(k):
            torch.testing.assert_close(end[k], start[k], msg=k)
    moved = {k for k in start if not frozen(k) and "running" not in k and not torch.equal(end[k], start[k])}
    # the encoder's queries, temporal self-attention, sampling offsets / weights and FFNs still learn
    for part in ("encoder.bev_queries", ".self_attn.", ".cross_attn.sampling_offsets.", ".cross_attn.output_proj.",
                 ".ffn.", "decoder."):
        assert any(part in k for k in moved), part
    assert all(not m.training for m in frozen_modules(run.model, features=True)) and run.model.encoder.training


@pytest.mark.parametrize("gate", ["side_gate", "content_gate"])
def test_init_from_weights_without_the_zero_started_modules_starts_them_at_zero(tmp_path, gate):
    fine = ["model.decoder.query_init=bev_heatmap", "model.decoder.fine_bev=true", "model.encoder.bev_shape=16,16"]
    first = train(FIXTURE, tmp_path / "a", _cfg(["max_iters=1", *fine]), progress=False)
    second = train(FIXTURE, tmp_path / "b", _cfg(["max_iters=1", "optim.lr=0", "optim.warmup_iters=0", *fine,
                                                  "model.decoder.fine_bev_infrastructure=true",
                                                  f"model.encoder.{gate}=true",
                                                  f"init_from={first.final_weights}"]), progress=False)
    state = second.model.state_dict()
    for pattern in ("fine_bev.infrastructure.", f".cross_attn.{gate}"):
        term = {k: v for k, v in state.items() if pattern in k}
        assert term and all(v.abs().sum() == 0 for v in term.values()), pattern
    a = first.model.state_dict()
    torch.testing.assert_close(a["fine_bev.proj.weight"], second.model.state_dict()["fine_bev.proj.weight"])


def test_init_from_weights_without_the_side_scale_starts_it_at_the_mean(tmp_path):
    first = train(FIXTURE, tmp_path / "a", _cfg(["max_iters=1"]), progress=False)
    second = train(FIXTURE, tmp_path / "b", _cfg(["max_iters=1", "optim.lr=0", "optim.warmup_iters=0",
                                                  "model.encoder.side_scale=true", "optim.gate_lr_mult=10",
                                                  f"init_from={first.final_weights}"]), progress=False)
    scales = {k: v for k, v in second.model.state_dict().items() if k.endswith(".cross_attn.side_scale")}
    assert scales and all(torch.equal(v, torch.full_like(v, 0.5)) for v in scales.values())


def test_final_validation_is_logged(tmp_path):
    result = train(FIXTURE, tmp_path / "v", TrainConfig.for_preset("tiny", [
        "clips.length=2", "num_workers=0", "max_iters=1", "val_split=val"]), progress=False)
    assert set(result.val_metrics) >= {"mAP", "AMOTA", "AMOTP", "MOTA", "IDS", "ms_per_frame"}
    assert [r for r in read_log(tmp_path / "v" / "log.jsonl") if r["kind"] == "val"]
    none = train(FIXTURE, tmp_path / "n", TrainConfig.for_preset("tiny", [
        "clips.length=2", "num_workers=0", "max_iters=1", "val_split=test"]), progress=False)
    assert none.val_metrics is None  # the fixture's test split is empty: not validated, no crash



def test_keep_val_weights_keeps_each_intermediate_validations_model(tmp_path):
    cfg = ["clips.length=2", "num_workers=0", "max_iters=3", "val_split=val", "val_every=1", "checkpoint_every=10"]
    train(FIXTURE, tmp_path / "k", TrainConfig.for_preset("tiny", cfg + ["keep_val_weights=true"]), progress=False)
    vals = [r for r in read_log(tmp_path / "k" / "log.jsonl") if r["kind"] == "val"]
    assert [r.get("weights") for r in vals] == ["step1.safetensors", "step2.safetensors", None]  # None: the final
    w1, w2 = (load_weights(tmp_path / "k" / f"step{i}.safetensors")[0] for i in (1, 2))
    assert any(not torch.equal(w1[k], w2[k]) for k in w1)  # two different models
    train(FIXTURE, tmp_path / "d", TrainConfig.for_preset("tiny", cfg), progress=False)
    assert not list((tmp_path / "d").glob("step*.safetensors"))  # off by default

def test_presets_backbone_learning_rate():
    # the released x0.1 is kept for the paper preset; small trains its backbone from scratch at full rate
    assert TrainConfig.for_preset("paper").optim.backbone_lr_mult == 0.1
    small = TrainConfig.for_preset("small")
    assert small.optim.backbone_lr_mult == 1.0 and small.optim.lr == 1e-3
    # neither preset sets a gate or the side scale, so neither speeds their learning rate up
    assert not small.model.encoder.side_scale and small.optim.gate_lr_mult == 1.0
    assert TrainConfig.for_preset("paper").optim.gate_lr_mult == 1.0
    assert TrainConfig.for_preset("small", ["optim.backbone_lr_mult=0.1"]).optim.backbone_lr_mult == 0.1


def test_init_backbone_from_a_pointpillars_checkpoint(tmp_path):
    """The pillar nets and trunk of a PointPillars detector of the same preset start a LET-VIC run; a
    detector without an infrastructure pillar net fills it from its vehicle one; nothing else is touched."""
    from letvic.engine.trainer import load_backbone
    from letvic.errors import ConfigError

    det = train(FIXTURE, tmp_path / "pp", TrainConfig.for_pointpillars("tiny", "vehicle", [
        "num_workers=0", "val_split=", "max_iters=1"]), progress=False)
    pp, _ = load_weights(det.final_weights)
    torch.manual_seed(0)
    model = LETVIC(_cfg().model)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    kept = load_backbone(model, det.final_weights)
    after = model.state_dict()
    assert kept == ["trunk.neck.extra.0.bias", "trunk.neck.extra.0.weight"]  # PointPillars has no extra level
    for k, v in pp.items():
        if k.startswith(("vehicle_pillars.", "trunk.")):
            torch.testing.assert_close(after[k], v, msg=k)
        if k.startswith("vehicle_pillars."):
            torch.testing.assert_close(after[k.replace("vehicle_", "infrastructure_", 1)], v, msg=k)
    for k in after:
        if not k.startswith(("vehicle_pillars.", "infrastructure_pillars.", "trunk.")):
            torch.testing.assert_close(after[k], before[k], msg=k)
    # through the trainer
    run = train(FIXTURE, tmp_path / "l", _cfg(["max_iters=1", "optim.lr=0", "optim.warmup_iters=0",
                                               f"init_backbone_from={det.final_weights}"]), progress=False)
    torch.testing.assert_close(run.model.state_dict()["trunk.backbone.stages.0.0.weight"],
                               pp["trunk.backbone.stages.0.0.weight"])
    with pytest.raises(ConfigError, match="exclude each other"):
        train(FIXTURE, tmp_path / "x", _cfg(["max_iters=1", f"init_from={run.final_weights}",
                                             f"init_backbone_from={det.final_weights}"]), progress=False)
    # a checkpoint of another pillar width is refused with the tensor named
    wide = train(FIXTURE, tmp_path / "w", TrainConfig.for_pointpillars("tiny", "vehicle", [
        "num_workers=0", "val_split=", "max_iters=1", "pointpillars.vehicle_pillars.out_channels=8"]),
        progress=False)
    with pytest.raises(ConfigError, match=r"trunk\.backbone.* has shape"):
        load_backbone(LETVIC(_cfg().model), wide.final_weights)


def test_freeze_backbone_keeps_pillars_and_second_fixed_and_trains_the_rest(tmp_path):
    from letvic.engine.trainer import frozen_modules

    first = train(FIXTURE, tmp_path / "a", _cfg(["max_iters=1"]), progress=False)
    run = train(FIXTURE, tmp_path / "f", _cfg(["max_iters=2", f"init_from={first.final_weights}",
                                               "freeze_backbone=true", "val_split=val"]), progress=False)
    start, end = load_weights(first.final_weights)[0], run.model.state_dict()
    frozen = ("vehicle_pillars.", "infrastructure_pillars.", "trunk.backbone.")
    for k in start:  # batch-norm statistics included: the frozen modules ran in eval mode
        if k.startswith(frozen):
            torch.testing.assert_close(end[k], start[k], msg=k)
    assert not torch.equal(end["trunk.neck.lateral.0.weight"], start["trunk.neck.lateral.0.weight"])
    # after the final validation the frozen modules are still in eval mode, the rest trains
    assert all(not m.training for m in frozen_modules(run.model)) and run.model.decoder.training
    from letvic.errors import ConfigError

    with pytest.raises(ConfigError, match="LET-VIC"):
        train(FIXTURE, tmp_path / "p", TrainConfig.for_pointpillars("tiny", "vehicle", [
            "num_workers=0", "val_split=", "max_iters=1", "freeze_backbone=true"]), progress=False)


def test_freeze_encoder_also_keeps_the_trunk_and_bev_encoder_fixed(tmp_path):
    from letvic.engine.trainer import frozen_modules
    from letvic.errors import ConfigError

    first = train(FIXTURE, tmp_path / "a", _cfg(["max_iters=1"]), progress=False)
    run = train(FIXTURE, tmp_path / "f", _cfg(["max_iters=2", f"init_from={first.final_weights}",
                                               "freeze_encoder=true", "val_split=val"]), progress=False)
    start, end = load_weights(first.final_weights)[0], run.model.state_dict()
    frozen = ("vehicle_pillars.", "infrastructure_pillars.", "trunk.", "encoder.")
    assert any(k.startswith("encoder.") for k in start) and any(k.startswith("trunk.neck.") for k in start)
    for k in start:
        if k.startswith(frozen):
            torch.testing.assert_close(end[k], start[k], msg=k)
    trained = [k for k in start if k.startswith("decoder.") and not torch.equal(end[k], start[k])]
    assert trained  # what follows the BEV still learns
    assert all(not m.training for m in frozen_modules(run.model, encoder=True)) and run.model.decoder.training
    with pytest.raises(ConfigError, match="LET-VIC"):
        train(FIXTURE, tmp_path / "p", TrainConfig.for_pointpillars("tiny", "vehicle", [
            "num_workers=0", "val_split=", "max_iters=1", "freeze_encoder=true"]), progress=False)
