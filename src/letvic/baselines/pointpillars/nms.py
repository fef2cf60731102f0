"""Rotated non-maximum suppression (per class) and the score-aware merge of late fusion, in numpy.

- :func:`rotated_nms`: greedy NMS on rotated BEV IoU - boxes in decreasing score order, each kept box
  suppresses the later ones overlapping it by more than the threshold.
- :func:`multiclass_nms`: the same per class (boxes of different classes never suppress each other).
- :func:`merge_detections` (late fusion): the detections of several agents, already in one frame,
  are clustered per class by the same greedy rule; each cluster becomes one box whose centre and
  size are the score-weighted means of its members, whose heading is that of its best member, and
  whose score is the best member's - so an object both agents see is reported once, placed by
  both, and an object only one agent sees is kept as it is.
"""

from __future__ import annotations

import numpy as np

from letvic.baselines.pointpillars.bev_iou import bev_iou
from letvic.data.objects import Detections
from letvic.geometry.boxes import Boxes3D


def _clusters(bev: np.ndarray, scores: np.ndarray, iou_threshold: float) -> list[np.ndarray]:
    """Greedy clusters: [kept index, then the indices it suppresses] in decreasing score order."""
    order = np.argsort(-scores, kind="stable")
    iou = bev_iou(bev[order], bev[order])
    alive = np.ones(order.size, dtype=bool)
    clusters = []
    for i in range(order.size):
        if not alive[i]:
            continue
        members = np.flatnonzero(alive & (iou[i] > iou_threshold))
        members = np.concatenate([[i], members[members != i]])
        alive[members] = False
        clusters.append(order[members])
    return clusters


def rotated_nms(bev: np.ndarray, scores: np.ndarray, iou_threshold: float) -> np.ndarray:
    """Indices of the boxes kept, best score first.

    Args:
        bev: (N, 5) boxes ``x, y, l, w, yaw`` (metres, radians). scores: (N,).
        iou_threshold: a box overlapping a kept one by more than this is suppressed.
    """
    bev = np.asarray(bev, dtype=np.float64).reshape(-1, 5)
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    if bev.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    return np.array([c[0] for c in _clusters(bev, scores, iou_threshold)], dtype=np.int64)


def multiclass_nms(bev: np.ndarray, scores: np.ndarray, labels: np.ndarray, iou_threshold: float) -> np.ndarray:
    """Indices kept by :func:`rotated_nms` run per class, all classes together sorted by score."""
    labels = np.asarray(labels).reshape(-1)
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    keep = [idx[rotated_nms(bev[idx], scores[idx], iou_threshold)] for idx in
            (np.flatnonzero(labels == k) for k in np.unique(labels))]
    if not keep:
        return np.zeros(0, dtype=np.int64)
    keep = np.concatenate(keep)
    return keep[np.argsort(-scores[keep], kind="stable")]


def merge_detections(parts: list[Detections], iou_threshold: float, max_boxes: int | None = None) -> Detections:
    """Score-aware merge of detections of several agents expressed in one frame (see the module docstring).

    Raises:
        ValueError: if the parts are in different frames.
    """
    parts = [p for p in parts if len(p)]
    if not parts:
        return Detections.empty()
    boxes = Boxes3D.concatenate([p.boxes for p in parts])
    names = np.concatenate([p.class_names for p in parts])
    scores = np.concatenate([p.scores for p in parts])
    bev = np.concatenate([boxes.center[:, :2], boxes.size[:, :2], boxes.yaw[:, None]], axis=1)
    centre, size, yaw, vel, out_names, out_scores = [], [], [], [], [], []
    for name in sorted(set(names.tolist())):
        idx = np.flatnonzero(names == name)
        for cluster in _clusters(bev[idx], scores[idx], iou_threshold):
            members = idx[cluster]
            w = scores[members] / max(scores[members].sum(), 1e-12)
            best = members[0]
            centre.append(w @ boxes.center[members])
            size.append(w @ boxes.size[members])
            vel.append(w @ boxes.velocity[members])
            yaw.append(boxes.yaw[best])
            out_names.append(name)
            out_scores.append(scores[best])
    order = np.argsort(-np.asarray(out_scores), kind="stable")[:max_boxes]
    merged = Boxes3D(np.asarray(centre)[order], np.asarray(size)[order], np.asarray(yaw)[order],
                     np.asarray(vel)[order], boxes.frame)
    return Detections(merged, np.asarray(out_names, dtype=object)[order], np.asarray(out_scores)[order])
