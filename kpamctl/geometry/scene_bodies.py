"""The static scene of a task spec as world-frame collision bodies."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol

import numpy as np

from kpamctl.errors import GeometryError
from kpamctl.geometry.bodies import Body, bodies_from_primitive


class SceneSource(Protocol):
    """What the scene's bodies are built from (a ``kpamctl.spec.model.TaskSpec``): its scene
    objects by name (each a ``kind`` with ``primitives()`` and a world pose ``T_world_object``) and
    the spec file, whose folder relative mesh paths start from. Geometry sits below the spec.
    Read-only members, so that the frozen ``TaskSpec`` satisfies it."""

    @property
    def scene(self) -> dict[str, Any]: ...
    @property
    def file(self) -> Path: ...


def scene_bodies(spec: SceneSource) -> list[Body]:
    """Every scene object's convex pieces placed in the world (metres)."""
    out: list[Body] = []
    for name, obj in spec.scene.items():
        if not np.isfinite(obj.T_world_object).all():
            raise GeometryError(f"{spec.file}: scene object '{name}' has a non-finite pose")
        for prim in obj.kind.primitives():
            out.extend(bodies_from_primitive(prim, name, obj.T_world_object, base_dir=spec.file.parent))
    return out
