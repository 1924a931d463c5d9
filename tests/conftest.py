"""Shared test helpers: run the CLI in-process and capture what a user would see."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from kpamctl.cli import main

REPO = Path(__file__).resolve().parent.parent


@dataclass
class CliResult:
    code: int
    out: str
    err: str


@pytest.fixture
def run_cli(capsys):
    """Run ``kpamctl ARGS`` in-process; returns exit code, stdout and stderr."""

    def _run(*args: str) -> CliResult:
        capsys.readouterr()
        code = main([str(a) for a in args])
        captured = capsys.readouterr()
        return CliResult(code, captured.out, captured.err)

    return _run


@pytest.fixture(scope="module")
def mug_frame(tmp_path_factory):
    """A synthetic mug_in_box frame (seed 7), loaded and validated (for the camera-format tests)."""
    from kpamctl.perception.frame import load_frame
    from kpamctl.synth import synth_frame

    d = tmp_path_factory.mktemp("frame")
    synth_frame(str(REPO / "specs" / "mug_in_box.yaml"), 7, d / "frame.npz")
    return load_frame(d / "frame.npz")
