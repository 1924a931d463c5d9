"""RGBD frame files (``frame.npz``): loading with validation, and back-projection to the world.

A frame holds only what a sensor gives (``docs/synthetic-world.md``, "Frame and truth files"):

- ``rgb`` uint8 H×W×3; ``depth`` float H×W in metres, 0 = no return;
- ``K`` 3×3 pinhole intrinsics (pixels); ``T_world_camera`` 4×4 camera pose in the world
  (OpenCV camera frame: x right, y down, z forward; metres);
- optional ``mask`` integer H×W instance ids (0 = background) and ``instance`` (the id of the
  object to manipulate), both or neither.

Pixel (u, v) has its centre at integer coordinates: its ray is ``K⁻¹ [u, v, 1]``.

Ground truth of synthetic frames lives in ``<stem>.truth.npz`` next to the frame. Nothing here
opens it: :func:`load_frame` refuses such a path, so no caller on the perception path can read
ground truth by mistake.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kpamctl.errors import FrameError
from kpamctl.transforms import rigid_problem
from kpamctl.limits import FOCAL_LENGTH_RANGE_PX, MAX_COORDINATE_M, MAX_FRAME_PIXELS

if TYPE_CHECKING:
    from kpamctl.npz_io import ArrayHeader

#: A median depth (metres) above this means the file is in millimetres.
MAX_MEDIAN_DEPTH_M = 20.0
#: Tolerance on RᵀR = I and det R = 1 for the camera pose.
TRUTH_SUFFIX = ".truth.npz"
REQUIRED_KEYS = ("rgb", "depth", "K", "T_world_camera")
OPTIONAL_KEYS = ("mask", "instance")
#: Bytes per pixel an image array may hold (rgb: 3 × uint8; depth, mask: up to 8-byte numbers).
_MAX_BYTES_PER_PIXEL = {"rgb": 3, "depth": 8, "mask": 8}


@dataclass(frozen=True, eq=False)
class Frame:
    """A validated RGBD frame. ``depth`` float32 metres (0 = no return); ``K`` float64 3×3;
    ``T_world_camera`` float64 4×4; ``mask`` int64 H×W or None; ``instance`` int or None."""

    path: Path
    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    T_world_camera: np.ndarray
    mask: np.ndarray | None = None
    instance: int | None = None

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return int(self.depth.shape[1]), int(self.depth.shape[0])

    def camera_points(self, pixels_uv: np.ndarray) -> np.ndarray:
        """Camera-frame points (P×3, m) of integer pixels ``pixels_uv`` (P×2, u, v) from their depth."""
        u, v = pixels_uv[:, 0], pixels_uv[:, 1]
        z = self.depth[v, u].astype(np.float64)
        fx, fy, cx, cy = self.K[0, 0], self.K[1, 1], self.K[0, 2], self.K[1, 2]
        x = (u - cx - self.K[0, 1] * (v - cy) / fy) / fx * z
        return np.stack([x, (v - cy) / fy * z, z], axis=1)

    def world_points(self, pixels_uv: np.ndarray) -> np.ndarray:
        """World points (P×3, m) of integer pixels ``pixels_uv`` (P×2, u, v) with a depth return."""
        pc = self.camera_points(pixels_uv)
        return pc @ self.T_world_camera[:3, :3].T + self.T_world_camera[:3, 3]

    def valid_pixels(self, where: np.ndarray | None = None) -> np.ndarray:
        """Pixels (P×2 int, u, v) with a depth return, optionally only where ``where`` (bool H×W)."""
        sel = self.depth > 0
        if where is not None:
            sel &= where
        v, u = np.nonzero(sel)
        return np.stack([u, v], axis=1)


def is_truth_path(path: str | os.PathLike[str]) -> bool:
    """True for ground-truth files (``*.truth.npz``), which the perception path never opens."""
    return Path(path).name.endswith(TRUTH_SUFFIX)


def _fail(path: Path, key: str, message: str) -> FrameError:
    return FrameError(f"{path}: '{key}': {message}")


def load_frame(path: str | os.PathLike[str]) -> Frame:
    """Load and validate ``frame.npz`` (or a capture folder: :mod:`kpamctl.perception.capture`);
    :class:`FrameError` (exit 3) naming the file and the key.

    Checks: required keys; every array's declared size before it is read (at most
    MAX_FRAME_PIXELS pixels); shapes and dtypes; depth finite, ≥ 0, within MAX_COORDINATE_M and in
    metres (median of the returns ≤ :data:`MAX_MEDIAN_DEPTH_M`); ``K`` a pinhole with focal lengths
    in FOCAL_LENGTH_RANGE_PX, skew at most fx and the principal point inside the image;
    ``T_world_camera`` rigid (orthonormal R with det +1, last row [0, 0, 0, 1]) and within
    MAX_COORDINATE_M; ``mask`` and ``instance`` together, the instance present in the mask.
    """
    p = Path(path)
    if is_truth_path(p):
        raise FrameError(f"{p}: this is a ground-truth file; give the frame itself (…/frame.npz), not {TRUTH_SUFFIX}")
    if (p / "metadata.yaml").is_file():
        raise FrameError(f"{p}: a ROS 2 bag; convert the moment to plan with into a frame first "
                         "(kpamctl frame import BAG --pose POSE.json -o frame.npz)")
    if p.is_dir():  # a capture folder of images and a camera JSON (kpamctl.perception.capture)
        from kpamctl.perception.capture import read_capture

        data = read_capture(p)
    elif not p.is_file():
        raise FrameError(f"{p}: frame file not found")
    else:
        data = _read_arrays(p)
    return validate_arrays(p, data)


def validate_arrays(p: Path, data: dict[str, np.ndarray]) -> Frame:
    """The :class:`Frame` of a frame's arrays read from ``p`` (a file or a capture folder), checked
    as :func:`load_frame` says."""
    for key in REQUIRED_KEYS:
        if key not in data:
            raise _fail(p, key, f"missing; a frame needs {', '.join(REQUIRED_KEYS)} (and optionally mask + instance)")
    depth = _depth(p, data["depth"])
    h, w = depth.shape
    rgb = _rgb(p, data["rgb"], (h, w))
    K = _intrinsics(p, data["K"], (w, h))
    T = _pose(p, data["T_world_camera"])
    mask, instance = _mask(p, data, (h, w))
    return Frame(p, rgb, depth, K, T, mask, instance)


def _read_arrays(p: Path) -> dict[str, np.ndarray]:
    """The frame's arrays (:data:`REQUIRED_KEYS`, :data:`OPTIONAL_KEYS`; no other is read), each
    read only once its header shows it within bounds (:func:`_header_problem`): a lying or huge
    header is refused before its data is inflated."""
    from kpamctl.npz_io import NpzError, npz_headers, npz_read

    keys = REQUIRED_KEYS + OPTIONAL_KEYS
    try:
        headers = npz_headers(p)
    except NpzError as exc:
        raise FrameError(f"{p}: {exc}") from None
    for key in keys:
        problem = _header_problem(key, headers[key]) if key in headers else None
        if problem:
            raise _fail(p, key, problem)
    try:
        return npz_read(p, keys)
    except NpzError as exc:
        raise FrameError(f"{p}: {exc}") from None


def _header_problem(key: str, head: "ArrayHeader") -> str | None:
    """Why the array ``key`` is too large to read, from its header: an image (rgb, depth, mask)
    of more than MAX_FRAME_PIXELS pixels or more than its bytes per pixel, another array of more
    than 16 values of 8 bytes (K, T_world_camera, instance); None when it is within bounds."""
    per_pixel = _MAX_BYTES_PER_PIXEL.get(key)
    if per_pixel is None:
        limit = 16 * 8
    else:
        pixels = int(np.prod(head.shape[:2], dtype=object))
        if pixels > MAX_FRAME_PIXELS:
            return f"declares {'×'.join(map(str, head.shape[:2]))} pixels, more than the limit of {MAX_FRAME_PIXELS}"
        limit = per_pixel * MAX_FRAME_PIXELS
    if head.nbytes > limit:
        return f"declares shape {head.shape} of {head.dtype} ({head.nbytes} bytes), more than the {limit} bytes it may hold"
    return None


def _depth(p: Path, depth: np.ndarray) -> np.ndarray:
    if depth.ndim != 2 or min(depth.shape) < 1:
        raise _fail(p, "depth", f"must be an H×W array, got shape {depth.shape}")
    if not np.issubdtype(depth.dtype, np.floating):
        raise _fail(p, "depth", f"must be float metres (0 = no return), got dtype {depth.dtype}")
    if not np.isfinite(depth).all():
        raise _fail(p, "depth", "has non-finite values (NaN/inf); use 0 for pixels without a return")
    if (depth < 0).any():
        raise _fail(p, "depth", "has negative values; depth is metres ≥ 0 (0 = no return)")
    if depth.max() > MAX_COORDINATE_M:
        raise _fail(p, "depth", f"has depths up to {float(depth.max()):.4g} m, beyond the {MAX_COORDINATE_M:g} m any position may be")
    returns = depth[depth > 0]
    if returns.size == 0:
        raise _fail(p, "depth", "has no pixel with a depth return")
    median = float(np.median(returns))
    if median > MAX_MEDIAN_DEPTH_M:
        raise _fail(p, "depth", f"depth looks like millimetres (median {median:.4g}); depth must be in metres")
    return depth.astype(np.float32, copy=False)


def _rgb(p: Path, rgb: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    if rgb.shape != (*hw, 3):
        raise _fail(p, "rgb", f"must be H×W×3 matching depth {hw[0]}×{hw[1]}, got shape {rgb.shape}")
    if rgb.dtype != np.uint8:
        raise _fail(p, "rgb", f"must be uint8, got dtype {rgb.dtype}")
    return rgb


def _intrinsics(p: Path, K: np.ndarray, wh: tuple[int, int]) -> np.ndarray:
    if K.shape != (3, 3) or not np.issubdtype(K.dtype, np.number):
        raise _fail(p, "K", f"must be a numeric 3×3 intrinsics matrix, got shape {K.shape}, dtype {K.dtype}")
    K = K.astype(np.float64)
    if not np.isfinite(K).all():
        raise _fail(p, "K", "has non-finite values")
    w, h = wh
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    if not (fx > 0 and fy > 0):
        raise _fail(p, "K", f"is not a pinhole: focal lengths must be positive, got fx={fx:.4g}, fy={fy:.4g}")
    lo, hi = FOCAL_LENGTH_RANGE_PX
    if not (lo <= fx <= hi and lo <= fy <= hi):
        raise _fail(p, "K", f"focal lengths fx={fx:.4g}, fy={fy:.4g} must be {lo:g}–{hi:g} pixels")
    if abs(K[0, 1]) > fx:
        raise _fail(p, "K", f"skew K[0, 1] = {K[0, 1]:.4g} is larger than fx = {fx:.4g}")
    if not (0 <= cx <= w - 1 and 0 <= cy <= h - 1):
        raise _fail(p, "K", f"principal point ({cx:.4g}, {cy:.4g}) lies outside the {w}×{h} image")
    if abs(K[1, 0]) > 0 or abs(K[2, 0]) > 0 or abs(K[2, 1]) > 0 or abs(K[2, 2] - 1) > 1e-9:
        raise _fail(p, "K", "is not a pinhole: the last row must be [0, 0, 1] and K[1, 0] = 0")
    return K


def _pose(p: Path, T: np.ndarray) -> np.ndarray:
    if T.shape != (4, 4) or not np.issubdtype(T.dtype, np.number):
        raise _fail(p, "T_world_camera", f"must be a numeric 4×4 transform, got shape {T.shape}, dtype {T.dtype}")
    T = T.astype(np.float64)
    if not np.isfinite(T).all():
        raise _fail(p, "T_world_camera", "has non-finite values")
    problem = rigid_problem(T)
    if problem:
        raise _fail(p, "T_world_camera", problem)
    far = float(np.abs(T[:3, 3]).max())
    if far > MAX_COORDINATE_M:
        raise _fail(p, "T_world_camera", f"places the camera {far:.4g} m out, beyond the ±{MAX_COORDINATE_M:g} m any position may be")
    return T


def _mask(p: Path, data: dict[str, np.ndarray], hw: tuple[int, int]) -> tuple[np.ndarray | None, int | None]:
    has_mask, has_inst = "mask" in data, "instance" in data
    if has_mask != has_inst:
        missing = "instance" if has_mask else "mask"
        raise _fail(p, missing, "missing: mask and instance go together (the instance id names the object in the mask)")
    if not has_mask:
        return None, None
    mask, inst = data["mask"], data["instance"]
    if mask.shape != hw:
        raise _fail(p, "mask", f"must be H×W matching depth {hw[0]}×{hw[1]}, got shape {mask.shape}")
    if not (np.issubdtype(mask.dtype, np.integer) or mask.dtype == np.bool_):
        raise _fail(p, "mask", f"must hold integer instance ids, got dtype {mask.dtype}")
    if inst.size != 1 or not np.issubdtype(inst.dtype, np.integer):
        raise _fail(p, "instance", f"must be one integer id, got shape {inst.shape}, dtype {inst.dtype}")
    instance = int(inst.reshape(()))
    mask = mask.astype(np.int64)
    if not (mask == instance).any():
        raise _fail(p, "instance", f"no object: id {instance} does not occur in the mask")
    return mask, instance
