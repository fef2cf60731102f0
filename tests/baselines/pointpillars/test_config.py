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


@pytest.mark.parametrize("setting, names", [
    ("vehicle_pillars.pillar_size=0,1.6", ("pointpillars.vehicle_pillars.pillar_size", "> 0")),
    ("vehicle_pillars.max_pillars_train=0", ("pointpillars.vehicle_pillars.max_pillars_train", ">= 1")),
    ("vehicle_pillars.bn_momentum=1.5", ("pointpillars.vehicle_pillars.bn_momentum", "[0, 1]")),
    ("vehicle_pillars.point_cloud_range=51.2,-51.2,-5,-51.2,51.2,3", ("pointpillars.vehicle_pillars.point_cloud_range",
                                                                       "max above its min")),
    ("vehicle_pillars.point_cloud_range=-50.4,-51.2,-5,50.4,51.2,3", ("pointpillars.vehicle_pillars", "x extent",
                                                                       "3.2 m")),
    ("trunk.stage_strides=0,2,2", ("pointpillars.trunk.stage_strides", ">= 1")),
    ("trunk.stage_layers=1,2", ("pointpillars.trunk", "one entry per stage")),
    ("trunk.extra_levels=-1", ("pointpillars.trunk.extra_levels", ">= 0")),
    ("loss.focal_alpha=2", ("pointpillars.loss.focal_alpha", "[0, 1]")),
    ("loss.box_weight=-1", ("pointpillars.loss.box_weight", ">= 0")),
    ("loss.code_weights=1,1,1,1,1,1,-1", ("pointpillars.loss.code_weights", ">= 0")),
    ("score_threshold=1.5", ("pointpillars.score_threshold", "[0, 1]")),
])
def test_out_of_range_values_name_the_key(setting, names):
    with pytest.raises(ConfigError) as err:
        apply_overrides(preset("tiny"), [setting])
    for name in names:
        assert name in str(err.value), (name, str(err.value))


def test_infrastructure_pillars_checked_only_where_built():
    from dataclasses import replace

    cfg = preset("tiny")
    bad = replace(cfg.infrastructure_pillars, pillar_size=(0.0, 1.6))
    assert replace(cfg, infrastructure_pillars=bad).fusion is FusionMode.VEHICLE  # not built: not checked
    with pytest.raises(ConfigError, match="pointpillars.infrastructure_pillars.pillar_size"):
        replace(cfg, infrastructure_pillars=bad, fusion=FusionMode.LATE)


def test_non_finite_values_in_python_are_refused():
    from dataclasses import replace

    cfg = preset("tiny")
    with pytest.raises(ConfigError, match="pointpillars.anchors.z_vehicle"):
        replace(cfg, anchors=replace(cfg.anchors, z_vehicle=(float("nan"), -1.0, -1.1, -1.55)))
    with pytest.raises(ConfigError, match="pointpillars.loss.dir_offset"):
        replace(cfg, loss=replace(cfg.loss, dir_offset=float("inf")))


def test_checkpoint_metadata_with_a_bad_value_is_refused():
    data = to_dict(preset("tiny"))
    data["loss"]["cls_weight"] = -1.0
    with pytest.raises(ConfigError, match="pointpillars.loss.cls_weight"):
        from_dict(PointPillarsConfig, data)
