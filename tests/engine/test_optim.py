import pytest
import torch

from letvic.engine.optim import OptimConfig, build_optimizer, build_scheduler, lr_factor


class _M(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.trunk = torch.nn.Linear(2, 2)
        self.head = torch.nn.Linear(2, 1)


def test_backbone_group_has_lower_lr():
    opt = build_optimizer(_M().named_parameters(), OptimConfig(lr=1e-3))
    lrs = {g["name"]: g["lr"] for g in opt.param_groups}
    assert lrs == {"default": pytest.approx(1e-3), "backbone": pytest.approx(1e-4)}


def test_warmup_then_cosine():
    cfg = OptimConfig(warmup_iters=10, warmup_ratio=0.1, min_lr_ratio=0.0)
    assert lr_factor(0, 110, cfg) == pytest.approx(0.1)
    assert lr_factor(10, 110, cfg) == pytest.approx(1.0)
    assert lr_factor(60, 110, cfg) == pytest.approx(0.5)
    assert lr_factor(110, 110, cfg) == pytest.approx(0.0, abs=1e-12)
    vals = [lr_factor(i, 110, cfg) for i in range(10, 111)]
    assert all(a >= b for a, b in zip(vals, vals[1:]))


def test_scheduler_drives_optimizer():
    opt = build_optimizer(_M().named_parameters(), OptimConfig(lr=1.0, warmup_iters=4, warmup_ratio=0.0))
    sched = build_scheduler(opt, 8, OptimConfig(lr=1.0, warmup_iters=4, warmup_ratio=0.0))
    seen = []
    for _ in range(4):
        seen.append(opt.param_groups[0]["lr"])
        opt.step()
        sched.step()
    assert seen == pytest.approx([0.0, 0.25, 0.5, 0.75])


def test_fused_on_cpu_same_update_and_kept_after_loading_an_unfused_state():
    from letvic.engine.optim import keep_fused

    torch.manual_seed(0)
    fused_model, plain_model = _M(), _M()
    plain_model.load_state_dict(fused_model.state_dict())
    fused = build_optimizer(fused_model.named_parameters(), OptimConfig(lr=1e-2))
    assert all(g["fused"] for g in fused.param_groups)
    plain = torch.optim.AdamW([{"params": [plain_model.head.weight, plain_model.head.bias], "lr": 1e-2},
                               {"params": [plain_model.trunk.weight, plain_model.trunk.bias], "lr": 1e-3}],
                              weight_decay=OptimConfig().weight_decay)
    for _ in range(5):
        x = torch.randn(8, 2)
        for model, opt in ((fused_model, fused), (plain_model, plain)):
            opt.zero_grad()
            model.head(model.trunk(x)).square().sum().backward()
            opt.step()
    for a, b in zip(fused_model.parameters(), plain_model.parameters()):
        assert torch.allclose(a, b, atol=1e-6)
    # resuming from a checkpoint of an unfused optimizer (as before session 19) stays fused
    wanted = [g["fused"] for g in fused.param_groups]
    state = plain.state_dict()
    state["param_groups"] = [dict(g, name=n) for g, n in zip(state["param_groups"], ("default", "backbone"))]
    fused.load_state_dict(state)
    assert not any(g["fused"] for g in fused.param_groups)
    keep_fused(fused, wanted)
    assert all(g["fused"] for g in fused.param_groups)
    fused.step()  # the loaded (float32, CPU) step counters work with the fused kernel


def test_gate_group_only_with_a_multiplier():
    model = _M()
    model.cross_attn = torch.nn.Module()
    model.cross_attn.content_gate = torch.nn.Linear(2, 2)
    model.cross_attn.content_gate_bias = torch.nn.Parameter(torch.zeros(2, 2))
    plain = build_optimizer(model.named_parameters(), OptimConfig(lr=1e-3))
    assert [g["name"] for g in plain.param_groups] == ["default", "backbone"]  # as before: resumable
    opt = build_optimizer(model.named_parameters(), OptimConfig(lr=1e-3, gate_lr_mult=50))
    groups = {g["name"]: g for g in opt.param_groups}
    assert groups["gates"]["lr"] == pytest.approx(5e-2)
    assert {id(p) for p in groups["gates"]["params"]} == {
        id(model.cross_attn.content_gate.weight), id(model.cross_attn.content_gate.bias),
        id(model.cross_attn.content_gate_bias)}
    assert len(groups["default"]["params"]) == 2  # the head's weight and bias
    with pytest.raises(Exception, match="gate_lr_mult"):
        OptimConfig(gate_lr_mult=-1)
