"""What the command modules share: option enums and value checks (usage errors, exit 2)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Optional
from enum import Enum

import typer

from kpamctl.category import CATEGORIES



class OutputFormat(str, Enum):
    text = "text"
    json = "json"


class ModelKind(str, Enum):
    keypoints = "keypoints"
    completion = "completion"


class SchemaName(str, Enum):
    task = "task"
    solver = "solver"
    trajectory = "trajectory"
    object = "object"
    ros_trajectory = "ros_trajectory"


def _finite(value: float | None) -> float | None:
    """Typer callback: refuse NaN and infinite option values (FloatRange lets NaN through)."""
    if value is not None and not math.isfinite(value):
        raise typer.BadParameter(f"{value} is not a finite number")
    return value


def _positive(value: float | None) -> float | None:
    """Typer callback: refuse zero, negative, NaN and infinite option values."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise typer.BadParameter(f"{value} is not a positive finite number")
    return value


def _camera_options(text: str | None) -> dict | None:
    """``distance=0.8,elevation_deg=45,…`` → a dict of numbers (target as x;y;z)."""
    if not text:
        return None
    out: dict = {}
    for item in text.split(","):
        key, sep, value = item.partition("=")
        if not sep:
            raise typer.BadParameter(f"'{item}' is not KEY=VALUE", param_hint="--camera")
        try:
            numbers = tuple(float(v) for v in value.split(";"))
        except ValueError:
            raise typer.BadParameter(f"'{value}' is not a number", param_hint="--camera") from None
        if not all(math.isfinite(v) for v in numbers):
            raise typer.BadParameter(f"{key.strip()}={value}: not a finite number", param_hint="--camera")
        out[key.strip()] = numbers if key.strip() == "target" else numbers[0] if len(numbers) == 1 else numbers
    for k in ("width", "height"):
        if k in out:
            if not isinstance(out[k], float) or not out[k].is_integer():
                raise typer.BadParameter(f"{k}={out[k]}: not a whole number of pixels", param_hint="--camera")
            out[k] = int(out[k])
    return out


#: ``--category``: one of the categories :data:`kpamctl.category.CATEGORIES` defines (the help
#: lists them from that table, so a new category needs no CLI change).
CategoryOption = Annotated[str, typer.Option("--category", help=f"Object category: {', '.join(sorted(CATEGORIES))}.")]


#: ``--world``: the synthetic world procedural objects come from (:data:`kpamctl.synth.instance.WORLDS`).
WorldOption = Annotated[Optional[str], typer.Option(
    "--world", help="Synthetic world of the procedural objects: wide (default: the original families and the wider ones "
                    "real objects have) or classic (the original generator, for comparisons).")]


def _world_option(world: str | None, meshes: Path | None = None, meshes_flag: str = "--meshes") -> str:
    """The synthetic world ``--world`` names (default: the package's), a usage error (exit 2) for an
    unknown one or when the objects are the user's meshes (``meshes``), which belong to no world."""
    from kpamctl.synth.instance import DEFAULT_WORLD, WORLDS

    if world is not None and meshes is not None:
        raise typer.BadParameter(f"--world picks procedural objects; with {meshes_flag} the objects are your meshes",
                                 param_hint="--world")
    if world is not None and world not in WORLDS:
        raise typer.BadParameter(f"unknown world {world!r}; choose from {', '.join(WORLDS)}", param_hint="--world")
    return DEFAULT_WORLD if world is None else world
