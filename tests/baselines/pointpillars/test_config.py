"""PointPillars configuration: presets, validation, the to_dict / from_dict round trip, overrides."""

import pytest

from letvic.baselines.pointpillars.config import FusionMode, PointPillarsConfig, preset
from letvic.errors import ConfigError
from letvic.models.config import small as letvic_small
from letvic.overrides import apply_overrides, from_dict, to_dict


def test_small_is_sized_like_letvic_small():
    pp, lv = preset("small"), letvic_small()
    assert pp.vehicle_pillars == lv.vehicle_pillars and pp.infrastructure_pillars == lv.infrastructure_pillars
    assert pp.trunk.stage_channels == lv.trunk.stage_channels and pp.trunk.fpn_channels == lv.trunk.fpn_channels
    assert pp.trunk.stage_layers == lv.trunk.stage_layers
    assert pp.head_stride == 2 and pp.vehicle_pillars.grid.shape == (128, 128)


@pytest.mark.parametrize("fusion", list(FusionMode))
def test_round_trip(fusion):
    cfg = preset("tiny", fusion)
    assert cfg.fusion is fusion and cfg.uses_infrastructure_encoder == (fusion in (FusionMode.INTERMEDIATE,
                                                                                    FusionMode.LATE))
    assert from_dict(PointPillarsConfig, to_dict(cfg)) == cfg


def test_bad_values_name_the_field():
    with pytest.raises(ConfigError, match="anchors.lengths: expected 4 values"):
        apply_overrides(preset("tiny"), ["anchors.lengths=4.0,1.0"])
    with pytest.raises(ConfigError, match="neg_iou <= pos_iou"):
        apply_overrides(preset("tiny"), ["anchors.neg_iou=0.7,0.3,0.3,0.3"])
    with pytest.raises(ConfigError, match="expected one of"):
        preset("huge")
    with pytest.raises(ConfigError, match="unknown fusion mode"):
        preset("tiny", "mid")
    assert apply_overrides(preset("tiny"), ["fusion=late"]).fusion is FusionMode.LATE
