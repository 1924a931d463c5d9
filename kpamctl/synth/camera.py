"""A Primesense-Carmine-like pinhole RGBD camera looking at the workspace from a random viewpoint.

Intrinsics (default): 640×480 pixels, fx = fy = 525 px, principal point at the image centre
((W − 1)/2, (H − 1)/2); pixel (u, v) has its centre at integer coordinates, so the ray through it
is K⁻¹ [u, v, 1]. A width/height override without fx scales fx with the width.

Camera frame (OpenCV): x right, y down, z forward (optical axis). The camera sits at ``distance``
metres from its ``target`` at ``elevation_deg`` above the horizontal and ``azimuth_deg`` around the
vertical (0° = on the +x side of the target, 90° = on +y), looking at the target with the image's
"up" as close to world +z as possible.

Random draw (each field independently unless given in :class:`CameraOptions`): distance uniform
in :data:`DISTANCE_RANGE`, elevation in :data:`ELEVATION_RANGE_DEG`, azimuth in
:data:`AZIMUTH_RANGE_DEG`, target = the workspace centre moved by up to ±:data:`TARGET_JITTER`
metres in x and y.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from kpamctl.errors import InputError
from kpamctl.limits import FOCAL_LENGTH_RANGE_PX, MAX_COORDINATE_M, MAX_FRAME_PIXELS

DEFAULT_WIDTH, DEFAULT_HEIGHT, DEFAULT_FX = 640, 480, 525.0
DISTANCE_RANGE = (0.6, 1.0)  # metres
ELEVATION_RANGE_DEG = (30.0, 70.0)
AZIMUTH_RANGE_DEG = (-180.0, 180.0)
TARGET_JITTER = 0.02  # metres


@dataclass(frozen=True)
class CameraOptions:
    """Camera settings that override the random draw; ``None`` fields are drawn.

    ``distance`` m, ``elevation_deg``/``azimuth_deg`` degrees, ``width``/``height`` pixels,
    ``fx`` pixels (fy = fx), ``target`` [x, y, z] m (world).
    """

    distance: float | None = None
    elevation_deg: float | None = None
    azimuth_deg: float | None = None
    width: int | None = None
    height: int | None = None
    fx: float | None = None
    target: tuple[float, float, float] | None = None

    @classmethod
    def parse(cls, value: "CameraOptions | dict[str, Any] | None") -> "CameraOptions":
        """Options from ``None``, a dict with some of the fields, or options; InputError if bad."""
        if value is None:
            return cls()
        if isinstance(value, CameraOptions):
            opts = value
        elif isinstance(value, dict):
            known = {f.name for f in fields(cls)}
            unknown = sorted(set(value) - known)
            if unknown:
                raise InputError(f"unknown camera option(s) {unknown}; known: {sorted(known)}")
            opts = cls(**value)
        else:
            raise InputError(f"camera options must be a dict or CameraOptions, got {type(value).__name__}")
        opts._check()
        return opts

    def _check(self) -> None:
        """InputError naming the first option out of range: distance, angles and fx finite and in
        range, width/height whole pixels with at most MAX_FRAME_PIXELS in all, target a point."""
        def number(name: str, v: Any, lo: float, hi: float) -> None:
            if v is None:
                return
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v) or not lo <= v <= hi:
                raise InputError(f"camera option {name}={v!r} must be a number in [{lo:g}, {hi:g}]")

        number("distance", self.distance, 0.05, 20.0)
        number("elevation_deg", self.elevation_deg, -89.0, 89.0)
        number("azimuth_deg", self.azimuth_deg, -360.0, 360.0)
        number("fx", self.fx, *FOCAL_LENGTH_RANGE_PX)
        for name in ("width", "height"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 8 <= v <= 8192):
                raise InputError(f"camera option {name}={v!r} must be an integer number of pixels in [8, 8192]")
        pixels = (self.width or DEFAULT_WIDTH) * (self.height or DEFAULT_HEIGHT)
        if pixels > MAX_FRAME_PIXELS:
            raise InputError(f"camera options width={self.width or DEFAULT_WIDTH}, height={self.height or DEFAULT_HEIGHT} "
                             f"make {pixels} pixels, more than the limit of {MAX_FRAME_PIXELS}")
        if self.target is not None:
            t = np.asarray(self.target, dtype=float) if _numeric(self.target) else None
            if t is None or t.shape != (3,) or not np.isfinite(t).all() or np.abs(t).max() > MAX_COORDINATE_M:
                raise InputError(f"camera option target={self.target!r} must be [x, y, z] in metres "
                                 f"(within ±{MAX_COORDINATE_M:g} m)")


def _numeric(v: Any) -> bool:
    try:
        np.asarray(v, dtype=float)
        return True
    except (TypeError, ValueError):
        return False


@dataclass(frozen=True)
class Camera:
    """A resolved camera: intrinsics (pixels) and viewpoint (metres, degrees)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distance: float
    elevation_deg: float
    azimuth_deg: float
    target: tuple[float, float, float]

    @property
    def K(self) -> np.ndarray:
        """3×3 intrinsic matrix (float64)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def position(self) -> np.ndarray:
        """Camera centre in the world (metres)."""
        el, az = math.radians(self.elevation_deg), math.radians(self.azimuth_deg)
        offset = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        return np.asarray(self.target, dtype=float) + self.distance * offset

    @property
    def T_world_camera(self) -> np.ndarray:
        """4×4 pose of the (OpenCV) camera frame in the world."""
        eye = self.position
        z = np.asarray(self.target, dtype=float) - eye
        z /= np.linalg.norm(z)
        x = np.cross(z, [0.0, 0.0, 1.0])
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        T = np.eye(4)
        T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
        return T

    def to_dict(self) -> dict[str, Any]:
        return {f.name: (list(getattr(self, f.name)) if f.name == "target" else getattr(self, f.name)) for f in fields(self)}


def sample_camera(rng: np.random.Generator, target: np.ndarray, options: CameraOptions | None = None) -> Camera:
    """A camera drawn with ``rng`` around ``target`` (world, metres), fields of ``options`` kept.

    All random numbers are drawn whether or not overridden, so overriding one field leaves the
    others' draws unchanged.
    """
    o = options or CameraOptions()
    draws: dict[str, Any] = {
        "distance": rng.uniform(*DISTANCE_RANGE),
        "elevation_deg": rng.uniform(*ELEVATION_RANGE_DEG),
        "azimuth_deg": rng.uniform(*AZIMUTH_RANGE_DEG),
        "jitter": rng.uniform(-TARGET_JITTER, TARGET_JITTER, size=2),
    }
    width = o.width or DEFAULT_WIDTH
    height = o.height or DEFAULT_HEIGHT
    fx = float(o.fx) if o.fx is not None else DEFAULT_FX * width / DEFAULT_WIDTH
    if o.target is not None:
        tgt = tuple(float(v) for v in o.target)
    else:
        t = np.asarray(target, dtype=float).copy()
        t[:2] += draws["jitter"]
        tgt = tuple(float(v) for v in t)
    return Camera(
        width=int(width),
        height=int(height),
        fx=fx,
        fy=fx,
        cx=(width - 1) / 2.0,
        cy=(height - 1) / 2.0,
        distance=float(o.distance if o.distance is not None else draws["distance"]),
        elevation_deg=float(o.elevation_deg if o.elevation_deg is not None else draws["elevation_deg"]),
        azimuth_deg=float(o.azimuth_deg if o.azimuth_deg is not None else draws["azimuth_deg"]),
        target=tgt,  # type: ignore[arg-type]
    )
