"""``container``: an open box — a floor and four walls of thickness ``wall`` around ``inner`` [x, y, z].

The pose is the centre of the floor's underside. Anchors (z up): ``floor_center`` on the inner floor
surface, ``center`` in the middle of the inner volume, ``rim_center`` at the height of the rim.
"""

from __future__ import annotations

import numpy as np

from kpamctl.scene.base import Face, Primitive, SceneKind
from kpamctl.transforms import translation


class Container(SceneKind):
    key = "container"

    def _anchors(self) -> dict[str, np.ndarray]:
        _, _, height = self.params["inner"]
        wall = self.params["wall"]
        return {
            "floor_center": translation([0.0, 0.0, wall]),
            "center": translation([0.0, 0.0, wall + height / 2]),
            "rim_center": translation([0.0, 0.0, wall + height]),
        }

    def faces(self) -> dict[str, Face]:
        ix, iy, _ = self.params["inner"]
        return {"floor_center": Face((-ix / 2, -iy / 2), (ix / 2, iy / 2))}

    def primitives(self) -> list[Primitive]:
        ix, iy, h = self.params["inner"]
        w = self.params["wall"]
        z = w + h / 2
        return [
            Primitive("floor", "box", (ix + 2 * w, iy + 2 * w, w), translation([0.0, 0.0, w / 2])),
            Primitive("wall_px", "box", (w, iy + 2 * w, h), translation([ix / 2 + w / 2, 0.0, z])),
            Primitive("wall_nx", "box", (w, iy + 2 * w, h), translation([-ix / 2 - w / 2, 0.0, z])),
            Primitive("wall_py", "box", (ix, w, h), translation([0.0, iy / 2 + w / 2, z])),
            Primitive("wall_ny", "box", (ix, w, h), translation([0.0, -iy / 2 - w / 2, z])),
        ]

    def inner_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corner of the inner volume (floor top to rim), object frame, metres."""
        ix, iy, h = self.params["inner"]
        w = self.params["wall"]
        return np.array([-ix / 2, -iy / 2, w]), np.array([ix / 2, iy / 2, w + h])
