"""``kpamctl simulate``'s text output: what happened, in a few lines, ending with the verdict line."""

from __future__ import annotations

import math

from kpamctl.sim.result import SimulationResult


def text_lines(result: SimulationResult, trajectory: str, truth: str) -> list[str]:
    """Human-readable lines; the last is :meth:`SimulationResult.summary` (``physics=… …``)."""
    r = result
    out = [f"simulated {r.sim_time_s:.2f} s of {trajectory} with the true object of {truth} in {r.wall_time_s:.2f} s"]
    grasp = "held" if r.grasped else "not held"
    out.append(f"  grasp: {grasp}; slip while carried {r.slip_m * 1000:.1f} mm / {math.degrees(r.slip_rad):.1f}°")
    for c in r.contacts[:12]:
        mark = "COLLISION" if c.collision else "expected"
        out.append(f"  contact {c.a:36s} {c.b:22s} {c.first_t:5.2f}–{c.last_t:5.2f} s  depth {c.depth * 1000:.1f} mm  ({c.phase})  {mark}")
    if len(r.contacts) > 12:
        out.append(f"  … {len(r.contacts) - 12} more contact pair(s) (--format json lists them all)")
    p = r.final_pose
    out.append(f"  final object position [{p[0][3]:.3f}, {p[1][3]:.3f}, {p[2][3]:.3f}] m, {r.place_offset_m * 1000:.1f} mm "
               f"(horizontally) from where the plan puts it; {'at rest' if r.settled else 'STILL MOVING'}")
    if r.release_height_m is not None and r.drop_m is not None and r.settle_shift_m is not None:  # set together
        out.append(f"  released {r.release_height_m * 1000:.1f} mm above where it came to rest; it then fell "
                   f"{r.drop_m * 1000:.1f} mm, moved {r.settle_shift_m * 1000:.1f} mm and turned {r.settle_turn_deg:.1f}° settling")
    if r.target:
        out.append(f"  target: {r.target}: {'yes' if r.on_target else 'NO'}")
    for e in r.place_errors:
        if e.value is None:
            out.append(f"  place {e.label}: not judged at rest")
            continue
        scale, unit = (1000.0, "mm") if e.unit == "m" else (1.0, e.unit)
        tol = "" if e.tolerance is None else f" (tolerance {e.tolerance * scale:g} {unit})"
        verdict = ("holds" if e.holds else "VIOLATED") if e.judged else ("holds" if e.holds else "off") + ", reported only"
        out.append(f"  place {e.label}: {e.value * scale:.1f} {unit}{tol}  {verdict}")
    for w in r.warnings:
        out.append(f"  MuJoCo warning: {w}")
    out.append(("success: " if r.success else f"{r.failure} ({r.mode}): ") + r.reason)
    out.append(r.summary())
    return out
