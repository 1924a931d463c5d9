"""The ``kpamctl`` command line: parse, call one library function, print, exit with a documented code.

Exit codes: 0 ok, 1 internal error, 2 usage error, 3 invalid spec or input file, 4 no feasible plan.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer
from typer import echo as _echo

from kpamctl import __version__
from kpamctl.commands.common import OutputFormat, SchemaName  # noqa: F401  (the commands' enums)
from kpamctl.errors import ExitCode, KpamError, SpecError

app = typer.Typer(
    name="kpamctl",
    help="Plan robot trajectories that move a never-seen object of a known category to a target "
    "stated by keypoints, from one RGBD frame (kPAM-SC). Exit codes: 0 ok, 1 internal error, "
    "2 usage error, 3 invalid spec or input file, 4 no feasible plan, 5 a replay that does not reproduce.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)

def _version(value: bool) -> None:
    if value:
        typer.echo(f"kpamctl {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: Annotated[
        Optional[bool], typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit.")
    ] = None,
) -> None:
    """kpamctl: declarative category-level pick-and-place planning."""


@app.command()
def validate(
    specs: Annotated[list[Path], typer.Argument(help="Task spec files (YAML).", show_default=False)],
    format: Annotated[OutputFormat, typer.Option("--format", help="text: FILE:LINE:COL messages; json: for machines.")] = OutputFormat.text,
) -> None:
    """Check task specs: schema first, then semantics. Prints every problem of every file; exit 3 if any."""
    from kpamctl.spec.validate import validate_spec_file

    results = [validate_spec_file(p) for p in specs]
    if format is OutputFormat.json:
        payload = {"files": [{"file": r.file, "valid": r.ok, "errors": [d.to_dict() for d in r.diagnostics]} for r in results]}
        typer.echo(json.dumps(payload, indent=2))
    else:
        for r in results:
            if r.ok:
                typer.echo(f"{r.file}: ok")
            for d in r.diagnostics:
                typer.echo(d.format(), err=True)
        bad = sum(not r.ok for r in results)
        if bad:
            typer.echo(f"{bad} of {len(results)} file(s) invalid", err=True)
    if any(not r.ok for r in results):
        raise typer.Exit(ExitCode.INVALID_INPUT)


@app.command()
def schema(name: Annotated[SchemaName, typer.Argument(help="Which schema to print.")]) -> None:
    """Print a JSON Schema (draft 2020-12): task, solver, trajectory or object."""
    from kpamctl.spec.schema import schema_document

    typer.echo(json.dumps(schema_document(name.value), indent=2, ensure_ascii=False))


@app.command("import-kpam")
def import_kpam_cmd(
    source: Annotated[Path, typer.Argument(help="kPAM optimisation config (YAML).", show_default=False)],
    output: Annotated[Path, typer.Option("-o", "--output", help="Where to write the kpamctl spec.", show_default=False)],
) -> None:
    """Convert a kPAM optimisation config into a kpamctl task spec (assumptions noted at its top)."""
    from kpamctl.fileio import check_outputs
    from kpamctl.kpam_import import import_kpam

    check_outputs({"-o/--output": output}, inputs=[source])
    result = import_kpam(source, output)
    typer.echo(f"wrote {output} ({len(result.assumptions)} assumptions noted at its top; review them)")


from kpamctl.commands import data, planning  # noqa: E402  (after the app, whose commands they are)

app.command()(data.synth)
app.command("synth-dataset")(data.synth_dataset_cmd)
app.command()(data.train)
app.command("export-onnx")(data.export_onnx)
app.command()(data.perceive)
app.command("eval-perception")(data.eval_perception_cmd)
app.command()(planning.plan)
app.command()(planning.check)
app.command()(planning.view)
app.command("eval")(data.eval_cmd)
app.command()(planning.replay)
app.command()(planning.simulate)
app.command()(planning.export)
app.command()(planning.serve)
app.add_typer(data.frame_app, name="frame")


def _report(exc: KpamError) -> None:
    if isinstance(exc, SpecError):
        for d in exc.diagnostics:
            _echo(d.format(), err=True)
    else:
        _echo(f"kpamctl: error: {exc}", err=True)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code (usage errors: 2, via typer)."""
    from kpamctl.category import PLUGIN_ERRORS

    for line in PLUGIN_ERRORS:  # a broken category package is named, not silently missing
        _echo(f"kpamctl: warning: {line}", err=True)
    try:
        app(args=argv, prog_name="kpamctl")  # standalone mode: always ends in SystemExit
        code: int | str | None = ExitCode.OK
    except SystemExit as exc:
        code = exc.code
    except KpamError as exc:
        _report(exc)
        code = exc.exit_code
    except Exception as exc:  # noqa: BLE001 - the last line of defence: no traceback for users
        if os.environ.get("KPAMCTL_DEBUG"):
            raise
        _echo(f"kpamctl: internal error: {type(exc).__name__}: {exc} (set KPAMCTL_DEBUG=1 for a traceback)", err=True)
        code = ExitCode.INTERNAL
    if isinstance(code, str):  # sys.exit("message")
        _echo(code, err=True)
        return int(ExitCode.INTERNAL)
    return int(code or 0)


def run() -> None:
    """Console-script wrapper: exit with :func:`main`'s code."""
    sys.exit(main())
