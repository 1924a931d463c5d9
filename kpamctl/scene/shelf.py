"""``shelf``: horizontal boards of ``width`` (local y) × ``depth`` (local x); front edge faces local −x.

``boards`` are the heights of the boards' top surfaces above the pose (the centre of the footprint
on the floor). Anchors per board i: ``board<i>_center`` (centre of the top surface) and
``board<i>_front_edge`` (middle of its front edge); ``board_center``/``front_edge`` are the top board.
Each lies on its board's top face (``faces``): a ``support`` on it keeps the object on the board.
"""

from __future__ import annotations

import numpy as np

from kpamctl.scene.base import Face, Primitive, SceneKind
from kpamctl.transforms import translation


DEFAULT_BOARD_THICKNESS = 0.02  # metres


class Shelf(SceneKind):
    key = "shelf"

    def _anchors(self) -> dict[str, np.ndarray]:
        depth = self.params["depth"]
        out: dict[str, np.ndarray] = {}
        boards = self.params["boards"]
        for i, height in enumerate(boards):
            out[f"board{i}_center"] = translation([0.0, 0.0, height])
            out[f"board{i}_front_edge"] = translation([-depth / 2, 0.0, height])
        out["board_center"] = out[f"board{len(boards) - 1}_center"]
        out["front_edge"] = out[f"board{len(boards) - 1}_front_edge"]
        return out

    def faces(self) -> dict[str, Face]:
        width, depth = self.params["width"], self.params["depth"]
        center = Face((-depth / 2, -width / 2), (depth / 2, width / 2))
        front = Face((0.0, -width / 2), (depth, width / 2))
        out: dict[str, Face] = {}
        for i in range(len(self.params["boards"])):
            out[f"board{i}_center"], out[f"board{i}_front_edge"] = center, front
        out["board_center"], out["front_edge"] = center, front
        return out

    def primitives(self) -> list[Primitive]:
        width, depth = self.params["width"], self.params["depth"]
        t = self.params.get("board_thickness", DEFAULT_BOARD_THICKNESS)
        out = [
            Primitive(f"board{i}", "box", (depth, width, t), translation([0.0, 0.0, h - t / 2]))
            for i, h in enumerate(self.params["boards"])
        ]
        side = self.params.get("side_height")
        if side:
            for name, y in (("side_py", width / 2 + t / 2), ("side_ny", -width / 2 - t / 2)):
                out.append(Primitive(name, "box", (depth, t, side), translation([0.0, y, side / 2])))
        return out
