import json

import pytest
import torch
import torch.nn.functional as F
from torch.utils.flop_counter import FlopCounterMode

from letvic.cli import main
from letvic.models.complexity import _grid_sampler_macs, count_macs, count_parameters, synthetic_frame
from letvic.models.config import paper, tiny
from letvic.models.letvic import LETVIC


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """Many small ops: one thread is much faster than two on a shared 2-core machine."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_parameter_table_sums_to_total():
    torch.manual_seed(0)
    model = LETVIC(tiny())
    table = count_parameters(model)
    assert sum(table.values()) == sum(p.numel() for p in model.parameters())
    assert {"vehicle_pillars", "infrastructure_pillars", "decoder", "heads.cls", "heads.box"} <= set(table)
    let_v = count_parameters(LETVIC(tiny().vehicle_only()))
    assert "infrastructure_pillars" not in let_v


def test_paper_preset_parameters_within_3_percent():
    with torch.device("meta"):
        model = LETVIC(paper())
    total = sum(p.numel() for p in model.parameters())
    assert abs(total / 30.11e6 - 1) < 0.03, total


def test_grid_sample_formula_is_counted():
    x = torch.randn(2, 3, 5, 6)
    grid = torch.rand(2, 7, 4, 2) * 2 - 1
    counter = FlopCounterMode(display=False, custom_mapping={torch.ops.aten.grid_sampler_2d: _grid_sampler_macs})
    with counter:
        F.grid_sample(x, grid, align_corners=False)
    assert counter.get_total_flops() == 2 * 4 * 2 * 3 * 7 * 4


def test_macs_of_tiny_frame():
    torch.manual_seed(0)
    model = LETVIC(tiny())
    macs = count_macs(model, synthetic_frame(tiny(), 2000))
    assert macs.sampling > 0 and macs.counted > 0 and macs.total == macs.counted + macs.sampling
    assert {"trunk", "encoder", "decoder"} <= set(macs.per_module)
    assert model.training  # restored
    # the trunk runs once per side: LET-V costs less
    let_v = LETVIC(tiny().vehicle_only())
    assert count_macs(let_v, synthetic_frame(tiny(), 2000, with_infrastructure=False)).total < macs.total


def test_model_info_json(capsys):
    assert main(["model-info", "--preset", "tiny", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["params"] == sum(out["params_per_module"].values())
    assert out["macs"] > 0 and out["paper_macs"] == 514.86e9
    assert main(["model-info", "--preset", "tiny", "--no-macs"]) == 0
    assert "paper 30.11 M" in capsys.readouterr().out


def test_sampling_macs_do_not_depend_on_the_sampling_path(monkeypatch):
    """CPU inference gathers with embedding_bag; its MACs equal grid_sample's 4 taps per sample and channel."""
    from letvic.ops import deform_attn

    torch.manual_seed(0)
    model = LETVIC(tiny())
    frame = synthetic_frame(tiny(), 2000)
    gathered = count_macs(model, frame)
    monkeypatch.setattr(deform_attn, "ms_deform_attn_gather", deform_attn.ms_deform_attn_grid)
    sampled = count_macs(model, frame)
    assert gathered.sampling > 0
    assert gathered.sampling == sampled.sampling and gathered.total == sampled.total
