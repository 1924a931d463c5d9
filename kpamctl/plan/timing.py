"""Time-parameterise a joint path with TOPP-RA (the ``toppra`` package), and verify the result.

The timed trajectory is q(s(t)): q(s) a cubic spline through the knots in a path parameter s equal
to cumulative joint distance (toppra's ``SplineInterpolator``, not-a-knot), s(t) TOPP-RA's
parameterisation (constant path acceleration between grid points). Limits: joint speeds at
``speed_scale`` of the robot's rated ones, accelerations ``ACCEL_FACTOR`` × that per second
(conservative for an iiwa 14). The motion stops at every ``dwell`` knot (the gripper closes or
opens while the arm rests) and pauses there; each stretch between stops is timed rest to rest.

TOPP-RA enforces its constraints at grid points only; between them (and on the left of a grid
point, where the previous interval's path acceleration still applies) a joint can exceed them.
:func:`check_timing` samples the timed trajectory densely — every grid interval at several instants,
both one-sided limits at the grid points — and reports the worst ratio of |q̇| and |q̈| to their
limits per joint. :func:`time_path` slows a stretch down uniformly by the factor those samples ask
for (speeds scale by 1/λ, accelerations by 1/λ²), so the check then holds; any remaining ratio
above 1 is a violation, which the planner reports as an error.

Units: radians, seconds.
"""

from __future__ import annotations

import importlib
import importlib.machinery
import sys
import types
from dataclasses import dataclass, field
from typing import Any

import numpy as np

ACCEL_FACTOR = 2.0  # rad/s² per rad/s of velocity limit
SPEED_SCALE = 0.5  # plan at half the rated joint speeds
GRID_POINTS = 60  # TOPP-RA grid besides the knots themselves, over the whole path
SAMPLES_PER_INTERVAL = 17  # slow-down: instants per grid interval (its two ends included)
CHECK_SAMPLES_PER_INTERVAL = 65  # the check: four times denser than what the slow-down first saw
TARGET_RATIO = 0.99  # a stretch that the samples find above its limits is slowed down to this
RATIO_TOL = 1e-9  # a checked ratio above 1 + this is a violation


@dataclass
class Stretch:
    """One rest-to-rest piece of the timed trajectory: starts at time ``t0`` (s), follows
    ``spline`` (q of s) over the grid ``grid`` (s values, rad) with path speeds ``sd`` (1/s)."""

    t0: float
    grid: np.ndarray
    sd: np.ndarray
    spline: Any | None

    @property
    def times(self) -> np.ndarray:
        """Time (s, from ``t0``) at each grid point: constant path acceleration in between."""
        if self.spline is None:
            return np.zeros(1)
        dt = 2.0 * np.diff(self.grid) / np.maximum(self.sd[:-1] + self.sd[1:], 1e-12)
        return np.concatenate([[0.0], np.cumsum(dt)])

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def slowed(self, factor: float) -> "Stretch":
        """The same path ``factor`` (≥ 1) times slower."""
        return Stretch(self.t0, self.grid, self.sd / factor, self.spline)

    def sample(self, per_interval: int = SAMPLES_PER_INTERVAL) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(t, q, q̇, q̈) at ``per_interval`` instants of every grid interval (ends included, so
        each interior grid point is seen with both neighbouring path accelerations)."""
        if self.spline is None:
            return np.zeros(0), np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0))
        ts = self.times
        dt = np.diff(ts)
        u = (self.sd[1:] ** 2 - self.sd[:-1] ** 2) / (2.0 * np.diff(self.grid))  # path acceleration per interval
        tau = np.linspace(0.0, 1.0, per_interval)
        local = dt[:, None] * tau[None, :]  # (intervals, per_interval)
        s = self.grid[:-1, None] + self.sd[:-1, None] * local + 0.5 * u[:, None] * local ** 2
        s = np.minimum(s, self.grid[1:, None])
        sd = self.sd[:-1, None] + u[:, None] * local
        uu = np.broadcast_to(u[:, None], s.shape)
        s, sd, uu = s.ravel(), sd.ravel(), uu.ravel()
        t = (ts[:-1, None] + local).ravel() + self.t0
        q = self.spline(s)
        d1, d2 = self.spline(s, 1), self.spline(s, 2)
        return t, q, d1 * sd[:, None], d2 * (sd ** 2)[:, None] + d1 * uu[:, None]


@dataclass
class TimedPath:
    """A timed path: each knot's time (s), the stretches between stops, and the limits it was
    timed to (rad/s, rad/s²)."""

    times: np.ndarray
    stretches: list[Stretch]
    velocity_limits: np.ndarray
    acceleration_limits: np.ndarray
    slowdowns: list[float] = field(default_factory=list)
    """Per stretch, the uniform slow-down applied after the dense check (1.0: none)."""
    fallback: bool = False
    """TOPP-RA found no parameterisation for some stretch; a velocity-bound one was used."""


class TimingCheck:
    """Worst ratio of |q̇| and |q̈| to their limits per joint over the dense samples, and where
    the worst one is (joint index, 'velocity' or 'acceleration', time s)."""

    def __init__(self, velocity: np.ndarray, acceleration: np.ndarray, samples: int, where: tuple[int, str, float],
                 joint_names: tuple[str, ...] = ()):
        self.velocity, self.acceleration, self.samples, self.where = velocity, acceleration, samples, where
        self.joint_names = tuple(joint_names) or tuple(f"joint {i}" for i in range(len(velocity)))

    @property
    def worst(self) -> float:
        return float(max(self.velocity.max(initial=0.0), self.acceleration.max(initial=0.0)))

    @property
    def ok(self) -> bool:
        return self.worst <= 1.0 + RATIO_TOL

    def message(self) -> str:
        j, kind, t = self.where
        return (f"the timed trajectory exceeds joint {self.joint_names[j]}'s {kind} limit by {(self.worst - 1) * 100:.2f} % "
                f"at t = {t:.3f} s (ratio {self.worst:.4f})")

    def to_dict(self) -> dict[str, Any]:
        j, kind, t = self.where
        return {
            "ok": self.ok,
            "worst_ratio": round(self.worst, 6),
            "worst": {"joint": self.joint_names[j] if self.joint_names else j, "kind": kind, "t": round(t, 4)},
            "velocity_ratio": {n: round(float(v), 6) for n, v in zip(self.joint_names, self.velocity)},
            "acceleration_ratio": {n: round(float(a), 6) for n, a in zip(self.joint_names, self.acceleration)},
            "samples": self.samples,
        }


def limits(velocity_limits: np.ndarray, speed_scale: float = SPEED_SCALE) -> tuple[np.ndarray, np.ndarray]:
    """(velocity, acceleration) limits the planner times to (rad/s, rad/s²)."""
    v = np.asarray(velocity_limits, dtype=float) * speed_scale
    return v, ACCEL_FACTOR * v


def time_path(path: np.ndarray, velocity_limits: np.ndarray, dwell: dict[int, float] | None = None,
              speed_scale: float = SPEED_SCALE) -> TimedPath:
    """The timed path through every knot of ``path`` (n × nq): stopping and pausing ``dwell[k]``
    seconds at knot k, each stretch between stops timed by TOPP-RA and slowed down until the dense
    check holds. ``times`` starts at 0 and never decreases."""
    path = np.asarray(path, dtype=float)
    v, a = limits(velocity_limits, speed_scale)
    dwell = dict(dwell or {})
    stops = sorted(k for k in dwell if 0 < k < len(path) - 1)
    bounds = [0, *stops, len(path) - 1]
    times = np.zeros(len(path))
    stretches, slowdowns = [], []
    fallback = False
    t = 0.0
    for i, (lo, hi) in enumerate(zip(bounds[:-1], bounds[1:])):
        piece = path[lo:hi + 1]
        stretch, s_knots, fb = _stretch(piece, v, a, t, max(2, round(GRID_POINTS * _share(path, lo, hi))))
        fallback |= fb
        factor = _slowdown(stretch, v, a)
        if factor > 1.0:
            stretch = stretch.slowed(factor)
        again = _slowdown(stretch, v, a, CHECK_SAMPLES_PER_INTERVAL)  # what the denser check would still find
        if again > 1.0:
            stretch, factor = stretch.slowed(again), factor * again
        slowdowns.append(factor)
        stretches.append(stretch)
        knot_t = t + (np.interp(s_knots, stretch.grid, stretch.times) if stretch.spline is not None else np.zeros(len(piece)))
        times[lo + (1 if i else 0):hi + 1] = knot_t[(1 if i else 0):]
        t = float(knot_t[-1])
        if hi in dwell and hi != len(path) - 1:
            t += float(dwell[hi])
    # knots after a stop that repeat its configuration start when the pause ends
    for k in stops:
        if k + 1 < len(path) and np.allclose(path[k + 1], path[k], atol=1e-12, rtol=0):
            times[k + 1] = max(times[k + 1], times[k] + dwell[k])
    return TimedPath(np.maximum.accumulate(times), stretches, v, a, slowdowns, fallback)


class _Deferred(types.ModuleType):
    """Stands in for the module ``name`` until one of its attributes is first read, then imports
    the real one and forwards to it."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.__spec__ = importlib.machinery.ModuleSpec(name, None)  # not initialising: import returns it as is

    def __getattr__(self, attr: str) -> Any:
        real = self.__dict__.get("_real")
        if real is None:
            if sys.modules.get(self.__name__) is self:
                del sys.modules[self.__name__]
            real = importlib.import_module(self.__name__)
            self.__dict__["_real"] = real
        return getattr(real, attr)


def _toppra() -> tuple[Any, Any, Any]:
    """The toppra package and its ``algorithm`` and ``constraint`` modules. toppra imports
    ``matplotlib.pyplot`` at load time for plotting helpers that timing never calls: about 0.8 s of
    a cold ``kpamctl plan`` (0.2–0.4 s of it the ``matplotlib`` package itself, which Python imports
    before returning a ``pyplot`` already in ``sys.modules``). While toppra loads, :class:`_Deferred`
    modules stand in for pyplot and, when not yet imported, for matplotlib (toppra's helpers would
    import the real ones on first use); afterwards both ``import`` statements give the real ones."""
    stubs: dict[str, _Deferred] = {}
    if "toppra.algorithm" not in sys.modules and "matplotlib.pyplot" not in sys.modules:
        stubs["matplotlib.pyplot"] = _Deferred("matplotlib.pyplot")
        if "matplotlib" not in sys.modules:
            stubs["matplotlib"] = _Deferred("matplotlib")
            stubs["matplotlib"].__dict__["pyplot"] = stubs["matplotlib.pyplot"]  # `import matplotlib.pyplot as plt` reads it
        sys.modules.update(stubs)
    try:
        import toppra
        import toppra.algorithm
        import toppra.constraint
    finally:
        for name, stub in stubs.items():
            if sys.modules.get(name) is stub:
                del sys.modules[name]
    return toppra, toppra.algorithm, toppra.constraint


def _share(path: np.ndarray, lo: int, hi: int) -> float:
    """Fraction of the path's joint distance between knots lo and hi."""
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    total = float(steps.sum())
    return float(steps[lo:hi].sum()) / total if total > 0 else 0.0


def _stretch(piece: np.ndarray, v: np.ndarray, a: np.ndarray, t0: float, grid_points: int) -> tuple[Stretch, np.ndarray, bool]:
    """One rest-to-rest stretch through the knots of ``piece``; also each knot's path parameter
    and whether the velocity-bound fallback was needed."""
    ta, algo, constraint = _toppra()

    steps = np.linalg.norm(np.diff(piece, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(steps)])
    keep = np.concatenate([[True], steps > 1e-9])  # repeated knots share a parameter
    if keep.sum() < 2:
        return Stretch(t0, s[:1], np.zeros(1), None), s, False
    spline = ta.SplineInterpolator(s[keep], piece[keep])
    grid = np.unique(np.concatenate([s[keep], np.linspace(0.0, s[-1], grid_points)]))
    instance = algo.TOPPRA([constraint.JointVelocityConstraint(np.column_stack([-v, v])),
                            constraint.JointAccelerationConstraint(np.column_stack([-a, a]))],
                           spline, gridpoints=grid, parametrizer="ParametrizeConstAccel")
    _, sd, _ = instance.compute_parameterization(0.0, 0.0)
    fallback = sd is None or not np.all(np.isfinite(sd))
    if fallback:
        sd = _velocity_bound(spline, grid, v)
    sd = np.maximum(np.asarray(sd, dtype=float), 0.0)
    sd[0] = sd[-1] = 0.0
    return Stretch(t0, grid, sd, spline), s, bool(fallback)


def _velocity_bound(spline, grid: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Path speeds at the velocity limit of the most loaded joint (rest at both ends); the dense
    check's slow-down then brings the accelerations within theirs."""
    d1 = np.abs(spline(grid, 1))
    sd = np.min(v[None, :] / np.maximum(d1, 1e-9), axis=1)
    sd[0] = sd[-1] = 0.0
    return sd


def _ratios(stretch: Stretch, v: np.ndarray, a: np.ndarray,
            per_interval: int = SAMPLES_PER_INTERVAL) -> tuple[np.ndarray, np.ndarray, int, tuple[int, str, float]]:
    t, _, qd, qdd = stretch.sample(per_interval)
    if not len(t):
        return np.zeros(len(v)), np.zeros(len(v)), 0, (0, "velocity", stretch.t0)
    rv, ra = np.abs(qd) / v, np.abs(qdd) / a
    iv, ia = np.unravel_index(np.argmax(rv), rv.shape), np.unravel_index(np.argmax(ra), ra.shape)
    where = (int(iv[1]), "velocity", float(t[iv[0]])) if rv[iv] >= ra[ia] else (int(ia[1]), "acceleration", float(t[ia[0]]))
    return rv.max(axis=0), ra.max(axis=0), len(t), where


def _slowdown(stretch: Stretch, v: np.ndarray, a: np.ndarray, per_interval: int = SAMPLES_PER_INTERVAL) -> float:
    """The uniform slow-down (≥ 1) that brings the stretch's sampled ratios to TARGET_RATIO
    (only when some ratio exceeds it)."""
    rv, ra, n, _ = _ratios(stretch, v, a, per_interval)
    if not n:
        return 1.0
    worst_v, worst_a = float(rv.max(initial=0.0)), float(ra.max(initial=0.0))
    if max(worst_v, worst_a) <= TARGET_RATIO:
        return 1.0
    return max(1.0, worst_v / TARGET_RATIO, np.sqrt(worst_a / TARGET_RATIO))


def check_timing(timed: TimedPath, joint_names: tuple[str, ...] = (),
                 per_interval: int = CHECK_SAMPLES_PER_INTERVAL) -> TimingCheck:
    """The dense check of ``timed`` against the limits it was timed to: ``per_interval`` instants
    of every grid interval (denser than the slow-down's own samples)."""
    nq = len(timed.velocity_limits)
    vel, acc = np.zeros(nq), np.zeros(nq)
    n = 0
    where: tuple[int, str, float] = (0, "velocity", 0.0)
    worst = -1.0
    for stretch in timed.stretches:
        rv, ra, m, w = _ratios(stretch, timed.velocity_limits, timed.acceleration_limits, per_interval)
        vel, acc, n = np.maximum(vel, rv), np.maximum(acc, ra), n + m
        here = float(max(rv.max(initial=0.0), ra.max(initial=0.0)))
        if m and here > worst:
            worst, where = here, w
    return TimingCheck(vel, acc, n, where, joint_names)
