"""Template-registration baseline: one canonical instance of the category, posed by ICP.

This is the pose-based representation kPAM-SC argues against: every object is assumed to be the
category's *template* — the instance built from the middle of every parameter range (a C-handled
mug without foot or lip; a round-toed, unshifted shoe) — and only its pose is estimated. Because
objects stand upright on the table, the pose has three degrees of freedom in frame O: a yaw ψ and
a translation (x, y). ICP matches every observed point to its nearest template surface point,
drops the worst :data:`TRIM` of the pairs, solves the 2D Procrustes problem in closed form and
repeats; it starts from :data:`YAW_STARTS` yaws about the observation's centre, refines the best
:data:`REFINE` and keeps the fit with the smallest trimmed mean distance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from kpamctl.geometry.meshing import sample_surface
from kpamctl.synth.instance import Instance, make_template

YAW_STARTS = 12
COARSE_ITERATIONS = 6
REFINE = 2
ITERATIONS = 30
TRIM = 0.1
TEMPLATE_POINTS = 3000
MAX_OBSERVED = 800


@lru_cache(maxsize=4)
def template_instance(category: str) -> Instance:
    """The category's canonical template (mid-range parameters), object frame: its generator's
    (``Category.template``)."""
    return make_template(category)


@lru_cache(maxsize=4)
def _template_cloud(category: str) -> np.ndarray:
    inst = template_instance(category)
    pts, _ = sample_surface(inst.mesh.vertices, inst.mesh.triangles, TEMPLATE_POINTS, seed=0)
    return pts


@dataclass(frozen=True)
class TemplateFit:
    """The template's pose in frame O (4×4: yaw + x–y translation) and the trimmed mean distance (m)."""

    T_obs_template: np.ndarray
    distance: float

    def keypoints_obs(self, category: str) -> np.ndarray:
        """The template's keypoints (K×3, frame O, m) at the fitted pose."""
        kp = template_instance(category).keypoint_array()
        return kp @ self.T_obs_template[:3, :3].T + self.T_obs_template[:3, 3]


def _pose(yaw: float, t: np.ndarray) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:2, 3] = t
    return T


def _icp(tree: object, tmpl: np.ndarray, obs: np.ndarray, yaw: float, t: np.ndarray, iterations: int) -> tuple[float, np.ndarray, float]:
    """``iterations`` trimmed ICP steps from (yaw, t); returns the new (yaw, t, trimmed mean distance)."""
    keep = max(int(len(obs) * (1.0 - TRIM)), 1)
    dist = math.inf
    for _ in range(iterations):
        T = _pose(yaw, t)
        local = (obs - T[:3, 3]) @ T[:3, :3]  # observed points in the template frame
        d, j = tree.query(local)  # type: ignore[attr-defined]
        order = np.argpartition(d, keep - 1)[:keep]
        a, b = tmpl[j[order], :2], obs[order, :2]  # template xy ↔ observed xy
        ac, bc = a - a.mean(0), b - b.mean(0)
        yaw = math.atan2(float((bc[:, 1] * ac[:, 0] - bc[:, 0] * ac[:, 1]).sum()), float((bc * ac).sum()))
        c, s = math.cos(yaw), math.sin(yaw)
        t = b.mean(0) - np.array([[c, -s], [s, c]]) @ a.mean(0)
        new = float(d[order].mean())
        converged = abs(dist - new) < 1e-6
        dist = new
        if converged:
            break
    return yaw, t, dist


def fit_template(category: str, points_obs: np.ndarray, seed: int = 0) -> TemplateFit:
    """Fit the template to observed points (P×3, frame O, m): :data:`COARSE_ITERATIONS` ICP steps from
    each of :data:`YAW_STARTS` yaws, then the best :data:`REFINE` continue for :data:`ITERATIONS`."""
    from scipy.spatial import cKDTree

    obs = np.asarray(points_obs, dtype=np.float64)
    if len(obs) > MAX_OBSERVED:
        obs = obs[np.random.default_rng(seed).choice(len(obs), MAX_OBSERVED, replace=False)]
    tmpl = _template_cloud(category)
    tree = cKDTree(tmpl)
    starts = [_icp(tree, tmpl, obs, float(y), np.zeros(2), COARSE_ITERATIONS)
              for y in np.arange(YAW_STARTS) * (2 * math.pi / YAW_STARTS)]
    starts.sort(key=lambda r: r[2])
    fits = [_icp(tree, tmpl, obs, yaw, t, ITERATIONS) for yaw, t, _ in starts[:REFINE]]
    yaw, t, dist = min(fits, key=lambda r: r[2])
    return TemplateFit(_pose(yaw, t), dist)
