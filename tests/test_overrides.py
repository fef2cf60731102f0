import pytest

from letvic.errors import ConfigError
from letvic.models.config import CECMode, ModelConfig, preset
from letvic.overrides import apply_overrides, from_dict, to_dict


def test_overrides_by_type():
    cfg = apply_overrides(preset("tiny"), [
        "encoder.num_layers=3", "encoder.cec=predicted", "encoder.dropout=0.2",
        "vehicle_pillars.pillar_size=0.8,0.8", "use_infrastructure=false", "loss.code_weights=1,1,1,1,1,1,1,1,0,0",
    ])
    assert cfg.encoder.num_layers == 3 and cfg.encoder.cec is CECMode.PREDICTED
    assert cfg.vehicle_pillars.pillar_size == (0.8, 0.8) and cfg.use_infrastructure is False
    assert cfg.loss.code_weights[-1] == 0.0
    assert preset("tiny").encoder.num_layers == 1  # the original is untouched


@pytest.mark.parametrize("item, match", [
    ("encoder.nope=1", "expected one of"),
    ("encoder.num_layers=two", "expected int"),
    ("encoder.cec=sometimes", "not one of"),
    ("encoder=3", "is a section"),
    ("noequals", "key=value"),
    ("vehicle_pillars.pillar_size=1,2,3", "2 comma-separated"),
])
def test_bad_overrides_named(item, match):
    with pytest.raises(ConfigError, match=match):
        apply_overrides(preset("tiny"), [item])


def test_dict_round_trip():
    cfg = apply_overrides(preset("small"), ["encoder.cec=per_query"])
    assert from_dict(ModelConfig, to_dict(cfg)) == cfg
    with pytest.raises(ConfigError, match="unknown keys"):
        from_dict(ModelConfig, {"bogus": 1})
