"""Base of the scene-object kinds: parameters from the spec, named anchor frames."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np


@dataclass(frozen=True)
class Primitive:
    """One convex solid of a scene object, in the object's frame (metres).

    ``size``: box → full extents (x, y, z); cylinder and capsule → (radius, length) along the
    primitive's z axis; sphere → (radius,); mesh → (scale,) with ``file`` the mesh path.
    """

    name: str
    kind: Literal["box", "cylinder", "sphere", "capsule", "mesh"]
    size: tuple[float, ...]
    T_object_primitive: np.ndarray
    file: str | None = None


@dataclass(frozen=True)
class Face:
    """The extent of a flat face an anchor lies on, as bounds in the anchor's own x and y (metres).

    A ``support`` on that anchor keeps the object's bottom within these bounds: on the board, not
    beside it.
    """

    lo: tuple[float, float]
    hi: tuple[float, float]


class SceneKind:
    """One kind of scene object, built from its (schema-validated) spec parameters.

    Anchor frames are 4×4 transforms in the object's own frame (metres); the world anchor is
    ``T_world_object @ anchor``. Every kind has the anchor ``origin`` (the object's pose itself).
    """

    key: ClassVar[str]

    def __init__(self, params: dict[str, Any]):
        self.params = params

    def anchors(self) -> dict[str, np.ndarray]:
        """Named anchor frames in the object frame, ``origin`` included."""
        return {"origin": np.eye(4), **self._anchors()}

    def _anchors(self) -> dict[str, np.ndarray]:
        return {}

    def faces(self) -> dict[str, Face]:
        """Anchors that lie on a bounded flat face (a box top, a shelf board) → that face's extent.
        Anchors not listed here bound no support: their plane is unlimited."""
        return {}

    def anchor_names(self) -> list[str]:
        """Names a term may use after ``OBJECT.``."""
        return list(self.anchors())

    def primitives(self) -> list[Primitive]:
        """The object's solid geometry as convex primitives (or one mesh), object frame."""
        raise NotImplementedError(f"scene kind '{self.key}' declares no geometry")

    def inner_box(self) -> tuple[np.ndarray, np.ndarray]:
        """A container's inner volume: its lower and upper corner, object frame, metres (the
        ``container`` kind overrides it; the spec's checks let terms name only containers)."""
        raise TypeError(f"scene kind '{self.key}' is not a container")
