"""Start-up cost: each command imports only what it needs (``python -X importtime``, issue #24).

Every case runs ``kpamctl ARGS`` in a fresh interpreter under ``-X importtime`` and reads the
modules it imported from the report, so a failure names who pulled a heavy package in.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.conftest import REPO

#: Packages no planning command needs: training, physics, the open3d fallbacks, a Ray cluster,
#: plotting.
HEAVY = ("torch", "open3d", "mujoco", "ray", "matplotlib", "onnx")
#: What ``validate``/``schema``/``--help`` need is far less: not even the planner's numerics.
PLANNER = ("onnxruntime", "scipy", "pinocchio", "coal", "toppra", "qpsolvers", "clarabel", "trimesh")

RUN = "import sys; from kpamctl.cli import main; sys.exit(main(sys.argv[1:]))"


def _imports(args: list[str]) -> tuple[list[tuple[int, str]], str]:
    """(indent, module) of every import of ``kpamctl ARGS``, in report order; and stderr."""
    out = subprocess.run([sys.executable, "-X", "importtime", "-c", RUN, *args], capture_output=True, text=True,
                         timeout=300, cwd=REPO)
    assert out.returncode == 0, out.stderr[-2000:]
    rows = []
    for line in out.stderr.splitlines():
        if line.startswith("import time:") and "|" in line and "cumulative" not in line:
            name = line.rsplit("|", 1)[1]
            rows.append(((len(name) - len(name.lstrip())) // 2, name.strip()))
    assert rows, "no -X importtime report"
    return rows, out.stderr


def _who_imported(rows: list[tuple[int, str]], package: str) -> list[str]:
    """The import chains (outermost first) that loaded ``package``'s top module."""
    chains = []
    for i, (depth, name) in enumerate(rows):
        if name == package:  # importtime prints children before their parent, deeper indented
            chain, d = [name], depth
            for later_depth, later in rows[i + 1:]:
                if later_depth < d:
                    chain.append(later)
                    d = later_depth
            chains.append(" <- ".join(chain))
    return chains


def _loaded(rows: list[tuple[int, str]], packages: tuple[str, ...]) -> dict[str, list[str]]:
    names = {n for _, n in rows}
    return {p: _who_imported(rows, p) for p in packages if p in names}


@pytest.mark.parametrize("args", [["--help"], ["validate", "specs/mug_in_box.yaml"], ["schema", "task"], ["plan", "--help"]])
def test_light_commands_import_neither_heavy_packages_nor_the_planner(args):
    rows, _ = _imports(args)
    assert not _loaded(rows, HEAVY + PLANNER)


def test_plan_rgbd_imports_only_what_it_needs(tmp_path):
    rows, err = _imports(["plan", "specs/mug_in_box.yaml", "--rgbd", "examples/mug_in_box.npz", "-o", str(tmp_path / "t.json")])
    assert (tmp_path / "t.json").is_file(), err[-2000:]
    assert not _loaded(rows, HEAVY)
    names = {n for _, n in rows}
    assert {"onnxruntime", "toppra", "pinocchio", "coal"} <= names  # it did perceive, plan and time


def test_the_report_parser_finds_an_import_chain():
    """The checks above would pass vacuously if the parser missed imports: here a known one is found."""
    rows, _ = _imports(["validate", "specs/mug_in_box.yaml"])
    chains = _who_imported(rows, "yaml")
    assert chains and all(c.startswith("yaml <- ") and "kpamctl" in c for c in chains)
