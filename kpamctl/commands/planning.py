"""Commands that plan and judge a plan: plan, check, view, replay, simulate."""

from __future__ import annotations

import json
from enum import Enum
from pathlib import Path
from typing import Annotated, NoReturn, Optional

import typer
from typer import echo as _echo

from kpamctl.errors import ExitCode
from kpamctl.commands.common import ModelKind, OutputFormat, SchemaName, _camera_options, _finite, _positive  # noqa: F401


def plan(
    spec: Annotated[Path, typer.Argument(help="Task spec (YAML).", show_default=False)],
    object: Annotated[Optional[Path], typer.Option("--object", help="Object model file (.json/.npz): keypoints + geometry.")] = None,
    rgbd: Annotated[Optional[Path], typer.Option("--rgbd", help="An RGBD frame (frame.npz): perception runs first.")] = None,
    output: Annotated[Path, typer.Option("-o", "--output", help="Where to write trajectory.json.")] = Path("trajectory.json"),
    save_qp: Annotated[Optional[Path], typer.Option("--save-qp", help="On failure, save the last QP (.npz) for inspection.")] = None,
    format: Annotated[OutputFormat, typer.Option("--format", help="text: a status line per stage; json: the report.")] = OutputFormat.text,
    viz: Annotated[Optional[Path], typer.Option("--viz", help="Also write a self-contained HTML viewer of the plan (see `kpamctl view`).")] = None,
    png: Annotated[Optional[Path], typer.Option("--png", help="Also write a PNG picture of the final configuration.")] = None,
    report_file: Annotated[Optional[Path], typer.Option("--report", help="Write the full report (JSON): failures with knot, amount, pair and hint; timing ratios.")] = None,
    bundle: Annotated[Optional[Path], typer.Option("--bundle", help="Save everything needed to reproduce this run (.kpam.zip; see `kpamctl replay`).")] = None,
    seed_trajectory: Annotated[Optional[Path], typer.Option("--seed-trajectory", help="Warm-start from a previous trajectory.json, or JSON/CSV joint rows (rad).")] = None,
    restarts: Annotated[int, typer.Option("--restarts", min=1, help="Plan from this many initial paths; keep the feasible one of least cost.")] = 1,
    workers: Annotated[int, typer.Option("--workers", min=1, help="Worker processes for --restarts.")] = 1,
) -> None:
    """Plan a pick-and-place trajectory for SPEC and an object model; exit 4 when no feasible plan exists."""
    from kpamctl.fileio import all_or_nothing, check_outputs
    from kpamctl.pipeline import run_plan
    from kpamctl.plan.trajectory import save_trajectory

    if (object is None) == (rgbd is None):
        raise typer.BadParameter("give either --object OBJ (an object file) or --rgbd FRAME (perception runs first)", param_hint="--object/--rgbd")
    check_outputs({"-o/--output": output, "--save-qp": save_qp, "--viz": viz, "--png": png, "--report": report_file,
                   "--bundle": bundle}, inputs=[spec, object, rgbd, seed_trajectory])
    command = {"command": "plan", "spec": spec, "object": object, "rgbd": rgbd, "output": output,
               "seed_trajectory": seed_trajectory, "restarts": restarts, "workers": workers}
    planned = run_plan(spec, object_file=object, rgbd=rgbd, seed_trajectory=seed_trajectory, restarts=restarts,
                       workers=workers, save_qp=save_qp, command=command)
    run = planned.record
    if run.error is not None:
        _preflight_failed(run.error, run, report_file, bundle)
    assert run.result is not None and run.obj is not None  # set whenever no pre-flight check failed
    result, report = run.result, run.result.report
    if result.trajectory is None:
        with all_or_nothing():
            _write_report_and_bundle(run, report_file, bundle)
    for note in report.notes:
        typer.echo(f"note: {note}", err=True)
    if format is OutputFormat.json:
        typer.echo(json.dumps(report.to_dict(), indent=2))
    else:
        stage = "perceive " if rgbd is not None else "load     "
        typer.echo(f"{stage} {planned.load_s:6.3f} s  {spec} + {planned.source} ({len(run.obj.pieces)} pieces, {len(run.obj.keypoints)} keypoints)")
        for stage, secs in report.times.items():
            typer.echo(f"{stage:9s} {secs:6.3f} s")
        typer.echo(f"status    {report.status} after {report.sqp_iterations} SQP iterations, {report.grasps_tried} grasp(s) tried"
                   + (f", route {report.route}" if report.route else ""))
    if result.trajectory is None:
        from kpamctl.plan.hints import summary

        typer.echo(f"no feasible plan: {report.message}", err=True)
        for name in report.violated if not report.failures else ():
            typer.echo(f"  violated: {name} (residual {report.residuals.get(name, float('nan')):.4g})", err=True)
        for line in summary(report.failures):
            typer.echo(f"  violated: {line}", err=True)
        if report.failures and report_file is None:
            typer.echo(f"  ({len(report.failures)} failure(s) in all; --report FILE writes every one as JSON)", err=True)
        if save_qp is not None:
            typer.echo(f"  last QP saved to {save_qp}", err=True)
        raise typer.Exit(ExitCode.INFEASIBLE)
    with all_or_nothing():  # the trajectory, report, bundle and pictures, or none of them
        _write_report_and_bundle(run, report_file, bundle)
        save_trajectory(result.trajectory, output)
        pictures: list[Path] = []
        if viz is not None or png is not None:
            from kpamctl.viz import write_pictures

            pictures = write_pictures(result.trajectory, page=viz, png=png, source=output)
    if format is OutputFormat.text:
        mc = report.min_clearance
        if mc:
            typer.echo(f"clearance {mc['distance']:+.4f} m minimum at knot {mc['knot']} ({mc['pair'][0]} vs {mc['pair'][1]})")
        typer.echo(f"wrote {output}")
        for written in pictures:
            typer.echo(f"wrote {written}")


def check(
    trajectory: Annotated[Path, typer.Argument(help="trajectory.json to re-check.", show_default=False)],
    spec: Annotated[Optional[Path], typer.Option("--spec", help="Task spec (default: the one the trajectory names).")] = None,
    object: Annotated[Optional[Path], typer.Option("--object", help="Object file (.json/.npz) whose geometry moves with the grasp.")] = None,
    truth: Annotated[Optional[Path], typer.Option("--truth", help="A synthetic frame's .truth.npz: judge against the true object (clearance, place constraints, grasp).")] = None,
    step: Annotated[float, typer.Option("--step", min=0.001, max=0.1, callback=_finite, help="Largest motion of any point between checked states, metres.")] = 0.01,
    format: Annotated[OutputFormat, typer.Option("--format", help="text or json.")] = OutputFormat.text,
) -> None:
    """Re-check a trajectory densely against the scene: minimum clearance per pair; exit 4 on any violation."""
    from kpamctl.eval.check_report import check_lines, check_payload
    from kpamctl.eval.dense_check import check_files

    report, task = check_files(trajectory, spec, object, step, truth_path=truth)
    if format is OutputFormat.json:
        typer.echo(json.dumps(check_payload(report, task), indent=2))
    else:
        for line in check_lines(report, task, step):
            typer.echo(line.text, err=line.err)
    if not report.ok:
        raise typer.Exit(ExitCode.INFEASIBLE)


def view(
    trajectory: Annotated[Path, typer.Argument(help="trajectory.json to look at.", show_default=False)],
    output: Annotated[Path, typer.Option("-o", "--output", help="HTML page to write (self-contained, works offline).")] = Path("plan.html"),
    png: Annotated[Optional[Path], typer.Option("--png", help="Also write a PNG picture of the final configuration.")] = None,
) -> None:
    """Write a self-contained HTML viewer of a trajectory: scene, robot over time, object, keypoints, clearance."""
    from kpamctl.viz import view_file

    for written in view_file(trajectory, output, png=png):
        typer.echo(f"wrote {written}")


def replay(
    bundle: Annotated[Path, typer.Argument(help="A .kpam.zip from `kpamctl plan --bundle`.", show_default=False)],
    output: Annotated[Optional[Path], typer.Option("-o", "--output", help="Also write the replayed trajectory.json.")] = None,
    no_perception: Annotated[bool, typer.Option("--no-perception", help="Do not rerun perception on a bundled frame.")] = False,
    format: Annotated[OutputFormat, typer.Option("--format", help="text or json.")] = OutputFormat.text,
) -> None:
    """Rerun a bundled plan and say whether it reproduces (to 1e-9); exit 5 when it does not."""
    from kpamctl.bundle import replay_bundle
    from kpamctl.errors import ReplayMismatch
    from kpamctl.plan.trajectory import save_trajectory

    from kpamctl.fileio import check_outputs

    check_outputs({"-o/--output": output}, inputs=[bundle])
    result = replay_bundle(bundle, perception=not no_perception)
    if output is not None and result.trajectory is not None:
        save_trajectory(result.trajectory, output)
    if format is OutputFormat.json:
        typer.echo(json.dumps(result.to_dict(), indent=2, default=str))
    else:
        for note in result.notes:
            typer.echo(f"note: {note}")
        if result.perception:
            p = result.perception
            typer.echo(f"perception {'reproduces' if p['reproduced'] else 'differs'}: keypoints within {p['keypoints_max_m']:.2g} m, "
                       f"voxels differing {p['voxels_differing']}")
        diff = ", ".join(f"{k} {v:.2g}" for k, v in result.max_difference.items())
        typer.echo(f"replayed: {result.status} (recorded {result.recorded_status})" + (f"; largest differences {diff}" if diff else ""))
    if not result.identical:
        raise ReplayMismatch(f"{bundle}: the replay does not reproduce the recorded result")
    if format is OutputFormat.text:
        typer.echo("identical: the replay reproduces the recorded result" + (" to 1e-9" if result.max_difference else ""))


def _write_report_and_bundle(run, report_file: Path | None, bundle: Path | None) -> None:
    """``plan --report`` (the full report as JSON) and ``--bundle`` (see kpamctl.bundle)."""
    from kpamctl.bundle import write_bundle
    from kpamctl.fileio import write_atomic

    if report_file is not None:
        payload = run.error.to_dict() if run.error is not None else run.result.report.to_dict()
        write_atomic(report_file, json.dumps(payload, indent=2, default=str) + "\n")
    if bundle is not None:
        write_bundle(bundle, run)


def _preflight_failed(exc, run, report_file: Path | None, bundle: Path | None) -> NoReturn:
    """A pre-flight check stopped ``plan``: a short summary, the report and bundle; exit 4."""
    from kpamctl.fileio import all_or_nothing

    run.error = exc
    with all_or_nothing():
        _write_report_and_bundle(run, report_file, bundle)
    _echo(f"no feasible plan (pre-flight check '{exc.check}'): {exc}", err=True)
    if exc.term:
        _echo(f"  violated: {exc.term}", err=True)
    if exc.hint:
        _echo(f"  hint: {exc.hint}", err=True)
    raise typer.Exit(ExitCode.INFEASIBLE)


def simulate(
    trajectory: Annotated[Path, typer.Argument(help="trajectory.json to execute.", show_default=False)],
    truth: Annotated[Path, typer.Option("--truth", help="The synthetic frame's .truth.npz: the true object to execute against.", show_default=False)],
    spec: Annotated[Optional[Path], typer.Option("--spec", help="Task spec (default: the one embedded in the trajectory).")] = None,
    video: Annotated[Optional[Path], typer.Option("--video", help="Write a video (.mp4 needs imageio-ffmpeg, .gif needs Pillow); rendered headless with EGL.")] = None,
    frames: Annotated[Optional[Path], typer.Option("--frames", help="Write PNG frames into this folder (rendered headless with EGL).")] = None,
    grip_force: Annotated[Optional[float], typer.Option("--grip-force", min=0.1, max=1000.0, callback=_finite, help="Gripper clamping force, newtons (default: the plan's grasp.grip_force, else 40).")] = None,
    format: Annotated[OutputFormat, typer.Option("--format", help="text or json.")] = OutputFormat.text,
) -> None:
    """Execute a plan in MuJoCo against the true object: where it lands, slip, scene contacts; exit 4 on a physics failure."""
    from kpamctl.errors import InputError

    try:
        from kpamctl.sim import SimOptions, simulate_plan
        from kpamctl.sim.report import text_lines
        from kpamctl.plan.embed import spec_for
    except ImportError as exc:
        raise InputError(f"simulate needs the physics extra (pip install 'kpamctl[physics]'): {exc}") from None
    from kpamctl.fileio import all_or_nothing, check_outputs
    from kpamctl.plan.trajectory import load_trajectory

    check_outputs({"--video": video}, inputs=[trajectory, truth, spec], folders={"--frames": frames})
    traj = load_trajectory(trajectory)
    with all_or_nothing():  # the video and the frames, or neither
        result = simulate_plan(traj, truth, video=video, frames=frames, spec=spec_for(traj, trajectory, spec),
                               options=SimOptions(grip_force=grip_force))
    if format is OutputFormat.json:
        typer.echo(json.dumps(result.to_dict(), indent=2))
    else:
        for line in text_lines(result, str(trajectory), str(truth)):
            typer.echo(line)
    if not result.success:
        raise typer.Exit(ExitCode.INFEASIBLE)


class ExportFormat(str, Enum):
    ros = "ros"
    csv = "csv"
    npz = "npz"


def export(
    trajectory: Annotated[Path, typer.Argument(help="trajectory.json to export.", show_default=False)],
    output: Annotated[Path, typer.Option("-o", "--output", help="File to write (ros: .json, or .yaml/.yml for YAML).", show_default=False)],
    format: Annotated[ExportFormat, typer.Option("--format", help="ros (JointTrajectory fields, the gripper as a second stream), csv (a row per knot) or npz (arrays).")] = ExportFormat.ros,
    spec: Annotated[Optional[Path], typer.Option("--spec", help="Task spec (default: the one the trajectory embeds or names).")] = None,
) -> None:
    """Write a planned trajectory in a controller's form: ROS JointTrajectory fields, CSV or npz."""
    from kpamctl.plan.embed import spec_for
    from kpamctl.plan.export import export_trajectory
    from kpamctl.plan.trajectory import check_robot_fit, load_trajectory
    from kpamctl.robot.model import load_robot

    traj = load_trajectory(trajectory)
    robot = load_robot(spec_for(traj, trajectory, spec).robot)
    check_robot_fit(traj, robot)
    path = export_trajectory(traj, robot, format.value, output)
    _echo(f"wrote {path} ({format.value}, {len(traj.knots)} knots, {len(traj.joint_names)} joints)")


def serve(
    port: Annotated[int, typer.Option("--port", min=1, max=65535, help="TCP port on localhost.")] = 8765,
    host: Annotated[str, typer.Option("--host", help="Address to listen on (localhost by default: the service reads the server's files).")] = "127.0.0.1",
) -> None:
    """Serve plan requests over HTTP/JSON with the models loaded once (POST /plan, GET /health); see docs/service.md."""
    from kpamctl.service import PlanServer, warm_up

    loaded = warm_up()
    server = PlanServer(port, host, log=lambda line: _echo(line, err=True))
    _echo(f"serving on http://{host}:{server.server_address[1]} (models loaded: {', '.join(loaded) or 'none'}); Ctrl-C stops", err=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
