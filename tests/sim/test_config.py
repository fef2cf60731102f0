"""SimConfig / LidarConfig validation (issue 18): every number finite and in range, the field named."""

from __future__ import annotations

import dataclasses
import math

import pytest

from letvic.errors import ConfigError
from letvic.overrides import from_dict, to_dict
from letvic.sim.config import PRESETS, LidarConfig, SimConfig, preset

NAN, INF = float("nan"), float("inf")


def _numeric_fields(cfg) -> list[str]:
    return [f.name for f in dataclasses.fields(cfg)
            if isinstance(getattr(cfg, f.name), (int, float, tuple)) and not isinstance(getattr(cfg, f.name), bool)]


@pytest.mark.parametrize("name", _numeric_fields(SimConfig()))
@pytest.mark.parametrize("bad", [NAN, INF, -INF])
def test_every_numeric_field_refuses_non_finite_values(name, bad):
    value = getattr(SimConfig(), name)
    changed = (bad,) + value[1:] if isinstance(value, tuple) else bad
    with pytest.raises(ConfigError, match=name):
        SimConfig().replace(**{name: changed})


@pytest.mark.parametrize("name", _numeric_fields(LidarConfig()))
def test_every_lidar_field_refuses_nan(name):
    cfg = SimConfig()
    with pytest.raises(ConfigError, match=f"vehicle_lidar.{name}"):
        cfg.replace(vehicle_lidar=dataclasses.replace(cfg.vehicle_lidar, **{name: NAN}))


@pytest.mark.parametrize("changes, named", [
    (dict(seed=-1), "seed"),  # numpy's SeedSequence refuses it with a traceback
    (dict(sequences=2.5), "sequences"),
    (dict(seconds=1e9), "seconds"),  # would allocate for 2e10 traffic steps
    (dict(frame_rate_hz=1e6), "frame_rate_hz"),
    (dict(pedestrians=(14, 6)), "pedestrians"),  # numpy: low >= high
    (dict(parked_per_curb=(-1, 3)), "parked_per_curb"),
    (dict(clutter_per_corner=(5, 2)), "clutter_per_corner"),
    (dict(ego_start_m=(60.0, 30.0)), "ego_start_m"),
    (dict(signal_green_s=(0.0, 20.0)), "signal_green_s"),
    (dict(vehicle_rate_per_lane_hz=-0.1), "vehicle_rate_per_lane_hz"),
    (dict(cyclist_share=1.5), "cyclist_share"),
    (dict(warmup_s=-1.0), "warmup_s"),
    (dict(lanes_per_direction=(2.5, 3)), "lanes_per_direction"),
])
def test_out_of_range_fields_are_named(changes, named):
    with pytest.raises(ConfigError, match=named):
        SimConfig().replace(**changes)


@pytest.mark.parametrize("changes, named", [
    (dict(beams=10_000), "beams"),
    (dict(elevation_min_deg=-120.0), "elevation_min_deg"),
    (dict(azimuth_res_deg=1e-6), "azimuth_res_deg"),
    (dict(height_m=-1.0), "height_m"),
    (dict(pitch_deg=135.0), "pitch_deg"),
])
def test_out_of_range_lidar_fields_are_named(changes, named):
    cfg = SimConfig()
    with pytest.raises(ConfigError, match=named) as err:
        cfg.replace(infrastructure_lidar=dataclasses.replace(cfg.infrastructure_lidar, **changes))
    assert "infrastructure_lidar" in str(err.value)


@pytest.mark.parametrize("name", PRESETS)
def test_presets_validate_and_round_trip(name):
    cfg = preset(name)
    assert from_dict(SimConfig, to_dict(cfg)) == cfg
    assert all(math.isfinite(v) for v in (cfg.seconds, cfg.frame_rate_hz, cfg.warmup_s))


def test_edge_values_are_accepted():
    SimConfig(seed=0, pedestrians=(0, 0), parked_per_curb=(0, 0), clutter_per_corner=(0, 0), cyclist_share=1.0,
              vehicle_rate_per_lane_hz=0.0, warmup_s=0.0, ego_start_m=(30.0, 30.0), split_fractions=(1, 0, 0))


def test_a_recorded_config_with_a_bad_value_is_refused():
    """A provenance file (letvic_simulation.json) edited by hand goes through from_dict, hence validate."""
    data = to_dict(preset("demo"))
    data["pedestrians"] = [14, 6]
    with pytest.raises(ConfigError, match="pedestrians"):
        from_dict(SimConfig, data)
