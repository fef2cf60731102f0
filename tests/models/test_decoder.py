import torch

from letvic.models.config import tiny
from letvic.models.decoder import (DeformableCrossAttention, TrackDecoder, inverse_sigmoid, metric_to_normalized,
                                   normalized_to_metric)
from letvic.models.heads import DetectionHeads


def _decoder():
    torch.manual_seed(0)
    cfg = tiny()
    c = cfg.encoder.embed_dims
    return cfg, c, TrackDecoder(cfg.decoder, c, cfg.encoder.grid).eval(), DetectionHeads(c, 4, cfg.decoder.num_layers)


def test_shapes_and_refinement():
    cfg, c, dec, heads = _decoder()
    h, w = cfg.encoder.bev_shape
    ref = torch.rand(1, 9, 3)
    out = dec(torch.randn(1, 9, c), torch.randn(1, 9, c), ref, torch.randn(1, h * w, c), (h, w), heads)
    L = cfg.decoder.num_layers
    assert out.hidden.shape == (L, 1, 9, c)
    assert out.class_logits.shape == (L, 1, 9, 4)
    assert out.box_codes.shape == (L, 1, 9, 10)
    assert out.references.shape == (L + 1, 1, 9, 3)
    assert torch.equal(out.references[0], ref)
    # the metric centre of each layer's code is its refined reference
    for lvl in range(L):
        centre = out.box_codes[lvl][..., [0, 1, 4]]
        assert torch.allclose(centre, normalized_to_metric(out.references[lvl + 1], cfg.encoder.grid), atol=1e-4)
        assert not out.references[lvl + 1].requires_grad


def test_zero_queries():
    cfg, c, dec, heads = _decoder()
    h, w = cfg.encoder.bev_shape
    out = dec(torch.zeros(1, 0, c), torch.zeros(1, 0, c), torch.zeros(1, 0, 3), torch.randn(1, h * w, c), (h, w),
              heads)
    assert out.box_codes.shape == (cfg.decoder.num_layers, 1, 0, 10)


def test_cross_attention_reads_the_bev_at_the_reference():
    torch.manual_seed(0)
    att = DeformableCrossAttention(8, 2, 1)
    with torch.no_grad():
        att.sampling_offsets.bias.zero_()
        att.value_proj.weight.copy_(torch.eye(8))
        att.output_proj.weight.copy_(torch.eye(8))
    h, w = 4, 5
    bev = torch.zeros(1, h * w, 8)
    bev[0, 2 * w + 3] = 1.0  # cell row 2, col 3
    ref = torch.tensor([[[(3 + 0.5) / w, (2 + 0.5) / h], [(0 + 0.5) / w, (0 + 0.5) / h]]])
    out = att(torch.randn(1, 2, 8), ref, bev, (h, w))
    assert torch.allclose(out[0, 0], torch.ones(8), atol=1e-5)
    assert torch.allclose(out[0, 1], torch.zeros(8), atol=1e-5)


def test_gradients_reach_reference_and_bev():
    cfg, c, dec, heads = _decoder()
    h, w = cfg.encoder.bev_shape
    ref = torch.rand(1, 5, 3, requires_grad=True)
    bev = torch.randn(1, h * w, c, requires_grad=True)
    out = dec(torch.randn(1, 5, c), torch.randn(1, 5, c), ref, bev, (h, w), heads)
    (out.box_codes.sum() + out.class_logits.sum()).backward()
    assert ref.grad is not None and ref.grad.abs().sum() > 0
    assert bev.grad is not None and bev.grad.abs().sum() > 0


def test_normalisation_round_trip():
    grid = tiny().encoder.grid
    xyz = torch.tensor([[-51.2, -51.2, -5.0], [10.0, -3.0, 1.0]])
    n = metric_to_normalized(xyz, grid)
    assert torch.allclose(n[0], torch.zeros(3))
    assert torch.allclose(normalized_to_metric(n, grid), xyz, atol=1e-5)
    assert torch.isfinite(inverse_sigmoid(torch.tensor([0.0, 1.0]))).all()


def test_cell_refinement_moves_the_reference_by_the_head_output_in_cells():
    from dataclasses import replace

    from letvic.models.config import CenterRefinement

    cfg = tiny()
    c = cfg.encoder.embed_dims
    h, w = cfg.encoder.bev_shape
    torch.manual_seed(0)
    dec = TrackDecoder(replace(cfg.decoder, refinement=CenterRefinement.CELLS), c, cfg.encoder.grid).eval()
    heads = DetectionHeads(c, 4, cfg.decoder.num_layers)
    with torch.no_grad():
        for box in heads.box:  # every layer moves x by +1 cell and y by -0.5 cell, z not at all
            box.out.bias[[0, 1]] = torch.tensor([1.0, -0.5])
    ref = torch.tensor([[[0.5, 0.5, 0.5]]])
    out = dec(torch.randn(1, 1, c), torch.randn(1, 1, c), ref, torch.randn(1, h * w, c), (h, w), heads)
    L = cfg.decoder.num_layers
    expect = torch.tensor([0.5 + L / w, 0.5 - 0.5 * L / h, 0.5])
    torch.testing.assert_close(out.references[-1, 0, 0], expect)
    # metric: one cell is the grid's cell size
    cell = cfg.encoder.grid.size_x / w
    torch.testing.assert_close(out.box_codes[-1, 0, 0, 0] - out.box_codes[0, 0, 0, 0],
                               torch.tensor((L - 1) * cell), atol=1e-4, rtol=0)
    # the default (release) refinement moves it in inverse-sigmoid space: a different place
    rel = TrackDecoder(cfg.decoder, c, cfg.encoder.grid).eval()
    rel.load_state_dict(dec.state_dict())
    other = rel(torch.randn(1, 1, c), torch.randn(1, 1, c), ref, torch.randn(1, h * w, c), (h, w), heads)
    assert not torch.allclose(other.references[-1, 0, 0], expect, atol=1e-3)
