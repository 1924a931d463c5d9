"""Object categories kpamctl knows: one data record per category (:class:`Category`) — its semantic
keypoints (kPAM's sets) and what they mean, plausible size and mass, perception's voxel size, the
grasp strategy, the default scene spec and where its procedural generator lives — in the table
:data:`CATEGORIES`, which everything else reads.

A new category is a record, a generator and trained weights (docs/tutorial-add-a-category.md): add
the record here, or ship it in your own package under the entry-point group ``kpamctl.categories``
(``[project.entry-points."kpamctl.categories"] can = "mypkg.can:CATEGORY"``), or call
:func:`register_category` from Python before using it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # numpy only where a function measures points: the CLI reads this table at start-up
    import numpy as np

from kpamctl.limits import OBJECT_SIZE_SLACK


@dataclass(frozen=True)
class Category:
    """An object category: the keypoints its perception models predict, each with its meaning."""

    name: str
    keypoints: dict[str, str]
    description: str
    extent_m: tuple[float, float] = (0.0, float("inf"))
    """Plausible range (m) of the largest horizontal dimension of the *observed* object (its points
    seen in one frame, so at most the true size): outside it, the object is not of this category."""
    mass_kg: float = 0.3
    """A plausible mass (kg) of an instance: what the simulator gives the true object and what a
    grasp must hold against gravity."""
    sole_axis: tuple[str, str] | None = None
    """Keypoints (rear, front) along a sole whose top edge stands proud of the rest (a shoe's welt):
    perception finds that edge's height in the depth points (:mod:`kpamctl.perception.sole_line`)."""
    voxel_size_m: float = 0.006
    """Edge (m) of the voxels of perception's 32³ grid for this category (the grid spans 32 of
    them): what the networks are trained and run at."""
    default_spec: str = ""
    """The task spec whose scene datasets of this category render by default: a file name of
    kpamctl's specs/, or a path (a category from another package names its own)."""
    rim_grasp: bool = False
    """Grasped by the rim from above (fingers straddling a wall near the top) when a top-down rim
    grasp exists, else across the body (docs/grasping.md)."""
    rim_avoid: str | None = None
    """A keypoint rim grasps keep away from (a mug's handle), or None."""
    rim_axis: str | None = None
    """A keypoint on the axis rim grasps turn about (a mug's rim centre), or None: the completed
    voxels' centroid then."""
    body_grasp_avoid: str | None = None
    """A keypoint that grasps across the body do not close towards (a mug's handle: fingers closing
    along it squeeze the handle with the body), or None. Its horizontal direction is taken from
    ``rim_axis`` (else the centroid); :data:`kpamctl.grasp.antipodal.AVOID_DEG` says how far."""
    generator: str = ""
    """``module:function`` of the procedural generator: ``function(seed: int, world: str)`` returns
    a :class:`kpamctl.synth.instance.Instance` of this category; "" for a category with none (its
    objects then come only from meshes, ``--mesh``/``--meshes``)."""
    template: str = ""
    """``module:function`` returning the category's canonical template instance (no arguments; the
    template-registration baseline's object), or ""."""
    weights_dir: str = ""
    """Folder of the category's trained weights (``<name>_keypoints.pt`` …, from ``kpamctl train``);
    "" for the ones shipped in kpamctl (``kpamctl/perception/weights``). A category from another
    package points at the weights it ships."""


CATEGORIES: dict[str, Category] = {
    "mug": Category(
        name="mug",
        keypoints={
            "bottom_center": "centre of the mug's bottom (outer base), on the body axis",
            "top_center": "centre of the rim opening, on the body axis",
            "handle_center": "centre of the handle loop",
        },
        description="mugs: a body of revolution with one handle",
        extent_m=(0.03, 0.20),  # bodies 6–13 cm across plus a handle of ≤ 4.5 cm
        mass_kg=0.30,  # a ceramic mug
        voxel_size_m=0.006,  # a 19.2 cm cube
        default_spec="mug_in_box.yaml",
        # rim grasps measured on mugs (plan_bench mug_in_box 1.000)
        rim_grasp=True,
        rim_avoid="handle_center",
        rim_axis="top_center",
        body_grasp_avoid="handle_center",
        generator="kpamctl.synth.mug:make_mug",
        template="kpamctl.synth.mug:template_mug",
    ),
    "shoe": Category(
        name="shoe",
        keypoints={
            "toe": "front-most point of the sole at the outsole's bottom edge (raised by the toe spring)",
            "heel_bottom": "rear-most point of the sole at the outsole's bottom edge (ground level unless the sole rockers up at the heel)",
            "heel_top": "top of the heel counter, at the back of the collar",
            "tongue": "top of the tongue, front of the collar opening",
        },
        description="shoes: a sole outline with a lofted upper and a collar opening",
        extent_m=(0.15, 0.36),  # 22–32 cm long; a view may foreshorten or clip a little
        mass_kg=0.40,  # a light shoe
        sole_axis=("heel_bottom", "toe"),
        voxel_size_m=0.0125,  # a 40 cm cube
        default_spec="shoe_on_shelf.yaml",
        # no rim grasps: on a perceived shoe the rim grasps found (its collar) put a finger inside it
        # on a wall perception places a voxel off; antipodal grasps across the body instead
        rim_grasp=False,
        generator="kpamctl.synth.shoe:make_shoe",
        template="kpamctl.synth.shoe:template_shoe",
    ),
}

ENTRY_POINT_GROUP = "kpamctl.categories"
"""The entry-point group through which installed packages add categories (each entry names a
:class:`Category` object)."""
PLUGIN_ERRORS: list[str] = []
"""Why an entry point of :data:`ENTRY_POINT_GROUP` was not registered, one line each (the CLI
prints them as warnings)."""


def category_problems(category: Category) -> list[str]:
    """What makes ``category`` unusable as a record (empty when nothing does)."""
    out = []
    if not (isinstance(category.name, str) and category.name.isidentifier()):
        out.append(f"name {category.name!r} is not an identifier")
    if not category.keypoints:
        out.append("it names no keypoints")
    lo, hi = category.extent_m
    if not 0.0 <= lo < hi:
        out.append(f"extent_m {category.extent_m} is not an increasing pair of non-negative sizes")
    if not category.mass_kg > 0.0 or not category.voxel_size_m > 0.0:
        out.append("mass_kg and voxel_size_m must be positive")
    for field_name in ("rim_avoid", "rim_axis", "body_grasp_avoid"):
        ref = getattr(category, field_name)
        if ref is not None and ref not in category.keypoints:
            out.append(f"{field_name} {ref!r} is not one of its keypoints")
    if category.sole_axis is not None and not set(category.sole_axis) <= set(category.keypoints):
        out.append(f"sole_axis {category.sole_axis} names keypoints it does not have")
    for field_name in ("generator", "template"):
        ref = getattr(category, field_name)
        if ref and ref.count(":") != 1:
            out.append(f"{field_name} {ref!r} is not of the form module:function")
    return out


def register_category(category: Category, *, replace: bool = False) -> Category:
    """Add ``category`` to :data:`CATEGORIES` (replacing one of the same name only with
    ``replace``); ValueError naming what is wrong with the record. Register before starting worker
    processes: they inherit the table."""
    problems = category_problems(category)
    if category.name in CATEGORIES and not replace:
        problems.append(f"a category named {category.name!r} exists")
    if problems:
        raise ValueError(f"category {category.name!r}: " + "; ".join(problems))
    CATEGORIES[category.name] = category
    return category


def _load_entry_points() -> None:
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        try:
            record = ep.load()
            if not isinstance(record, Category):
                raise ValueError(f"it names a {type(record).__name__}, not a kpamctl.category.Category")
            register_category(record)
        except Exception as exc:  # noqa: BLE001 - a broken plugin must not stop kpamctl: reported instead
            PLUGIN_ERRORS.append(f"category entry point {ep.name!r} ({ep.value}) not registered: {exc}")


_load_entry_points()


def horizontal_extent(points: np.ndarray) -> float:
    """Largest horizontal dimension (m) of points (P×3, world, z up): the longer side of their
    minimum-area bounding rectangle in x–y, over 5° steps of orientation."""
    import numpy as np

    xy = np.asarray(points, dtype=float)[:, :2]
    if len(xy) < 2:
        return 0.0
    xy = xy - xy.mean(axis=0)
    best = np.inf, 0.0
    for a in np.radians(np.arange(0.0, 90.0, 5.0)):
        c, s = np.cos(a), np.sin(a)
        u, v = xy @ np.array([c, s]), xy @ np.array([-s, c])
        w, h = np.ptp(u), np.ptp(v)
        if w * h < best[0]:
            best = w * h, max(w, h)
    return float(best[1])


def object_size(points: np.ndarray) -> float:
    """Metres: the larger of an object's horizontal extent (:func:`horizontal_extent`) and its
    height, from points on it (P×3, world, z up)."""
    import numpy as np

    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    return max(horizontal_extent(pts), float(np.ptp(pts[:, 2]))) if len(pts) else 0.0


def size_problem(category: str, size_m: float, *, smallest: bool = False) -> str | None:
    """Why an object of ``category`` cannot be ``size_m`` metres across (:func:`object_size`), or
    None: more than OBJECT_SIZE_SLACK × the category's largest plausible size, or (``smallest``)
    less than its smallest plausible size / OBJECT_SIZE_SLACK."""
    lo, hi = CATEGORIES[category].extent_m
    lo, hi = lo / OBJECT_SIZE_SLACK, hi * OBJECT_SIZE_SLACK
    if size_m > hi or (smallest and size_m < lo):
        bounds = f"{lo:.3g}–{hi:.3g} m" if smallest else f"at most {hi:.3g} m"
        return f"is {size_m:.3g} m across; a {category} is {bounds} (are the units metres?)"
    return None
