"""Greedy same-class centre matching of scored boxes to GT boxes in one frame (the diagnostics' rule, not the
devkit's): boxes in decreasing score order, each takes the nearest GT box of its class not yet taken whose
ground-plane centre distance is at most a radius.
"""

from __future__ import annotations

import numpy as np


def match_centres(xy: np.ndarray, class_name: np.ndarray, score: np.ndarray, gt_xy: np.ndarray,
                  gt_class_name: np.ndarray, radius: float) -> np.ndarray:
    """(N,) int: the GT index each box is matched to, -1 for none.

    Args:
        xy: (N, 2) box centres, metres (any frame shared with ``gt_xy``). class_name: (N,). score: (N,); ties keep
            the given order.
        gt_xy: (G, 2) GT centres, metres. gt_class_name: (G,).
        radius: largest centre distance of a match, metres (inclusive).
    """
    matched = np.full(len(xy), -1, dtype=np.int64)
    used = np.zeros(len(gt_xy), dtype=bool)
    gt_xy = np.asarray(gt_xy, dtype=np.float64).reshape(-1, 2)
    for k in np.argsort(-np.asarray(score), kind="stable"):
        if used.all():
            break
        d = np.hypot(*(gt_xy - xy[k]).T)
        ok = ~used & (gt_class_name == class_name[k]) & (d <= radius)
        if ok.any():
            matched[k] = int(np.argmin(np.where(ok, d, np.inf)))
            used[matched[k]] = True
    return matched
