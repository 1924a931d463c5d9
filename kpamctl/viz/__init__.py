"""Look at a plan: a self-contained HTML viewer (``write_page``) and a static PNG (``write_png``).

Both are drawn from the trajectory alone (its embedded spec and object, see
``kpamctl.plan.embed``); see ``docs/viewer.md``. plotly and matplotlib are imported only when a
picture is made.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from kpamctl.errors import InputError
from kpamctl.fileio import all_or_nothing, check_file_output, check_outputs

if TYPE_CHECKING:
    from kpamctl.plan.trajectory import Trajectory
    from kpamctl.viz.page import PageInfo

__all__ = ["write_page", "write_png", "write_pictures", "view_file", "check_output"]


def check_output(path: str | Path | None, option: str = "output") -> None:
    """InputError (exit 3) naming ``option`` when ``path`` cannot be written as a file (see
    :func:`kpamctl.fileio.check_file_output`). ``None`` is fine (nothing asked)."""
    if path is not None:
        check_file_output(option, Path(path))


def write_page(traj: "Trajectory", path: str | Path, *, title: str | None = None, source: str | Path = "") -> "PageInfo":
    """Write the HTML viewer of ``traj`` to ``path`` (atomically) and return its ``PageInfo``
    (path, bytes, knots). ``title`` defaults to the task's name; ``source`` is the trajectory's file,
    for error messages and for a spec given by a relative path. Works for any trajectory with an
    embedded spec (or a spec path), feasible or not."""
    from kpamctl.viz.page import write_page_for
    from kpamctl.viz.plan_scene import plan_scene

    check_output(path, "page")
    return write_page_for(plan_scene(traj, source), path, title)


def write_png(traj: "Trajectory", path: str | Path, *, knot: int | None = None, title: str | None = None,
              source: str | Path = "") -> Path:
    """Write a PNG picture of ``traj`` at ``knot`` (default: the final configuration) to ``path``."""
    from kpamctl.viz.plan_scene import plan_scene
    from kpamctl.viz.png import write_png_for

    check_output(path, "png")
    return write_png_for(plan_scene(traj, source), path, knot, title)


def write_pictures(traj: "Trajectory", page: str | Path | None = None, png: str | Path | None = None,
                   source: str | Path = "") -> list[Path]:
    """Write the page and/or the PNG of ``traj`` (posing the plan once); the paths written."""
    from kpamctl.viz.page import write_page_for
    from kpamctl.viz.plan_scene import plan_scene
    from kpamctl.viz.png import write_png_for

    check_output(page, "page")
    check_output(png, "png")
    if page is None and png is None:
        return []
    scene = plan_scene(traj, source)
    out = []
    with all_or_nothing():  # the page and the picture, or neither
        if page is not None:
            out.append(write_page_for(scene, page).path)
        if png is not None:
            out.append(write_png_for(scene, png))
    return out


def view_file(trajectory: str | Path, page: str | Path, png: str | Path | None = None) -> list[Path]:
    """``kpamctl view``: read a trajectory file (SpecError, exit 3, on a bad one) and write its
    page (and PNG)."""
    from kpamctl.plan.trajectory import load_trajectory

    check_outputs({"-o/--output": page, "--png": png}, inputs=[trajectory])
    if not Path(trajectory).is_file():
        raise InputError(f"{trajectory}: trajectory file not found")
    return write_pictures(load_trajectory(trajectory), page, png, source=trajectory)
