"""Hostile object files, frames and synthetic-generator inputs: every one a located exit 3 (file and
field named), refused where it enters, quickly, with nothing written. Inputs are built small and
directly; nothing here plans."""

from __future__ import annotations

import io
import json
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from benchmarks.pieces_bench import mug_grid
from kpamctl.errors import ExitCode, GeometryError, InputError
from kpamctl.limits import (FOCAL_LENGTH_RANGE_PX, MAX_FRAME_PIXELS, MAX_GRID_VOXELS, MAX_OBJECT_GRASPS,
                            MAX_OBJECT_PIECES, VOXEL_SIZE_RANGE_M)
from kpamctl.object_model import ObjectModel, check_object_for_task, load_object
from kpamctl.perception.frame import load_frame
from kpamctl.spec.schema import schema_document
from kpamctl.spec.validate import load_task
from kpamctl.synth import synth_frame
from kpamctl.synth.camera import CameraOptions
from tests.conftest import REPO

SPEC = REPO / "specs" / "mug_in_box.yaml"
BASE = np.array([0.6, -0.1, 0.0])
NAMES = ["bottom_center", "top_center", "handle_center"]
FAST_S = 5.0
"""Wall seconds a refused input may take, at most (most take milliseconds)."""


# ------------------------------------------------------------------------------ building inputs


def _object_arrays(**over) -> dict[str, np.ndarray]:
    """A valid object.npz's arrays (a 32³ mug at BASE) with some replaced; None removes one."""
    g = mug_grid(32)
    data = {"category": np.array("mug"), "keypoint_names": np.array(NAMES),
            "keypoints": np.array([BASE, BASE + [0, 0, 0.1], BASE + [0.07, 0, 0.05]]),
            "occupancy": g.occupancy, "origin": g.origin + BASE, "voxel_size": np.array(g.voxel_size)}
    data.update(over)
    return {k: v for k, v in data.items() if v is not None}


def _write_npz(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    np.savez_compressed(path, **arrays)
    return path


def _lying_npy(shape: tuple[int, ...], descr: str = "|b1") -> bytes:
    """An .npy header declaring ``shape`` with no data after it."""
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": descr, "fortran_order": False, "shape": shape})
    return buf.getvalue()


def _npz_with_lie(path: Path, arrays: dict[str, np.ndarray], key: str, shape: tuple[int, ...], descr: str) -> Path:
    """``arrays`` as an .npz whose ``key`` member is only a header declaring ``shape``."""
    with zipfile.ZipFile(path, "w") as zf:
        for name, value in arrays.items():
            buf = io.BytesIO()
            np.save(buf, value)
            zf.writestr(f"{name}.npy", buf.getvalue())
        zf.writestr(f"{key}.npy", _lying_npy(shape, descr))
    return path


def _object_json(tmp_path: Path, occupancy: np.ndarray | None = None, **over) -> Path:
    """A valid object.json (+ its .npy grid) with top-level fields replaced."""
    g = mug_grid(32)
    np.save(tmp_path / "grid.npy", g.occupancy if occupancy is None else occupancy)
    doc = {"category": "mug", "keypoints": {n: list(map(float, p)) for n, p in zip(NAMES, _object_arrays()["keypoints"])},
           "geometry": {"occupancy": {"file": "grid.npy", "origin": (g.origin + BASE).tolist(), "voxel_size": g.voxel_size}}}
    doc.update(over)
    path = tmp_path / "object.json"
    path.write_text(json.dumps(doc, indent=2))
    return path


def _plan_refuses(run_cli, tmp_path: Path, obj: Path, *words: str) -> str:
    """``kpamctl plan SPEC --object OBJ`` exits 3 quickly, naming the file and ``words``, writing nothing."""
    out = tmp_path / "t.json"
    t0 = time.perf_counter()
    result = run_cli("plan", SPEC, "--object", obj, "-o", out)
    assert time.perf_counter() - t0 < FAST_S
    assert result.code == ExitCode.INVALID_INPUT, result.err
    assert obj.name in result.err and "Traceback" not in result.err and "internal error" not in result.err
    for w in words:
        assert w in result.err, result.err
    assert not out.exists()
    return result.err


def _cube_obj(path: Path, half: float, height: float) -> Path:
    """A closed box mesh (OBJ), ``2·half`` across and ``height`` tall, metres."""
    v = "".join(f"v {x} {y} {z}\n" for x in (-half, half) for y in (-half, half) for z in (0.0, height))
    f = "".join(f"f {a} {b} {c}\nf {a} {c} {d}\n"
                for a, b, c, d in ((1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)))
    path.write_text(v + f)
    return path


# ------------------------------------------------------------------------------ object.npz

CHECKER = np.indices((17, 17, 17)).sum(axis=0) % 2 == 0  # 2457 single voxels: one box each
GRID_65 = np.zeros((65, 65, 65), bool)
GRID_65[30:34, 30:34, 0:4] = True
NOT_RIGID = np.diag([2.0, 1.0, 1.0, 1.0])[None]


@pytest.mark.parametrize("over, field, words", [
    ({"occupancy": np.zeros((32, 32, 32), bool)}, "occupancy", "no occupied voxel"),
    ({"occupancy": np.ones((4, 4), bool)}, "occupancy", "3-D"),
    ({"occupancy": np.ones((4, 4, 4, 2), bool)}, "occupancy", "3-D"),
    ({"occupancy": np.full((4, 4, 4), 0.7)}, "occupancy", "boolean"),
    ({"occupancy": GRID_65}, "occupancy", f"more than the limit of {MAX_GRID_VOXELS}"),
    ({"occupancy": CHECKER, "voxel_size": np.array(0.004)}, "occupancy", f"limit of {MAX_OBJECT_PIECES} pieces"),
    ({"voxel_size": np.array(0.05)}, "occupancy", "a mug is at most 0.3 m"),
    ({"keypoints": np.full((3, 3), np.nan)}, "keypoints", "NaN"),
    ({"keypoints": np.zeros((3, 2))}, "keypoints", "N×3"),
    ({"keypoints": np.array([["a", "b", "c"]] * 3)}, "keypoints", "N×3"),
    ({"keypoints": np.full((3, 3), 1e300)}, "keypoints[0]", "beyond the ±1000 m"),
    ({"keypoint_names": np.array(NAMES[:2])}, "keypoints", "3 rows but keypoint_names has 2"),
    ({"keypoint_names": np.array(["bottom_center", "top_center", "top_center"])}, "keypoint_names[2]", "listed twice"),
    ({"keypoint_names": np.array([NAMES])}, "keypoint_names", "1-D text"),
    ({"category": np.array(["mug", "mug"])}, "category", "one text value"),
    ({"category": np.array("cup")}, "category", "unknown category 'cup'"),
    ({"origin": np.array([np.nan, 0, 0])}, "origin", "NaN"),
    ({"origin": np.array([1e300, 0, 0])}, "origin", "beyond the ±1000 m"),
    ({"origin": np.zeros(2)}, "origin", "3 numbers"),
    ({"voxel_size": np.array(np.nan)}, "voxel_size", "NaN"),
    ({"voxel_size": np.array(-0.01)}, "voxel_size", "outside"),
    ({"voxel_size": np.array(10.0)}, "voxel_size", "outside"),
    ({"voxel_size": np.array([0.01, 0.01])}, "voxel_size", "a single number"),
    ({"grasps": np.tile(np.eye(3), (2, 1, 1))}, "grasps", "N×4×4"),
    ({"grasps": np.full((1, 4, 4), np.nan)}, "grasps", "NaN"),
    ({"grasps": NOT_RIGID}, "grasps[0]", "not rigid"),
    ({"grasps": np.tile(np.eye(4), (MAX_OBJECT_GRASPS + 1, 1, 1))}, "grasps", f"limit of {MAX_OBJECT_GRASPS}"),
    ({"confidence": np.array([np.nan, 1, 1])}, "confidence", "NaN"),
    ({"confidence": np.array([1.0])}, "confidence", "3 numbers"),
    ({"confidence": np.array([2.0, 1, 1])}, "confidence[0]", "not a probability"),
    ({"mesh_vertices": np.zeros((3, 3))}, "mesh_triangles", "go together"),
    ({"mesh_vertices": np.zeros((3, 3)), "mesh_triangles": np.array([[0, 1, 7]])}, "mesh_triangles", "outside 0…2"),
    ({"mesh_vertices": np.full((3, 3), np.inf), "mesh_triangles": np.array([[0, 1, 2]])}, "mesh_vertices", "NaN"),
    ({"occupancy": None}, "occupancy", "missing"),
    ({"voxel_size": None}, "voxel_size", "missing"),
    ({"keypoints": None}, "keypoints", "missing"),
])
def test_hostile_npz_objects_exit_3_naming_the_array(run_cli, tmp_path, over, field, words):
    path = _write_npz(tmp_path / "obj.npz", _object_arrays(**over))
    _plan_refuses(run_cli, tmp_path, path, f"array '{field}'", words)


def test_a_valid_npz_object_loads_with_its_exact_cover(tmp_path):
    obj = load_object(_write_npz(tmp_path / "obj.npz", _object_arrays(grasps=np.eye(4)[None], confidence=np.ones(3))))
    assert obj.category == "mug" and list(obj.keypoints) == NAMES and len(obj.grasps) == 1 and obj.confidence["top_center"] == 1.0
    assert 1 < len(obj.pieces) <= MAX_OBJECT_PIECES and obj.occupancy.shape == (32, 32, 32)


@pytest.mark.parametrize("key, shape, descr, words", [
    ("occupancy", (100_000, 100_000, 100_000), "|b1", "more than the limit of"),
    ("keypoints", (10 ** 9, 3), "<f8", "bytes an object file's array may hold"),
    ("occupancy", (64, 64, 64), "|b1", "not a readable .npz archive"),  # within bounds, but no data
])
def test_lying_npz_headers_are_refused_before_their_data_is_read(run_cli, tmp_path, key, shape, descr, words):
    arrays = {k: v for k, v in _object_arrays().items() if k != key}
    path = _npz_with_lie(tmp_path / "lie.npz", arrays, key, shape, descr)
    err = _plan_refuses(run_cli, tmp_path, path, words)
    assert f"'{key}'" in err or "readable" in err


def test_a_scattered_but_connected_grid_is_refused_within_seconds(tmp_path):
    occ = np.random.default_rng(0).random((40, 40, 40)) < 0.9  # one clump, thousands of boxes
    path = _write_npz(tmp_path / "noisy.npz", _object_arrays(occupancy=occ, voxel_size=np.array(0.002)))
    t0 = time.perf_counter()
    with pytest.raises(InputError, match=rf"array 'occupancy'.*more box pieces.*limit of {MAX_OBJECT_PIECES}"):
        load_object(path)
    assert time.perf_counter() - t0 < FAST_S


# ------------------------------------------------------------------------------ object.json


@pytest.mark.parametrize("occupancy, over, where, words", [
    (np.zeros((8, 8, 8), bool), {}, "$.geometry.occupancy.file", "no occupied voxel"),
    (np.ones((4, 4, 4, 2), bool), {}, "$.geometry.occupancy.file", "3-D"),
    (GRID_65, {}, "$.geometry.occupancy.file", f"more than the limit of {MAX_GRID_VOXELS}"),
    (None, {"grasps": [(2 * np.eye(4)).tolist()]}, "$.grasps[0]", "not rigid"),
    (None, {"grasps": [[[1, 0, 0, 1e6], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]]}, "$.grasps[0]", "beyond the ±1000 m"),
    (None, {"grasps": [np.eye(4).tolist()] * (MAX_OBJECT_GRASPS + 1)}, "$.grasps", "at most"),
    (None, {"confidence": {"toe": 0.5}}, "$.confidence.toe", "not one of this object's keypoints"),
    (None, {"category": "shoe"}, "$.keypoints.bottom_center", "category 'shoe' has no keypoint"),
])
def test_hostile_json_objects_exit_3_located(run_cli, tmp_path, occupancy, over, where, words):
    path = _object_json(tmp_path, occupancy, **over)
    err = _plan_refuses(run_cli, tmp_path, path, where, words)
    assert f"{path}:" in err and ": error: " in err  # FILE:LINE:COL: error: PATH: message


@pytest.mark.parametrize("voxel_size", [1e-6, 0.5])
def test_json_voxel_size_outside_the_range_is_refused(run_cli, tmp_path, voxel_size):
    path = _object_json(tmp_path)
    doc = json.loads(path.read_text())
    doc["geometry"]["occupancy"]["voxel_size"] = voxel_size
    path.write_text(json.dumps(doc, indent=2))
    _plan_refuses(run_cli, tmp_path, path, "$.geometry.occupancy.voxel_size")


def test_json_grid_file_with_a_lying_header_is_refused_unread(run_cli, tmp_path):
    path = _object_json(tmp_path)
    (tmp_path / "grid.npy").write_bytes(_lying_npy((100_000, 100_000, 100_000)))
    _plan_refuses(run_cli, tmp_path, path, "$.geometry.occupancy.file", "more than the limit of")


def test_json_mesh_of_an_implausible_size_is_refused(run_cli, tmp_path, monkeypatch):
    monkeypatch.setenv("KPAMCTL_CACHE", str(tmp_path / "cache"))
    _cube_obj(tmp_path / "big.obj", 0.5, 1.0)
    path = _object_json(tmp_path, geometry={"mesh": "big.obj"})
    err = _plan_refuses(run_cli, tmp_path, path, "$.geometry.mesh", "m across; a mug is at most 0.3 m")
    assert " the mesh is 1.0" in err


def test_schema_bounds_match_the_limits():
    occ = schema_document("object")["properties"]["geometry"]["properties"]["occupancy"]["properties"]
    assert (occ["voxel_size"]["minimum"], occ["voxel_size"]["maximum"]) == VOXEL_SIZE_RANGE_M
    assert schema_document("object")["properties"]["grasps"]["maxItems"] == MAX_OBJECT_GRASPS


# ------------------------------------------------------------------------------ object against its task


def _model(keypoints: dict[str, np.ndarray], category: str = "mug") -> ObjectModel:
    return ObjectModel(category, keypoints, [], source="obj.npz")


def test_an_object_missing_a_keypoint_the_spec_uses_is_named_with_the_field():
    task = load_task(SPEC)
    kp = {n: BASE.copy() for n in ("bottom_center", "top_center")}
    with pytest.raises(InputError) as err:
        check_object_for_task(_model(kp), task)
    msg = str(err.value)
    assert err.value.exit_code == ExitCode.INVALID_INPUT
    assert msg.startswith("obj.npz: ") and "no keypoint 'handle_center'" in msg and "$.place.costs[0].keypoint" in msg
    assert str(task.file) in msg and "bottom_center, top_center" in msg


def test_an_object_of_another_category_is_refused_for_the_task():
    with pytest.raises(InputError, match=r"obj\.npz: the object is a shoe, .*task for a mug"):
        check_object_for_task(_model({"toe": BASE.copy()}, "shoe"), load_task(SPEC))


def test_an_object_with_every_keypoint_the_spec_uses_passes():
    check_object_for_task(_model({n: BASE.copy() for n in NAMES}), load_task(SPEC))


# ------------------------------------------------------------------------------ frames

H, W = 48, 64


def _frame_arrays(**over) -> dict[str, np.ndarray]:
    K = np.array([[50.0, 0, (W - 1) / 2], [0, 50.0, (H - 1) / 2], [0, 0, 1]])
    T = np.eye(4)
    T[:3, 3] = [0.1, 0.2, 1.0]
    data = {"rgb": np.zeros((H, W, 3), np.uint8), "depth": np.full((H, W), 0.8, np.float32), "K": K, "T_world_camera": T}
    data.update(over)
    return data


def _k(**entries: float) -> np.ndarray:
    K = _frame_arrays()["K"].copy()
    for name, value in entries.items():
        K[{"fx": (0, 0), "fy": (1, 1), "skew": (0, 1)}[name]] = value
    return K


FAR = np.eye(4)
FAR[:3, 3] = [1e300, 0, 0]
SPIKES = np.full((H, W), 0.8, np.float32)
SPIKES[::7, ::7] = 1e30


@pytest.mark.parametrize("over, key, words", [
    ({"T_world_camera": FAR}, "T_world_camera", "beyond the ±1000 m"),
    ({"depth": SPIKES}, "depth", "beyond the 1000 m"),
    ({"K": _k(fx=1e-300)}, "K", f"must be {FOCAL_LENGTH_RANGE_PX[0]:g}–{FOCAL_LENGTH_RANGE_PX[1]:g} pixels"),
    ({"K": _k(fx=1e300, fy=1e300)}, "K", "pixels"),
    ({"K": _k(skew=1e300)}, "K", "skew"),
])
def test_hostile_frames_exit_3_naming_the_key(run_cli, tmp_path, over, key, words):
    path = _write_npz(tmp_path / "frame.npz", _frame_arrays(**over))
    result = run_cli("perceive", path, "--category", "mug", "-o", tmp_path / "o.npz")
    assert result.code == ExitCode.INVALID_INPUT and f"frame.npz: '{key}': " in result.err and words in result.err, result.err
    assert not (tmp_path / "o.npz").exists()


@pytest.mark.parametrize("key, shape, descr, words", [
    ("depth", (5000, 5000), "<f4", f"more than the limit of {MAX_FRAME_PIXELS}"),
    ("rgb", (H, W, 10 ** 6), "|u1", "bytes it may hold"),
    ("K", (10 ** 9, 3), "<f8", "bytes it may hold"),
])
def test_lying_frame_headers_are_refused_before_their_data_is_read(tmp_path, key, shape, descr, words):
    arrays = {k: v for k, v in _frame_arrays().items() if k != key}
    path = _npz_with_lie(tmp_path / "frame.npz", arrays, key, shape, descr)
    with pytest.raises(InputError, match=rf"frame\.npz: '{key}': declares .*{words}"):
        load_frame(path)


# ------------------------------------------------------------------------------ synth


@pytest.mark.parametrize("camera, words", [
    ({"width": float("nan")}, "width=nan must be an integer number of pixels"),
    ({"width": 8.5}, "width=8.5 must be an integer"),
    ({"width": 100_000}, "width=100000"),
    ({"width": 8192, "height": 8192}, f"more than the limit of {MAX_FRAME_PIXELS}"),
    ({"distance": -1.0}, "distance=-1.0 must be a number in [0.05, 20]"),
    ({"distance": float("nan")}, "distance=nan"),
    ({"fx": float("inf")}, "fx=inf must be a number in [1, 100000]"),
    ({"target": (1e9, 0.0, 0.0)}, "within ±1000 m"),
])
def test_synth_camera_values_are_checked_by_the_library(tmp_path, camera, words):
    with pytest.raises(InputError) as err:
        synth_frame(SPEC, 0, tmp_path / "f.npz", camera=camera)
    assert err.value.exit_code == ExitCode.INVALID_INPUT and words in str(err.value)
    assert not list(tmp_path.iterdir())


def test_camera_options_accept_numpy_integers():
    assert CameraOptions.parse({"width": np.int64(320), "height": np.int32(240)}).width == 320


def test_synth_refuses_a_mesh_of_implausible_size_writing_nothing(run_cli, tmp_path):
    tiny = _cube_obj(tmp_path / "tiny.obj", 5e-6, 1e-5)  # 10 µm: a mesh in the wrong units
    result = run_cli("synth", SPEC, "--mesh", tiny, "-o", tmp_path / "f.npz")
    assert result.code == ExitCode.INVALID_INPUT and "tiny.obj: the mesh is 1e-05 m across; a mug is 0.02–0.3 m" in result.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.obj"]


def test_synth_refuses_a_view_without_the_object_writing_nothing(run_cli, tmp_path):
    camera = "distance=0.8,elevation_deg=10,azimuth_deg=0,width=64,height=48,target=5;5;0"
    result = run_cli("synth", SPEC, "--camera", camera, "-o", tmp_path / "f.npz")
    assert result.code == ExitCode.INVALID_INPUT, result.err
    assert "f.npz: the object is not visible in the rendered view" in result.err
    assert not list(tmp_path.iterdir())


def test_synth_checks_both_outputs_before_rendering(tmp_path):
    (tmp_path / "f.truth.npz").mkdir()  # the truth cannot be written: the frame must not be either
    t0 = time.perf_counter()
    with pytest.raises(InputError, match=r"truth file .*f\.truth\.npz: is a folder"):
        synth_frame(SPEC, 0, tmp_path / "f.npz")
    assert time.perf_counter() - t0 < FAST_S and not (tmp_path / "f.npz").exists()


@pytest.mark.parametrize("header", [
    "ply\nformat ascii 1.0\nelement vertex 1000000000\nproperty float x\nproperty float y\nproperty float z\n"
    "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
    "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000\nproperty float x\nproperty float y\n"
    "property float z\nend_header\n",
    "ply\nformat ascii 1.0\nelement vertex lots\nend_header\n",
    "ply\nformat ascii 1.0\nelement vertex 3\n" + "comment padding\n" * 5000,
])
def test_ply_headers_that_lie_are_refused_before_reading(run_cli, tmp_path, header):
    mesh = tmp_path / "bomb.ply"
    mesh.write_text(header)
    t0 = time.perf_counter()
    result = run_cli("synth", SPEC, "--mesh", mesh, "-o", tmp_path / "f.npz")
    assert time.perf_counter() - t0 < FAST_S
    assert result.code == ExitCode.INVALID_INPUT and "bomb.ply: " in result.err and "PLY header" in result.err, result.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bomb.ply"]


def test_an_honest_ply_mesh_still_loads(tmp_path):
    from kpamctl.geometry.mesh_pieces import load_mesh

    ply = tmp_path / "box.ply"
    v = [(x, y, z) for x in (-0.03, 0.03) for y in (-0.03, 0.03) for z in (0.0, 0.1)]
    faces = ((0, 2, 3), (0, 3, 1), (4, 5, 7), (4, 7, 6), (0, 1, 5), (0, 5, 4), (2, 6, 7), (2, 7, 3), (0, 4, 6), (0, 6, 2),
             (1, 3, 7), (1, 7, 5))
    ply.write_text("ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\nproperty float z\n"
                   "element face 12\nproperty list uchar int vertex_indices\nend_header\n"
                   + "".join(f"{x} {y} {z}\n" for x, y, z in v) + "".join(f"3 {a} {b} {c}\n" for a, b, c in faces))
    assert load_mesh(ply).vertices.shape == (8, 3)
    ply.write_text(ply.read_text().replace("element vertex 8", "element vertex 9").split("end_header")[0] + "end_header\n")
    with pytest.raises(GeometryError, match="PLY header declares 9 'vertex' elements, at least 54 bytes"):
        load_mesh(ply)


def test_plan_refuses_an_object_missing_a_keypoint_the_spec_uses(run_cli, tmp_path):
    arrays = _object_arrays(keypoint_names=np.array(NAMES[:2]), keypoints=_object_arrays()["keypoints"][:2])
    err = _plan_refuses(run_cli, tmp_path, _write_npz(tmp_path / "two_keypoints.npz", arrays), "no keypoint 'handle_center'")
    assert "$.keypoints[2]" in err and "$.place.costs[0].keypoint" in err
