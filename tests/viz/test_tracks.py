import numpy as np

from letvic.data.structures import AgentFrame, AgentRole, CooperativeFrame, ObjectLabels
from letvic.eval.results import FramePredictions
from letvic.geometry import Boxes3D
from letvic.viz.tracks import distinct_boxes, missed_ground_truth


def _frame():
    gt = ObjectLabels(Boxes3D([[5.0, 0.0, 0.0], [20.0, 3.0, 0.0]], [[4, 2, 1.5]] * 2, [0.0, 0.0]),
                      class_name=["car", "pedestrian"], track_id=["1", "2"])
    veh = AgentFrame(AgentRole.VEHICLE, "000001", "0001", 0.0, np.zeros((0, 4)), np.eye(4), labels=gt)
    return CooperativeFrame(veh, None, None, 0.0, gt)


def test_missed_gt_needs_distance_and_class():
    frame = _frame()
    pred = FramePredictions("000001", Boxes3D([[5.5, 0.5, 0.0], [20.0, 3.0, 0.0]], [[4, 2, 1.5]] * 2, [0.0, 0.0]),
                            ["car", "car"], [0.9, 0.8], np.eye(4), ["a", "b"])
    np.testing.assert_array_equal(missed_ground_truth(frame, pred), [False, True])  # 2nd: wrong class
    empty = FramePredictions("000001", Boxes3D.empty(), [], [], np.eye(4), [])
    np.testing.assert_array_equal(missed_ground_truth(frame, empty), [True, True])


def test_a_box_listed_under_two_classes_is_drawn_once_as_its_best_entry():
    """A track under two class hypotheses (same box, two ids): one entry, the better-scoring one; distinct boxes
    and their order stay."""
    centres = [[5.0, 0.0, 0.0], [20.0, 3.0, 0.0], [5.0, 0.0, 0.0], [20.0, 3.0, 0.0], [30.0, 0.0, 0.0]]
    yaw = [0.0, 0.1, 0.0, 0.1, 0.0]
    pred = FramePredictions("000001", Boxes3D(centres, [[4, 2, 1.5]] * 5, yaw),
                            ["car", "pedestrian", "bicycle", "car", "car"], [0.9, 0.3, 0.4, 0.6, 0.5], np.eye(4),
                            ["4", "9", "6", "8", "12"])
    one = distinct_boxes(pred)
    assert list(one.track_id) == ["4", "8", "12"] and list(one.class_name) == ["car", "car", "car"]
    np.testing.assert_allclose(one.score, [0.9, 0.6, 0.5])
    np.testing.assert_allclose(one.boxes.center[:, 0], [5.0, 20.0, 30.0])
    turned = FramePredictions("000001", Boxes3D([centres[0]] * 2, [[4, 2, 1.5]] * 2, [0.0, 0.2]), ["car", "car"],
                              [0.9, 0.8], np.eye(4), ["a", "b"])
    assert distinct_boxes(turned) is turned  # one centre, two headings: two boxes, unchanged
