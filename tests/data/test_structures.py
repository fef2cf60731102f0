"""Frame structures: defaults, validation, subsetting and frame changes."""

from __future__ import annotations

import numpy as np
import pytest

from letvic.data.structures import AgentFrame, AgentRole, CooperativeFrame, DatasetSplit, ObjectLabels
from letvic.geometry.boxes import Boxes3D
from letvic.geometry.transforms import invert, make_transform, rotation_z


def _labels(n=3):
    boxes = Boxes3D(np.arange(3 * n, dtype=float).reshape(n, 3), np.ones((n, 3)), np.zeros(n))
    return ObjectLabels(boxes, spd_type=["Car"] * n, track_id=[str(i) for i in range(n)])


def test_object_labels_defaults_and_select():
    lab = _labels()
    assert list(lab.veh_track_id) == ["-1"] * 3 and list(lab.from_side) == [""] * 3
    assert lab.occluded_state.dtype == np.int64
    sub = lab.select(np.array([True, False, True]))
    assert len(sub) == 2 and list(sub.track_id) == ["0", "2"]
    with pytest.raises(ValueError, match="expected 3"):
        ObjectLabels(lab.boxes, track_id=["a"])
    assert len(ObjectLabels.empty("world")) == 0


def test_object_labels_transform_keeps_attributes():
    lab = _labels()
    T = make_transform(rotation_z(0.5), [1, 2, 3])
    moved = lab.transform(T, "world")
    assert moved.boxes.frame == "world" and list(moved.track_id) == list(lab.track_id)
    back = moved.transform(invert(T), "vehicle_lidar")
    np.testing.assert_allclose(back.boxes.center, lab.boxes.center, atol=1e-12)


def test_agent_frame_validation_and_pose():
    with pytest.raises(ValueError, match=r"\(N, 4\)"):
        AgentFrame(AgentRole.VEHICLE, "000000", "0000", 0.0, np.zeros((5, 3)), np.eye(4))
    T_we = make_transform(rotation_z(0.2), [10, 0, 0])
    T_el = make_transform(np.eye(3), [1, 0, 0])
    f = AgentFrame(AgentRole.VEHICLE, "000000", "0000", 0.0, np.zeros((0, 4)), T_we, T_el)
    np.testing.assert_allclose(f.T_world_from_lidar @ [0, 0, 0, 1], [10 + np.cos(0.2), np.sin(0.2), 0, 1])
    assert f.labels.boxes.frame == "vehicle_lidar" and f.points.dtype == np.float32
    assert AgentRole.INFRASTRUCTURE.lidar_frame == "infrastructure_lidar" and AgentRole.VEHICLE.short == "veh"


def test_cooperative_frame_requires_transform_with_infrastructure():
    veh = AgentFrame(AgentRole.VEHICLE, "000000", "0000", 0.0, np.zeros((0, 4)), np.eye(4))
    inf = AgentFrame(AgentRole.INFRASTRUCTURE, "000100", "0100", 0.0, np.zeros((0, 4)), np.eye(4))
    with pytest.raises(ValueError):
        CooperativeFrame(veh, inf, None, 0.0, ObjectLabels.empty())
    with pytest.raises(ValueError):
        CooperativeFrame(veh, None, np.eye(4), 0.0, ObjectLabels.empty())
    f = CooperativeFrame(veh, inf, make_transform(np.eye(3), [1, 2, 0]), 0.0, ObjectLabels.empty())
    np.testing.assert_allclose(f.T_inf_from_veh[:3, 3], [-1, -2, 0])
    assert f.frame_id == "000000" and f.sequence_id == "0000"


def test_dataset_split():
    s = DatasetSplit(train=["0001"], val=["0002"])
    assert s.sequences("train") == ["0001"] and s.sequences("test") == []
    with pytest.raises(ValueError, match="unknown split"):
        s.sequences("dev")
