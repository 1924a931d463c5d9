"""Where a shoe's sole ends, from the depth points of the side the camera sees.

A shoe's sole stands 2–5 mm proud of its upper (the welt). A finger pad whose lower edge ends a
few millimetres under the sole's top rests on that corner, and its contact is far from antipodal
(docs/results.md: most shoe grasp failures). The 12.5 mm completion cannot show the step, but the
depth points can.

:func:`sole_top` cuts the visible side's points into 1 cm slices across the sole, 2–12 cm from the
rear keypoint along the rear → front axis. In each slice it takes the side's outward extent (90th
percentile) per 2 mm of height. The sole's top is the highest height above :data:`LOWEST` from
which the extent falls by at least :data:`STEP` within the next :data:`ABOVE`. The estimate is the
median over the slices that find one. ``python benchmarks/sole_line.py --n 30``: within 4 mm of
the true sole top on 30 of 30 validation shoes, median error 1.1 mm.

Units: metres; heights above the support plane.
"""

from __future__ import annotations

import math

import numpy as np

BIN = 0.002
"""m: height bins of the side's extent."""
STEP = 0.0015
"""m: the least inward step that counts as the sole's top."""
ABOVE = 0.004
"""m: the step must come within this height above the bin."""
LOWEST = 0.008
"""m: soles are thicker than this; a lower step is the scan's edge at the table."""
SLICES = np.arange(0.02, 0.12, 0.01)
"""m from the rear keypoint along the sole: where the slices are centred (the heel and the waist,
where grasps close)."""
MIN_POINTS = 30
"""Depth points a slice needs."""


def sole_top(points: np.ndarray, support_z: float, rear: np.ndarray, front: np.ndarray, camera: np.ndarray) -> float:
    """Height (m above the support) of the sole's top on the visible side; NaN when no slice finds
    one. ``points``: the object's depth points (world, m); ``rear``/``front``: keypoints along the
    sole (world, m); ``camera``: the camera's position (world, m)."""
    ax = np.asarray(front, float) - np.asarray(rear, float)
    ax[2] = 0.0
    if np.linalg.norm(ax) < 1e-6:
        return math.nan
    ax /= np.linalg.norm(ax)
    lat = np.cross([0.0, 0.0, 1.0], ax)
    rel = np.asarray(points, float) - rear
    side = 1.0 if (np.asarray(camera, float) - rear) @ lat > 0 else -1.0  # the side the camera sees
    along, out, z = rel @ ax, side * (rel @ lat), np.asarray(points, float)[:, 2] - support_z
    bins = np.arange(0.0, 0.06, BIN)
    k = int(round(ABOVE / BIN))
    found = []
    for s0 in SLICES:
        m = np.abs(along - s0) < 0.005
        if m.sum() < MIN_POINTS:
            continue
        ext = np.full(len(bins), np.nan)
        for i, b in enumerate(bins):
            sel = m & (z >= b) & (z < b + BIN)
            if sel.sum() >= 3:
                ext[i] = np.percentile(out[sel], 90)
        for i in range(len(bins) - k - 1):
            nxt = ext[i + 1:i + 1 + k]
            if bins[i] <= LOWEST or np.isnan(ext[i]) or np.all(np.isnan(nxt)):
                continue
            if ext[i] - np.nanmax(nxt) >= STEP:
                found.append(bins[i] + BIN)
                break
    return float(np.median(found)) if found else math.nan
