"""The wide shoe world: design families and modifiers drawn on top of a classic shoe, and the
geometry helpers they need (rocker sole, heel tab).

A wide shoe starts from the classic parameters of its seed (:func:`kpamctl.synth.shoe.sample_shoe_params`
with ``world="classic"``) and replaces some of them. The family and every extra parameter come
from their own random stream, so the classic stream is untouched. Functions here work on plain
dictionaries of :class:`~kpamctl.synth.shoe.ShoeParams` fields (metres, radians; ratios
dimensionless) so that this module does not import the generator.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from kpamctl.synth.mesh_utils import smoothstep

#: Design families of the wide world and their probabilities.
FAMILIES: dict[str, float] = {"classic": 0.28, "boot": 0.15, "high_top": 0.15, "low": 0.15, "stylised": 0.27}
#: Modifiers (applied to every family but ``classic``) and their probabilities.
MODIFIERS: dict[str, float] = {"rocker": 0.25, "platform": 0.2, "narrow_collar": 0.25, "heel_tab": 0.3}
#: Toe shapes only the stylised family uses (super-ellipse exponents ahead of the ball).
STYLISED_TOES: dict[str, float] = {"sharp": 1.15, "chisel": 6.0}
#: Families that never get a heel tab (a boot's shaft top is its ``heel_top``).
_NO_TAB = ("boot",)
#: Largest collar height of a boot at the back above ground, metres (the shaft top stays ≤ 0.22 m).
BOOT_MAX_HEIGHT = 0.215

#: Fraction of the way from the collar to the axis from which a wide shoe's collar cap (the
#: envelope) is level: the classic cap, a cone of straight lines to its pole, has sliver
#: triangles near the pole lying almost on one tilted plane, which open3d's self-intersection
#: test misreads as crossing on some shoes; exactly level ones it reads right.
CAP_FLAT = 0.4

Draw = dict[str, Any]


def draw_family(rng: np.random.Generator) -> str:
    """One family name, drawn with the probabilities of :data:`FAMILIES`."""
    names = list(FAMILIES)
    return names[int(rng.choice(len(names), p=np.array(list(FAMILIES.values()))))]


def draw_modifiers(rng: np.random.Generator, family: str) -> tuple[str, ...]:
    """The modifiers of a shoe of ``family``, each drawn with its own probability."""
    draws = rng.random(len(MODIFIERS))
    if family == "classic":
        return ()
    return tuple(m for (m, prob), u in zip(MODIFIERS.items(), draws)
                 if u < prob and not (m == "heel_tab" and family in _NO_TAB))


def _boot(rng: np.random.Generator, base: Draw) -> Draw:
    """A boot: a near-vertical shaft 0.12–0.215 m high at the back, front of the collar close to it."""
    return {"heel_height": rng.uniform(0.12, BOOT_MAX_HEIGHT), "tongue_rise": rng.uniform(-0.01, 0.01),
            "collar_dip": rng.uniform(0.004, 0.012), "toe_box": rng.uniform(0.03, 0.05),
            "collar_front": rng.uniform(0.25, 0.35)}


def _high_top(rng: np.random.Generator, base: Draw) -> Draw:
    """A high-top: collar 0.11–0.14 m high at the back (over the ankle)."""
    return {"heel_height": rng.uniform(0.11, 0.14), "tongue_rise": rng.uniform(0.0, 0.02),
            "collar_dip": rng.uniform(0.005, 0.015)}


def _low(rng: np.random.Generator, base: Draw) -> Draw:
    """A low sneaker or loafer: collar 0.05–0.065 m high at the back, a thinner sole."""
    return {"heel_height": rng.uniform(0.05, 0.065), "sole_thickness": rng.uniform(0.010, 0.02),
            "heel_drop": rng.uniform(0.0, 0.006), "tongue_rise": rng.uniform(0.005, 0.02),
            "collar_dip": rng.uniform(0.004, 0.012), "toe_box": rng.uniform(0.022, 0.04)}


def _stylised(rng: np.random.Generator, base: Draw) -> Draw:
    """Stylised: a narrow, normal or wide last, a long exaggerated toe, a high or flat toe box."""
    last = ("narrow", "normal", "wide")[int(rng.integers(3))]
    ratio = {"narrow": (0.28, 0.34), "normal": (0.34, 0.42), "wide": (0.42, 0.48)}[last]
    ball = rng.uniform(*ratio) * base["length"]
    toes = ("sharp", "pointed", "round", "square", "chisel")
    return {"ball_width": ball, "heel_width": rng.uniform(0.55, 0.85) * ball,
            "ball_x": rng.uniform(0.05, 0.15) * base["length"], "toe_shape": toes[int(rng.integers(len(toes)))],
            "toe_offset": rng.uniform(-0.12, 0.12) * ball, "toe_box": rng.uniform(0.018, 0.05),
            "toe_spring": rng.uniform(0.005, 0.03), "heel_height": rng.uniform(0.06, 0.12),
            "vamp_bulge": rng.uniform(0.0, 0.12), "last": last}


_FAMILY_DRAWS: dict[str, Callable[[np.random.Generator, Draw], Draw]] = {
    "classic": lambda rng, base: {}, "boot": _boot, "high_top": _high_top, "low": _low, "stylised": _stylised,
}


def _rocker(rng: np.random.Generator, p: Draw) -> Draw:
    """A rocker sole: the outsole curves up towards the toe (from behind the ball) and the heel."""
    return {"toe_spring": rng.uniform(0.02, 0.035), "spring_lead": rng.uniform(0.05, 0.15) * p["length"],
            "heel_rise": rng.uniform(0.004, 0.012), "heel_rise_length": rng.uniform(0.12, 0.22) * p["length"]}


def _platform(rng: np.random.Generator, p: Draw) -> Draw:
    """A thick (platform) sole 0.030–0.045 m; the collar rises with it (a boot's stays ≤ 0.215 m)."""
    sole = rng.uniform(0.030, 0.045)
    height = p["heel_height"] + sole - p["sole_thickness"]
    if p["family"] == "boot":
        height = min(height, BOOT_MAX_HEIGHT)
    return {"sole_thickness": sole, "heel_height": height}


def _narrow_collar(rng: np.random.Generator, p: Draw) -> Draw:
    """A small collar opening (slip-ons, closed high-tops)."""
    return {"collar_front": rng.uniform(0.2, 0.26), "collar_side": rng.uniform(0.5, 0.68)}


def _heel_tab(rng: np.random.Generator, p: Draw) -> Draw:
    """A pull tab rising 0.012–0.03 m above the heel counter at the back, 0.015–0.03 m wide."""
    return {"tab_height": rng.uniform(0.012, 0.03), "tab_width": rng.uniform(0.015, 0.03)}


_MODIFIER_DRAWS: dict[str, Callable[[np.random.Generator, Draw], Draw]] = {
    "rocker": _rocker, "platform": _platform, "narrow_collar": _narrow_collar, "heel_tab": _heel_tab,
}


def draw_wide(rng: np.random.Generator, base: Draw, family: str, modifiers: tuple[str, ...]) -> Draw:
    """Replacement parameters for the classic shoe ``base`` making it a ``family`` shoe with
    ``modifiers``: every modifier's numbers are drawn (in :data:`MODIFIERS` order), so one draw
    consumes the same amount of ``rng`` whatever the outcome."""
    out: Draw = {"world": "wide", "family": family, "modifiers": modifiers, "cap_flat": CAP_FLAT}
    out.update(_FAMILY_DRAWS[family](rng, base))
    for name, draw in _MODIFIER_DRAWS.items():
        values = draw(rng, {**base, **out})
        if name in modifiers:
            out.update(values)
    return out


# --- geometry helpers ----------------------------------------------------------------------------


def heel_rise(x: np.ndarray | float, length: float, rise: float, rise_length: float) -> np.ndarray:
    """Rise (metres) of a rocker outsole towards the heel at x: ``rise`` at the heel tip (−L/2),
    falling quadratically to 0 at ``rise_length`` metres ahead of it."""
    t = np.clip((-0.5 * length + rise_length - np.asarray(x)) / rise_length, 0.0, 1.0)
    return rise * t * t


def tab_lift(theta: np.ndarray, rho: np.ndarray, height: float, width: float) -> np.ndarray:
    """Height (metres) of a heel tab above the counter for columns at angles ``theta`` (radians,
    π at the back) whose outer wall is ``rho`` metres from the loft axis: ``height`` over the
    middle of the tab, falling smoothly to 0 at ``width``/2 metres (along the wall) from the back."""
    s = np.asarray(rho) * (np.pi - np.abs(np.asarray(theta)))
    return height * smoothstep((0.5 * width - s) / (0.3 * width))
