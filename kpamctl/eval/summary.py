"""A campaign's summary: counts by outcome and by physical failure mode, where the two judges
disagree, the per-mesh table, and the Markdown report (results.md)."""

from __future__ import annotations

import statistics
from typing import Any

import numpy as np

from kpamctl.eval.records import OUTCOMES, UNUSABLE, EvalSummary, TrialResult
from kpamctl.outcomes import Outcome


def summarise(trials: list[TrialResult]) -> dict[str, Any]:
    """Counts by outcome (and execution sub-class), success rate, perception error, median times."""
    n = len(trials)
    count = {o: sum(t.outcome == o for t in trials) for o in OUTCOMES}
    collision = sum(t.outcome == Outcome.EXECUTION_FAILURE and t.reason.startswith("collision") for t in trials)
    errs = [v for t in trials for v in t.kp_err_mm.values()]
    plan_s = [t.times_s["plan"] for t in trials if "plan" in t.times_s]
    perceive_s = [t.times_s["perceive"] for t in trials if "perceive" in t.times_s]
    row: dict[str, Any] = {
        "trials": n,
        "successes": count[Outcome.SUCCESS],
        "success_rate": count[Outcome.SUCCESS] / n if n else 0.0,
        "grasp_failures": count[Outcome.GRASP_FAILURE],
        "planning_failures": count[Outcome.PLANNING_FAILURE],
        "execution_failures": count[Outcome.EXECUTION_FAILURE],
        "collisions": collision,
        "targets_missed": count[Outcome.EXECUTION_FAILURE] - collision,
        "unusable_meshes": count[UNUSABLE],
        "kp_mean_mm": float(np.mean(errs)) if errs else None,
        "perceive_median_s": statistics.median(perceive_s) if perceive_s else None,
        "plan_median_s": statistics.median(plan_s) if plan_s else None,
        "physics_success_rate": None,
    }
    sims = [t.physics for t in trials if t.physics is not None]
    if sims:
        row["physics_success_rate"] = sum(bool(s.get("success")) for s in sims) / n
        row["physics_successes"] = sum(bool(s.get("success")) for s in sims)
        modes = [str(s.get("mode") or "unknown") for s in sims if not s.get("success")]
        row["physics_failure_modes"] = {m: modes.count(m) for m in sorted(set(modes))}
        for key, name in (("release_height_m", "release_height_mm"), ("drop_m", "drop_mm")):
            vals = [1000.0 * float(s[key]) for s in sims if s.get(key) is not None]
            row[name] = {"median": round(statistics.median(vals), 2), "max": round(max(vals), 2)} if vals else None
        row["disagreements"] = disagreements(trials)
    return row


def _group_row(mine: list[TrialResult]) -> dict[str, Any]:
    """A group of trials' counts: trials, successes, physics successes (None without physics) and
    the failures by outcome class (``{"grasp failure": 2, …}``)."""
    failed = [t for t in mine if not t.success]
    sims = [t.physics for t in mine if t.physics is not None]
    return {
        "trials": len(mine),
        "successes": sum(t.success for t in mine),
        "physics_successes": sum(bool(s.get("success")) for s in sims) if sims else None,
        "failures": {o: sum(t.outcome == o for t in failed) for o in OUTCOMES if any(t.outcome == o for t in failed)},
    }


def summarise_meshes(trials: list[TrialResult]) -> dict[str, dict[str, Any]]:
    """Per mesh (in the order first met): :func:`_group_row`'s counts, the distinct failure
    reasons (at most 5, each cut to 200 characters), the mean keypoint error (mm) and the intake's
    repair report."""
    out: dict[str, dict[str, Any]] = {}
    for name in dict.fromkeys(t.mesh for t in trials):
        mine = [t for t in trials if t.mesh == name]
        errs = [v for t in mine for v in t.kp_err_mm.values()]
        out[name] = {
            **_group_row(mine),
            "reasons": list(dict.fromkeys(t.reason[:200] for t in mine if not t.success))[:5],
            "kp_mean_mm": float(np.mean(errs)) if errs else None,
            "repairs": next((t.repairs for t in mine if t.repairs), ""),
        }
    return out


def summarise_families(trials: list[TrialResult]) -> dict[str, dict[str, Any]]:
    """Per design family of the instances (sorted by name; "" counts as ``unrecorded``):
    :func:`_group_row`'s counts."""
    return {name or "unrecorded": _group_row([t for t in trials if t.family == name])
            for name in sorted({t.family for t in trials})}


def _group_table(title: str, key: str, rows: dict[str, dict[str, Any]], physics: bool,
                 extra: list[str], extra_cells) -> list[str]:
    """A results.md section of one row per group (mesh, family): name, trials, successes, physics
    successes with ``physics``, failures by class, then the ``extra`` columns that
    ``extra_cells(row)`` fills."""
    head = [key, "trials", "successes"] + (["physics successes"] if physics else []) + ["failures", *extra]
    lines = [title, "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, r in rows.items():
        n = r["trials"]
        cells = [name, str(n), f"{r['successes']} ({100 * r['successes'] / n:.0f}%)"]
        if physics:
            ph = r.get("physics_successes") or 0
            cells.append(f"{ph} ({100 * ph / n:.0f}%)")
        cells.append(", ".join(f"{o} {c}" for o, c in r["failures"].items()) or "none")
        lines.append("| " + " | ".join(cells + extra_cells(r)) + " |")
    return lines


def family_table(rows: dict[str, dict[str, Any]], physics: bool) -> list[str]:
    """The per-family section of results.md: one row per design family."""
    return _group_table("## Per design family", "family", rows, physics, [], lambda r: [])


def disagreements(trials: list[TrialResult]) -> list[dict[str, Any]]:
    """The trials whose kinematic judge (``kpamctl check --truth``) and physics (``kpamctl
    simulate``) disagree: seed, both verdicts, and why — the physical failure mode
    (:data:`kpamctl.sim.result.FAILURE_MODES`) where physics failed, the kinematic reason where only
    the kinematic judge did."""
    out = []
    for t in trials:
        ph = t.physics
        if ph is None or bool(ph.get("success")) == t.success:
            continue
        if t.success:
            entry = {"physics": ph.get("failure"), "mode": ph.get("mode") or "unknown", "why": str(ph.get("reason", ""))}
        else:
            entry = {"physics": "success", "mode": "kinematic only", "why": t.reason}
        where = {"mesh": t.mesh, "placement": t.placement} if t.mesh else {}
        out.append({"seed": t.seed, **where, "geometry": t.geometry, "kinematic": t.outcome, **entry})
    return out


GEOMETRY_LABEL = {"completion": "kPAM-SC (keypoints + shape completion)", "none": "kPAM (keypoints only)",
                  "template": "template registration", "oracle": "oracle (the true object: an upper bound)"}


def markdown(summary: EvalSummary, spec_path: str, seed: int, workers: int) -> str:
    """The Table-II-style Markdown report, with the failed trials listed (and linked to pages)."""
    physics = any(r.get("physics_success_rate") is not None for r in summary.rows.values())
    objects = (f"--meshes {summary.meshes_dir} --placements {summary.placements}" if summary.mesh_rows is not None
               else f"--instances {summary.n} --seed {seed}" + (f" --world {summary.world}" if summary.world else ""))
    lines = [f"# kpamctl eval — {summary.task}", "",
             f"`kpamctl eval {spec_path} {objects} --workers {workers} "
             + " ".join(f"--geometry {g}" for g in summary.geometries) + (" --physics" if physics else "") + "`", "",
             ("Real meshes, each in random placements; each trial judged against the mesh and its keypoints "
              "(`kpamctl check --truth`)." if summary.mesh_rows is not None else
              "Never-seen instances from the synthetic world's test seed range; each judged against its true mesh "
              "and keypoints (`kpamctl check --truth`)."), ""]
    head = ["geometry", "trials", "successes", "grasp failures", "planning failures",
            "execution: collision", "execution: target missed", "keypoint error (mm, mean)", "plan time (s, median)"]
    if physics:
        head.insert(3, "physics successes")
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for g in summary.geometries:
        r = summary.rows[g]
        cells = [GEOMETRY_LABEL.get(g, g), str(r["trials"]), f"{r['successes']} ({100 * r['success_rate']:.0f}%)",
                 str(r["grasp_failures"]), str(r["planning_failures"]), str(r["collisions"]), str(r["targets_missed"]),
                 f"{r['kp_mean_mm']:.2f}" if r["kp_mean_mm"] is not None else "–",
                 f"{r['plan_median_s']:.2f}" if r["plan_median_s"] is not None else "–"]
        if physics:
            cells.insert(3, f"{r.get('physics_successes', 0)} ({100 * (r['physics_success_rate'] or 0):.0f}%)")
        lines.append("| " + " | ".join(cells) + " |")
    if summary.family_rows:
        lines += ["", *family_table(summary.family_rows, physics)]
    if summary.mesh_rows is not None:
        lines += ["", *mesh_table(summary.mesh_rows, physics, GEOMETRY_LABEL.get(summary.geometries[0], summary.geometries[0]))]
    disagree = [d for g in summary.geometries for d in summary.rows[g].get("disagreements", [])]
    if physics:
        lines += ["", "## Physics: failure modes and the release", "",
                  "| geometry | physics failures by mode | release height (mm, median / max) | drop after the release (mm, median / max) |",
                  "|---|---|---|---|"]
        for g in summary.geometries:
            r = summary.rows[g]
            modes = ", ".join(f"{m} {n}" for m, n in (r.get("physics_failure_modes") or {}).items()) or "none"
            rel, drop = r.get("release_height_mm"), r.get("drop_mm")
            cell = lambda v: f"{v['median']:.1f} / {v['max']:.1f}" if v else "–"  # noqa: E731
            lines.append(f"| {GEOMETRY_LABEL.get(g, g)} | {modes} | {cell(rel)} | {cell(drop)} |")
        lines += ["", "## Where the kinematic judge and physics disagree", ""]
        if not disagree:
            lines.append("Nowhere: every trial has the same verdict from both.")
        else:
            lines += ["| geometry | seed | kinematic | physics | mode | why |", "|---|---|---|---|---|---|"]
            for d in disagree:
                why = d["why"].replace("|", "/")[:160]
                seed_cell = f"{d['mesh']}-{d['placement']} ({d['seed']})" if d.get("mesh") else str(d["seed"])
                lines.append(f"| {d['geometry']} | {seed_cell} | {d['kinematic']} | {d['physics']} | {d['mode']} | {why} |")
    failed = [t for g in summary.geometries for t in summary.trials[g] if not t.success]
    if failed:
        lines += ["", "## Failed trials", "", "| geometry | seed | outcome | why | page |", "|---|---|---|---|---|"]
        for t in failed:
            why = t.reason.replace("|", "/")[:160]
            page = f"[view]({t.page})" if t.page else ""
            label = f"{t.mesh}-{t.placement} ({t.seed})" if t.mesh else str(t.seed)
            lines.append(f"| {t.geometry} | {label} | {t.outcome} | {why} | {page} |")
    return "\n".join(lines) + "\n"


MESH_TABLE_REASONS = 3
"""Distinct failure reasons shown per mesh in results.md (each cut to 100 characters; summary.json keeps 5)."""


def mesh_table(rows: dict[str, dict[str, Any]], physics: bool, geometry: str) -> list[str]:
    """The per-mesh section of results.md: one row per mesh (trials, successes, physics successes
    with ``physics``, failures by class, the first MESH_TABLE_REASONS distinct reasons, mean
    keypoint error, repairs)."""
    def cells(r: dict[str, Any]) -> list[str]:
        reasons = " / ".join(why[:100] for why in r["reasons"][:MESH_TABLE_REASONS]) or "–"
        return [reasons.replace("|", "/"), f"{r['kp_mean_mm']:.2f}" if r["kp_mean_mm"] is not None else "–",
                (r["repairs"] or "none").replace("|", "/")[:200]]

    return _group_table(f"## Per mesh — {geometry}", "mesh", rows, physics,
                        ["failure reasons", "keypoint error (mm, mean)", "intake repairs"], cells)
