"""``kpamctl check``'s output: the dense re-check's report as JSON-ready data or as lines of text."""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from kpamctl.grasp.contact import FRICTION_CONE


class Line(NamedTuple):
    """One line of text output, and whether it goes to standard error (a problem found)."""

    text: str
    err: bool = False


def check_payload(report, task) -> dict[str, Any]:
    """The report of :func:`kpamctl.eval.dense_check.check_files` as plain data (``--format json``):
    metres, seconds, degrees."""
    return {
        "ok": report.ok, "states": report.states, "min_clearance": task.min_clearance,
        "pairs": [{"a": p.a, "b": p.b, "distance": p.distance, "required": p.required, "t": p.t} for p in report.pairs],
        "place": report.place, "grasp": report.grasp,
        "grasp_angle_deg": None if report.grasp_angle is None else math.degrees(report.grasp_angle),
        "path": {label: {"worst": p.value, "unit": p.unit, "t": p.t, "holds": p.holds, "states": p.states}
                 for label, p in report.path.items()},
    }


def check_lines(report, task, step: float, max_pairs: int = 15) -> list[Line]:
    """The text output: what was checked, the closest pairs (``max_pairs``), the true place
    constraints and grasp, and the verdict (problems on standard error). ``step`` in metres."""
    out = [Line(f"checked {report.states} states (≤ {step * 100:g} cm apart) against {task.file.name}, clearance {task.min_clearance:g} m")]
    for p in report.pairs[:max_pairs]:
        mark = "VIOLATION" if not p.ok else "ok"
        out.append(Line(f"  {p.a:34s} {p.b:28s} {p.distance:+.4f} m  (needs {p.required:.4f})  t={p.t:.2f} s  {mark}"))
    for label, holds in report.place.items():
        out.append(Line(f"  place {label}: {'holds' if holds else 'VIOLATED'} for the true keypoints"))
    for finger, d in report.grasp.items():
        out.append(Line(f"  grasp {finger}: {d:+.4f} m from the true object when closed"))
    if report.grasp_angle is not None:
        out.append(Line(f"  grasp contacts: {math.degrees(report.grasp_angle):.1f}° off antipodal on the true surface "
                        f"(friction cone {math.degrees(FRICTION_CONE):.1f}°)"))
    for label, p in report.path.items():
        worst = f"{p.value:.1f}°" if p.unit == "deg" else f"{p.value:+.4f} {p.unit}"
        out.append(Line(f"  path {label}: {'holds' if p.holds else 'VIOLATED'} over {p.states} states of the carry "
                        f"(worst {worst} at t={p.t:.2f} s)"))
    low = report.minimum
    if not all(p.holds for p in report.path.values()):
        out.append(Line("path constraints violated along the carry", err=True))
    if not report.grasp_ok:
        out.append(Line("the grasp does not close on the true object", err=True))
    if not all(report.place.values()):
        out.append(Line("place constraints violated for the true object", err=True))
    if not report.violations:
        where = f" ({low.a} vs {low.b})" if low else ""
        out.append(Line(f"clear: minimum clearance {low.distance:.4f} m{where}" if low else "clear: no pair within the query margin"))
    else:
        out.append(Line(f"{len(report.violations)} pair(s) violate the clearance; closest {low.a} vs {low.b}: {low.distance:+.4f} m", err=True))
    return out
