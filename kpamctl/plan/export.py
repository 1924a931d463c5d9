"""A planned trajectory in the forms robot controllers take (``kpamctl export``).

- ``ros``: the fields of ROS ``trajectory_msgs/JointTrajectory`` as JSON (or YAML for a ``.yaml``
  /``.yml`` file), checked against ``schemas/ros_trajectory.schema.json``: the arm's joint names
  (the URDF's), and per point ``positions`` (rad), ``velocities`` (rad/s), ``accelerations``
  (rad/s²) and ``time_from_start`` ({sec, nanosec}); the gripper as a separate stream, another
  JointTrajectory of its finger joints (positions from the opening by the gripper's joint map, m
  or rad) with ``opening_m`` per point and the plan's grip force.
- ``csv``: one row per knot, ``time_s``, the joint positions, ``gripper_opening_m``.
- ``npz``: arrays ``t`` (s), ``q``, ``qd``, ``qdd`` (knots × joints), ``gripper_opening`` (m) and
  ``joint_names``.

Velocities and accelerations at the knots come from a monotone piecewise-cubic interpolation of
each joint in time (PCHIP's slopes: no overshoot between knots, zero velocity where the arm dwells
and at both ends). The
planner timed the path with TOPP-RA over a spline in path length (``plan.timing``), whose
derivatives are not stored in trajectory.json; a controller given these knots interpolates them
its own way, and the knots' positions and times are exactly the plan's.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from kpamctl.errors import InputError
from kpamctl.fileio import write_atomic
from kpamctl.plan.trajectory import Trajectory
from kpamctl.robot.model import RobotModel

FORMATS = ("ros", "csv", "npz")
ROS_FORMAT = "kpamctl-ros-joint-trajectory-1"


class KnotDerivatives(NamedTuple):
    """Joint velocities (rad/s) and accelerations (rad/s²) at each knot (knots × joints)."""

    qd: np.ndarray
    qdd: np.ndarray


def knot_derivatives(t: np.ndarray, q: np.ndarray) -> KnotDerivatives:
    """Velocities and accelerations of the joint rows ``q`` at the knot times ``t`` (s): PCHIP's
    slopes inside, zero at the first and the last knot (the plan starts and ends at rest), through
    the cubic Hermite spline of those slopes. Knots at one time share their derivatives."""
    from scipy.interpolate import CubicHermiteSpline, PchipInterpolator

    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    keep = np.concatenate([[True], np.diff(t) > 0])
    if keep.sum() < 2:
        return KnotDerivatives(np.zeros_like(q), np.zeros_like(q))
    tk, qk = t[keep], q[keep]
    slopes = PchipInterpolator(tk, qk, axis=0).derivative(1)(tk)
    slopes[0] = slopes[-1] = 0.0
    f = CubicHermiteSpline(tk, qk, slopes, axis=0)
    return KnotDerivatives(f.derivative(1)(t), f.derivative(2)(t))


def _duration(seconds: float) -> dict[str, int]:
    sec = math.floor(seconds)
    nanosec = int(round((seconds - sec) * 1e9))
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return {"sec": int(sec), "nanosec": nanosec}


def ros_trajectory(traj: Trajectory, robot: RobotModel) -> dict[str, Any]:
    """The ``ros`` form of ``traj`` (see the module docstring) for ``robot`` (its joint names and
    gripper joint map)."""
    t = np.array([k.t for k in traj.knots])
    q = np.array([np.asarray(k.q, dtype=float) for k in traj.knots])
    d = knot_derivatives(t, q)
    arm = {
        "header": {"frame_id": ""},
        "joint_names": list(traj.joint_names),
        "points": [{"positions": q[i].tolist(), "velocities": d.qd[i].tolist(), "accelerations": d.qdd[i].tolist(),
                    "time_from_start": _duration(float(t[i]))} for i in range(len(t))],
    }
    g = robot.gripper
    joints = list(g.joints) if g is not None else []
    gripper = {
        "header": {"frame_id": ""},
        "joint_names": [j.name for j in joints],
        "points": [{"positions": [j.offset + j.ratio * float(k.gripper) for j in joints], "opening_m": float(k.gripper),
                    "time_from_start": _duration(float(k.t))} for k in traj.knots],
        "grip_force_n": traj.grip_force,
    }
    return {"format": ROS_FORMAT, "robot": traj.robot, "task": traj.task, "joint_trajectory": arm,
            "gripper_trajectory": gripper}


def check_ros(data: Any, where: str) -> None:
    """InputError naming ``where`` and the field when ``data`` is not a valid ``ros`` form."""
    import jsonschema

    from kpamctl.spec.schema import schema_document

    errors = sorted(jsonschema.Draft202012Validator(schema_document("ros_trajectory")).iter_errors(data),
                    key=lambda e: list(e.absolute_path))
    if errors:
        e = errors[0]
        path = "$" + "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in e.absolute_path)
        raise InputError(f"{where}: {path}: {e.message}")


def export_trajectory(traj: Trajectory, robot: RobotModel, fmt: str, out: str | Path) -> Path:
    """Write ``traj`` in the format ``fmt`` (:data:`FORMATS`) to ``out``; the path written."""
    out = Path(out)
    if fmt not in FORMATS:
        raise InputError(f"unknown export format {fmt!r}; choose from {', '.join(FORMATS)}")
    t = np.array([k.t for k in traj.knots])
    q = np.array([np.asarray(k.q, dtype=float) for k in traj.knots])
    opening = np.array([float(k.gripper) for k in traj.knots])
    if fmt == "ros":
        data = ros_trajectory(traj, robot)
        check_ros(data, str(out))
        if out.suffix in (".yaml", ".yml"):
            import yaml

            write_atomic(out, yaml.safe_dump(data, sort_keys=False))
        else:
            write_atomic(out, json.dumps(data, indent=1) + "\n")
    elif fmt == "csv":
        header = ",".join(["time_s", *traj.joint_names, "gripper_opening_m"])
        rows = [",".join(repr(float(v)) for v in (t[i], *q[i], opening[i])) for i in range(len(t))]
        write_atomic(out, "\n".join([header, *rows]) + "\n")
    else:
        from kpamctl.npz_io import write_npz_atomic

        d = knot_derivatives(t, q)
        write_npz_atomic(out, {"t": t, "q": q, "qd": d.qd, "qdd": d.qdd, "gripper_opening": opening,
                               "joint_names": np.array(traj.joint_names)})
    return out


def read_ros(path: str | Path) -> tuple[list[str], np.ndarray, np.ndarray]:
    """(joint names, knot times (s), positions) of a ``ros`` file written by :func:`export_trajectory`
    (JSON or YAML), checked against its schema."""
    p = Path(path)
    text = p.read_text(encoding="utf-8")
    if p.suffix in (".yaml", ".yml"):
        import yaml

        data = yaml.safe_load(text)
    else:
        data = json.loads(text)
    check_ros(data, str(p))
    pts = data["joint_trajectory"]["points"]
    t = np.array([pt["time_from_start"]["sec"] + pt["time_from_start"]["nanosec"] * 1e-9 for pt in pts])
    return list(data["joint_trajectory"]["joint_names"]), t, np.array([pt["positions"] for pt in pts], dtype=float)
