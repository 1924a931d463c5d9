"""The mug body's wall profile and the "wide" mug world's shapes: non-linear profiles, facets,
scan-like surface displacement, handle curves of straight pieces and arcs (the families' samplers
are :mod:`kpamctl.synth.mug_families`). Metres and radians in :mod:`kpamctl.synth.mug`'s object
frame."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kpamctl.synth.mesh_utils import smoothstep

#: Quad rows across each handle attachment hole.
HOLE_ROWS = 4
#: Longest row spacing along the body walls, metres (the wide world's curved walls: WIDE_WALL_STEP).
WALL_STEP, WIDE_WALL_STEP = 0.004, 0.0025
#: Fade-in of surface displacement, edge of a flattened patch (metres); bow of a handle's straight
#: pieces, curvature kept by facets, share of the curvature a patch removes (fractions; facet_scale).
FADE, PATCH_EDGE, BOW, SAG, FLATTEN = 0.004, 0.0015, 0.01, 0.02, 0.75


@dataclass(frozen=True)
class MugShape:
    """What a wide-world mug adds to the classic parameters (metres, radians); the defaults are
    the classic design's."""

    family: str  # one of kpamctl.synth.mug_families.FAMILIES
    bulge: float = 0.0  # radial bulge (+, barrel / bellied) or waist (−) at bulge_z, metres
    bulge_z: float = 0.5  # height of the bulge's extremum, fraction of the height
    flare: float = 0.0  # extra radius at the base that fades out over flare_height, metres
    flare_height: float = 0.0  # metres (0 without flare)
    thick_wall: bool = False  # wall drawn from the thick range
    small_body: bool = False  # radius and height drawn from the cup / espresso sizes
    facets: int = 0  # flat facets around the body (0: round), a facet centred on the handle
    noise_amplitude: float = 0.0  # bound of the smooth radial surface noise, metres
    noise_seed: int = 0  # seed of the noise field's terms
    patches: tuple[tuple[float, float, float], ...] = ()  # flattened patches (theta rad, z m, radius m)
    handle_corner: float = 0.0  # square / angular / ring: corner fillet radius, metres (0 otherwise)
    handle_slant: float = 0.0  # angular: outer segment's slant, fraction of the reach (0 otherwise)
    handle_segments: int = 0  # angular: 3 (trapezoid) or 4 (pointed); 0 otherwise
    handle_neck: float = 0.0  # ring: neck length, metres (0 otherwise)
    handle_ring: float = 0.0  # ring: loop radius, metres (0 otherwise)
    small_handle: bool = False  # reach, thickness and width drawn from the small ranges
    handle_near_rim: bool = False  # upper attachment drawn next to the rim


def wide(shape: MugShape | None) -> MugShape:
    """``shape``, which every wide-world mug has (ValueError for a classic mug's None)."""
    if shape is None:
        raise ValueError("a classic mug has no wide-world shape")
    return shape


def _bump_u(t: np.ndarray, q: float) -> tuple[np.ndarray, np.ndarray]:
    """Piecewise-linear map of the height fraction t to u in [0, 1] with u(q) = 0.5, and du/dt."""
    below = t < q
    u = np.where(below, t / (2 * q), 0.5 + (t - q) / (2 * (1 - q)))
    du = np.where(below, 1 / (2 * q), 1 / (2 * (1 - q)))
    return np.clip(u, 0.0, 1.0), du


def profile_offset(shape: MugShape, z: np.ndarray | float, height: float, fillet: float) -> np.ndarray:
    """Radial offset (metres) of the outer wall at heights ``z`` beyond the linear taper: the
    bulge (zero at the base and the rim, extreme at ``bulge_z``) plus the base flare."""
    z = np.asarray(z, dtype=np.float64)
    u, _ = _bump_u(z / height, shape.bulge_z)
    out = shape.bulge * np.sin(np.pi * u)
    if shape.flare > 0:
        out = out + shape.flare * (1.0 - smoothstep((z - fillet) / shape.flare_height))
    return out


def profile_slope(shape: MugShape, z: np.ndarray | float, height: float, fillet: float) -> np.ndarray:
    """d(profile_offset)/dz (dimensionless) at heights ``z``."""
    z = np.asarray(z, dtype=np.float64)
    u, du = _bump_u(z / height, shape.bulge_z)
    out = shape.bulge * np.pi * np.cos(np.pi * u) * du / height
    if shape.flare > 0:
        v = np.clip((z - fillet) / shape.flare_height, 0.0, 1.0)
        out = out - shape.flare * 6.0 * v * (1.0 - v) / shape.flare_height
    return out


class WallProfile:
    """The body profile of a mug: the outer radius is linear in z (r = r_b + (R − r_b)·z/H) plus,
    in the wide world, a bulge and a base flare (:func:`profile_offset`); the inner wall is
    ``wall`` inside it (radially)."""

    def __init__(self, p):  # p: a kpamctl.synth.mug.MugParams
        self.p = p
        self.r_base = p.radius * (1.0 - p.taper)
        self.slope = (p.radius - self.r_base) / p.height  # dr/dz of the outer wall
        self.rim_r = 0.5 * (p.wall + p.lip)  # radius of the rounded rim
        self.z_rim = p.height - self.rim_r
        self.f_in = max(0.0015, 0.6 * p.fillet)
        self.curved = p.shape is not None and (p.shape.bulge != 0 or p.shape.flare != 0)
        self.step = WIDE_WALL_STEP if self.curved else WALL_STEP

    def r_out(self, z: np.ndarray | float) -> np.ndarray:
        """Outer wall radius (metres) at heights ``z`` (metres), without lip and facets."""
        r = self.r_base + self.slope * np.asarray(z, dtype=np.float64)
        return r + profile_offset(self.p.shape, z, self.p.height, self.p.fillet) if self.curved else r

    def dr(self, z: np.ndarray) -> np.ndarray:
        """dr_out/dz (dimensionless) at heights ``z`` (metres)."""
        s = np.full_like(np.asarray(z, dtype=np.float64), self.slope)
        return s + profile_slope(self.p.shape, z, self.p.height, self.p.fillet) if self.curved else s

    def normal(self, z: float) -> np.ndarray:
        """Outward unit normal (x, z) of the outer wall at height ``z`` (metres)."""
        s = float(self.dr(np.array([z]))[0]) if self.curved else self.slope
        return np.array([1.0, -s]) / np.hypot(1.0, s)

    def wall_gap(self, points: np.ndarray) -> np.ndarray:
        """Distance (metres) of x–z ``points`` (K×2) from the outer wall, for points beside it."""
        if not self.curved:
            return (points - np.array([float(self.r_out(0.0)), 0.0])) @ self.normal(0.0)
        z = np.clip(points[:, 1], 0.0, self.p.height)  # the local wall's normal distance
        return (points[:, 0] - self.r_out(z)) / np.hypot(1.0, self.dr(z))

    def skin_range(self) -> tuple[float, float]:
        """Heights (metres) between which the wide world's surface displacement acts: above the
        fillet, flare and inner floor, below the rim and its lip."""
        p = self.p
        lo = max(p.fillet + p.shape.flare_height, p.bottom + self.f_in)
        return lo, self.z_rim - (p.lip_height if p.lip > 0 else 0.0)

    def wall_rows(self) -> tuple[np.ndarray, int, int]:
        """Heights of the outer wall rows (metres) above the fillet up to the rim, and the row
        index (in this array) of the lower edge of the upper and lower handle holes."""
        p, t = self.p, self.p.handle_thickness
        fixed = [p.fillet, self.z_rim]
        if p.lip > 0:
            fixed.append(self.z_rim - p.lip_height)
        holes = [c - t / 2 + t * np.arange(HOLE_ROWS + 1) / HOLE_ROWS for c in (p.handle_top, p.handle_bottom)]
        anchors = np.unique(np.concatenate([fixed, *holes]))
        rows = [anchors[:1]]
        for a, b in zip(anchors[:-1], anchors[1:]):
            k = max(1, int(np.ceil((b - a) / self.step - 1e-9)))
            rows.append(a + (b - a) * np.arange(1, k + 1) / k)
        z = np.concatenate(rows)
        # Rows from inside a hole were only its own rows, so the hole edges are exact matches.
        top = int(np.argmin(np.abs(z - holes[0][0])))
        bot = int(np.argmin(np.abs(z - holes[1][0])))
        return z[1:], top - 1, bot - 1  # the first row (z = fillet) is the fillet's last point

    def outer_profile(self) -> tuple[np.ndarray, float, int, int, int]:
        """Outer profile points [(r, z)] from next to the bottom pole up to the rim start, the
        bottom pole's height, the index of the first wall row, and the hole rows' indices."""
        p = self.p
        nb, nf = 5, 5
        pts: list[tuple[float, float]] = []
        r_fs = float(self.r_out(p.fillet)) - p.fillet  # where the base meets the fillet
        if p.foot:
            r_fi = r_fs - p.foot_width
            pts += [(r_fi * k / nb, p.foot_recess) for k in range(1, nb + 1)]
            pts.append((r_fi + p.foot_recess, 0.0))  # 45° chamfer down to the ring
            pole_z = p.foot_recess
        else:
            pts += [(r_fs * k / nb, 0.0) for k in range(1, nb)]
            pole_z = 0.0
        pts.append((r_fs, 0.0))
        for k in range(1, nf + 1):
            a = -0.5 * np.pi * (1 - k / nf)
            pts.append((r_fs + p.fillet * np.cos(a), p.fillet + p.fillet * np.sin(a)))
        z_wall, top, bot = self.wall_rows()
        first_wall = len(pts)
        bead = p.lip * smoothstep((z_wall - (self.z_rim - p.lip_height)) / p.lip_height) if p.lip > 0 else 0.0
        pts += list(zip(self.r_out(z_wall) + bead, z_wall))
        return np.array(pts), pole_z, first_wall, first_wall + top, first_wall + bot

    def rim(self, upto: float) -> np.ndarray:
        """Points of the rounded rim from the outer side (angle 0) to angle ``upto`` (radians)."""
        c = float(self.r_out(self.z_rim)) + self.p.lip - self.rim_r
        n = 8
        a = np.pi * np.arange(1, n + 1) / n
        a = a[a <= upto + 1e-12]
        return np.stack([c + self.rim_r * np.cos(a), self.z_rim + self.rim_r * np.sin(a)], axis=1)

    def inner_profile(self) -> tuple[np.ndarray, float]:
        """Inner profile below the rim down to next to the inner pole, and the pole's height."""
        p = self.p
        z_low = p.bottom + self.f_in
        k = max(1, int(np.ceil((self.z_rim - z_low) / self.step)))
        z = self.z_rim - (self.z_rim - z_low) * np.arange(1, k + 1) / k
        pts = list(zip(self.r_out(z) - p.wall, z))
        c = float(self.r_out(z_low)) - p.wall - self.f_in
        nf, nb = 5, 5
        for j in range(1, nf + 1):
            a = -0.5 * np.pi * j / nf
            pts.append((c + self.f_in * np.cos(a), z_low + self.f_in * np.sin(a)))
        pts += [(c * (1 - j / nb), p.bottom) for j in range(1, nb)]
        return np.array(pts), p.bottom



def facet_scale(thetas: np.ndarray | float, facets: int) -> np.ndarray:
    """Radius factor (1 − SAG·a²) / cos(a), a the local angle, of a polygon of ``facets`` faces
    (apothem 1, a face centred on theta = 0; 1 when ``facets`` is 0). SAG curves the faces a little:
    exactly coplanar triangles trip self-intersection tests."""
    thetas = np.asarray(thetas, dtype=np.float64)
    half = np.pi / max(facets, 1)
    local = np.mod(thetas + half, 2 * half) - half
    return (1.0 - SAG * local**2) / np.cos(local) if facets else np.ones_like(thetas)



def _noise(shape: MugShape, thetas: np.ndarray, zn: np.ndarray) -> np.ndarray:
    """Smooth noise (N×M, metres, |value| ≤ noise_amplitude) on angles × normalised heights."""
    rng = np.random.default_rng([shape.noise_seed, 0x6E6F])
    m, f, a = rng.integers(2, 10, 6), rng.uniform(0.5, 3.0, 6), rng.random(6)
    ph, ps = rng.uniform(0, 2 * np.pi, 6), rng.uniform(0, 2 * np.pi, 6)
    around = np.cos(m[None] * thetas[:, None] + ph) * (a / a.sum())
    return shape.noise_amplitude * around @ np.cos(np.pi * f[None] * zn[:, None] + ps).T


def _patch(shape: MugShape, r_out, dr, thetas: np.ndarray, z: np.ndarray,
           patch: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Radial offset (N×M, metres) that moves the outer surface at angles × heights onto a plane
    over the patch's disc (FLATTEN of the way), and the patch's weight (N×M, 1 on the disc). The
    plane is normal to the wall at the patch centre, its sagitta rho²/(2 r) inside it."""
    tc, zc, rho = patch
    r_c, slope = float(r_out(np.array([zc]))[0]), float(dr(np.array([zc]))[0])
    normal = np.array([np.cos(tc), np.sin(tc), -slope]) / np.hypot(1.0, slope)
    offset = r_c * np.cos(tc) * normal[0] + r_c * np.sin(tc) * normal[1] + zc * normal[2] - rho**2 / (2 * r_c)
    c, s = np.cos(thetas)[:, None], np.sin(thetas)[:, None]
    target = (offset - z[None, :] * normal[2]) / (c * normal[0] + s * normal[1])
    dist = np.hypot(r_c * np.angle(np.exp(1j * (thetas - tc)))[:, None], z[None, :] - zc)
    weight = np.where(dist < rho + PATCH_EDGE, 1.0 - smoothstep((dist - rho) / PATCH_EDGE), 0.0)
    return np.where(weight > 0, FLATTEN * weight * (target - facet_scale(thetas, shape.facets)[:, None] * r_out(z)[None, :]), 0.0), weight


def surface_offset(shape: MugShape, thetas: np.ndarray, z: np.ndarray, outer: np.ndarray, r_out, dr,
                   band: float, z_lo: float, z_hi: float) -> np.ndarray:
    """Radial displacement (N×M, metres) at angles ``thetas`` × heights ``z`` of a body whose
    undisplaced outer radius and slope at heights z are ``r_out(z)`` and ``dr(z)``: noise and
    flattened patches (on the ``outer`` (M,) points only, FLATTEN of the noise removed), zero within ``band`` radians of the handle side
    (theta = 0) and outside heights (z_lo, z_hi). A function of (theta, z) only, so the same on
    every surface through those points."""
    noise = np.zeros((len(thetas), len(z)))
    if shape.noise_amplitude > 0:
        noise = _noise(shape, thetas, (z - z_lo) / max(z_hi - z_lo, 1e-9))
    flat, keep = np.zeros_like(noise), np.ones_like(noise)
    for patch in shape.patches:
        off, weight = _patch(shape, r_out, dr, thetas, z, patch)
        flat, keep = flat + off * outer, keep * np.where(outer, 1.0 - FLATTEN * weight, 1.0)
    w_theta = smoothstep((np.abs(np.angle(np.exp(1j * thetas))) - band) / 0.3)
    w_z = smoothstep((z - z_lo) / FADE) * smoothstep((z_hi - z) / FADE)
    return (noise * keep + flat) * w_theta[:, None] * w_z[None, :]



def rounded_polyline(points: np.ndarray, radii: np.ndarray, per_arc: int = 24) -> np.ndarray:
    """A polyline (K×2) through ``points`` (P×2, metres) with interior corner i replaced by a
    circular arc of radius ``radii[i]`` (0: kept sharp; shrunk where its segments are short)."""
    out = [points[0]]
    for i in range(1, len(points) - 1):
        a, v, b = points[i - 1], points[i], points[i + 1]
        u1, u2 = v - a, b - v
        l1, l2 = np.linalg.norm(u1), np.linalg.norm(u2)
        u1, u2 = u1 / l1, u2 / l2
        turn = float(np.arccos(np.clip(u1 @ u2, -1.0, 1.0)))
        if radii[i] <= 0 or turn < 1e-6:
            out.append(v)
            continue
        tan_len = min(radii[i] * np.tan(turn / 2), 0.45 * min(l1, l2))
        r = tan_len / np.tan(turn / 2)
        side = np.sign(u1[0] * u2[1] - u1[1] * u2[0])
        normal = side * np.array([-u1[1], u1[0]])
        centre = v - tan_len * u1 + r * normal
        start = np.arctan2(*(v - tan_len * u1 - centre)[::-1])
        ang = start + side * turn * np.arange(per_arc + 1) / per_arc
        out.extend(centre + r * np.stack([np.cos(ang), np.sin(ang)], axis=1))
    out.append(points[-1])
    return _bowed(np.asarray(out))


def _bowed(line: np.ndarray) -> np.ndarray:
    """``line`` (K×2) with every piece longer than 2 mm bowed to the right of travel by BOW of its
    length: a straight tube would have exactly coplanar neighbouring faces, which trip
    self-intersection tests."""
    out = [line[0]]
    u = np.arange(1, 16) / 16
    for a, b in zip(line[:-1], line[1:]):
        seg = b - a
        length = float(np.linalg.norm(seg))
        if length > 0.002:
            right = np.array([seg[1], -seg[0]]) / length
            out.extend(a + u[:, None] * seg + (BOW * length * np.sin(np.pi * u))[:, None] * right)
        out.append(b)
    return np.asarray(out)


def square_points(e_top: np.ndarray, e_bot: np.ndarray, n_top: np.ndarray, n_bot: np.ndarray,
                  reach: float, slant: float, segments: int) -> np.ndarray:
    """Control polygon (x–z, metres) of a square (slant 0, 3 segments) or angular handle."""
    if segments == 4:  # pointed: the outer vertex half-way between the attachments
        mid = 0.5 * (e_top + e_bot) + reach * 0.5 * (n_top + n_bot)
        return np.array([e_top, e_top + 0.55 * reach * n_top, mid, e_bot + 0.55 * reach * n_bot, e_bot])
    return np.array([e_top, e_top + reach * (1 + slant) * n_top, e_bot + reach * (1 - slant) * n_bot, e_bot])


def _tangent_point(point: np.ndarray, centre: np.ndarray, rho: float, leaving: bool) -> np.ndarray:
    """Where a line from ``point`` touches the circle (centre, rho) so that the circle is run
    clockwise in x–z after it (``leaving`` False: before it)."""
    d = point - centre
    ang = np.arctan2(d[1], d[0]) + np.array([1.0, -1.0]) * np.arccos(rho / np.linalg.norm(d))
    t = centre + rho * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    runs_cw = ((t - point) * np.stack([np.sin(ang), -np.cos(ang)], axis=1)).sum(1) > 0
    return t[int(np.flatnonzero(runs_cw != leaving)[0])]


def ring_points(e_top: np.ndarray, e_bot: np.ndarray, n_top: np.ndarray, n_bot: np.ndarray,
                neck: float, rho: float) -> np.ndarray:
    """Polyline (x–z, metres) of a ring handle: a neck out of each attachment, tangent lines to a
    circle of radius ``rho``, and the circle's far side run clockwise between them."""
    a, b = e_top + neck * n_top, e_bot + neck * n_bot
    half = 0.5 * np.linalg.norm(a - b)
    n_mid = (n_top + n_bot) / np.linalg.norm(n_top + n_bot)
    d = np.sqrt(max((1.25 * rho) ** 2 - half**2, (0.3 * rho) ** 2))
    centre = 0.5 * (a + b) + d * n_mid
    t1, t2 = _tangent_point(a, centre, rho, False), _tangent_point(b, centre, rho, True)
    a1, a2 = np.arctan2(*(t1 - centre)[::-1]), np.arctan2(*(t2 - centre)[::-1])
    sweep = np.mod(a1 - a2, 2 * np.pi)
    ang = a1 - sweep * np.arange(1, 48) / 48
    arc = centre + rho * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    return np.concatenate([[e_top, a, t1], arc, [t2, b, e_bot]])



def polygon_centroid(poly: np.ndarray) -> tuple[np.ndarray, float]:
    """Centroid (2,) and area (m²) of a closed polygon (K×2, metres)."""
    x, y = poly[:, 0], poly[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * cross.sum()
    cx = ((x + xn) * cross).sum() / (6 * area)
    cy = ((y + yn) * cross).sum() / (6 * area)
    return np.array([cx, cy]), float(abs(area))


def distance_to_polygon(point: np.ndarray, poly: np.ndarray) -> float:
    """Distance (metres) of ``point`` (2,) to the closed polygon ``poly`` (K×2)."""
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a
    t = np.clip(((point - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-18), 0, 1)
    return float(np.linalg.norm(a + t[:, None] * ab - point, axis=1).min())
