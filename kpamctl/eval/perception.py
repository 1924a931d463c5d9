"""``eval_perception``: perception accuracy on held-out test instances, against two baselines.

For each seed of the test split (from ``seed_offset`` on) a synthetic frame with sensor noise is
rendered in the category's default scene (``kpamctl.synth.synth_frame``), and three methods see the
same frame:

- ``kpam_sc`` — :func:`~kpamctl.perception.perceive.perceive`, exactly as the planner's path runs it
  (from the frame file; the truth file beside it is never opened by it);
- ``observed_only`` — no completion: the occupied voxels are the observed ones (input channel 0),
  the surface is the observed point cloud; it predicts no keypoints;
- ``template`` — :mod:`~kpamctl.eval.template`: the canonical instance posed by ICP.

Only the evaluator reads ``*.truth.npz``, for scoring:

- keypoint error: ‖x̂ − x‖ in the world (mm), per keypoint and over all: mean, median, p95;
- ``iou``: IoU of the predicted collision envelope with the true envelope (openings capped), both on
  frame O's 32³ grid (the training grid: 19.2 cm cube of 6 mm voxels for mugs, 40 cm of 12.5 mm for
  shoes), truth voxel = centre inside the mesh; ``iou_walls``: the same for the true watertight
  mesh (walls only); ``iou_world`` (kpam_sc only): the world-axis grid written to the object file
  against the envelope voxelised on that grid;
- ``chamfer_mm``: Chamfer-L1 between 10 000 area-uniform samples of the predicted envelope surface
  and of the true envelope; ``chamfer_walls_mm``: predicted walls surface vs the true mesh;
- ``ms``: the method's own time per object, median (kpam_sc: ``perceive``'s total without loading
  the networks; template: the ICP fit; observed_only: nothing to run).

With ``meshes`` (``eval-perception --meshes DIR``, see :mod:`kpamctl.eval.mesh_set`) the objects are
the folder's real meshes, ``placements`` frames each, through the mesh intake; the report then has
``per_mesh`` (each method's figures per mesh: keypoint error per keypoint, IoU, Chamfer) and
``unusable`` (the frames whose mesh the intake or the scene refused, with the reason). A real mesh
has no capped envelope: its "envelope" is the mesh itself (walls only, the inside of a mug empty),
so ``iou`` compares a capped prediction with an uncapped truth and ``iou_walls`` is the like-for-like
figure there.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from kpamctl.category import CATEGORIES
from kpamctl.errors import InputError
from kpamctl.geometry.meshing import sample_surface
from kpamctl.geometry.o3d_tensor import o3d_tensor
from kpamctl.perception.metrics import CHAMFER_SAMPLES, chamfer_l1, error_stats, iou
from kpamctl.perception.observation import voxel_centres
from kpamctl.perception.progress import ProgressBar
from kpamctl.synth import GRID_N
from kpamctl.synth.instance import DEFAULT_WORLD, check_world

METHODS = ("kpam_sc", "observed_only", "template")


def _inside(vertices: np.ndarray, triangles: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Which ``points`` (world, m) lie inside the closed mesh (bool)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d_tensor(vertices.astype(np.float32)), o3d_tensor(triangles.astype(np.uint32)))
    return scene.compute_occupancy(o3d_tensor(points.astype(np.float32)), nthreads=1).numpy() > 0.5


def _surface(vertices: np.ndarray, triangles: np.ndarray, seed: int) -> np.ndarray:
    return sample_surface(vertices, triangles, CHAMFER_SAMPLES, seed)[0]


def _points_sample(points: np.ndarray, seed: int) -> np.ndarray:
    if len(points) <= CHAMFER_SAMPLES:
        return points
    return points[np.random.default_rng(seed).choice(len(points), CHAMFER_SAMPLES, replace=False)]


def eval_perception(
    category: str,
    instances: int | None,
    *,
    seed_offset: int = 0,
    weights_dir: str | os.PathLike[str] | None = None,
    progress: bool = True,
    spec: str | os.PathLike[str] | None = None,
    work_dir: str | os.PathLike[str] | None = None,
    stream: TextIO | None = None,
    meshes: str | os.PathLike[str] | None = None,
    placements: int = 5,
    world: str = DEFAULT_WORLD,
) -> dict[str, Any]:
    """Evaluate perception on ``instances`` test seeds (module docstring) — or, with ``meshes`` (a
    folder; ``instances`` None), on ``placements`` frames of each of its meshes; returns the report
    dict, whose ``summary`` is the line ``category=… kp_mean_mm=… iou=… chamfer_mm=… ms=…``.

    ``spec``: the scene (default: the category's default spec); ``work_dir``: where the frames go
    (default: a temporary folder, removed afterwards); ``world``: the synthetic world the test
    instances come from (:data:`kpamctl.synth.instance.WORLDS`).
    """
    from kpamctl.errors import KpamError
    from kpamctl.eval.mesh_set import MeshTrial, mesh_trials, scan_meshes
    from kpamctl.perception.perceive import perceive
    from kpamctl.eval.template import fit_template, template_instance
    from kpamctl.perception.weights import read_metadata
    from kpamctl.synth import default_spec, split_seeds, synth_frame

    if category not in CATEGORIES:
        raise InputError(f"unknown category '{category}'; known: {', '.join(CATEGORIES)}")
    if (instances is None) == (meshes is None):
        raise InputError("give either a number of instances or a folder of meshes (--instances N or --meshes DIR), not both")
    check_world(world)
    if instances is not None and instances < 1:
        raise InputError(f"instances must be ≥ 1, got {instances}")
    for kind in ("keypoints", "completion"):
        read_metadata(weights_dir, category, kind)  # fail before rendering anything
    jobs: list[tuple[int, MeshTrial | None]]
    if meshes is not None:  # the whole folder is checked before any frame is rendered
        folder_meshes = scan_meshes(meshes, category)
        jobs = [(m.seed, m) for m in mesh_trials(folder_meshes, placements)]
    else:
        assert instances is not None  # exactly one of the two, checked above
        seeds = split_seeds("test", instances, seed_offset)
        jobs = [(s, None) for s in seeds]
    unusable: list[dict[str, Any]] = []
    spec_path = Path(spec) if spec is not None else default_spec(category)
    names = list(CATEGORIES[category].keypoints)
    tmpl = template_instance(category)
    rows: dict[str, list[dict[str, Any]]] = {m: [] for m in METHODS}
    with tempfile.TemporaryDirectory(prefix="kpamctl-eval-") as tmp:
        folder = Path(work_dir) if work_dir is not None else Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        bar = ProgressBar(f"eval-perception {category}", len(jobs), enabled=progress, stream=stream, unit="objects")
        obs = None
        for seed, mesh in jobs:
            frame_path = folder / (f"frame_{mesh.key}.npz" if mesh is not None else f"frame_{seed}.npz")
            tag: dict[str, Any] = {"mesh": mesh.name, "placement": mesh.placement} if mesh is not None else {}
            if mesh is None:
                res = synth_frame(spec_path, seed, frame_path, world=world)
            else:
                try:
                    res = synth_frame(spec_path, seed, frame_path, mesh=mesh.mesh, keypoints_json=mesh.keypoints)
                except KpamError as exc:  # the intake or the scene refused this mesh: recorded, not fatal
                    unusable.append({**tag, "seed": seed, "reason": str(exc)})
                    bar.step(extra=f"{len(unusable)} unusable")
                    continue
                tag["repairs"] = res.repairs
            p = perceive(frame_path, category, weights_dir=weights_dir)
            with np.load(res.truth_path, allow_pickle=False) as f:  # the evaluator's own truth, for scoring only
                truth = {k: f[k] for k in f.files}
            kp_true = np.stack([truth["keypoints"][list(truth["keypoint_names"]).index(n)] for n in names])
            obs = p.observation
            centres_w = obs.to_world(voxel_centres(obs.origin, obs.voxel_size, GRID_N))
            env_v, env_t = truth["envelope_vertices"], truth["envelope_triangles"]
            mesh_v, mesh_t = truth["vertices"], truth["triangles"]
            true_env = _inside(env_v, env_t, centres_w).reshape((GRID_N,) * 3)
            true_walls = _inside(mesh_v, mesh_t, centres_w).reshape((GRID_N,) * 3)
            surf_env, surf_walls = _surface(env_v, env_t, seed), _surface(mesh_v, mesh_t, seed + 1)
            # kPAM-SC
            g = p.occupancy
            world_truth = _inside(env_v, env_t, g.centers(np.argwhere(np.ones(g.shape, bool)))).reshape(g.shape)
            wv_o, wt = p.mesh_obs("walls")
            err = np.linalg.norm(p.keypoints - kp_true, axis=1) * 1000.0
            rows["kpam_sc"].append({
                **tag, "seed": seed, "kp_err_mm": err.tolist(), "expected_error_mm": (p.expected_error * 1000).tolist(),
                "iou": iou(p.occupancy_obs("envelope"), true_env), "iou_walls": iou(p.occupancy_obs("walls"), true_walls),
                "iou_world": iou(g.occupancy, world_truth),
                "chamfer_mm": 1000 * chamfer_l1(_surface(p.mesh_vertices, p.mesh_triangles, seed + 2), surf_env),
                "chamfer_walls_mm": 1000 * chamfer_l1(_surface(obs.to_world(wv_o), wt, seed + 3), surf_walls),
                "ms": p.timings_ms["total"],
            })
            # observed only
            seen = obs.grid[0].astype(bool)
            cloud = _points_sample(obs.to_world(obs.points_obs), seed)
            rows["observed_only"].append({
                **tag, "seed": seed, "iou": iou(seen, true_env), "iou_walls": iou(seen, true_walls),
                "chamfer_mm": 1000 * chamfer_l1(cloud, surf_env), "chamfer_walls_mm": 1000 * chamfer_l1(cloud, surf_walls),
                "ms": 0.0,
            })
            # template registration
            t0 = time.perf_counter()
            fit = fit_template(category, obs.points_obs, seed)
            t_ms = 1000 * (time.perf_counter() - t0)
            T_w_tmpl = obs.T_world_obs @ fit.T_obs_template
            tv_env = tmpl.envelope.vertices @ T_w_tmpl[:3, :3].T + T_w_tmpl[:3, 3]
            tv_mesh = tmpl.mesh.vertices @ T_w_tmpl[:3, :3].T + T_w_tmpl[:3, 3]
            kp_t = obs.to_world(fit.keypoints_obs(category))
            rows["template"].append({
                **tag, "seed": seed, "kp_err_mm": (np.linalg.norm(kp_t - kp_true, axis=1) * 1000.0).tolist(),
                "iou": iou(_inside(tv_env, tmpl.envelope.triangles, centres_w).reshape((GRID_N,) * 3), true_env),
                "iou_walls": iou(_inside(tv_mesh, tmpl.mesh.triangles, centres_w).reshape((GRID_N,) * 3), true_walls),
                "chamfer_mm": 1000 * chamfer_l1(_surface(tv_env, tmpl.envelope.triangles, seed + 4), surf_env),
                "chamfer_walls_mm": 1000 * chamfer_l1(_surface(tv_mesh, tmpl.mesh.triangles, seed + 5), surf_walls),
                "ms": t_ms,
            })
            if work_dir is None:
                frame_path.unlink(missing_ok=True)
                res.truth_path.unlink(missing_ok=True)
            bar.step(extra=f"iou {np.mean([r['iou'] for r in rows['kpam_sc']]):.3f}")
        bar.close()
    report: dict[str, Any] = {"category": category, "instances": len(jobs)}
    if meshes is not None:
        report.update({"meshes": str(Path(meshes).resolve()), "placements": placements})
    else:
        report.update({"seeds": [seeds.start, seeds.stop - 1], "split": "test", "world": world})
    report.update({
        "spec": str(spec_path),
        "noise": True,
        "grid": ({"n": GRID_N, "voxel_size": obs.voxel_size, "extent_m": GRID_N * obs.voxel_size,
                  "frame": "observation frame O (z up, x = horizontal viewing direction)"} if obs is not None else None),
        "weights": {k: read_metadata(weights_dir, category, k).get("created") for k in ("keypoints", "completion")},
        "methods": {m: _summarise(rows[m], names) for m in METHODS},
        "per_instance": rows,
    })
    if meshes is not None:
        report["per_mesh"] = per_mesh(rows, unusable, names, [m.name for m in folder_meshes])
        report["unusable"] = unusable
    ours = report["methods"]["kpam_sc"]
    if ours.get("keypoints") is None:
        report["summary"] = f"category={category} frames=0 unusable={len(unusable)}: no frame to evaluate"
    else:
        report["summary"] = (f"category={category} kp_mean_mm={ours['keypoints']['all']['mean']:.2f} iou={ours['iou']:.3f} "
                             f"chamfer_mm={ours['chamfer_mm']:.2f} ms={ours['ms']:.1f}")
        if meshes is not None:
            report["summary"] += f" iou_walls={ours['iou_walls']:.3f} meshes={len(report['per_mesh'])} unusable={len(unusable)}"
    return report


def per_mesh(rows: dict[str, list[dict[str, Any]]], unusable: list[dict[str, Any]], names: list[str],
             meshes: list[str]) -> dict[str, dict[str, Any]]:
    """Per mesh name: frames evaluated, frames refused (with the first reason), the intake's
    repairs, and each method's summary (keypoint error per keypoint in mm, IoU, Chamfer in mm)
    over that mesh's frames."""
    out: dict[str, dict[str, Any]] = {}
    for name in meshes:
        mine = {m: [r for r in rows[m] if r.get("mesh") == name] for m in METHODS}
        refused = [u for u in unusable if u["mesh"] == name]
        out[name] = {
            "frames": len(mine["kpam_sc"]),
            "unusable": len(refused),
            "unusable_reason": refused[0]["reason"] if refused else "",
            "repairs": next((r.get("repairs", "") for r in mine["kpam_sc"] if r.get("repairs")), ""),
            "methods": {m: _summarise(mine[m], names) for m in METHODS} if mine["kpam_sc"] else None,
        }
    return out


def _summarise(rows: list[dict[str, Any]], names: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if rows and "kp_err_mm" in rows[0]:
        err = np.array([r["kp_err_mm"] for r in rows])
        out["keypoints"] = {"all": error_stats(err), "per_keypoint": {n: error_stats(err[:, i]) for i, n in enumerate(names)}}
        if "expected_error_mm" in rows[0]:
            from scipy.stats import spearmanr

            sig = np.array([r["expected_error_mm"] for r in rows])
            rho = spearmanr(sig.ravel(), err.ravel()).statistic if err.size > 2 else float("nan")
            out["keypoints"]["expected_error_mean_mm"] = float(sig.mean())
            out["keypoints"]["spearman_expected_vs_actual"] = float(rho)
    else:
        out["keypoints"] = None
    for key in ("iou", "iou_walls", "iou_world", "chamfer_mm", "chamfer_walls_mm"):
        if rows and key in rows[0]:
            out[key] = float(np.mean([r[key] for r in rows]))
    out["ms"] = float(np.median([r["ms"] for r in rows])) if rows else float("nan")
    return out
