"""A toy category, ``can``: a closed cylinder with two keypoints, the record and the generator that
docs/tutorial-add-a-category.md writes (a package would list ``CATEGORY`` under the entry-point
group ``kpamctl.categories``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kpamctl.category import Category
from kpamctl.synth.instance import Instance
from kpamctl.synth.mesh_utils import Mesh, cylinder_mesh

CATEGORY = Category(
    name="can",
    keypoints={"bottom_center": "centre of the can's base", "top_center": "centre of its lid"},
    description="cans: closed cylinders",
    extent_m=(0.04, 0.12),
    mass_kg=0.35,
    voxel_size_m=0.006,
    default_spec=str(Path(__file__).resolve().parent / "can_in_box.yaml"),
    generator="tests.toy.can:make_can",
    template="tests.toy.can:template_can",
)


def build_can(radius: float, height: float, seed: int = 0) -> Instance:
    """A can of ``radius`` and ``height`` (m) standing on z = 0, axis on z."""
    body = cylinder_mesh(radius, height, segments=40)
    mesh = Mesh(body.vertices + [0.0, 0.0, 0.5 * height], body.triangles)
    keypoints = {"bottom_center": np.zeros(3), "top_center": np.array([0.0, 0.0, height])}
    params = {"radius": radius, "height": height}
    return Instance("can", int(seed), params, mesh, mesh, keypoints, (0.7, 0.2, 0.2))


def make_can(seed: int, world: str = "wide") -> Instance:
    """The can of ``seed``: radius 28-38 mm, height 70-110 mm (one world: ``world`` is ignored)."""
    rng = np.random.default_rng(seed)
    return build_can(float(rng.uniform(0.028, 0.038)), float(rng.uniform(0.07, 0.11)), seed)


def template_can() -> Instance:
    """The mid-range can."""
    return build_can(0.033, 0.09)
