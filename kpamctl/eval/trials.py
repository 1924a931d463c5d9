"""``kpamctl eval``: the paper's Table II in simulation — trials on never-seen instances.

One trial per seed of the synthetic world's *test* range (``seed`` is the first offset into it):
render the spec's scene with that seed's instance (frame + separate truth), perceive the frame (the
networks only), plan once per requested geometry (``completion`` = kPAM-SC, and the baselines
``none`` = kPAM's keypoints only, ``template`` = template registration, and ``oracle`` = the
true object, an upper bound; see :mod:`kpamctl.eval.baselines`), then judge each plan against the truth exactly as
``kpamctl check --truth`` does. Outcomes, in the paper's classes:

- ``success``: the plan exists, is clear of the true object and the scene at the spec's clearance,
  closes on the true object, and the true keypoints meet every place constraint;
- ``grasp failure``: no grasp candidate, or the closed fingers miss the true object;
- ``planning failure``: the planner found no feasible plan (or perception found no object);
- ``execution failure``: ``collision`` (on the dense re-check with the true object: the true
  object touching anything, or the robot closer to the scene than the spec's clearance) or
  ``target missed`` (a place constraint fails for the true keypoints). A pair with the true object
  that stays out of contact but inside the spec's clearance is not a collision — that clearance is
  the planner's margin for perception error — and is listed in the trial as a margin shortfall.

Per trial a JSON file goes to ``DIR/trials/<geometry>/<seed>.json`` (the run resumes: present files
are reused when their configuration matches), the trajectory to ``DIR/trajectories/…``, and the
summary to ``DIR/summary.json`` and ``DIR/results.md``. The planner never sees the truth file: it
is read only after the plan, for judging.

With ``meshes=DIR`` (``kpamctl eval --meshes``) the objects are the folder's real meshes instead
of procedural instances (:mod:`kpamctl.eval.mesh_set`): ``placements`` trials per mesh, trial
files ``trials/<geometry>/<NAME>-<i>.json``. Each mesh comes in through the mesh intake in its
trial; its repair report is kept in the trial record, and a mesh the intake (or the scene) refuses
is that trial's outcome ``unusable mesh``, with the refusal as the reason. results.md then has a
per-mesh table.

Why one module: a trial is run, judged, recorded and resumed here, and the campaign loop that
schedules them needs the same configuration and file keys; summaries and records are their own
modules.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from kpamctl.errors import InputError, KpamError
from kpamctl.eval.executor import run_jobs
from kpamctl.eval.mesh_set import MeshTrial
from kpamctl.fileio import read_json, write_atomic
from kpamctl.outcomes import Outcome
from kpamctl.eval.records import (GRASP_CHECKS, OUTCOMES, TRIAL_VERSION, UNUSABLE, EvalSummary,  # noqa: F401  (re-exported)
                                  TrialResult)
from kpamctl.eval.summary import (GEOMETRY_LABEL, disagreements, markdown, mesh_table, summarise,  # noqa: F401
                                  summarise_families, summarise_meshes)
from kpamctl.synth.instance import DEFAULT_WORLD, check_world

# --- one trial -------------------------------------------------------------------------------

_TASKS: dict[str, Any] = {}


def _task(spec_path: str):
    from kpamctl.spec.validate import load_task

    if spec_path not in _TASKS:
        _TASKS[spec_path] = load_task(spec_path)
    return _TASKS[spec_path]


ORACLE_TIME_LIMIT_S = 60.0
"""Seconds the oracle may plan for (the spec's profile allows 8): it asks whether the task can be
done on the true object, which the true mesh's many convex pieces make slower to answer, not how
fast."""


def _unhurried(task):
    """``task`` with its plan time limit raised to ORACLE_TIME_LIMIT_S."""
    import dataclasses

    limit = max(float(task.profile["sqp"].get("time_limit_s", 0.0)), ORACLE_TIME_LIMIT_S)
    return dataclasses.replace(task, profile={**task.profile, "sqp": {**task.profile["sqp"], "time_limit_s": limit}})


def _trial_file(out_dir: Path, geometry: str, key: int | str) -> Path:
    return out_dir / "trials" / geometry / f"{key}.json"


def _config(spec_path: str, physics: bool, mesh: MeshTrial | None = None, world: str = DEFAULT_WORLD) -> dict[str, Any]:
    """What a finished trial must match to be reused: version, spec, physics and, for a real
    mesh, the seed and both files' SHA-256 (for a procedural instance, its synthetic world)."""
    config: dict[str, Any] = {"version": TRIAL_VERSION, "spec": str(Path(spec_path).resolve()), "physics": bool(physics)}
    if mesh is not None:
        config["mesh"] = {"seed": mesh.seed, "sha256": mesh.mesh_sha256, "keypoints_sha256": mesh.keypoints_sha256}
    else:
        config["world"] = world
    return config


def _load_done(path: Path, config: dict[str, Any]) -> TrialResult | None:
    if not path.is_file():
        return None
    try:
        data = read_json(path, "trial record")
    except InputError:
        return None
    if not isinstance(data, dict) or data.get("config") != config:
        return None  # another campaign's trial, or a damaged file: the trial runs again
    try:
        return TrialResult(**data)
    except TypeError:
        return None


def _true_object_pair(p) -> bool:
    return p.a.startswith("object/") or p.b.startswith("object/")


def _margin_only(p) -> bool:
    """A pair with the *true* object that keeps out of contact but inside the spec's clearance:
    the clearance is the planner's margin for perception error, and perception error used it up;
    nothing touched. Counted as a shortfall in the trial, not as a collision. Pairs without the
    object (robot vs scene) owe the full clearance: no perception error excuses them."""
    return _true_object_pair(p) and p.distance >= min(p.required, 0.0)


def judge_trajectory(traj_path: Path, spec_path: str, truth_path: Path) -> tuple[str, str, dict[str, Any]]:
    """(outcome, reason, details) of a trajectory against the truth (``kpamctl check --truth``)."""
    from kpamctl.eval.dense_check import check_files

    report, _ = check_files(traj_path, spec_path, truth_path=truth_path)
    low = report.minimum
    details: dict[str, Any] = {
        "true_min_clearance": ({"distance": round(low.distance, 6), "required": round(low.required, 6), "pair": [low.a, low.b], "t": round(low.t, 3)}
                               if low else {}),
        "place": {k: bool(v) for k, v in report.place.items()},
        "grasp": {k: (round(float(v), 6) if np.isfinite(v) else None) for k, v in report.grasp.items()},
    }
    details["grasp_angle_deg"] = round(float(np.degrees(report.grasp_angle)), 2) if report.grasp_angle is not None and np.isfinite(report.grasp_angle) else None
    if not report.grasp_ok:
        from kpamctl.eval.dense_check import GRASP_TOUCH
        from kpamctl.grasp.contact import FRICTION_CONE

        far = max(report.grasp.items(), key=lambda kv: kv[1])
        if far[1] > GRASP_TOUCH:
            return Outcome.GRASP_FAILURE, f"closed {far[0]} is {far[1] * 1000:.1f} mm from the true object", details
        angle = "no pad contact facing it" if details["grasp_angle_deg"] is None else f"{details['grasp_angle_deg']:.0f}° off antipodal"
        return Outcome.GRASP_FAILURE, f"pad contacts on the true surface: {angle} (friction cone {np.degrees(FRICTION_CONE):.1f}°)", details
    collisions = [p for p in report.violations if not _margin_only(p)]
    details["margin_shortfalls"] = [f"{p.a} vs {p.b}: {p.distance * 1000:+.1f} mm (spec {p.required * 1000:.1f})"
                                    for p in report.violations if _margin_only(p)]
    if collisions:
        v = min(collisions, key=lambda p: p.distance - p.required)
        return Outcome.EXECUTION_FAILURE, f"collision: {v.a} vs {v.b} at {v.distance * 1000:+.1f} mm (needs {(min(v.required, 0.0) if _true_object_pair(v) else v.required) * 1000:.1f})", details
    # a spec `clearance` term with the true object is judged by the dense check above (contact
    # fails it, a shortfall inside the margin does not); the other place terms by the true keypoints
    missed = [label for label, ok in report.place.items() if not ok and not label.startswith("clearance")]
    details["margin_shortfalls"] += [f"place term {label}" for label, ok in report.place.items() if not ok and label.startswith("clearance")]
    if missed:
        return Outcome.EXECUTION_FAILURE, "target missed: " + ", ".join(missed), details
    details["path"] = {label: {"worst": round(p.value, 6), "unit": p.unit, "holds": p.holds} for label, p in report.path.items()}
    broken = [f"{label} (worst {p.value:.1f}{'°' if p.unit == 'deg' else ' ' + p.unit})" for label, p in report.path.items() if not p.holds]
    if broken:
        return Outcome.EXECUTION_FAILURE, "path constraint violated: " + ", ".join(broken), details
    return Outcome.SUCCESS, "", details


def run_seed(spec_path: str, seed: int, geometries: list[str], out_dir: str, physics: bool = False,
             pages: bool = True, mesh: MeshTrial | None = None, world: str = DEFAULT_WORLD) -> list[TrialResult]:
    """All requested geometries' trials on one seed of the synthetic ``world`` (those already on
    disk are reused); with ``mesh``, on that placement of a real mesh (``seed`` is then
    ``mesh.seed``)."""
    from kpamctl.eval.baselines import ORACLE, object_for
    from kpamctl.eval.truth import load_truth
    from kpamctl.perception.perceive import perceive
    from kpamctl.plan.perceived import plan_perceived
    from kpamctl.plan.planner import plan
    from kpamctl.plan.trajectory import save_trajectory
    from kpamctl.synth import synth_frame

    out = Path(out_dir)
    if mesh is not None:
        seed = mesh.seed
    key: int | str = mesh.key if mesh is not None else seed
    config = _config(spec_path, physics, mesh, world)
    done = {g: _load_done(_trial_file(out, g, key), config) for g in geometries}
    todo = [g for g in geometries if done[g] is None]
    if not todo:
        return [done[g] for g in geometries]  # type: ignore[misc]
    task = _task(spec_path)
    frames = out / "frames"
    frames.mkdir(parents=True, exist_ok=True)
    frame = frames / f"{key}.npz"
    t0 = time.perf_counter()
    if mesh is None:
        res = synth_frame(spec_path, seed, frame, world=world)
    else:
        try:
            res = synth_frame(spec_path, seed, frame, mesh=mesh.mesh, keypoints_json=mesh.keypoints)
        except KpamError as exc:  # the intake or the scene refused this mesh: its recorded failure
            return _unusable(out, geometries, done, todo, seed, mesh, config, str(exc), time.perf_counter() - t0)
    synth_s = time.perf_counter() - t0
    mesh_fields: dict[str, Any] = ({"mesh": mesh.name, "placement": mesh.placement, "repairs": res.repairs} if mesh is not None else {})
    try:
        t0 = time.perf_counter()
        perception = perceive(frame, task.category, workspace=task.workspace)  # the frame only; truth stays unread
        perceive_s = time.perf_counter() - t0
        perceive_error = ""
    except KpamError as exc:
        perception, perceive_s, perceive_error = None, time.perf_counter() - t0, str(exc)
    with np.load(res.truth_path, allow_pickle=False) as f:  # judging only, after perception
        names = [str(s) for s in f["keypoint_names"]]
        kp_true = {n: np.asarray(f["keypoints"][i], float) for i, n in enumerate(names)}
        # the classic world's instances record no family: they are all of the classic design
        family = str(json.loads(str(f["params"])).get("family", "classic")) if mesh is None else ""
    kp_err = ({n: round(float(np.linalg.norm(perception.keypoints[i] - kp_true[n])) * 1000, 3)
               for i, n in enumerate(perception.keypoint_names)} if perception is not None else {})
    results: dict[str, TrialResult] = {g: r for g, r in done.items() if r is not None}
    for g in todo:
        trial = TrialResult(seed, g, Outcome.PLANNING_FAILURE, kp_err_mm={n: 0.0 for n in kp_err} if g == ORACLE else kp_err, config=config,
                            times_s={"synth": round(synth_s, 4), "perceive": round(perceive_s, 4)}, family=family,
                            **mesh_fields)
        results[g] = trial
        if perception is None:
            trial.reason = f"perception: {perceive_error}"
            continue
        try:
            obj = load_truth(res.truth_path) if g == ORACLE else object_for(perception, g)
        except KpamError as exc:
            trial.reason = f"object model: {exc}"
            continue
        t0 = time.perf_counter()
        try:
            if g == "completion":  # kPAM-SC as `kpamctl plan --rgbd` runs it, the confident shape included
                planned = plan_perceived(perception, lambda o: plan(task, o), obj=obj).result
            elif g == ORACLE:  # an upper bound: the wall clock of this machine's load does not bound it
                planned = plan(_unhurried(task), obj)
            else:
                planned = plan(task, obj)
        except KpamError as exc:  # a pre-flight check refused this object model (exit 4 in `plan`)
            trial.times_s["plan"] = round(time.perf_counter() - t0, 4)
            check = getattr(exc, "check", "")
            trial.outcome = Outcome.GRASP_FAILURE if check in GRASP_CHECKS else Outcome.PLANNING_FAILURE
            trial.reason = f"pre-flight: {exc}"
            continue
        trial.times_s["plan"] = round(time.perf_counter() - t0, 4)
        rep = planned.report
        trial.plan_status, trial.route, trial.violated = rep.status, rep.route, list(rep.violated)
        if planned.trajectory is None:
            grasp_less = rep.no_grasp or "hold" in rep.violated
            trial.outcome = Outcome.GRASP_FAILURE if grasp_less else Outcome.PLANNING_FAILURE
            trial.reason = rep.message
            continue
        traj_path = out / "trajectories" / g / f"{key}.json"
        traj_path.parent.mkdir(parents=True, exist_ok=True)
        save_trajectory(planned.trajectory, traj_path)
        trial.trajectory = str(traj_path.relative_to(out))
        t0 = time.perf_counter()
        trial.outcome, trial.reason, details = judge_trajectory(traj_path, spec_path, res.truth_path)
        trial.times_s["check"] = round(time.perf_counter() - t0, 4)
        trial.true_min_clearance, trial.place, trial.grasp = details["true_min_clearance"], details["place"], details["grasp"]
        trial.grasp_angle_deg = details["grasp_angle_deg"]
        trial.margin_shortfalls = details.get("margin_shortfalls", [])
        if physics:
            trial.physics = _simulate(traj_path, res.truth_path)
        if pages and not trial.success:
            trial.page = _page(planned.trajectory, out, g, key)
    _write_trials(out, todo, results, key)
    frame.unlink(missing_ok=True)
    res.truth_path.unlink(missing_ok=True)
    return [results[g] for g in geometries]


def _write_trials(out: Path, todo: list[str], results: dict[str, TrialResult], key: int | str) -> None:
    for g in todo:
        path = _trial_file(out, g, key)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, json.dumps(asdict(results[g]), indent=1) + "\n")


def _unusable(out: Path, geometries: list[str], done: dict[str, TrialResult | None], todo: list[str], seed: int,
              mesh: MeshTrial, config: dict[str, Any], why: str, synth_s: float) -> list[TrialResult]:
    """Every still-to-run geometry's trial of a placement whose frame could not be made (the
    intake refused the mesh, or no camera sees it), recorded as ``unusable mesh``."""
    results = {g: r for g, r in done.items() if r is not None}
    for g in todo:
        results[g] = TrialResult(seed, g, UNUSABLE, f"mesh {mesh.name}: {why}", config=config,
                                 times_s={"synth": round(synth_s, 4)}, mesh=mesh.name, placement=mesh.placement)
    _write_trials(out, todo, results, mesh.key)
    return [results[g] for g in geometries]


def _simulate(traj_path: Path, truth_path: Path) -> dict[str, Any]:
    """The physics outcome of one plan (``kpamctl simulate``), as a plain dict."""
    from kpamctl.plan.trajectory import load_trajectory
    from kpamctl.sim import simulate_plan

    result = simulate_plan(load_trajectory(traj_path), truth_path)
    d = result.to_dict() if hasattr(result, "to_dict") else asdict(result)
    return {k: v for k, v in d.items() if isinstance(v, (bool, int, float, str, list, dict, type(None)))}


def _page(traj, out: Path, geometry: str, seed: int | str) -> str:
    """A viewer page for a failed trial (relative path), or "" when the viewer is not available."""
    try:
        from kpamctl.viz import write_page
    except ImportError:
        return ""
    path = out / "pages" / f"{geometry}-{seed}.html"
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        write_page(traj, path)
    except KpamError:
        return ""
    return str(path.relative_to(out))


# --- the campaign ----------------------------------------------------------------------------

DEFAULT_PLACEMENTS = 5
"""Trials per mesh of ``eval --meshes`` unless ``--placements`` says otherwise."""


def run_eval(spec_path: str | os.PathLike[str], instances: int | None, *, seed: int = 0, workers: int = 1,
             out_dir: str | os.PathLike[str] = "eval", geometries: list[str] | None = None, physics: bool = False,
             pages: bool = True, progress: bool = True, stream: TextIO | None = None,
             meshes: str | os.PathLike[str] | None = None, placements: int = DEFAULT_PLACEMENTS,
             world: str = DEFAULT_WORLD, executor: str = "process", address: str | None = None) -> EvalSummary:
    """Run ``instances`` trials from the test seed ``seed`` (offset into the test range, instances
    of the synthetic ``world``) for each geometry — or, with ``meshes`` (a folder, see :mod:`kpamctl.eval.mesh_set`; ``instances`` then
    None), ``placements`` trials per mesh of the folder; returns the summary and writes
    DIR/summary.json and DIR/results.md. The folder is checked before any trial runs. ``executor``:
    ``process`` (``workers`` processes here) or ``ray`` (:mod:`kpamctl.eval.executor`; ``address``
    a running cluster's, else a local Ray of ``workers`` CPUs)."""
    from kpamctl.eval.mesh_set import mesh_trials, scan_meshes
    from kpamctl.eval.baselines import GEOMETRIES
    from kpamctl.perception.progress import ProgressBar
    from kpamctl.synth.splits import split_seeds

    if (instances is None) == (meshes is None):
        raise InputError("give either a number of instances or a folder of meshes (--instances N or --meshes DIR), not both")
    check_world(world)
    spec_path = str(spec_path)
    geometries = list(geometries or ["completion"])
    for g in geometries:
        if g not in GEOMETRIES:
            raise InputError(f"--geometry: unknown geometry '{g}'; choose from {', '.join(GEOMETRIES)}")
    if len(set(geometries)) != len(geometries):
        raise InputError("--geometry: each geometry once")
    if physics:
        try:
            import kpamctl.sim  # noqa: F401
        except ImportError as exc:
            raise InputError(f"--physics needs the physics extra (pip install 'kpamctl[physics]'): {exc}") from None
    task = _task(spec_path)  # validate before any work (exit 3 on a bad spec)
    jobs: list[tuple[int, MeshTrial | None]]
    if meshes is not None:
        jobs = [(m.seed, m) for m in mesh_trials(scan_meshes(meshes, task.category), placements)]
    else:
        assert instances is not None  # exactly one of the two, checked above
        jobs = [(s, None) for s in split_seeds("test", instances, seed)]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    bar = ProgressBar(f"eval {task.task}", len(jobs), enabled=progress, stream=stream, unit="trials")
    by_job: dict[int, list[TrialResult]] = {}

    def tally(index: int, results: list[TrialResult]) -> None:
        by_job[index] = results
        ok = sum(r[0].success for r in by_job.values())
        bar.step(extra=f"success {ok}/{len(by_job)}")

    def lost(index: int, exc: BaseException) -> None:  # the worker died on every retry
        s, m = jobs[index]
        why = f"worker lost ({type(exc).__name__}): {str(exc).splitlines()[0] if str(exc) else ''}"
        tally(index, [TrialResult(s, g, Outcome.INFRASTRUCTURE_FAILURE, why, mesh=m.name if m is not None else "",
                                  placement=m.placement if m is not None else None) for g in geometries])

    run_jobs(run_seed, [(spec_path, s, geometries, str(out), physics, pages, m, world) for s, m in jobs], workers=workers,
             executor=executor, address=address, on_result=tally, on_failure=lost)
    bar.close()
    trials = {g: [by_job[i][k] for i in range(len(jobs))] for k, g in enumerate(geometries)}
    rows = {g: summarise(trials[g]) for g in geometries}
    summary = EvalSummary(task.task, len(jobs), geometries, rows, trials, out / "results.md", out / "summary.json")
    record: dict[str, Any] = {"task": task.task, "spec": spec_path, "n": len(jobs)}
    if meshes is not None:
        summary.mesh_rows = summarise_meshes(trials[geometries[0]])
        summary.meshes_dir, summary.placements = str(meshes), placements
        record.update({"meshes": str(Path(meshes).resolve()), "placements": placements, "mesh_rows": summary.mesh_rows})
    else:
        summary.family_rows, summary.world = summarise_families(trials[geometries[0]]), world
        record.update({"seeds": [jobs[0][0], jobs[-1][0]], "split": "test", "world": world,
                       "family_rows": summary.family_rows})
    record.update({"geometries": geometries, "physics": physics, "rows": rows})
    write_atomic(summary.summary_path, json.dumps(record, indent=2) + "\n")
    write_atomic(summary.table_path, markdown(summary, spec_path, seed, workers))
    return summary
