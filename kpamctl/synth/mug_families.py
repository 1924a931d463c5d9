"""Samplers of the "wide" mug world: which body family, handle shape and surface modifiers a
seed's mug gets, and their parameter ranges (metres, radians; :mod:`kpamctl.synth.mug`'s object
frame). The geometry they parameterise is :mod:`kpamctl.synth.mug_shapes`."""

from __future__ import annotations

import numpy as np

from kpamctl.synth.mug_shapes import FADE, PATCH_EDGE

#: Body families of the wide world and their probabilities.
FAMILIES = ("classic", "tapered", "barrel", "bellied", "stein", "flared", "waisted")
FAMILY_P = (0.31, 0.12, 0.12, 0.12, 0.11, 0.11, 0.11)
#: Handle shapes of the wide world (non-classic families) and their probabilities.
WIDE_HANDLES = ("C", "D", "ear", "square", "angular", "ring")
WIDE_HANDLE_P = (0.16, 0.16, 0.14, 0.18, 0.18, 0.18)
#: Probabilities of the orthogonal modifiers (thick walls: not for classic, always for stein).
P_THICK, P_FACETS, P_SCAN = 0.3, 0.15, 0.25
#: Probability that a non-classic body is cup- or espresso-sized (radius 25–33 mm, 55–80 mm tall:
#: real small mugs, e.g. 54 mm across and 66 mm tall, are below the classic world's sizes).
P_SMALL = 0.2


def draw_family(rng: np.random.Generator, classic: bool = True) -> str:
    """A body family drawn with :data:`FAMILY_P` (without "classic" when ``classic`` is False)."""
    names, p = (FAMILIES, FAMILY_P) if classic else (FAMILIES[1:], FAMILY_P[1:])
    return names[int(rng.choice(len(names), p=np.asarray(p) / sum(p)))]


def _family_profile(rng: np.random.Generator, family: str) -> dict:
    """radius, taper, height (metres) and the profile's bulge / flare for ``family``."""
    small = bool(rng.random() < P_SMALL)
    radius = rng.uniform(0.025, 0.033) if small else rng.uniform(0.032, 0.052)
    taper = rng.uniform(-0.08, 0.15)
    height = rng.uniform(0.055, 0.08) if small else rng.uniform(0.07, 0.13)
    out = dict(bulge=0.0, bulge_z=0.5, flare=0.0, flare_height=0.0)
    if family == "tapered":
        taper = rng.uniform(0.2, 0.42) if rng.random() < 0.6 else rng.uniform(-0.35, -0.1)
        height = rng.uniform(0.055, 0.08) if small else rng.uniform(0.06, 0.13)
    elif family == "barrel":
        out.update(bulge=radius * rng.uniform(0.08, 0.2), bulge_z=rng.uniform(0.4, 0.6))
    elif family == "bellied":
        out.update(bulge=radius * rng.uniform(0.1, 0.25), bulge_z=rng.uniform(0.2, 0.35))
    elif family == "waisted":
        out.update(bulge=-radius * rng.uniform(0.06, 0.15), bulge_z=rng.uniform(0.35, 0.6))
    elif family == "stein":
        radius, taper, height = rng.uniform(0.036, 0.05), rng.uniform(-0.06, 0.06), rng.uniform(0.12, 0.15)
    if family == "flared" or (family == "stein" and rng.random() < 0.4):
        big = family == "flared"
        out.update(flare=rng.uniform(0.003, 0.010) if big else rng.uniform(0.002, 0.005),
                   flare_height=rng.uniform(0.008, 0.025) if big else rng.uniform(0.006, 0.012))
    return dict(radius=radius, taper=taper, height=height, small_body=small and family != "stein", **out)


def draw_body(rng: np.random.Generator, family: str) -> tuple[dict, dict]:
    """(MugParams body fields, MugShape body fields) of a non-classic ``family``; lengths metres."""
    prof = _family_profile(rng, family)
    thick = family == "stein" or bool(rng.random() < P_THICK)
    wall = rng.uniform(0.008 if family == "stein" else 0.006, 0.015) if thick else rng.uniform(0.002, 0.006)
    foot = bool(rng.random() < 0.4)
    recess = rng.uniform(0.0015, 0.003) if foot else 0.0
    bottom = max(rng.uniform(0.006, 0.016) if thick else rng.uniform(0.004, 0.010), recess + 0.003)
    lip = rng.uniform(0.001, 0.004) if rng.random() < (0.6 if family == "stein" else 0.45) else 0.0
    body = dict(radius=prof.pop("radius"), taper=prof.pop("taper"), height=prof.pop("height"), wall=wall,
                bottom=bottom, fillet=rng.uniform(0.002, 0.010 if thick else 0.008), foot=foot,
                foot_recess=recess, foot_width=rng.uniform(0.005, 0.010), lip=lip,
                lip_height=rng.uniform(0.004, 0.012))
    return body, dict(family=family, thick_wall=thick, **prof)


def draw_surface(rng: np.random.Generator, z_lo: float, z_hi: float, r_min: float, wall: float,
                 band: float) -> dict:
    """MugShape's facet and scan fields: facets, noise and flattened patches placed between
    heights z_lo and z_hi (metres) away from the handle band (radians)."""
    out: dict = dict(facets=int(rng.integers(6, 15)) if rng.random() < P_FACETS else 0)
    if rng.random() >= P_SCAN:
        return out
    limit = min(0.0008, wall / 4)
    out.update(noise_amplitude=rng.uniform(0.3, 1.0) * limit, noise_seed=int(rng.integers(2**31)))
    rho_max = min(0.010, np.sqrt(2 * r_min * limit))
    patches: list[tuple[float, float, float]] = []
    for _ in range(int(rng.integers(0, 4))):
        rho = rng.uniform(0.6, 1.0) * rho_max
        lo, hi = z_lo + rho + 2 * FADE, z_hi - rho - 2 * FADE
        if hi <= lo or rho < 0.004:
            break
        theta = rng.choice([-1.0, 1.0]) * rng.uniform(band + 0.5, np.pi)
        zc = rng.uniform(lo, hi)
        if all(np.hypot(r_min * np.angle(np.exp(1j * (theta - t))), zc - z) > r + rho + 2 * PATCH_EDGE
               for t, z, r in patches):
            patches.append((float(theta), float(zc), float(rho)))
    return dict(out, patches=tuple(patches))


def draw_handle(rng: np.random.Generator, bounds, thin_span: float) -> tuple[dict, dict]:
    """(MugParams handle fields, MugShape handle fields) of a wide-world handle. ``bounds(t)``
    gives the lowest and highest attachment centre (metres) for a tube thickness t (metres);
    ``thin_span`` is the least attachment distance beyond the thickness (metres)."""
    name = WIDE_HANDLES[int(rng.choice(len(WIDE_HANDLES), p=WIDE_HANDLE_P))]
    small, near_rim = bool(rng.random() < 0.2), bool(rng.random() < 0.25)
    t = rng.uniform(0.0035, 0.006) if small else rng.uniform(0.005, 0.011)
    lo, hi = bounds(t)
    top = hi - rng.uniform(0.0, 0.08) * (hi - lo) if near_rim else lo + rng.uniform(0.6, 1.0) * (hi - lo)
    if small or name == "ring":
        bot = max(lo, top - t - rng.uniform(thin_span, thin_span + 0.025))
    else:
        bot = lo + rng.uniform(0.0, 0.4) * (hi - lo)
    reach = rng.uniform(0.010, 0.018) if small else rng.uniform(0.018, 0.035)
    width = rng.uniform(0.006, 0.010) if small else rng.uniform(0.008, 0.018)
    extra: dict = {}
    if name == "square":
        extra["handle_corner"] = max(rng.uniform(0.25, 0.45) * min(reach, 0.5 * (top - bot)), 0.8 * t)
    elif name == "angular":
        extra.update(handle_corner=max(rng.uniform(0.003, 0.006), 0.8 * t), handle_slant=rng.uniform(-0.35, 0.35),
                     handle_segments=int(rng.integers(3, 5)))
    elif name == "ring":
        rho = rng.uniform(0.006, 0.010) if small else rng.uniform(0.008, 0.016)
        neck, half = rng.uniform(0.002, 0.006), 0.5 * (top - bot)
        extra.update(handle_corner=max(rng.uniform(0.002, 0.004), 0.8 * t), handle_neck=neck, handle_ring=rho)
        reach = neck + rho + np.sqrt(max((1.25 * rho) ** 2 - half**2, (0.3 * rho) ** 2))
    handle = dict(handle_shape=name, handle_top=float(top), handle_bottom=float(bot), handle_reach=float(reach),
                  handle_thickness=t, handle_width=width,
                  handle_exponent=rng.uniform(0.45, 0.7) if name == "D" else 1.0,
                  handle_skew=rng.uniform(0.25, 0.5) if name == "ear" else 0.0,
                  handle_lift=rng.uniform(0.1, 0.3) if name == "ear" else 0.0)
    return handle, dict(small_handle=small, handle_near_rim=near_rim, **extra)
