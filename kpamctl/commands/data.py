"""Commands that make and judge data: synth, synth-dataset, train, export-onnx, perceive, eval-perception, eval."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from kpamctl.commands.common import (CategoryOption, ModelKind, OutputFormat, SchemaName, WorldOption, _camera_options, _finite,  # noqa: F401
                                     _positive, _world_option)


def synth(
    spec: Annotated[Path, typer.Argument(help="Task spec whose scene and category to render.", show_default=False)],
    seed: Annotated[int, typer.Option("--seed", min=0, help="Instance, placement, camera and noise seed.")] = 0,
    output: Annotated[Path, typer.Option("-o", "--output", help="frame.npz to write (truth goes to <stem>.truth.npz).")] = Path("frame.npz"),
    mesh: Annotated[Optional[Path], typer.Option("--mesh", help="Render your own object (OBJ/PLY/STL, metres, z up) instead of a procedural one.")] = None,
    keypoints: Annotated[Optional[Path], typer.Option("--keypoints", help="With --mesh: keypoints JSON {name: [x, y, z]} in the mesh frame.")] = None,
    scale: Annotated[Optional[float], typer.Option("--scale", callback=_positive, help="With --mesh: multiply the mesh and keypoint coordinates by this (0.001 for millimetres) instead of detecting the units by size.")] = None,
    no_noise: Annotated[bool, typer.Option("--no-noise", help="Render without the sensor noise model.")] = False,
    camera: Annotated[Optional[str], typer.Option("--camera", help="Override the camera draw: distance=0.8,elevation_deg=50,azimuth_deg=10,width=640,height=480,fx=525,target=x;y;z")] = None,
    world: WorldOption = None,
) -> None:
    """Render a synthetic RGBD frame of SPEC's scene with a never-seen instance; ground truth goes to a separate file."""
    from kpamctl.synth import synth_frame

    camera_options = _camera_options(camera)
    result = synth_frame(spec, seed, output, mesh=mesh, keypoints_json=keypoints, noise=not no_noise, camera=camera_options,
                         mesh_scale=scale, world=_world_option(world, mesh, "--mesh"))
    if result.repairs:
        typer.echo(result.repairs, err=True)
    typer.echo(f"wrote {result.frame_path} and {result.truth_path} ({result.category} seed {result.seed}, {result.visible_pixels} object pixels)")


def synth_dataset_cmd(
    category: CategoryOption,
    split: Annotated[str, typer.Option("--split", help="train, val or test (disjoint seed ranges).")] = "train",
    n: Annotated[int, typer.Option("--n", min=1, help="Number of samples.")] = 100,
    output: Annotated[Path, typer.Option("-o", "--output", help="Dataset folder (resumable).")] = Path("dataset"),
    workers: Annotated[int, typer.Option("--workers", min=1, help="Worker processes.")] = 2,
    seed_offset: Annotated[int, typer.Option("--seed-offset", min=0, help="First seed within the split's range.")] = 0,
    world: WorldOption = None,
) -> None:
    """Write perception training samples (deterministic by seed, resumable) with a progress bar."""
    from kpamctl.category import CATEGORIES
    from kpamctl.errors import InputError
    from kpamctl.synth import synth_dataset

    from kpamctl.fileio import check_outputs

    if category not in CATEGORIES:
        raise InputError(f"unknown category '{category}'; known: {', '.join(CATEGORIES)}")
    check_outputs({}, folders={"-o/--output": output})
    result = synth_dataset(category, split, n, output, workers=workers, seed_offset=seed_offset, world=_world_option(world))
    typer.echo(f"{output}: {result.written} written, {result.skipped} already there, {result.samples_per_s:.1f} samples/s")


def train(
    kind: Annotated[ModelKind, typer.Argument(help="Which network: keypoints or completion.")],
    category: CategoryOption,
    data: Annotated[Path, typer.Option("--data", help="Training samples from `kpamctl synth-dataset --split train`.")],
    val: Annotated[Optional[Path], typer.Option("--val", help="Validation samples (`--split val`).")] = None,
    out: Annotated[Optional[Path], typer.Option("--out", help="Weights folder (default: the package's, shipped with kpamctl).")] = None,
    epochs: Annotated[Optional[int], typer.Option("--epochs", min=1, help="Epochs (default per network).")] = None,
    seed: Annotated[int, typer.Option("--seed", help="Training seed.")] = 0,
    device: Annotated[str, typer.Option("--device", help="cpu, or cuda where a GPU exists.")] = "cpu",
    max_minutes: Annotated[float, typer.Option("--max-minutes", min=0.0, callback=_finite, help="Stop after this long, keeping the best epoch.")] = 28.0,
) -> None:
    """Train a perception network on synthetic samples; writes weights, metadata and the validation curve."""
    from kpamctl.perception.train import train_completion, train_keypoints
    from kpamctl.perception.weights import PACKAGE_WEIGHTS

    from kpamctl.fileio import check_outputs

    check_outputs({}, inputs=[data, val], folders={"--out": out})
    fn = train_keypoints if kind is ModelKind.keypoints else train_completion
    kwargs: dict[str, Any] = {"val_dir": val, "seed": seed, "device": device, "max_minutes": max_minutes}
    if epochs is not None:
        kwargs["epochs"] = epochs
    result = fn(category, data, out or PACKAGE_WEIGHTS, **kwargs)
    best = f", best epoch {result.best_epoch}: {result.validation}" if result.validation else ""
    typer.echo(f"wrote {result.weights} ({result.epochs} epochs{best})")


def export_onnx(
    weights: Annotated[Optional[Path], typer.Option("--weights", help="Weights folder (default: the package's).")] = None,
    category: Annotated[Optional[list[str]], typer.Option("--category", help="Only this category (repeatable; default: every one).")] = None,
) -> None:
    """Write the ONNX files run-time perception uses from the trained .pt weights (`train` writes both)."""
    from kpamctl.category import CATEGORIES
    from kpamctl.errors import InputError
    from kpamctl.fileio import check_outputs
    from kpamctl.perception.onnx_export import export_folder

    check_outputs({}, folders={"--weights": weights})
    unknown = [c for c in category or [] if c not in CATEGORIES]
    if unknown:
        raise InputError(f"unknown category '{unknown[0]}'; known: {', '.join(CATEGORIES)}")
    for path in export_folder(weights, category or sorted(CATEGORIES)):
        typer.echo(f"wrote {path}")


def perceive(
    frame: Annotated[Path, typer.Argument(help="frame.npz (never a .truth.npz).", show_default=False)],
    category: CategoryOption,
    output: Annotated[Path, typer.Option("-o", "--output", help="object.npz to write (what `plan --object` reads).")] = Path("object.npz"),
    spec: Annotated[Optional[Path], typer.Option("--spec", help="Task spec whose workspace finds the object in frames without a mask.")] = None,
    weights: Annotated[Optional[Path], typer.Option("--weights", help="Weights folder (default: the package's).")] = None,
) -> None:
    """Keypoints and completed geometry of the object in FRAME, written as an object file."""
    from kpamctl.perception.perceive import perceive as run_perceive
    from kpamctl.perception.perceive import save_object_file
    from kpamctl.fileio import check_outputs
    from kpamctl.spec.validate import load_task

    check_outputs({"-o/--output": output}, inputs=[frame, spec])
    workspace = load_task(spec).workspace if spec is not None else None
    result = run_perceive(frame, category, workspace=workspace, weights_dir=weights)
    path = save_object_file(result, output)
    typer.echo(f"wrote {path} ({len(result.keypoint_names)} keypoints, {int(result.occupancy.occupancy.sum())} occupied voxels, "
               f"{result.timings_ms.get('total', float('nan')):.0f} ms)")


def eval_perception_cmd(
    category: CategoryOption,
    instances: Annotated[Optional[int], typer.Option("--instances", min=1, help="Held-out test instances (default 200).")] = None,
    meshes: Annotated[Optional[Path], typer.Option("--meshes", help="Instead of instances: a folder of real meshes, NAME.obj|ply|stl + NAME.keypoints.json each (see docs/real-meshes.md).")] = None,
    placements: Annotated[Optional[int], typer.Option("--placements", min=1, help="With --meshes: frames per mesh, each a different placement, camera and noise (default 5).")] = None,
    seed_offset: Annotated[int, typer.Option("--seed-offset", min=0, help="First seed within the test range.")] = 0,
    weights: Annotated[Optional[Path], typer.Option("--weights", help="Weights folder (default: the package's).")] = None,
    world: WorldOption = None,
) -> None:
    """Perception accuracy on held-out synthetic instances (or real meshes), with the observed-only and template baselines."""
    from kpamctl.eval.perception import eval_perception

    instances, placements = _objects_option(instances, meshes, placements, 200, ("--seed-offset", seed_offset))
    report = eval_perception(category, instances, seed_offset=seed_offset, weights_dir=weights, meshes=meshes,
                             placements=placements, world=_world_option(world, meshes))
    typer.echo(json.dumps({k: v for k, v in report.items() if k != "summary"}, indent=2, default=float))
    typer.echo(report["summary"])


def eval_cmd(
    spec: Annotated[Path, typer.Argument(help="Task spec (YAML).", show_default=False)],
    instances: Annotated[Optional[int], typer.Option("--instances", min=1, help="Trials: never-seen instances from the test seed range (default 50).")] = None,
    meshes: Annotated[Optional[Path], typer.Option("--meshes", help="Instead of instances: a folder of real meshes, NAME.obj|ply|stl + NAME.keypoints.json each (see docs/real-meshes.md).")] = None,
    placements: Annotated[Optional[int], typer.Option("--placements", min=1, help="With --meshes: trials per mesh, each a different placement, camera and noise (default 5).")] = None,
    seed: Annotated[int, typer.Option("--seed", min=0, help="First seed, as an offset into the test range (deterministic by seed).")] = 0,
    workers: Annotated[int, typer.Option("--workers", min=1, help="Worker processes.")] = 1,
    output: Annotated[Path, typer.Option("-o", "--output", help="Folder for trials, trajectories, summary.json and results.md (resumable).")] = Path("eval"),
    geometry: Annotated[Optional[list[str]], typer.Option("--geometry", help="completion (kPAM-SC), none (keypoints only, as kPAM), template, or oracle (the true object: an upper bound that separates perception's failures from the task's); repeat to compare on the same instances.")] = None,
    physics: Annotated[bool, typer.Option("--physics", help="Also execute each plan in MuJoCo against the true mesh (the physics extra).")] = False,
    no_pages: Annotated[bool, typer.Option("--no-pages", help="Do not write viewer pages for failed trials.")] = False,
    world: WorldOption = None,
    executor: Annotated[str, typer.Option("--executor", help="process (worker processes here) or ray (a Ray cluster: --address, else a local Ray of --workers CPUs; the ray extra).")] = "process",
    address: Annotated[Optional[str], typer.Option("--address", help="With --executor ray: the cluster's address (ray.init's), e.g. ray://head:10001.")] = None,
) -> None:
    """Synth → perceive → plan → check on never-seen instances; a Table-II-style results.md; last line task=… n=… success=…."""
    from kpamctl.eval.trials import run_eval
    from kpamctl.fileio import check_outputs

    instances, placements = _objects_option(instances, meshes, placements, 50, ("--seed", seed))
    check_outputs({}, inputs=[spec], folders={"-o/--output": output})
    summary = run_eval(spec, instances, seed=seed, workers=workers, out_dir=output, geometries=geometry or ["completion"],
                       physics=physics, pages=not no_pages, meshes=meshes, placements=placements, world=_world_option(world, meshes),
                       executor=executor, address=address)
    for g in summary.geometries:
        r = summary.rows[g]
        typer.echo(f"{g:10s} success {r['successes']}/{r['trials']}  grasp {r['grasp_failures']}  planning {r['planning_failures']}  "
                   f"collision {r['collisions']}  target missed {r['targets_missed']}"
                   + (f"  physics {r['physics_successes']}/{r['trials']}" if r.get("physics_success_rate") is not None else ""))
    for name, r in (summary.mesh_rows or {}).items():
        typer.echo(f"  {name}: success {r['successes']}/{r['trials']}"
                   + (f"  physics {r['physics_successes']}/{r['trials']}" if r.get("physics_successes") is not None else "")
                   + "".join(f"  {o} {c}" for o, c in r["failures"].items()))
    typer.echo(f"wrote {summary.table_path} and {summary.summary_path}")
    typer.echo(summary.last_line())


def _objects_option(instances: int | None, meshes: Path | None, placements: int | None, default: int,
                    seed: tuple[str, int]) -> tuple[int | None, int]:
    """(instances, placements) of ``eval``/``eval-perception``: ``--instances`` or ``--meshes``,
    never both; ``--placements`` and a non-zero ``seed`` option (its name, value) each with only one
    of them (usage errors, exit 2). Instances: ``default`` when neither is given, None with
    ``--meshes``; placements: DEFAULT_PLACEMENTS unless given."""
    from kpamctl.eval.trials import DEFAULT_PLACEMENTS

    if instances is not None and meshes is not None:
        raise typer.BadParameter("give --instances N (procedural instances) or --meshes DIR (real meshes), not both",
                                 param_hint="--instances/--meshes")
    if placements is not None and meshes is None:
        raise typer.BadParameter("--placements counts trials per real mesh; it needs --meshes DIR", param_hint="--placements")
    name, value = seed
    if meshes is not None and value:
        raise typer.BadParameter(f"{name} picks test instances; with --meshes each placement's seed comes from the mesh name and index",
                                 param_hint=name)
    if meshes is not None:
        return None, DEFAULT_PLACEMENTS if placements is None else placements
    return (default if instances is None else instances), DEFAULT_PLACEMENTS


frame_app = typer.Typer(help="RGBD frames: convert a camera's capture into frame.npz.", no_args_is_help=True)


@frame_app.command("import")
def frame_import(
    source: Annotated[Path, typer.Argument(help="A capture folder (rgb/color .png/.jpg, depth.png, camera.json or BOP's scene_camera.json, optional mask.png) or a ROS 2 bag folder.", show_default=False)],
    output: Annotated[Path, typer.Option("-o", "--output", help="frame.npz to write.")] = Path("frame.npz"),
    image_id: Annotated[Optional[str], typer.Option("--image-id", help="The image entry of a BOP scene_camera.json that holds several.")] = None,
    pose: Annotated[Optional[Path], typer.Option("--pose", help='JSON {"T_world_camera": [16 numbers, row-major]}: the camera in the robot\'s world (a bag needs it).')] = None,
    color_topic: Annotated[Optional[str], typer.Option("--color-topic", help="Bag: the colour Image topic (default: the only one).")] = None,
    depth_topic: Annotated[Optional[str], typer.Option("--depth-topic", help="Bag: the depth Image topic, 16UC1 mm or 32FC1 m (default: the only one).")] = None,
    info_topic: Annotated[Optional[str], typer.Option("--info-topic", help="Bag: the CameraInfo topic (default: the only one).")] = None,
    time_ns: Annotated[Optional[int], typer.Option("--time", min=0, help="Bag: the first depth message at or after this time (ns, the bag's clock; default: the first).")] = None,
) -> None:
    """Convert a capture folder or a ROS 2 bag into frame.npz (validated as any frame); --rgbd also takes a capture folder itself."""
    from kpamctl.perception.capture import write_frame

    frame = write_frame(source, output, image_id=image_id, pose=pose, color_topic=color_topic, depth_topic=depth_topic,
                        info_topic=info_topic, time_ns=time_ns)
    w, h = frame.size
    typer.echo(f"wrote {output} ({w}×{h}, {int((frame.depth > 0).sum())} depth returns"
               + (f", mask with instance {frame.instance}" if frame.mask is not None else "") + ")")
