"""A static picture of one knot of a plan (the final one by default): scene, robot, object,
keypoints and targets, drawn with matplotlib's 3-D axes on the Agg backend (no display, no browser).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from kpamctl.fileio import write_atomic
from kpamctl.viz.meshes import TriMesh, decimated
from kpamctl.viz.page import COLORS
from kpamctl.viz.plan_scene import PlanScene

FIGURE_INCHES = (8.0, 6.0)
DPI = 110
PNG_MAX_TRIANGLES = 3000
"""matplotlib sorts and shades every polygon: the object's surface is decimated to this for the PNG."""


def _add_mesh(ax, mesh: TriMesh, color: str, alpha: float, edge: str | None = None) -> None:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    if mesh.empty:
        return
    polys = mesh.vertices[mesh.triangles]
    edges = {"edgecolors": edge, "linewidths": 0.2} if edge else {"linewidths": 0.0}
    coll = Poly3DCollection(polys, facecolors=color, alpha=alpha, shade=True, **edges)
    ax.add_collection3d(coll)


def png_bytes(s: PlanScene, knot: int | None = None, title: str | None = None) -> bytes:
    """The PNG picture of ``s`` at ``knot`` (default: the last), as bytes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    k = s.n_knots - 1 if knot is None else int(knot)
    if not 0 <= k < s.n_knots:
        raise ValueError(f"knot {knot} is outside 0..{s.n_knots - 1}")
    fig = Figure(figsize=FIGURE_INCHES, dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d", computed_zorder=False)
    for _, kind, mesh in s.scene_solids:
        _add_mesh(ax, mesh, COLORS["table"] if kind == "box" else COLORS["scene"], 0.9 if kind == "box" else 0.35)
    _add_mesh(ax, decimated(s.object_surface.at(k), PNG_MAX_TRIANGLES), COLORS["object"], 0.9)
    _add_mesh(ax, s.arm.at(k), COLORS["arm"], 0.85)
    _add_mesh(ax, s.hand.at(k), COLORS["hand"], 0.9)
    if s.keypoints:
        pts = np.array([p[k] for p in s.keypoints.values()])
        ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], color=COLORS["keypoint"], s=18, depthshade=False, label="keypoints")
        for name, p in zip(s.keypoints, pts):
            ax.text(p[0], p[1], p[2] + 0.01, name, fontsize=7, color=COLORS["keypoint"])
    if s.targets:
        tp = np.array([t.point for t in s.targets])
        ax.scatter(tp[:, 0], tp[:, 1], tp[:, 2], color=COLORS["target"], marker="D", s=22, depthshade=False, label="targets")
    lo, hi = s.bounds()
    lo, hi = lo - 0.03, hi + 0.03
    lo[2] = min(lo[2], 0.0)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(hi - lo))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.view_init(elev=28, azim=-50)
    if s.keypoints or s.targets:
        ax.legend(loc="upper left", fontsize=8)
    line2 = f"knot {k} of {s.n_knots - 1} ({s.phases[k]}, {s.times[k]:.2f} s)" + (f", plan {s.status}" if s.status else "")
    if s.clearance is not None:
        line2 += f", min clearance {1000 * s.clearance.distance:.1f} mm at knot {s.clearance.knot}"
    ax.set_title(f"{title or s.task}\n{line2}", fontsize=10)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def write_png_for(s: PlanScene, path: str | Path, knot: int | None = None, title: str | None = None) -> Path:
    """Write the picture of ``s`` at ``knot`` (default: the last) to ``path`` atomically."""
    write_atomic(path, png_bytes(s, knot, title))
    return Path(path)
