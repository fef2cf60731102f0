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
