"""Per-class range filtering of the protocol (ours: the devkit's algorithm layer does not do it).

A box is kept when its centre's ground-plane distance from the ego origin (the vehicle's NovAtel
origin at that frame, in the world frame) is strictly below its class's range, the devkit's
``ego_dist < class_range`` rule. Boxes of classes outside the protocol are dropped as well.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from letvic.geometry.boxes import Boxes3D


def ego_distance(boxes: Boxes3D, ego_translation: np.ndarray) -> np.ndarray:
    """(N,) ground-plane distance in metres from ``ego_translation`` (3,) to each box centre.

    Both are in the same frame (normally "world").
    """
    ego = np.asarray(ego_translation, dtype=np.float64).reshape(-1)[:2]
    return np.hypot(boxes.center[:, 0] - ego[0], boxes.center[:, 1] - ego[1])


def in_class_range(
    boxes: Boxes3D, class_name: np.ndarray, ego_translation: np.ndarray, class_range: Mapping[str, float]
) -> np.ndarray:
    """(N,) bool: the box's class is in ``class_range`` and it lies strictly inside that range.

    Args:
        boxes: N boxes (world frame).
        class_name: (N,) class names.
        ego_translation: (3,) ego origin in the boxes' frame (metres).
        class_range: class -> maximum distance in metres.
    """
    names = np.asarray(class_name, dtype=object).reshape(-1)
    limit = np.array([class_range.get(str(c), -np.inf) for c in names], dtype=np.float64)
    if names.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    return ego_distance(boxes, ego_translation) < limit
