"""ROS 2 bags (kpamctl.perception.rosbag): a bag written with rosbags from a synthetic frame reads
back as that frame (32FC1 depth: exactly; 16UC1: to the millimetre) and gives the same plan; bad
bags and missing poses are exit 3 naming the topic or field."""

from __future__ import annotations

import json

import numpy as np
import pytest

from kpamctl.perception.frame import load_frame
from tests.conftest import REPO

SPEC = REPO / "specs" / "mug_in_box.yaml"


@pytest.fixture(scope="module")
def frame(mug_frame):
    return mug_frame


def write_bag(path, frame, depth_encoding="32FC1", *, colour=True, info=True, extra_depth=False):
    """A rosbag2 folder with one colour, depth and camera-info message (the test's own writer)."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    Image, Info = ts.types["sensor_msgs/msg/Image"], ts.types["sensor_msgs/msg/CameraInfo"]
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    RoI = ts.types["sensor_msgs/msg/RegionOfInterest"]
    h, w = frame.depth.shape
    hdr = Header(stamp=Time(sec=1, nanosec=0), frame_id="camera")
    if depth_encoding == "32FC1":
        raw = frame.depth.astype("<f4").tobytes()
        step = 4 * w
    else:
        raw = np.round(frame.depth * 1000).astype("<u2").tobytes()
        step = 2 * w
    depth = Image(header=hdr, height=h, width=w, encoding=depth_encoding, is_bigendian=0, step=step, data=np.frombuffer(raw, np.uint8))
    rgb = Image(header=hdr, height=h, width=w, encoding="rgb8", is_bigendian=0, step=3 * w, data=frame.rgb.reshape(-1).copy())
    cam = Info(header=hdr, height=h, width=w, distortion_model="plumb_bob", d=np.zeros(5), k=frame.K.reshape(-1).copy(),
               r=np.eye(3).reshape(-1), p=np.zeros(12), binning_x=0, binning_y=0,
               roi=RoI(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))
    with Writer(path, version=8) as wr:
        items = [("/camera/depth/image_raw", depth)]
        if extra_depth:
            items.append(("/camera/aligned_depth/image_raw", depth))
        if colour:
            items.append(("/camera/color/image_raw", rgb))
        if info:
            items.append(("/camera/depth/camera_info", cam))
        for topic, msg in items:
            conn = wr.add_connection(topic, msg.__msgtype__, typestore=ts)
            wr.write(conn, 1_000_000_000, ts.serialize_cdr(msg, msg.__msgtype__))
    return path


def _pose(tmp_path, frame):
    p = tmp_path / "pose.json"
    p.write_text(json.dumps({"T_world_camera": frame.T_world_camera.reshape(-1).tolist()}))
    return p


def test_a_bag_reads_back_as_its_frame_and_plans_the_same(frame, tmp_path, run_cli):
    bag = write_bag(tmp_path / "bag", frame)
    result = run_cli("frame", "import", bag, "--pose", _pose(tmp_path, frame), "-o", tmp_path / "f.npz")
    assert result.code == 0, result.err
    got = load_frame(tmp_path / "f.npz")
    np.testing.assert_array_equal(got.depth, frame.depth)
    np.testing.assert_array_equal(got.rgb, frame.rgb)
    np.testing.assert_allclose(got.K, frame.K)
    # the bag has no instance mask: compare with the frame without its mask (segmentation then finds the object alike)
    np.savez(tmp_path / "unmasked.npz", rgb=frame.rgb, depth=frame.depth, K=frame.K, T_world_camera=frame.T_world_camera)
    for name, src in (("a", tmp_path / "unmasked.npz"), ("b", tmp_path / "f.npz")):
        out = tmp_path / f"{name}.json"
        assert run_cli("plan", SPEC, "--rgbd", src, "-o", out).code == 0
    a, b = (json.loads((tmp_path / f"{n}.json").read_text())["knots"] for n in "ab")
    assert a == b


def test_16_bit_millimetre_depth(frame, tmp_path, run_cli):
    bag = write_bag(tmp_path / "bag", frame, "16UC1")
    assert run_cli("frame", "import", bag, "--pose", _pose(tmp_path, frame), "-o", tmp_path / "f.npz").code == 0
    np.testing.assert_allclose(load_frame(tmp_path / "f.npz").depth, frame.depth, atol=0.0006)


@pytest.mark.parametrize("case, needle", [
    ("no_pose", "'T_world_camera'"),
    ("unknown_topic", "'/nope' is not in the bag"),
    ("no_info", "'info_topic': 0 candidate"),
    ("two_depths", "'depth_topic': 2 candidate"),
])
def test_bad_bags_are_exit_3_naming_the_topic_or_field(frame, tmp_path, run_cli, case, needle):
    bag = write_bag(tmp_path / "bag", frame, info=case != "no_info", extra_depth=case == "two_depths")
    args = ["frame", "import", bag, "-o", tmp_path / "f.npz"]
    if case != "no_pose":
        args += ["--pose", _pose(tmp_path, frame)]
    if case == "unknown_topic":
        args += ["--depth-topic", "/nope"]
    result = run_cli(*args)
    assert result.code == 3 and needle in result.err, result.err
    assert not (tmp_path / "f.npz").exists()


def test_plan_refuses_a_bag_with_the_import_command(frame, tmp_path, run_cli):
    bag = write_bag(tmp_path / "bag", frame)
    result = run_cli("plan", SPEC, "--rgbd", bag, "-o", tmp_path / "t.json")
    assert result.code == 3 and "kpamctl frame import" in result.err
