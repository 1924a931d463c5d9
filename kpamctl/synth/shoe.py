"""Procedural shoes: a sole outline with toe spring, an upper lofted over it and a collar opening.

Object frame: metres, z up, the heel of the sole on z = 0, heel → toe along +x, the sole's length
centred on x = 0 (heel at −L/2, toe at +L/2), its centre line on y = 0.

Construction: the shoe is a *polar loft* around a vertical axis through the centre ``c`` of the
collar opening. Each of :data:`COLUMNS` half-planes (evenly spaced by arc length along the sole
outline, so the toe gets as many as the heel) holds one profile: out along the outsole, up the sole
edge, in along the welt, up the outer upper (a quarter ellipse that rounds into the top), along
the top (vamp) to the collar, round the collar lip, back along the inside of the upper
(offset by the wall thickness) and in along the insole. The result is one closed genus-0 surface:
walls and sole are solid, the foot cavity is empty and open through the collar.

Two worlds: ``classic`` (low shoes) and ``wide``, which adds boots, high-tops, low shoes,
stylised lasts and rocker/platform soles, narrow collars and heel tabs to the classic draw
(:mod:`kpamctl.synth.shoe_shapes`).

Keypoints (object frame):

- ``toe``: front-most point of the sole outline at the outsole's bottom edge (raised by the toe
  spring above z = 0);
- ``heel_bottom``: rear-most point of the sole at the outsole's bottom edge, (−L/2, 0, 0) — at
  ground level, except on a rocker sole, whose heel tip is ``heel_rise`` metres above it;
- ``heel_top``: top of the heel counter at the back of the collar — the middle of the upper's top
  edge behind the opening (a boot: the back of its shaft's top edge; with a heel tab: the
  counter's top edge in front of the tab, which rises behind it);
- ``tongue``: the front of the collar opening at its top edge (where the tongue is).

Why one module: the shoe's parameters and the builder that lofts its upper over the sole outline
share the outline's geometry; the wide world's families and shape helpers are in shoe_shapes.
"""

from __future__ import annotations

import colorsys
from dataclasses import asdict, dataclass, replace

import numpy as np

from kpamctl.synth.instance import Instance, rgb_triple
from kpamctl.synth.mesh_utils import Mesh, grid_surface, smoothstep
from kpamctl.synth.shoe_shapes import STYLISED_TOES, draw_family, draw_modifiers, draw_wide, heel_rise, tab_lift

#: Number of profile columns around the loft axis.
COLUMNS = 96
TOE_SHAPES = {"round": 2.0, "pointed": 1.4, "square": 3.5}
_SALT = 0x73686F65  # "shoe"
_NB, _NE, _NT = 10, 8, 8  # points along the outsole/insole, the upper's quarter ellipse, the top


@dataclass(frozen=True)
class ShoeParams:
    """Parameters of one shoe (metres; ratios are dimensionless)."""

    length: float  # sole length L, 0.22–0.32
    ball_width: float  # sole width at the ball, 0.34–0.42 L
    heel_width: float  # sole width at the heel, 0.62–0.78 of the ball width
    waist: float  # exponent shaping the arch between heel and ball, 0.8–1.6
    ball_x: float  # x of the widest point, 0.15–0.25 L
    heel_cap: float  # length of the rounded heel, 0.10–0.14 L
    toe_shape: str  # "round", "pointed" or "square"
    toe_offset: float  # sideways shift of the toe tip, ±0.12 of the ball width
    toe_spring: float  # rise of the outsole at the toe tip, 0.005–0.02
    sole_thickness: float  # outsole + midsole at the forefoot, 0.012–0.025
    heel_drop: float  # extra sole thickness at the heel, 0–0.012
    welt: float  # inset of the upper from the sole edge, 0.002–0.005
    wall: float  # thickness of the upper, 0.003–0.005
    toe_box: float  # height of the upper above the sole at the toe box, 0.025–0.045
    heel_height: float  # height of the collar at the back above ground, 0.065–0.10
    tongue_rise: float  # collar front (tongue) above the back, 0–0.02
    collar_dip: float  # collar sides below the lower of back/front, 0.006–0.02
    collar_x: float  # x of the collar opening's centre (the loft axis), −0.22 to −0.15 L
    collar_front: float  # collar reach forward, 0.25–0.40 of the inner length ahead of the axis
    collar_side: float  # collar half-width, 0.70–0.85 of the inner half-width at the axis
    collar_gap: float  # heel counter top width behind the opening, 0.005–0.009
    vamp_bulge: float  # upward bulge of the top surface, 0–0.08 of its length
    color: tuple[float, float, float]
    # the wide world's parameters (kpamctl.synth.shoe_shapes); the defaults are the classic shoe
    world: str = "classic"  # "classic" or "wide"
    family: str = "classic"  # wide: classic, boot, high_top, low or stylised
    modifiers: tuple[str, ...] = ()  # wide: any of rocker, platform, narrow_collar, heel_tab
    last: str = "normal"  # stylised: narrow, normal or wide last
    spring_lead: float = 0.0  # rocker: the toe spring starts this far behind ball_x
    heel_rise: float = 0.0  # rocker: rise of the outsole at the heel tip, 0.004–0.012
    heel_rise_length: float = 0.0  # rocker: length of the heel's rise, 0.12–0.22 L
    tab_height: float = 0.0  # heel tab: height above the counter, 0.012–0.03
    tab_width: float = 0.0  # heel tab: width along the back, 0.015–0.03
    cap_flat: float = 0.0  # envelope only: the collar cap is level from this fraction in (wide: 0.4)


#: The worlds a shoe can be drawn from.
SHOE_WORLDS = ("classic", "wide")
#: Fields of the classic shoe (all that a classic instance's ``params`` hold).
_CLASSIC_FIELDS = ("length", "ball_width", "heel_width", "waist", "ball_x", "heel_cap", "toe_shape", "toe_offset",
                   "toe_spring", "sole_thickness", "heel_drop", "welt", "wall", "toe_box", "heel_height",
                   "tongue_rise", "collar_dip", "collar_x", "collar_front", "collar_side", "collar_gap",
                   "vamp_bulge", "color")


def sample_shoe_params(seed: int, world: str = "wide") -> ShoeParams:
    """Draw shoe parameters of ``world`` ("classic" or "wide") from ``seed`` (deterministic),
    redrawing until the shoe is valid. A wide shoe is its seed's classic shoe with a family and
    modifiers drawn from a separate stream (:mod:`kpamctl.synth.shoe_shapes`)."""
    if world not in SHOE_WORLDS:
        raise ValueError(f"unknown shoe world {world!r}; known: {', '.join(SHOE_WORLDS)}")
    base = _sample_classic(int(seed))
    if world == "classic":
        return base
    rng = np.random.default_rng([int(seed), _SALT, 2])
    family = draw_family(rng)
    for _ in range(200):
        modifiers = draw_modifiers(rng, family)
        p = replace(base, **draw_wide(rng, asdict(base), family, modifiers))
        if _Shoe(p).problem is None:
            return p
    raise RuntimeError(f"shoe seed {seed}: no valid wide {family} shoe in 200 draws")


def _sample_classic(seed: int) -> ShoeParams:
    """The classic shoe of ``seed``: today's parameter stream, redrawn until the shoe is valid."""
    rng = np.random.default_rng([int(seed), _SALT])
    for _ in range(200):
        length = rng.uniform(0.22, 0.32)
        ball_width = rng.uniform(0.34, 0.42) * length
        sole = rng.uniform(0.012, 0.025)
        drop = rng.uniform(0.0, 0.012)
        heel_height = rng.uniform(max(0.065, sole + drop + 0.045), 0.10)
        hue, sat, val = rng.random(), rng.uniform(0.1, 0.85), rng.uniform(0.25, 0.95)
        toe = list(TOE_SHAPES)[int(rng.integers(len(TOE_SHAPES)))]
        p = ShoeParams(
            length=length,
            ball_width=ball_width,
            heel_width=rng.uniform(0.62, 0.78) * ball_width,
            waist=rng.uniform(0.8, 1.6),
            ball_x=rng.uniform(0.15, 0.25) * length,
            heel_cap=rng.uniform(0.10, 0.14) * length,
            toe_shape=toe,
            toe_offset=rng.uniform(-0.12, 0.12) * ball_width,
            toe_spring=rng.uniform(0.005, 0.02),
            sole_thickness=sole,
            heel_drop=drop,
            welt=rng.uniform(0.002, 0.005),
            wall=rng.uniform(0.003, 0.005),
            toe_box=rng.uniform(0.025, 0.045),
            heel_height=heel_height,
            tongue_rise=rng.uniform(0.0, 0.02),
            collar_dip=rng.uniform(0.006, 0.02),
            collar_x=rng.uniform(-0.22, -0.15) * length,
            collar_front=rng.uniform(0.25, 0.40),
            collar_side=rng.uniform(0.70, 0.85),
            collar_gap=rng.uniform(0.005, 0.009),
            vamp_bulge=rng.uniform(0.0, 0.08),
            color=rgb_triple(colorsys.hsv_to_rgb(hue, sat, val)),
        )
        if _Shoe(p).problem is None:
            return p
    raise RuntimeError(f"shoe seed {seed}: no valid shoe in 200 draws")  # never seen in practice


def template_shoe() -> Instance:
    """The shoe template: mid-range parameters, a round toe, no toe shift."""
    length = 0.27
    ball = 0.38 * length
    p = ShoeParams(length=length, ball_width=ball, heel_width=0.70 * ball, waist=1.2, ball_x=0.20 * length,
                   heel_cap=0.12 * length, toe_shape="round", toe_offset=0.0, toe_spring=0.0125,
                   sole_thickness=0.0185, heel_drop=0.006, welt=0.0035, wall=0.004, toe_box=0.035,
                   heel_height=0.0825, tongue_rise=0.01, collar_dip=0.013, collar_x=-0.185 * length,
                   collar_front=0.325, collar_side=0.775, collar_gap=0.007, vamp_bulge=0.04, color=(0.6, 0.6, 0.6))
    return build_shoe(p)


def make_shoe(seed: int, world: str = "wide") -> Instance:
    """The shoe of ``seed`` in ``world``: parameters from :func:`sample_shoe_params`, built by
    :func:`build_shoe`."""
    return build_shoe(sample_shoe_params(seed, world), seed)


# --- outline -----------------------------------------------------------------------------------


def _outline(p: ShoeParams, n: int = 160) -> tuple[np.ndarray, int]:
    """The sole outline, counter-clockwise seen from above, starting at the heel tip (K×2), and
    the index of the toe tip."""
    half = p.length / 2
    x = -half + p.length * 0.5 * (1 - np.cos(np.pi * np.arange(n + 1) / n))
    x_hc = -half + p.heel_cap
    e = TOE_SHAPES[p.toe_shape] if p.toe_shape in TOE_SHAPES else STYLISED_TOES[p.toe_shape]
    w = np.empty_like(x)
    heel = x < x_hc
    w[heel] = 0.5 * p.heel_width * np.sqrt(np.clip(1 - ((x[heel] - x_hc) / p.heel_cap) ** 2, 0, 1))
    mid = (x >= x_hc) & (x < p.ball_x)
    t = (x[mid] - x_hc) / (p.ball_x - x_hc)
    w[mid] = 0.5 * p.heel_width + 0.5 * (p.ball_width - p.heel_width) * smoothstep(t) ** p.waist
    fore = x >= p.ball_x
    t = (x[fore] - p.ball_x) / (half - p.ball_x)
    w[fore] = 0.5 * p.ball_width * np.clip(1 - t**e, 0, 1) ** (1 / e)
    yc = p.toe_offset * smoothstep((x - p.ball_x) / (half - p.ball_x))
    lower = np.stack([x, yc - w], axis=1)
    upper = np.stack([x, yc + w], axis=1)[::-1][1:-1]
    return np.concatenate([lower, upper]), n


def _polar(poly: np.ndarray, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Polar angle (from −π, increasing) and radius of polygon points about ``centre``."""
    d = poly - centre
    theta = np.arctan2(d[:, 1], d[:, 0])
    theta[0] = -np.pi
    theta[1:] = np.where(theta[1:] < -np.pi + 1e-9, np.pi, theta[1:])
    return theta, np.hypot(d[:, 0], d[:, 1])


def _inset(poly: np.ndarray, d: float) -> np.ndarray:
    """The closed counter-clockwise polygon moved inward by ``d`` metres along vertex normals."""
    e_prev = poly - np.roll(poly, 1, axis=0)
    e_next = np.roll(poly, -1, axis=0) - poly
    n = np.stack([-e_prev[:, 1], e_prev[:, 0]], 1) / np.linalg.norm(e_prev, axis=1, keepdims=True)
    n += np.stack([-e_next[:, 1], e_next[:, 0]], 1) / np.linalg.norm(e_next, axis=1, keepdims=True)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return poly + d * n


def _radius_at(poly: np.ndarray, centre: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Radius of a star-shaped closed polygon about ``centre`` along the angles ``theta``."""
    d = poly - centre
    th = np.arctan2(d[:, 1], d[:, 0])
    order = np.argsort(th)
    th, rho = th[order], np.hypot(d[:, 0], d[:, 1])[order]
    th = np.concatenate([th[-1:] - 2 * np.pi, th, th[:1] + 2 * np.pi])
    rho = np.concatenate([rho[-1:], rho, rho[:1]])
    return np.interp(np.mod(theta + np.pi, 2 * np.pi) - np.pi, th, rho)


# --- the loft ----------------------------------------------------------------------------------


class _Shoe:
    """Columns and heights of one shoe; ``problem`` says why it cannot be built (None if it can)."""

    def __init__(self, p: ShoeParams):
        self.p = p
        self.problem: str | None = None
        half = p.length / 2
        self.c = np.array([p.collar_x, 0.0])
        poly, toe = _outline(p)
        self.toe_tip = poly[toe]
        theta_poly, _ = _polar(poly, self.c)
        if not (np.diff(theta_poly) > 0).all():
            self.problem = "outline not star-shaped about the collar centre"
            return
        # columns evenly spaced along the outline by arc length, one exactly at the toe tip
        seg = np.linalg.norm(np.diff(np.vstack([poly, poly[:1]]), axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        targets = s[-1] * np.arange(COLUMNS) / COLUMNS
        targets[np.argmin(np.abs(targets - s[toe]))] = s[toe]
        closed = np.vstack([poly, poly[:1]])
        pts = np.stack([np.interp(targets, s, closed[:, k]) for k in (0, 1)], axis=1)
        self.theta = np.arctan2(pts[:, 1] - self.c[1], pts[:, 0] - self.c[0])
        self.theta[0] = -np.pi
        self.rho_s = np.hypot(*(pts - self.c).T)
        self.rho_o = _radius_at(_inset(poly, p.welt), self.c, self.theta)
        self.rho_i = _radius_at(_inset(poly, p.welt + p.wall), self.c, self.theta)
        # collar: an egg-shaped ellipse about c
        inner_poly = _inset(poly, p.welt + p.wall)
        a_back = float(_radius_at(inner_poly, self.c, np.array([np.pi]))[0]) - p.collar_gap
        a_front = p.collar_front * float(_radius_at(inner_poly, self.c, np.array([0.0]))[0])
        side = _radius_at(inner_poly, self.c, np.array([-np.pi / 2, np.pi / 2]))
        a_side = p.collar_side * float(side.min())
        self.collar_axes = (a_front, a_back, a_side)
        ct, st = np.cos(self.theta), np.sin(self.theta)
        ax = np.where(ct > 0, a_front, a_back)
        self.rho_c = 1.0 / np.sqrt((ct / ax) ** 2 + (st / a_side) ** 2)
        h_back, h_front = p.heel_height, p.heel_height + p.tongue_rise
        h_side = min(h_back, h_front) - p.collar_dip
        # collar height: a quadratic Bézier in x along the opening, back → sides (dip) → front
        t = np.clip((self.rho_c * ct + a_back) / (a_front + a_back), 0, 1)
        h_mid = 2 * h_side - 0.5 * (h_back + h_front)
        self.z_c = h_back * (1 - t) ** 2 + 2 * h_mid * t * (1 - t) + h_front * t * t
        self.tongue = np.array([self.c[0] + a_front, 0.0, h_front])
        x_o = self.c[0] + self.rho_o * ct
        toe_t = np.clip((x_o - p.ball_x) / (half - p.ball_x), 0, 1)
        z_box = self.z_st(x_o) + p.toe_box * (0.75 + 0.25 * (1 - toe_t))
        gap = self.rho_o - self.rho_c
        weight = 1 - smoothstep((gap - 0.012) / 0.04)
        self.z_e = weight * self.z_c + (1 - weight) * z_box
        self.r = (self.rho_o - self.rho_i) + 0.6 * (self.rho_i - self.rho_c)
        self.r_i = 0.6 * (self.rho_i - self.rho_c)
        if (self.rho_i - self.rho_c < 0.003).any():
            self.problem = "collar opening reaches the upper's wall"
        elif (self.rho_o - self.rho_i <= 0).any() or (self.rho_s - self.rho_o <= 0).any():
            self.problem = "sole outline too tight for welt and wall"
        elif (self.z_e - self.z_st(x_o) < p.wall + 0.012).any():
            self.problem = "upper too low"
        elif (self.z_c - p.wall - self.z_st(self.c[0] + self.rho_c * ct) < 0.012).any():
            self.problem = "collar too low"

    def z_b(self, x: np.ndarray | float) -> np.ndarray:
        """Height of the outsole's bottom at x, metres: the toe spring ahead of ``ball_x −
        spring_lead`` and, on a rocker sole, the heel's rise behind the flat middle."""
        p = self.p
        x0 = p.ball_x - p.spring_lead
        t = np.clip((np.asarray(x) - x0) / (p.length / 2 - x0), 0, 1)
        z = p.toe_spring * t * t
        if p.heel_rise > 0:
            z = z + heel_rise(x, p.length, p.heel_rise, p.heel_rise_length)
        return z

    def z_st(self, x: np.ndarray) -> np.ndarray:
        """Height of the sole's top (insole) at x, metres."""
        p = self.p
        x_heel = -p.length / 2 + p.heel_cap
        t = np.clip((np.asarray(x) - x_heel) / (p.ball_x - x_heel), 0, 1)
        return self.z_b(x) + p.sole_thickness + p.heel_drop * (1 - smoothstep(t))

    def profiles(self, capped: bool) -> tuple[np.ndarray, np.ndarray, float, float, dict[str, np.ndarray]]:
        """(ρ, z) profiles of all columns (N×M×2), the x of each point (N×M), the two poles'
        heights and the heel-top point. ``capped``: close the collar (collision envelope)."""
        p, n = self.p, COLUMNS
        ct = np.cos(self.theta)[:, None]
        cx = self.c[0]

        def with_z(rho: np.ndarray, z_of) -> np.ndarray:
            return np.stack([rho, z_of(cx + rho * ct)], axis=-1)

        k = np.arange(1, _NB + 1) / _NB
        parts = [with_z(self.rho_s[:, None] * k, self.z_b)]  # outsole
        xs = cx + self.rho_s[:, None] * ct
        j = np.arange(1, 4) / 3
        parts.append(np.stack([np.broadcast_to(self.rho_s[:, None], (n, 3)),
                               self.z_b(xs) + (self.z_st(xs) - self.z_b(xs)) * j], axis=-1))  # sole edge
        xo = cx + self.rho_o[:, None] * ct
        parts.append(np.stack([self.rho_o[:, None], self.z_st(xo)], axis=-1))  # welt
        phi = 0.5 * np.pi * np.arange(1, _NE + 1) / _NE
        h = self.z_e[:, None] - self.z_st(xo)
        lift = tab_lift(self.theta, self.rho_o, p.tab_height, p.tab_width)[:, None] if p.tab_height > 0 else None
        r = self.r[:, None]
        h_outer = h if lift is None else h + lift  # a heel tab: the outer shoulder rises at the back
        parts.append(np.stack([self.rho_o[:, None] - r + r * np.cos(phi), self.z_st(xo) + h_outer * np.sin(phi)], -1))
        tau = np.arange(1, _NT + 1) / _NT
        top_start = np.stack([self.rho_o - self.r, self.z_e], -1)[:, None, :]
        top_end = np.stack([self.rho_c, self.z_c], -1)[:, None, :]
        length = np.linalg.norm(top_end - top_start, axis=-1)
        bulge = p.vamp_bulge * length * 4 * tau * (1 - tau)
        top = top_start + tau[None, :, None] * (top_end - top_start)
        top[..., 1] += bulge
        if lift is not None:  # the tab's top: the outer 3/8 of the counter's top, in front of it a drop
            top[:, : _NT // 2 - 1, 1] += lift
        parts.append(top)
        heel_top = np.array([cx - 0.5 * (top_start[0, 0, 0] + top_end[0, 0, 0]),
                             0.0, 0.5 * (top_start[0, 0, 1] + top_end[0, 0, 1]) + p.vamp_bulge * length[0, 0]])
        if capped:
            z_cap = float(np.mean(self.z_c))
            kc = np.arange(1, 5) / 5
            z_rows = self.z_c[:, None] + (z_cap - self.z_c[:, None]) * kc
            if p.cap_flat > 0:  # level at z_cap from cap_flat of the way in: its middle exactly flat
                z_rows = np.where(kc >= p.cap_flat, z_cap,
                                  self.z_c[:, None] + (z_cap - self.z_c[:, None]) * kc / p.cap_flat)
            parts.append(np.stack([self.rho_c[:, None] * (1 - kc), z_rows], -1))
            top_pole = z_cap
        else:
            a = 0.5 * np.pi + np.pi * np.arange(1, 4) / 4  # lip: half circle facing the opening
            wl = 0.5 * p.wall
            parts.append(np.stack([self.rho_c[:, None] + wl * np.cos(a), self.z_c[:, None] - wl + wl * np.sin(a)], -1))
            tau_i = np.arange(0, _NT + 1) / _NT  # from the lip's lower end back to the ellipse
            inner_top = top_end + tau_i[None, :, None] * (top_start - top_end)
            inner_top[..., 1] += p.vamp_bulge * length * 4 * tau_i * (1 - tau_i) - p.wall
            parts.append(inner_top)
            xi = cx + self.rho_i[:, None] * ct
            phi_i = 0.5 * np.pi * (1 - np.arange(1, _NE + 1) / _NE)
            h_i = self.z_e[:, None] - p.wall - self.z_st(xi)
            ri = self.r_i[:, None]
            parts.append(np.stack([self.rho_o[:, None] - r + ri * np.cos(phi_i), self.z_st(xi) + h_i * np.sin(phi_i)], -1))
            ki = 1 - np.arange(1, _NB) / _NB
            parts.append(with_z(self.rho_i[:, None] * ki, self.z_st))  # insole
            top_pole = float(self.z_st(cx))
        prof = np.concatenate(parts, axis=1)
        return prof, cx + prof[..., 0] * ct, float(self.z_b(cx)), top_pole, {"heel_top": heel_top}

    def mesh(self, capped: bool) -> tuple[Mesh, dict[str, np.ndarray]]:
        prof, x, z0, z1, extra = self.profiles(capped)
        y = prof[..., 0] * np.sin(self.theta)[:, None]
        cols = np.stack([x, y, prof[..., 1]], axis=-1)
        cx = self.c[0]
        surf = grid_surface(cols, np.array([cx, 0.0, z0]), np.array([cx, 0.0, z1]))
        return surf.mesh, extra


def build_shoe(p: ShoeParams, seed: int = -1) -> Instance:
    """The shoe of parameters ``p`` (true mesh, envelope with the collar closed, keypoints)."""
    shoe = _Shoe(p)
    if shoe.problem is not None:
        raise ValueError(f"invalid shoe parameters: {shoe.problem}")
    mesh, extra = shoe.mesh(capped=False)
    envelope, _ = shoe.mesh(capped=True)
    keypoints = {
        "toe": np.array([shoe.toe_tip[0], shoe.toe_tip[1], float(shoe.z_b(shoe.toe_tip[0]))]),
        "heel_bottom": np.array([-p.length / 2, 0.0, float(shoe.z_b(-p.length / 2)) if p.heel_rise > 0 else 0.0]),
        "heel_top": extra["heel_top"],
        "tongue": shoe.tongue,
    }
    params = asdict(p)
    if p.world == "classic":
        params = {k: params[k] for k in _CLASSIC_FIELDS}
    params = {k: (list(v) if isinstance(v, tuple) else v) for k, v in params.items()}
    params = {k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in params.items()}
    return Instance("shoe", int(seed), params, mesh, envelope, keypoints, p.color)
