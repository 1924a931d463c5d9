"""Camera captures as they come off real sensors: a folder of images and a camera JSON, read into
the arrays of a ``frame.npz`` (:mod:`kpamctl.perception.frame` validates them as for any frame).

A capture folder holds

- the colour image: exactly one of ``rgb`` / ``color`` / ``colour`` with suffix ``.png``,
  ``.jpg`` or ``.jpeg`` (8-bit RGB; an alpha channel is dropped, grey is repeated);
- the depth image: ``depth.png``, 16-bit (``uint16``) integers, 0 = no return;
- the camera: ``camera.json`` or ``scene_camera.json``, in one of two conventions:

  - **BOP** (``scene_camera.json``): ``{"<image id>": {"cam_K": [9, row-major], "depth_scale": s,
    "cam_R_w2c": [9], "cam_t_w2c": [3, mm]}}``; depth in millimetres = raw × s, so metres =
    raw × s / 1000; the pose ``cam_R_w2c``/``cam_t_w2c`` maps world to camera. A file with several
    image ids needs the one to read (``image_id``).
  - **open3d** (``PinholeCameraIntrinsic`` or ``PinholeCameraParameters`` JSON, as
    ``open3d.io.write_pinhole_camera_*`` writes it): ``width``, ``height``, ``intrinsic_matrix``
    (9, **column-major**), optionally inside ``intrinsic`` with an ``extrinsic`` (16,
    column-major, world → camera); ``depth_scale`` (raw units per metre, open3d's own default
    1000) may be added.

  Either may carry ``T_world_camera`` (16 numbers, row-major, camera → world), which wins over an
  extrinsic; a frame needs the camera's pose in the robot's world, so a capture with none is
  refused. ``instance`` (an id in ``mask.png``) is optional, with the mask.
- optionally ``mask.png``: integer instance ids (0 = background), with ``instance`` in the JSON.

Every malformed case is a FrameError (exit 3) naming the file and the field: a missing image or
intrinsics, a depth image that is not 16-bit, sizes that do not match, a depth scale that gives
a median depth outside 0.05–20 m (the wrong unit), an unknown convention.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from kpamctl.errors import FrameError

CAMERA_FILES = ("camera.json", "scene_camera.json")
COLOUR_STEMS = ("rgb", "color", "colour")
COLOUR_SUFFIXES = (".png", ".jpg", ".jpeg")
MEDIAN_DEPTH_RANGE_M = (0.05, 20.0)
"""Metres: a capture whose scaled median depth falls outside this is in the wrong unit."""
OPEN3D_DEPTH_SCALE = 1000.0
"""open3d's default depth scale: raw depth units per metre (millimetres)."""


def _fail(path: Path, field: str, message: str) -> FrameError:
    return FrameError(f"{path}: '{field}': {message}")


def _image(path: Path) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            im.load()
            return np.array(im)
    except (OSError, UnidentifiedImageError) as exc:
        raise FrameError(f"{path}: not a readable image ({exc})") from None


def _colour(folder: Path) -> np.ndarray:
    found = [folder / f"{s}{x}" for s in COLOUR_STEMS for x in COLOUR_SUFFIXES if (folder / f"{s}{x}").is_file()]
    if len(found) != 1:
        names = ", ".join(f"{s}.png/.jpg" for s in COLOUR_STEMS)
        what = "none" if not found else ", ".join(p.name for p in found)
        raise _fail(folder, "rgb", f"needs exactly one colour image ({names}); found {what}")
    img = _image(found[0])
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    if img.ndim != 3 or img.shape[2] not in (3, 4) or img.dtype != np.uint8:
        raise _fail(found[0], "rgb", f"must be an 8-bit RGB image, got shape {img.shape}, dtype {img.dtype}")
    return np.ascontiguousarray(img[..., :3])


def _numbers(path: Path, field: str, value: Any, count: int) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise _fail(path, field, f"must be {count} numbers") from None
    if a.size != count or not np.isfinite(a).all():
        raise _fail(path, field, f"must be {count} finite numbers, got {a.size}")
    return a


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise FrameError(f"{path}: unreadable ({exc})") from None
    except json.JSONDecodeError as exc:
        raise FrameError(f"{path}:{exc.lineno}:{exc.colno}: not valid JSON ({exc.msg})") from None


def _camera(path: Path, data: Any, image_id: str | None) -> tuple[np.ndarray, float, np.ndarray | None, dict]:
    """(K, metres per raw depth unit, T_world_camera or None, the entry read) of a camera JSON."""
    if not isinstance(data, dict):
        raise FrameError(f"{path}: a camera JSON must be an object")
    if "intrinsic_matrix" in data or "intrinsic" in data:  # open3d
        intr = data.get("intrinsic", data)
        if not isinstance(intr, dict) or "intrinsic_matrix" not in intr:
            raise _fail(path, "intrinsic.intrinsic_matrix", "missing (open3d's PinholeCameraParameters keep it under 'intrinsic')")
        K = _numbers(path, "intrinsic_matrix", intr["intrinsic_matrix"], 9).reshape(3, 3).T  # column-major
        scale = float(data.get("depth_scale", OPEN3D_DEPTH_SCALE))
        if not scale > 0:
            raise _fail(path, "depth_scale", f"must be positive (raw units per metre), got {scale}")
        T = None
        if "extrinsic" in data:
            T_cw = _numbers(path, "extrinsic", data["extrinsic"], 16).reshape(4, 4).T  # column-major, world → camera
            T = np.linalg.inv(T_cw)
        entry = data
        return K, 1.0 / scale, T if "T_world_camera" not in data else _pose(path, data), entry
    # BOP: image id → entry
    ids = [k for k, v in data.items() if isinstance(v, dict)]
    if image_id is None:
        if len(ids) != 1:
            raise _fail(path, "image id", f"holds {len(ids)} image entries ({', '.join(ids[:5])}…); name the one to read")
        image_id = ids[0]
    if image_id not in data or not isinstance(data[image_id], dict):
        raise _fail(path, str(image_id), f"no such image entry; the file has {', '.join(ids[:5]) or 'none'}")
    entry = data[image_id]
    where = f"{image_id}.cam_K"
    if "cam_K" not in entry:
        raise _fail(path, where, "missing: BOP's intrinsics (9 numbers, row-major)")
    K = _numbers(path, where, entry["cam_K"], 9).reshape(3, 3)
    scale = float(entry.get("depth_scale", 1.0))
    if not scale > 0:
        raise _fail(path, f"{image_id}.depth_scale", f"must be positive (millimetres per raw unit), got {scale}")
    T = None
    if "cam_R_w2c" in entry or "cam_t_w2c" in entry:
        R = _numbers(path, f"{image_id}.cam_R_w2c", entry.get("cam_R_w2c"), 9).reshape(3, 3)
        t = _numbers(path, f"{image_id}.cam_t_w2c", entry.get("cam_t_w2c"), 3) / 1000.0  # mm → m
        T_cw = np.eye(4)
        T_cw[:3, :3], T_cw[:3, 3] = R, t
        T = np.linalg.inv(T_cw)
    if "T_world_camera" in entry:
        T = _pose(path, entry)
    return K, scale / 1000.0, T, entry


def _pose(path: Path, entry: dict) -> np.ndarray:
    return _numbers(path, "T_world_camera", entry["T_world_camera"], 16).reshape(4, 4)


def read_capture(folder: str | Path, image_id: str | None = None) -> dict[str, np.ndarray]:
    """The frame arrays (``rgb``, ``depth`` in metres, ``K``, ``T_world_camera``, optionally
    ``mask`` and ``instance``) of the capture ``folder`` (module docstring)."""
    d = Path(folder)
    cams = [d / n for n in CAMERA_FILES if (d / n).is_file()]
    if len(cams) != 1:
        raise _fail(d, "camera", f"needs exactly one camera JSON ({' or '.join(CAMERA_FILES)}); found "
                                 f"{', '.join(p.name for p in cams) or 'none'}")
    K, metres_per_unit, T, entry = _camera(cams[0], _read_json(cams[0]), image_id)
    if T is None:
        raise _fail(cams[0], "T_world_camera", "no camera pose: give T_world_camera (16 numbers, row-major, camera → "
                                               "world) or the convention's extrinsic, so the object can be placed in the robot's world")
    rgb = _colour(d)
    depth_path = d / "depth.png"
    if not depth_path.is_file():
        raise _fail(d, "depth", "needs depth.png (16-bit, 0 = no return)")
    raw = _image(depth_path)
    if raw.ndim != 2 or raw.dtype not in (np.uint16, np.int32):
        raise _fail(depth_path, "depth", f"must be a 16-bit single-channel PNG, got shape {raw.shape}, dtype {raw.dtype}")
    depth = raw.astype(np.float64) * metres_per_unit
    if depth.shape != rgb.shape[:2]:
        raise _fail(depth_path, "depth", f"is {depth.shape[1]}×{depth.shape[0]} but the colour image is {rgb.shape[1]}×{rgb.shape[0]}")
    returns = depth[depth > 0]
    if returns.size:
        median = float(np.median(returns))
        lo, hi = MEDIAN_DEPTH_RANGE_M
        if not lo <= median <= hi:
            raise _fail(cams[0], "depth_scale", f"gives a median depth of {median:.4g} m, outside {lo:g}–{hi:g} m: "
                                                f"the depth is in another unit than the scale says")
    out = {"rgb": rgb, "depth": depth.astype(np.float32), "K": K, "T_world_camera": T}
    mask_path = d / "mask.png"
    if mask_path.is_file() or "instance" in entry:
        if not mask_path.is_file():
            raise _fail(d, "mask", "the camera JSON names an instance but there is no mask.png")
        if "instance" not in entry:
            raise _fail(cams[0], "instance", "mask.png needs the id of the object to manipulate ('instance')")
        mask = _image(mask_path)
        if mask.ndim != 2:
            raise _fail(mask_path, "mask", f"must be a single-channel image of instance ids, got shape {mask.shape}")
        out["mask"] = mask.astype(np.int64)
        out["instance"] = np.asarray(int(entry["instance"]))
    return out


def read_pose_file(path: str | Path) -> np.ndarray:
    """A camera pose file: JSON ``{"T_world_camera": [16 numbers, row-major]}`` (or the 4×4 rows)."""
    p = Path(path)
    data = _read_json(p)
    value = data.get("T_world_camera") if isinstance(data, dict) else data
    return _numbers(p, "T_world_camera", value, 16).reshape(4, 4)


def write_frame(source: str | Path, out: str | Path, *, image_id: str | None = None, pose: str | Path | None = None,
                color_topic: str | None = None, depth_topic: str | None = None, info_topic: str | None = None,
                time_ns: int | None = None):
    """Read the capture folder or ROS 2 bag ``source``, validate it as a frame and write it as
    ``out`` (frame.npz); the validated :class:`kpamctl.perception.frame.Frame`. ``pose``: a pose
    file (:func:`read_pose_file`), which a bag needs and which replaces a capture's own."""
    from kpamctl.npz_io import write_npz_atomic
    from kpamctl.perception.frame import validate_arrays
    from kpamctl.perception.rosbag import is_bag, read_bag

    d = Path(source)
    T = read_pose_file(pose) if pose is not None else None
    if is_bag(d):
        arrays = read_bag(d, T, color_topic=color_topic, depth_topic=depth_topic, info_topic=info_topic, time_ns=time_ns)
    elif d.is_dir():
        arrays = read_capture(d, image_id)
        if T is not None:
            arrays["T_world_camera"] = T
    else:
        raise FrameError(f"{d}: neither a capture folder nor a ROS 2 bag (a folder with metadata.yaml)")
    frame = validate_arrays(d, arrays)
    out_arrays = {"rgb": frame.rgb, "depth": frame.depth, "K": frame.K, "T_world_camera": frame.T_world_camera}
    if frame.mask is not None:
        out_arrays.update(mask=frame.mask, instance=np.asarray(frame.instance))
    write_npz_atomic(out, out_arrays, compress_level=1)
    return frame
