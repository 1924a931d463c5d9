"""``box``: a box of full extents ``size`` [x, y, z] metres, centred on its pose."""

from __future__ import annotations

import numpy as np

from kpamctl.scene.base import Face, Primitive, SceneKind
from kpamctl.transforms import translation


class Box(SceneKind):
    key = "box"

    def _anchors(self) -> dict[str, np.ndarray]:
        sx, sy, sz = self.params["size"]
        return {"center": np.eye(4), "top_center": translation([0.0, 0.0, sz / 2])}

    def faces(self) -> dict[str, Face]:
        sx, sy, _ = self.params["size"]
        return {"top_center": Face((-sx / 2, -sy / 2), (sx / 2, sy / 2))}

    def primitives(self) -> list[Primitive]:
        return [Primitive("box", "box", tuple(self.params["size"]), np.eye(4))]
