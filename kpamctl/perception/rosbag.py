"""ROS 2 bags (rosbag2 folders: ``metadata.yaml`` plus the ``.db3`` or ``.mcap`` files) read into the
arrays of a ``frame.npz``, with the kept ``rosbags`` package (pure Python, no ROS install needed).

One frame is taken from three topics: a colour ``sensor_msgs/msg/Image`` (``rgb8``, ``bgr8``,
``rgba8``, ``bgra8`` or ``mono8``), a depth ``sensor_msgs/msg/Image`` (``16UC1`` in millimetres or
``32FC1`` in metres, as REP 118 says; 0 or NaN = no return) and a ``sensor_msgs/msg/CameraInfo``
(its ``k``). Topics are found by type and encoding when not named (a bag with two candidates for
one role needs it named). The depth message is the one at or after ``time`` (ns, the bag's clock;
default: the first), the colour and camera-info messages the ones nearest to it in time.

A bag does not say where its camera is in the robot's world in a form this reads (``/tf`` trees
are not followed), so the pose comes from ``pose`` (a 4×4 ``T_world_camera``, camera → world).
Every malformed case is a FrameError (exit 3) naming the bag and the topic or field.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from kpamctl.errors import FrameError

COLOUR_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8", "mono8")
DEPTH_ENCODINGS = {"16UC1": 0.001, "mono16": 0.001, "32FC1": 1.0}
"""Depth encodings and the metres per raw unit (REP 118)."""
IMAGE = "sensor_msgs/msg/Image"
INFO = "sensor_msgs/msg/CameraInfo"


def is_bag(path: str | Path) -> bool:
    """Whether ``path`` is a rosbag2 folder."""
    return (Path(path) / "metadata.yaml").is_file()


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _pick(bag: Path, role: str, named: str | None, candidates: list[str], topics: dict[str, str]) -> str:
    if named is not None:
        if named not in topics:
            raise FrameError(f"{bag}: {role} topic {named!r} is not in the bag; its topics: "
                             + ", ".join(f"{t} ({m})" for t, m in sorted(topics.items())))
        return named
    if len(candidates) != 1:
        what = "none" if not candidates else ", ".join(candidates)
        raise FrameError(f"{bag}: '{role}_topic': {len(candidates)} candidate topics ({what}); name the one to read")
    return candidates[0]


def _image_array(bag: Path, topic: str, msg: Any) -> np.ndarray:
    h, w, enc = int(msg.height), int(msg.width), str(msg.encoding)
    data = np.asarray(msg.data, dtype=np.uint8)
    if enc in COLOUR_ENCODINGS:
        channels = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1}[enc]
        if data.size < h * int(msg.step) or int(msg.step) < w * channels:
            raise FrameError(f"{bag}: {topic}: 'data' holds {data.size} bytes, too few for {w}×{h} {enc}")
        img = data[: h * int(msg.step)].reshape(h, int(msg.step))[:, : w * channels].reshape(h, w, channels)
        if enc.startswith("bgr"):
            img = img[..., [2, 1, 0]]
        if channels == 1:
            img = np.repeat(img, 3, axis=2)
        return np.ascontiguousarray(img[..., :3])
    if enc in DEPTH_ENCODINGS:
        dtype = np.dtype(">f4" if enc == "32FC1" and msg.is_bigendian else "<f4" if enc == "32FC1"
                         else ">u2" if msg.is_bigendian else "<u2")
        if data.size < h * int(msg.step):
            raise FrameError(f"{bag}: {topic}: 'data' holds {data.size} bytes, too few for {w}×{h} {enc}")
        rows = data[: h * int(msg.step)].reshape(h, int(msg.step))[:, : w * dtype.itemsize]
        raw = np.ascontiguousarray(rows).view(dtype).reshape(h, w).astype(np.float64)
        depth = np.nan_to_num(raw, nan=0.0, posinf=0.0, neginf=0.0) * DEPTH_ENCODINGS[enc]
        return depth.astype(np.float32)
    raise FrameError(f"{bag}: {topic}: 'encoding' {enc!r} is neither a colour ({', '.join(COLOUR_ENCODINGS)}) "
                     f"nor a depth encoding ({', '.join(DEPTH_ENCODINGS)})")


def read_bag(path: str | Path, pose: np.ndarray | None, *, color_topic: str | None = None, depth_topic: str | None = None,
             info_topic: str | None = None, time_ns: int | None = None) -> dict[str, np.ndarray]:
    """The frame arrays (``rgb``, ``depth`` m, ``K``, ``T_world_camera``) of one moment of the bag
    at ``path`` (module docstring); ``pose``: the camera's 4×4 pose in the world."""
    from rosbags.rosbag2 import Reader

    bag = Path(path)
    if pose is None:
        raise FrameError(f"{bag}: 'T_world_camera': a bag gives no camera pose in the robot's world; give it (--pose FILE)")
    ts = _typestore()
    try:
        reader = Reader(bag)
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags raises its own error types for a broken bag
        raise FrameError(f"{bag}: not a readable rosbag2 folder ({exc})") from None
    try:
        topics = {c.topic: c.msgtype for c in reader.connections}
        images = [t for t, m in topics.items() if m == IMAGE]
        infos = [t for t, m in topics.items() if m == INFO]
        first: dict[str, Any] = {}
        for conn, _, raw in reader.messages(connections=[c for c in reader.connections if c.topic in images]):
            if conn.topic not in first:
                first[conn.topic] = ts.deserialize_cdr(raw, conn.msgtype)
        colour_cands = [t for t in images if t in first and str(first[t].encoding) in COLOUR_ENCODINGS]
        depth_cands = [t for t in images if t in first and str(first[t].encoding) in DEPTH_ENCODINGS]
        c_topic = _pick(bag, "color", color_topic, colour_cands, topics)
        d_topic = _pick(bag, "depth", depth_topic, depth_cands, topics)
        i_topic = _pick(bag, "info", info_topic, infos, topics)
        msgs: dict[str, list[tuple[int, Any, str]]] = {c_topic: [], d_topic: [], i_topic: []}
        for conn, stamp, raw in reader.messages(connections=[c for c in reader.connections if c.topic in msgs]):
            msgs[conn.topic].append((int(stamp), raw, conn.msgtype))
    finally:
        reader.close()
    for topic, found in msgs.items():
        if not found:
            raise FrameError(f"{bag}: {topic}: no messages")
    depth_msgs = sorted(msgs[d_topic], key=lambda m: m[0])
    at = next((m for m in depth_msgs if time_ns is None or m[0] >= time_ns), None)
    if at is None:
        raise FrameError(f"{bag}: 'time': no depth message at or after {time_ns} ns (the last is at {depth_msgs[-1][0]})")
    t0 = at[0]

    def nearest(topic: str) -> Any:
        stamp, raw, msgtype = min(msgs[topic], key=lambda m: abs(m[0] - t0))
        return ts.deserialize_cdr(raw, msgtype)

    depth = _image_array(bag, d_topic, ts.deserialize_cdr(at[1], at[2]))
    rgb = _image_array(bag, c_topic, nearest(c_topic))
    if rgb.ndim != 3:
        raise FrameError(f"{bag}: {c_topic}: a depth encoding where the colour image was expected")
    if rgb.shape[:2] != depth.shape:
        raise FrameError(f"{bag}: {c_topic}: {rgb.shape[1]}×{rgb.shape[0]} but the depth ({d_topic}) is "
                         f"{depth.shape[1]}×{depth.shape[0]}: register the colour to the depth camera first")
    info = nearest(i_topic)
    if (int(info.width), int(info.height)) != (depth.shape[1], depth.shape[0]):
        raise FrameError(f"{bag}: {i_topic}: 'width'/'height' {info.width}×{info.height} differ from the depth image's "
                         f"{depth.shape[1]}×{depth.shape[0]}")
    K = np.asarray(info.k, dtype=float).reshape(3, 3)
    return {"rgb": rgb, "depth": depth, "K": K, "T_world_camera": np.asarray(pose, dtype=float)}
