"""The plan as one self-contained HTML page: a plotly 3-D figure with plotly.js inlined (no CDN,
works offline), a play button and a slider over the knots, and a toggle between the smooth
geometry and the convex pieces collision checking uses.

Traces (static first, then the ones the knot slider moves):

- the scene objects (their primitives as drawn), and — behind the toggle — their convex collision
  pieces, one colour per piece;
- the observed points of the RGBD frame (when the plan came from one);
- the place terms' targets, the tool frame at the grasp (x red, y green, z blue), the minimum
  clearance (segment between Coal's witness points, at the knot the report names);
- per knot: the robot's collision pieces (arm, hand), the object — completed surface, or behind the
  toggle its pieces (what the robot is checked against) and its envelope (what the scene is checked
  against) — and its keypoints.

The moving traces are rigid parts (robot pieces, the object, its keypoints): the page carries each
part's vertices once and its pose per knot, and a short script builds plotly's animation frames
from them when the page opens, so a plan adds a few hundred kB to plotly.js's 4.8 MB.
"""

from __future__ import annotations

import base64
import colorsys
import html
import json
from pathlib import Path
from typing import NamedTuple

import numpy as np

from kpamctl.fileio import write_atomic
from kpamctl.viz.meshes import TriMesh
from kpamctl.viz.plan_scene import MovingMesh, PlanScene

PLAY_FRAME_MS = 250
"""Milliseconds per knot when playing."""
EYE = np.array([1.15, -1.25, 0.75])
"""Camera position of the whole-plan view (plotly camera coordinates, from the box centre)."""
CLOSE_UP = 0.5
"""The close-up camera sits this fraction of the whole view's eye vector from the object."""

COLORS = {
    "table": "#b8a98f",
    "scene": "#8c9bab",
    "arm": "#f0a040",
    "hand": "#505860",
    "object": "#2f6fd0",
    "observed": "#101010",
    "keypoint": "#e02020",
    "target": "#10a010",
    "clearance": "#d000d0",
}


class PageInfo(NamedTuple):
    """A written page: where, its size (bytes) and how many knots it animates."""

    path: Path
    bytes: int
    knots: int


def _f32(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float32)


def _index(a: np.ndarray, n_vertices: int) -> np.ndarray:
    """Triangle indices in the smallest integer type that holds them (sent as base64)."""
    return np.ascontiguousarray(a, dtype=np.uint16 if n_vertices < 65536 else np.int32)


def _piece_colors(mesh: TriMesh, seed: int) -> list[str]:
    """One colour per connected piece of a merged mesh (pieces are vertex-disjoint), per triangle."""
    t = mesh.triangles
    if not len(t):
        return []
    # vertex-disjoint pieces: a piece starts where a triangle uses no vertex below the running maximum
    first = t.min(axis=1)
    run_max = np.maximum.accumulate(np.r_[-1, t.max(axis=1)[:-1]])
    piece = np.cumsum(first > run_max) - 1
    rng = np.random.default_rng(seed)
    hues = rng.permutation(max(int(piece.max()) + 1, 1)) / max(int(piece.max()) + 1, 1)
    palette = ["#%02x%02x%02x" % tuple(int(255 * c) for c in colorsys.hsv_to_rgb(h, 0.55, 0.95)) for h in hues]
    return [palette[p] for p in piece]


def _mesh(go, name: str, mesh: TriMesh, color: str | None = None, opacity: float = 1.0, visible: bool | str = True,
          facecolor: list[str] | None = None, group: str | None = None, flat: bool = False):
    v = mesh.vertices
    kw = {"facecolor": facecolor} if facecolor else {"color": color}
    return go.Mesh3d(x=_f32(v[:, 0]), y=_f32(v[:, 1]), z=_f32(v[:, 2]),
                     i=_index(mesh.triangles[:, 0], len(v)), j=_index(mesh.triangles[:, 1], len(v)), k=_index(mesh.triangles[:, 2], len(v)),
                     name=name, opacity=opacity, visible=visible, flatshading=flat, showlegend=True, hoverinfo="name",
                     legendgroup=group, lighting={"ambient": 0.55, "diffuse": 0.7, "specular": 0.15, "roughness": 0.8}, **kw)


def _xyz(p: np.ndarray) -> dict:
    p = np.asarray(p, dtype=float).reshape(-1, 3)
    return {"x": _f32(p[:, 0]), "y": _f32(p[:, 1]), "z": _f32(p[:, 2])}


def _normalised(p: np.ndarray, lo: np.ndarray, hi: np.ndarray, aspect: np.ndarray) -> np.ndarray:
    """A world point in plotly's camera coordinates: the axis box is centred at 0 and spans
    ± aspect / 2 along each axis."""
    return (np.asarray(p, float) - (lo + hi) / 2) / (hi - lo) * aspect


def _knot_label(s: PlanScene, k: int) -> str:
    return f"{k} · {s.times[k]:.2f} s · {s.phases[k]}"


def build_figure(s: PlanScene, title: str | None = None):
    """The plotly figure of a :class:`PlanScene` at knot 0 (see the module docstring for its
    traces) and its moving traces as (trace index, rigid parts) — the page's script makes a frame
    per knot from them (:func:`motion_script`)."""
    import plotly.graph_objects as go

    traces: list = []
    smooth: list[int] = []  # trace indices the toggle shows in its "smooth" / "pieces" states
    pieces: list[int] = []

    def add(trace, role: str = "") -> int:
        traces.append(trace)
        idx = len(traces) - 1
        (smooth if role == "smooth" else pieces if role == "pieces" else []).append(idx)
        return idx

    for name, kind, mesh in s.scene_solids:  # plain boxes (tables) solid, the rest see-through (the object goes in)
        solid = kind == "box"
        add(_mesh(go, name, mesh, COLORS["table"] if solid else COLORS["scene"], 1.0 if solid else 0.45, group="scene"), "smooth")
    add(_mesh(go, "scene: collision pieces", s.scene_pieces, opacity=0.5, visible=False,
              facecolor=_piece_colors(s.scene_pieces, 1), flat=True), "pieces")
    if s.observed_points is not None and len(s.observed_points):
        add(go.Scatter3d(mode="markers", name=f"observed points ({len(s.observed_points)})", hoverinfo="name",
                         marker={"size": 1.5, "color": COLORS["observed"], "opacity": 0.6}, **_xyz(s.observed_points)))
    if s.targets:
        pts = np.array([t.point for t in s.targets])
        add(go.Scatter3d(mode="markers", name="targets", marker={"size": 5, "color": COLORS["target"], "symbol": "diamond"},
                         text=[f"target of {t.keypoint}: {t.label}" for t in s.targets], hoverinfo="text", **_xyz(pts)))
    if s.T_world_grasp is not None:
        T = s.T_world_grasp
        for axis, color in zip(range(3), ("#e03030", "#30b030", "#3050e0")):
            seg = np.array([T[:3, 3], T[:3, 3] + 0.06 * T[:3, axis]])
            add(go.Scatter3d(mode="lines", name=f"grasp frame (knot {s.grasp_knot})", legendgroup="grasp", showlegend=axis == 0,
                             line={"color": color, "width": 6}, hoverinfo="name", **_xyz(seg)))
    if (c := s.clearance) is not None:
        text = f"min clearance {1000 * c.distance:.1f} mm at knot {c.knot}: {c.a} vs {c.b}"
        add(go.Scatter3d(mode="lines+markers", name=f"min clearance {1000 * c.distance:.1f} mm (knot {c.knot})",
                         line={"color": COLORS["clearance"], "width": 5}, marker={"size": 4, "color": COLORS["clearance"]},
                         text=[text, text], hoverinfo="text", **_xyz(np.array([c.point_a, c.point_b]))))

    moving: list[tuple[int, MovingMesh]] = []
    moving.append((add(_mesh(go, "robot", s.arm.at(0), COLORS["arm"], group="robot")), s.arm))
    moving.append((add(_mesh(go, "gripper", s.hand.at(0), COLORS["hand"], group="robot")), s.hand))
    if len(s.object_surface.triangles):
        moving.append((add(_mesh(go, "object: completed surface", s.object_surface.at(0), COLORS["object"], group="object"), "smooth"),
                       s.object_surface))
    if len(s.object_pieces.triangles):
        moving.append((add(_mesh(go, "object: pieces vs robot", s.object_pieces.at(0), opacity=0.6, visible=False, flat=True,
                                 facecolor=_piece_colors(s.object_pieces.at(0), 2)), "pieces"), s.object_pieces))
        moving.append((add(_mesh(go, "object: envelope vs scene", s.object_envelope.at(0), opacity=0.3, visible=False, flat=True,
                                 facecolor=_piece_colors(s.object_envelope.at(0), 3)), "pieces"), s.object_envelope))
    names = list(s.keypoints_local)
    if names:
        kp = MovingMesh(np.array([s.keypoints_local[n] for n in names]).reshape(-1, 3), np.zeros(len(names), dtype=np.int64),
                        s.object_poses[:, None], np.zeros((0, 3), dtype=np.int64))
        moving.append((add(go.Scatter3d(mode="markers+text", name="keypoints", text=names, textposition="top center",
                                        textfont={"size": 10, "color": COLORS["keypoint"]}, hoverinfo="text",
                                        marker={"size": 4, "color": COLORS["keypoint"]}, **_xyz(kp.at(0).vertices))), kp))

    lo, hi = s.work_bounds()
    span = hi - lo
    aspect = span / span.max()
    step_args = {"mode": "immediate", "frame": {"duration": 0, "redraw": True}, "transition": {"duration": 0}}
    sliders = [{
        "active": 0, "x": 0.12, "len": 0.86, "y": 0.02, "pad": {"t": 10},
        "currentvalue": {"prefix": "knot ", "xanchor": "right", "font": {"size": 13}},
        "steps": [{"label": _knot_label(s, k), "method": "animate", "args": [[str(k)], step_args]} for k in range(s.n_knots)],
    }]
    whole = {"eye": dict(zip("xyz", EYE.tolist())), "center": {"x": 0.0, "y": 0.0, "z": 0.0}}
    focus = _normalised(s.focus(), lo, hi, aspect)
    close = {"eye": dict(zip("xyz", (focus + CLOSE_UP * EYE).tolist())), "center": dict(zip("xyz", focus.tolist()))}
    toggled = smooth + pieces  # the toggle restyles only these; legend clicks on the others stay

    def show(on: list[int]) -> list[bool]:
        return [i in on for i in toggled]

    updatemenus = [
        {"type": "buttons", "direction": "left", "x": 0.0, "y": 0.02, "xanchor": "left", "yanchor": "top", "pad": {"t": 10, "r": 10},
         "buttons": [
             {"label": "▶ play", "method": "animate",
              "args": [None, {"frame": {"duration": PLAY_FRAME_MS, "redraw": True}, "fromcurrent": True, "transition": {"duration": 0}}]},
             {"label": "❚❚", "method": "animate", "args": [[None], {"mode": "immediate", "frame": {"duration": 0, "redraw": True}}]},
         ]},
        {"type": "buttons", "direction": "left", "x": 0.0, "y": 1.0, "xanchor": "left", "yanchor": "top",
         "buttons": [
             {"label": "smooth geometry", "method": "restyle", "args": [{"visible": show(smooth)}, toggled]},
             {"label": "collision pieces", "method": "restyle", "args": [{"visible": show(pieces)}, toggled]},
             {"label": "both", "method": "restyle", "args": [{"visible": show(toggled)}, toggled]},
         ]},
        {"type": "buttons", "direction": "left", "x": 0.32, "y": 1.0, "xanchor": "left", "yanchor": "top",
         "buttons": [
             {"label": "whole plan", "method": "relayout", "args": [{"scene.camera": whole}]},
             {"label": "close-up", "method": "relayout", "args": [{"scene.camera": close}]},
         ]},
    ]
    c = s.clearance
    subtitle = f"{s.n_knots} knots, {s.times[-1]:.1f} s" + (f", status {s.status}" if s.status else "")
    if c is not None:
        subtitle += f" · min clearance {1000 * c.distance:.1f} mm at knot {c.knot} ({c.a} vs {c.b})"
    layout = go.Layout(
        title={"text": f"{html.escape(title or s.task)}<br><sup>{html.escape(subtitle)}</sup>", "x": 0.5},
        scene={"aspectmode": "manual", "aspectratio": dict(zip("xyz", aspect.tolist())),
               "xaxis": {"title": "x (m)", "range": [lo[0], hi[0]]}, "yaxis": {"title": "y (m)", "range": [lo[1], hi[1]]},
               "zaxis": {"title": "z (m)", "range": [lo[2], hi[2]]}, "camera": whole},
        sliders=sliders, updatemenus=updatemenus, margin={"l": 0, "r": 0, "t": 60, "b": 0},
        legend={"x": 1.0, "xanchor": "right", "y": 0.95}, uirevision="plan",
    )
    return go.Figure(data=traces, layout=layout), moving


def motion(s: PlanScene, moving: list[tuple[int, MovingMesh]]) -> dict:
    """What the page's script needs to pose the moving traces at every knot: per trace its index,
    its local vertices (float32, base64), how many belong to each rigid part, and each part's pose
    per knot (3×4 row-major, rounded to 1e-6)."""
    out = []
    for index, m in moving:
        counts = np.bincount(m.part, minlength=m.poses.shape[1]) if len(m.part) else np.zeros(m.poses.shape[1], dtype=int)
        if np.any(np.diff(m.part) < 0):
            raise ValueError("a moving mesh must list its parts' vertices contiguously")
        out.append({
            "trace": index,
            "local": base64.b64encode(_f32(m.local).tobytes()).decode("ascii"),
            "counts": counts.tolist(),
            "poses": np.round(m.poses[:, :, :3, :].reshape(len(m.poses), -1, 12), 6).tolist(),
        })
    return {"knots": s.n_knots, "traces": out}


MOTION_JS = """
const gd = document.getElementById('{plot_id}');
const M = __MOTION__;
const f32 = b64 => { const s = atob(b64), u = new Uint8Array(s.length);
  for (let i = 0; i < s.length; i++) u[i] = s.charCodeAt(i); return new Float32Array(u.buffer); };
const prepared = M.traces.map(m => {
  const local = f32(m.local), part = new Int32Array(local.length / 3);
  let v = 0; m.counts.forEach((n, p) => { part.fill(p, v, v + n); v += n; });
  return {trace: m.trace, local, part, poses: m.poses};
});
const frames = [];
for (let k = 0; k < M.knots; k++) {
  const data = prepared.map(m => {
    const n = m.part.length, x = new Float32Array(n), y = new Float32Array(n), z = new Float32Array(n), P = m.poses[k];
    for (let v = 0; v < n; v++) {
      const p = P[m.part[v]], a = m.local[3 * v], b = m.local[3 * v + 1], c = m.local[3 * v + 2];
      x[v] = p[0] * a + p[1] * b + p[2] * c + p[3];
      y[v] = p[4] * a + p[5] * b + p[6] * c + p[7];
      z[v] = p[8] * a + p[9] * b + p[10] * c + p[11];
    }
    return {x, y, z};
  });
  frames.push({name: String(k), data, traces: prepared.map(m => m.trace)});
}
return Plotly.addFrames(gd, frames);
"""


def page_html(s: PlanScene, title: str | None = None) -> str:
    """The whole page (plotly.js inlined, nothing fetched)."""
    fig, moving = build_figure(s, title)
    data = json.dumps(motion(s, moving), separators=(",", ":")).replace("</", "<\\/")
    return fig.to_html(include_plotlyjs=True, full_html=True, auto_play=False, div_id="plan",
                       config={"displaylogo": False, "responsive": True}, post_script=MOTION_JS.replace("__MOTION__", data))


def write_page_for(s: PlanScene, path: str | Path, title: str | None = None) -> PageInfo:
    """Write the page of ``s`` to ``path`` atomically."""
    text = page_html(s, title)
    data = text.encode("utf-8")
    write_atomic(path, data)
    return PageInfo(Path(path), len(data), s.n_knots)
