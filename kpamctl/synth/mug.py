"""Procedural mugs: a body of revolution with a handle swept along a curve. World "classic": a linearly
tapered body, C, D or ear handles; "wide" adds families, handles, thick walls, facets, scan-like surfaces.

Object frame: metres, z up, the base on z = 0, body axis on z, handle towards +x (in the x–z plane). The
body profile is revolved over :data:`COLUMNS` angles; the handle tube starts and ends in rectangular holes
cut into the outer wall's grid and shares their vertices: one closed, oriented genus-1 surface.

Keypoints (object frame):
- ``bottom_center`` = (0, 0, 0): centre of the outer base, on the axis, on the plane the mug
  stands on (also when the base has a recessed foot ring);
- ``top_center`` = (0, 0, H): centre of the rim opening at the rim's top height H;
- ``handle_center``: centroid of the handle's hole in the handle's mid-plane y = 0 — the region
  bounded by the inner edge of the handle tube and the body wall.

Why one module: the builder of the stitched mesh shares the handle's centreline and holes with the
parameters; the samplers and wall profiles are mug_families and mug_shapes.
"""

from __future__ import annotations

import colorsys
from dataclasses import asdict, dataclass, replace
from typing import Any, NamedTuple

import numpy as np

from kpamctl.synth.instance import Instance, rgb_triple
from kpamctl.synth.mesh_utils import Mesh, grid_surface, orient_like, resample_polyline, revolve, smoothstep, tube_faces
from kpamctl.synth import mug_families as mf
from kpamctl.synth import mug_shapes as ms
from kpamctl.synth.mug_shapes import HOLE_ROWS, MugShape, WallProfile

#: Angular resolution of the body (columns around the axis).
COLUMNS = 96
#: Arc-length spacing of the handle tube's rings, metres.
TUBE_STEP = 0.0025
HANDLE_SHAPES = ("C", "D", "ear")
_WORLDS = ("classic", "wide")
#: Farthest a wide-world vertex may be from the z axis in x–y (the perception grid), metres.
MAX_EXTENT = 0.084
#: Rise of the envelope's cap at the axis above the rim top, metres.
CAP_DOME = 2e-4
_SALT = 0x6D7567  # "mug": mugs and shoes with the same seed are unrelated


@dataclass(frozen=True)
class MugParams:
    """Parameters of one mug (metres, radians; fractions are of the height). The ranges noted are
    the classic world's; the wide world's are in docs/synthetic-world.md."""

    radius: float  # outer radius at the rim (without lip), 0.030–0.055
    taper: float  # base radius = radius · (1 − taper); −0.08–0.20 (positive: wider at the top)
    height: float  # 0.07–0.13
    wall: float  # wall thickness, 0.003–0.006
    bottom: float  # thickness of the base (inner floor height), 0.004–0.010
    fillet: float  # outer base fillet radius, 0.002–0.008
    foot: bool  # recessed base with a foot ring
    foot_recess: float  # depth of the recess, 0.0015–0.003 (0 without foot)
    foot_width: float  # width of the foot ring, 0.005–0.010
    lip: float  # outward bead at the rim, 0.001–0.0025 (0 without lip)
    lip_height: float  # height of the bead, 0.004–0.008
    handle_shape: str  # "C" (half ellipse), "D" (super-ellipse), "ear" (bulging at the top)
    handle_top: float  # height of the upper attachment's centre, metres
    handle_bottom: float  # height of the lower attachment's centre, metres
    handle_reach: float  # how far the handle's centreline leaves the wall, 0.018–0.035
    handle_thickness: float  # tube extent in the loop's plane, 0.005–0.010
    handle_width: float  # tube extent across the loop's plane (along y), 0.008–0.016
    handle_exponent: float  # D shape: super-ellipse exponent 0.45–0.7 (1 for other shapes)
    handle_skew: float  # ear shape: extra reach at the top, 0.25–0.5 (0 otherwise)
    handle_lift: float  # ear shape: rise above the upper attachment, 0.1–0.3 of the span
    color: tuple[float, float, float]
    shape: MugShape | None = None  # the wide world's additions (None: classic)


class _Limits(NamedTuple):
    """Handle validity thresholds (metres, area m²): attachment centre to the fillet / rim zone
    beyond half the thickness, least attachment distance beyond the thickness, tube top below the
    rim top, tube to wall, hole area, hole centroid to the hole's edge."""
    margin: float
    span: float
    rim_clear: float
    clearance: float
    hole_area: float
    hole_inset: float


_CLASSIC = _Limits(0.004, 0.02, 0.003, 0.003, 2e-4, 0.004)
_WIDE = _Limits(0.0015, 0.008, 0.002, 0.0025, 5e-5, 0.0022)


def sample_mug_params(seed: int, world: str = "wide") -> MugParams:
    """Draw the mug parameters of ``seed`` in ``world`` ("classic" or "wide"), deterministically."""
    if world not in _WORLDS:
        raise ValueError(f"unknown mug world {world!r}; known: {', '.join(_WORLDS)}")
    classic = _sample_classic(seed)
    return classic if world == "classic" else _sample_wide(seed, classic)


def _sample_classic(seed: int) -> MugParams:
    """The classic world's parameters of ``seed``, retrying the handle until it is valid."""
    rng = np.random.default_rng([int(seed), _SALT])
    radius = rng.uniform(0.030, 0.055)
    taper = rng.uniform(-0.08, 0.20)
    height = rng.uniform(0.07, 0.13)
    wall = rng.uniform(0.003, 0.006)
    foot = bool(rng.random() < 0.4)
    recess = rng.uniform(0.0015, 0.003) if foot else 0.0
    bottom = max(rng.uniform(0.004, 0.010), recess + 0.003)
    fillet = rng.uniform(0.002, 0.008)
    foot_width = rng.uniform(0.005, 0.010)
    has_lip = bool(rng.random() < 0.35)
    lip = rng.uniform(0.001, 0.0025) if has_lip else 0.0
    lip_height = rng.uniform(0.004, 0.008)
    hue, sat, val = rng.random(), rng.uniform(0.15, 0.9), rng.uniform(0.35, 0.95)
    color = rgb_triple(colorsys.hsv_to_rgb(hue, sat, val))
    body: dict[str, Any] = dict(
        radius=radius, taper=taper, height=height, wall=wall, bottom=bottom, fillet=fillet,
        foot=foot, foot_recess=recess, foot_width=foot_width, lip=lip, lip_height=lip_height,
    )
    for _ in range(200):
        shape = HANDLE_SHAPES[int(rng.integers(len(HANDLE_SHAPES)))]
        thickness = rng.uniform(0.005, 0.010)
        lo = fillet + thickness / 2 + 0.004
        hi = height - 0.5 * (wall + lip) - lip_height - thickness / 2 - 0.004
        top = lo + rng.uniform(0.6, 1.0) * (hi - lo)
        bot = lo + rng.uniform(0.0, 0.4) * (hi - lo)
        params = MugParams(
            **body,
            handle_shape=shape,
            handle_top=float(top),
            handle_bottom=float(bot),
            handle_reach=rng.uniform(0.018, 0.035),
            handle_thickness=thickness,
            handle_width=rng.uniform(0.008, 0.016),
            handle_exponent=rng.uniform(0.45, 0.7) if shape == "D" else 1.0,
            handle_skew=rng.uniform(0.25, 0.5) if shape == "ear" else 0.0,
            handle_lift=rng.uniform(0.1, 0.3) if shape == "ear" else 0.0,
            color=color,
        )
        if _handle_problem(params) is None:
            return params
    raise RuntimeError(f"mug seed {seed}: no valid handle in 200 draws")  # never seen in practice


def _wide_bounds(body: dict, flare_height: float):
    """``bounds(t)``: the lowest and highest wide-world attachment centre (metres) of a tube of
    thickness t (metres) on ``body`` (MugParams' body fields): above the fillet and flare, below
    the rim and its lip."""
    z_rim = body["height"] - 0.5 * (body["wall"] + body["lip"])
    top = z_rim - (body["lip_height"] if body["lip"] > 0 else 0.0)
    return lambda t: (body["fillet"] + flare_height + t / 2 + _WIDE.margin, top - t / 2 - _WIDE.margin)


def _sample_wide(seed: int, classic: MugParams) -> MugParams:
    """The wide world's parameters of ``seed``: a family and modifiers from their own stream;
    the classic family keeps ``classic``'s parameters."""
    rng = np.random.default_rng([int(seed), _SALT, 2])
    family = mf.draw_family(rng)
    if family == "classic" and _handle_problem(replace(classic, shape=MugShape(family="classic"))):
        family = mf.draw_family(rng, classic=False)  # the classic design does not fit the perception grid
    for _ in range(400):
        if family == "classic":
            p = replace(classic, shape=MugShape(family="classic"))
        else:
            body, shape = mf.draw_body(rng, family)
            handle, extra = mf.draw_handle(rng, _wide_bounds(body, shape["flare_height"]), _WIDE.span)
            p = MugParams(**body, **handle, color=classic.color, shape=MugShape(**shape, **extra))
            if _body_problem(p) is not None or _handle_problem(p) is not None:
                continue
        b = WallProfile(p)
        r_min = float(b.r_out(np.linspace(0, p.height, 64)).min())
        surface = mf.draw_surface(rng, *b.skin_range(), r_min, p.wall, _band(p, b))
        p = replace(p, shape=replace(ms.wide(p.shape), **surface))
        if _handle_problem(p) is None:
            return p
    raise RuntimeError(f"mug seed {seed}: no valid wide mug in 400 draws")  # never seen in practice


def template_mug() -> Instance:
    """The mug template: mid-range parameters, a C handle, no foot or lip."""
    height, fillet, thickness, wall, lip_height = 0.10, 0.005, 0.0075, 0.0045, 0.006
    lo = fillet + thickness / 2 + 0.004
    hi = height - 0.5 * wall - lip_height - thickness / 2 - 0.004
    p = MugParams(radius=0.0425, taper=0.06, height=height, wall=wall, bottom=0.007, fillet=fillet, foot=False,
                  foot_recess=0.0, foot_width=0.0075, lip=0.0, lip_height=lip_height, handle_shape="C",
                  handle_top=lo + 0.8 * (hi - lo), handle_bottom=lo + 0.2 * (hi - lo), handle_reach=0.0265,
                  handle_thickness=thickness, handle_width=0.012, handle_exponent=1.0, handle_skew=0.0,
                  handle_lift=0.0, color=(0.6, 0.6, 0.6))
    return build_mug(p)


def make_mug(seed: int, world: str = "wide") -> Instance:
    """The mug of ``seed`` in ``world``: parameters from :func:`sample_mug_params`, built by
    :func:`build_mug`."""
    return build_mug(sample_mug_params(seed, world), seed)


def _centreline(p: MugParams, body: WallProfile) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Handle centreline in the x–z plane (K×2, metres, evenly spaced by arc length) and the
    wall's outward normals (2,) at the upper and the lower attachment."""
    e_top = np.array([float(body.r_out(p.handle_top)), p.handle_top])
    e_bot = np.array([float(body.r_out(p.handle_bottom)), p.handle_bottom])
    n_top, n_bot = body.normal(p.handle_top), body.normal(p.handle_bottom)
    if p.handle_shape in ("square", "angular", "ring"):
        dense = _piecewise_line(p, e_top, e_bot, n_top, n_bot)
    else:
        phi = np.linspace(0.0, np.pi, 1201)
        s, c = np.sin(phi), np.cos(phi)
        if p.handle_shape == "D":
            e = p.handle_exponent
            g = np.abs(s) ** e
            tz = 0.5 * (1.0 - np.sign(c) * np.abs(c) ** e)
        elif p.handle_shape == "ear":
            g = s * (1.0 + p.handle_skew * c)
            tz = 0.5 * (1.0 - c) - p.handle_lift * s * s * np.maximum(c, 0.0)
        else:
            g = s
            tz = 0.5 * (1.0 - c)
        n_wall = n_top
        if not np.array_equal(n_top, n_bot):  # a curved wall: the direction turns with the wall
            n_wall = (1 - tz)[:, None] * n_top + tz[:, None] * n_bot
            n_wall = n_wall / np.linalg.norm(n_wall, axis=1, keepdims=True)
        dense = e_top + tz[:, None] * (e_bot - e_top) + p.handle_reach * g[:, None] * n_wall
    length = float(np.linalg.norm(np.diff(dense, axis=0), axis=1).sum())
    count = max(24, int(np.ceil(length / TUBE_STEP)) + 1)
    return resample_polyline(dense, count), n_top, n_bot


def _piecewise_line(p: MugParams, e_top: np.ndarray, e_bot: np.ndarray, n_top: np.ndarray,
                    n_bot: np.ndarray) -> np.ndarray:
    """Dense centreline (x–z, metres) of a square, angular or ring handle: straight pieces and
    arcs, the corners rounded by ``handle_corner``."""
    sh = ms.wide(p.shape)
    if p.handle_shape == "ring":
        pts = ms.ring_points(e_top, e_bot, n_top, n_bot, sh.handle_neck, sh.handle_ring)
        radii = np.zeros(len(pts))
        radii[[1, -2]] = sh.handle_corner
    else:
        pts = ms.square_points(e_top, e_bot, n_top, n_bot, p.handle_reach, sh.handle_slant, max(3, sh.handle_segments))
        radii = np.full(len(pts), sh.handle_corner)
    return ms.rounded_polyline(pts, radii)


def _frames(line: np.ndarray, n_top: np.ndarray, n_bot: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit tangents T and in-plane normals W = T × y (both K×2 in x–z) and arc lengths (K,)."""
    d = np.gradient(line, axis=0)
    d[0], d[-1] = n_top, -n_bot
    t = d / np.linalg.norm(d, axis=1, keepdims=True)
    w = np.stack([-t[:, 1], t[:, 0]], axis=1)  # (Tx, 0, Tz) × (0, 1, 0) = (−Tz, 0, Tx)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))])
    return t, w, s


def _blend_length(p: MugParams) -> float:
    return max(0.006, 1.5 * p.handle_thickness)


def _hole_polygon(p: MugParams, body: WallProfile) -> np.ndarray:
    """The handle's hole in the plane y = 0 as a closed polygon in (x, z): the tube's inner edge
    from the upper to the lower attachment, closed along the wall."""
    line, n_top, n_bot = _centreline(p, body)
    _, w, _ = _frames(line, n_top, n_bot)
    inner = line - 0.5 * p.handle_thickness * w
    if not body.curved:
        return inner
    z = np.linspace(inner[-1, 1], inner[0, 1], 34)[1:-1]
    return np.concatenate([inner, np.stack([body.r_out(z), z], axis=1)])


def _hole_columns(p: MugParams, body: WallProfile) -> int:
    """Half the number of grid columns across each attachment hole."""
    dtheta = 2 * np.pi / COLUMNS
    return max(2, int(round(0.5 * p.handle_width / (float(body.r_out(p.handle_top)) * dtheta))))


def _band(p: MugParams, body: WallProfile) -> float:
    """Half-angle (radians) of the handle side's stripe that surface displacement leaves alone."""
    return (_hole_columns(p, body) + 2) * 2 * np.pi / COLUMNS


def _handle_problem(p: MugParams) -> str | None:
    """Why the handle of ``p`` cannot be built (None when it can)."""
    body = WallProfile(p)
    lim = _CLASSIC if p.shape is None else _WIDE
    t = p.handle_thickness
    if p.shape is None:
        lo, hi = p.fillet + t / 2 + 0.004, body.z_rim - p.lip_height - t / 2 - 0.004
    else:
        lo, hi = _wide_bounds(asdict(p), p.shape.flare_height)(t)
    if not (lo <= p.handle_bottom and p.handle_top <= hi):
        return "attachment outside the straight wall"
    if p.handle_top - p.handle_bottom < t + lim.span:
        return "attachments too close"
    line, n_top, n_bot = _centreline(p, body)
    tang, w, s = _frames(line, n_top, n_bot)
    b = t / 2
    if (line[:, 1] + b * np.abs(w[:, 1])).max() > p.height - lim.rim_clear:
        return "handle above the rim"
    interior = (s > _blend_length(p)) & (s < s[-1] - _blend_length(p))
    if (body.wall_gap(line)[interior] < b + lim.clearance).any():
        return "handle touches the body"
    turn = np.arccos(np.clip((tang[2:] * tang[:-2]).sum(1), -1, 1))
    radius = (s[2:] - s[:-2]) / np.maximum(turn, 1e-12)
    if (radius < 1.4 * b).any():
        return "handle bends too tightly"
    poly = _hole_polygon(p, body)
    centre, area = ms.polygon_centroid(poly)
    if area < lim.hole_area or ms.distance_to_polygon(centre, poly) < lim.hole_inset:
        return "handle hole too small"
    return None if p.shape is None else _wide_problem(p, body, line, w)


def _wide_problem(p: MugParams, body: WallProfile, line: np.ndarray, w: np.ndarray) -> str | None:
    """The wide world's extra checks of a handle (centreline ``line``, normals ``w``) and body."""
    b, sh = 0.5 * p.handle_thickness, ms.wide(p.shape)
    if (line[:, 1] - b * np.abs(w[:, 1])).min() < 0.002:
        return "handle below the base"
    if np.hypot(line[:, 0] + b, 0.5 * p.handle_width).max() > MAX_EXTENT:
        return "handle outside the perception grid"
    corner = 1.0 / np.cos(np.pi / sh.facets) if sh.facets else 1.0
    if (float(body.r_out(np.linspace(0, p.height, 64)).max()) + p.lip) * corner + sh.noise_amplitude > MAX_EXTENT:
        return "body outside the perception grid"
    if sh.facets and (_hole_columns(p, body) + 1) * 2 * np.pi / COLUMNS > np.pi / sh.facets:
        return "handle wider than a facet"
    return None


def _body_problem(p: MugParams) -> str | None:
    """Why the wide-world body of ``p`` cannot be built (None when it can)."""
    body = WallProfile(p)
    z = np.linspace(0.0, p.height, 200)
    r = body.r_out(z)
    if p.wall > 0.45 * r[z >= p.bottom].min():
        return "cavity narrower than 55 % of the body"
    if np.abs(body.dr(z[z >= p.fillet])).max() > 1.0:
        return "wall too steep"
    r_fs = float(body.r_out(p.fillet)) - p.fillet
    if r_fs - (p.foot_width + p.foot_recess if p.foot else 0.0) < 0.006:
        return "base too small"
    outer = body.outer_profile()[0]
    outer = outer[np.flatnonzero(outer[:, 1] == 0.0)[-1]:]  # from the base's rim on, z increases
    inner = body.inner_profile()[0]
    if inner[-1, 0] < 0.002 or (np.interp(inner[:, 1], outer[:, 1], outer[:, 0]) - inner[:, 0]).min() < 0.001:
        return "wall too thin near the base"
    return None


def _shaped_columns(p: MugParams, body: WallProfile, profile: np.ndarray, thetas: np.ndarray, n_outer: int) -> np.ndarray:
    """Grid columns (N×M×3, metres) of ``profile`` (its first ``n_outer`` points: the outer side)
    revolved to ``thetas`` with the wide world's facets and surface displacement."""
    sh, z = ms.wide(p.shape), profile[:, 1]
    offset = ms.surface_offset(sh, thetas, z, np.arange(len(z)) < n_outer, body.r_out, body.dr, _band(p, body), *body.skin_range())
    scale = np.where(z > p.height, 1.0, ms.facet_scale(thetas, sh.facets)[:, None])  # the envelope's cap stays round
    r = scale * profile[None, :, 0] + offset
    c, s = np.cos(thetas)[:, None], np.sin(thetas)[:, None]
    return np.stack([r * c, r * s, np.broadcast_to(z, r.shape)], axis=-1)



def _hole_loops(k: int, top_row: int, bottom_row: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(column offset, row) of the upper hole's boundary loop, the lower hole's matching loop
    (rows mirrored), and each loop vertex's position (u, v) on the unit square."""
    n = HOLE_ROWS
    cr = [(c, 0) for c in range(-k, k)] + [(k, r) for r in range(n)]
    cr += [(c, n) for c in range(k, -k, -1)] + [(-k, n - r) for r in range(n)]
    cr_arr = np.array(cr)
    upper = np.stack([cr_arr[:, 0], top_row + cr_arr[:, 1]], axis=1)
    lower = np.stack([cr_arr[:, 0], bottom_row + n - cr_arr[:, 1]], axis=1)
    uv = np.stack([cr_arr[:, 0] / k, 2.0 * cr_arr[:, 1] / n - 1.0], axis=1)
    return upper, lower, uv


def _body_with_handle(
    p: MugParams, body: WallProfile, profile: np.ndarray, pole_bottom: float, pole_top: float,
    top_row: int, bottom_row: int, n_outer: int,
) -> Mesh:
    thetas = 2 * np.pi * np.arange(COLUMNS) / COLUMNS
    dtheta = thetas[1]
    k = _hole_columns(p, body)
    skip = np.zeros((COLUMNS, len(profile) - 1), dtype=bool)
    cols = np.arange(-k, k) % COLUMNS
    for row in (top_row, bottom_row):
        skip[np.ix_(cols, np.arange(row, row + HOLE_ROWS))] = True
    columns = revolve(profile, thetas) if p.shape is None else _shaped_columns(p, body, profile, thetas, n_outer)
    surf = grid_surface(columns, np.array([0, 0, pole_bottom]), np.array([0, 0, pole_top]), skip)
    upper, lower, uv = _hole_loops(k, top_row, bottom_row)
    loop_a = surf.index[upper[:, 0] % COLUMNS, upper[:, 1]]
    loop_b = surf.index[lower[:, 0] % COLUMNS, lower[:, 1]]

    line, n_top, n_bot = _centreline(p, body)
    _, w, s = _frames(line, n_top, n_bot)
    phi = np.arctan2(uv[:, 1], uv[:, 0])
    ellipse = np.stack([np.cos(phi), np.sin(phi)], axis=1)
    blend = smoothstep(np.minimum(s, s[-1] - s) / _blend_length(p))[1:-1, None, None]
    a_end = np.where(np.arange(1, len(s) - 1) < len(s) / 2,
                     float(body.r_out(p.handle_top)), float(body.r_out(p.handle_bottom))) * np.sin(k * dtheta)
    if p.shape is not None:  # a faceted hole's corners lie on the flat face, farther out
        a_end = a_end * float(ms.facet_scale(k * dtheta, p.shape.facets))
    a = (1 - blend[:, :, 0]) * a_end[:, None] + blend[:, :, 0] * (0.5 * p.handle_width)  # (R, 1)
    coords = (1 - blend) * uv[None] + blend * ellipse[None]  # (R, L, 2): (alpha, beta)
    b = 0.5 * p.handle_thickness
    centre = np.stack([line[1:-1, 0], np.zeros(len(line) - 2), line[1:-1, 1]], axis=1)
    w3 = np.stack([w[1:-1, 0], np.zeros(len(line) - 2), w[1:-1, 1]], axis=1)
    rings = (
        centre[:, None, :]
        + (a * coords[:, :, 0])[:, :, None] * np.array([0.0, 1.0, 0.0])
        + (b * coords[:, :, 1])[:, :, None] * w3[:, None, :]
    )
    new_v, faces = tube_faces(loop_a, loop_b, rings, len(surf.mesh.vertices))
    faces = orient_like(surf.mesh.triangles, faces)
    vertices = np.concatenate([surf.mesh.vertices, new_v])
    return Mesh(vertices, np.concatenate([surf.mesh.triangles, faces]))


def build_mug(p: MugParams, seed: int = -1) -> Instance:
    """The mug of parameters ``p`` (true mesh, capped envelope, keypoints)."""
    problem = _handle_problem(p)
    if problem is not None:
        raise ValueError(f"invalid mug parameters: {problem}")
    body = WallProfile(p)
    outer, pole_bottom, _first_wall, top_row, bottom_row = body.outer_profile()
    inner, pole_inner = body.inner_profile()
    solid_profile = np.concatenate([outer, body.rim(np.pi), inner])
    rim_half = body.rim(0.5 * np.pi)
    c_top = rim_half[-1, 0]
    # the cap across the rim, domed by CAP_DOME so that no two of its triangles are coplanar
    # (exactly coplanar neighbours trip some self-intersection tests)
    cap = np.array([(c_top * (1 - j / 5), p.height + CAP_DOME * (1 - (1 - j / 5) ** 2)) for j in range(1, 5)])
    env_profile = np.concatenate([outer, rim_half, cap])
    mesh = _body_with_handle(p, body, solid_profile, pole_bottom, pole_inner, top_row, bottom_row, len(outer))
    envelope = _body_with_handle(p, body, env_profile, pole_bottom, p.height + CAP_DOME, top_row, bottom_row, len(outer))
    centre, _ = ms.polygon_centroid(_hole_polygon(p, body))
    keypoints = {
        "bottom_center": np.array([0.0, 0.0, 0.0]),
        "top_center": np.array([0.0, 0.0, p.height]),
        "handle_center": np.array([centre[0], 0.0, centre[1]]),
    }
    return Instance("mug", int(seed), _params_dict(p), mesh, envelope, keypoints, p.color)


def _params_dict(p: MugParams) -> dict:
    """``p`` as JSON-serialisable values; a wide mug's MugShape fields join the classic ones
    with ``world`` = "wide" (a classic mug's dict has only the classic fields)."""
    fields = asdict(p)
    shape = fields.pop("shape")
    if shape is not None:
        fields.update(world="wide", **shape)
        fields["patches"] = [list(patch) for patch in shape["patches"]]
    params = {k: (list(v) if isinstance(v, tuple) else v) for k, v in fields.items()}
    return {k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in params.items()}
