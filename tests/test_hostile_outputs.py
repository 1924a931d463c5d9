"""Output paths as a careless or hostile user gives them: checked before any work, never an input of
the same command, and a command's outputs written all together or not at all."""

from __future__ import annotations

import functools
import os
import shutil
from pathlib import Path

import pytest

from kpamctl.errors import InputError
from kpamctl.fileio import all_or_nothing, check_outputs, write_atomic
from tests.conftest import REPO

SPEC = REPO / "specs" / "mug_in_box.yaml"
FRAME = REPO / "examples" / "mug_in_box.npz"


def _files(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir()}


# ------------------------------------------------------------------------------ fileio


def test_all_or_nothing_puts_every_file_in_place_at_the_end(tmp_path):
    with all_or_nothing():
        write_atomic(tmp_path / "a.json", "{}")
        write_atomic(tmp_path / "b.bin", b"\x00\x01")
        assert not (tmp_path / "a.json").exists()  # held back until the block ends
    assert (tmp_path / "a.json").read_text() == "{}"
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    assert _files(tmp_path) == {"a.json", "b.bin"}  # no temporary file left


def test_all_or_nothing_leaves_nothing_when_the_block_fails(tmp_path):
    (tmp_path / "a.json").write_text("old")
    with pytest.raises(RuntimeError):
        with all_or_nothing():
            write_atomic(tmp_path / "a.json", "new")
            write_atomic(tmp_path / "b.json", "new")
            raise RuntimeError("the second output failed")
    assert _files(tmp_path) == {"a.json"}
    assert (tmp_path / "a.json").read_text() == "old"  # the earlier file is untouched


def test_an_inner_block_joins_the_outer_one(tmp_path):
    with pytest.raises(RuntimeError):
        with all_or_nothing():
            with all_or_nothing():
                write_atomic(tmp_path / "page.html", "<html>")
            raise RuntimeError("a later output failed")
    assert _files(tmp_path) == set()


def test_writing_the_same_path_twice_keeps_the_last(tmp_path):
    with all_or_nothing():
        write_atomic(tmp_path / "a.txt", "first")
        write_atomic(tmp_path / "a.txt", "second")
    assert (tmp_path / "a.txt").read_text() == "second"
    assert _files(tmp_path) == {"a.txt"}


def test_write_atomic_names_the_output_not_a_temporary_file(tmp_path):
    with pytest.raises(InputError) as exc:
        write_atomic(tmp_path / "missing" / "t.json", "{}")
    assert str(tmp_path / "missing" / "t.json") in str(exc.value)
    assert ".t.json." not in str(exc.value)


@pytest.mark.parametrize("case", ["folder", "missing folder", "file as folder output", "same as input", "same via other spelling",
                                  "two outputs", "not a regular file"])
def test_check_outputs_refuses(case, tmp_path):
    src = tmp_path / "in.npz"
    src.write_bytes(b"x")
    (tmp_path / "sub").mkdir()
    files, folders, needle = {}, {}, ""
    if case == "folder":
        files, needle = {"-o": tmp_path / "sub"}, "is a folder"
    elif case == "missing folder":
        files, needle = {"-o": tmp_path / "nope" / "t.json"}, "does not exist"
    elif case == "file as folder output":
        folders, needle = {"-o": src}, "is a file"
    elif case == "same as input":
        files, needle = {"-o": src}, "is also an input"
    elif case == "same via other spelling":
        files, needle = {"-o": tmp_path / "sub" / ".." / "in.npz"}, "is also an input"
    elif case == "two outputs":
        files, needle = {"-o": tmp_path / "t.json", "--report": tmp_path / "sub" / ".." / "t.json"}, "name the same path"
    elif case == "not a regular file":
        files, needle = {"-o": Path(os.devnull)}, "not a regular file"
    with pytest.raises(InputError) as exc:
        check_outputs(files, inputs=[src], folders=folders)
    assert needle in str(exc.value)
    assert "-o" in str(exc.value)


def test_check_outputs_accepts_new_files_and_folders_to_create(tmp_path):
    check_outputs({"-o": tmp_path / "t.json", "--png": None}, inputs=[tmp_path / "in.npz", None],
                  folders={"--out": tmp_path / "a" / "b"})


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_check_outputs_refuses_a_read_only_folder(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(InputError, match="not writable"):
            check_outputs({"-o": ro / "t.json"})
    finally:
        ro.chmod(0o700)


# ------------------------------------------------------------------------------ the CLI


def test_perceive_refuses_to_overwrite_its_frame(run_cli, tmp_path):
    frame = tmp_path / "f.npz"
    shutil.copy(FRAME, frame)
    before = frame.read_bytes()
    result = run_cli("perceive", frame, "--category", "mug", "-o", frame)
    assert result.code == 3, result.err
    assert "-o/--output" in result.err and "is also an input" in result.err
    assert frame.read_bytes() == before


def test_plan_refuses_to_overwrite_its_spec_before_any_work(run_cli, tmp_path):
    spec = tmp_path / "s.yaml"
    shutil.copy(SPEC, spec)
    before = spec.read_bytes()
    result = run_cli("plan", spec, "--rgbd", FRAME, "-o", spec)
    assert result.code == 3
    assert "is also an input" in result.err
    assert spec.read_bytes() == before
    assert "perceive" not in result.out  # refused before perception ran


@pytest.mark.parametrize("option", ["--report", "--bundle", "--viz", "--png", "--save-qp", "-o"])
def test_plan_refuses_an_output_in_a_missing_folder_before_any_work(option, run_cli, tmp_path):
    args = ["plan", SPEC, "--rgbd", FRAME, "-o", tmp_path / "t.json", option, tmp_path / "missing" / "x"]
    if option == "-o":
        args = ["plan", SPEC, "--rgbd", FRAME, "-o", tmp_path / "missing" / "x"]
    result = run_cli(*args)
    assert result.code == 3
    assert option in result.err and "does not exist" in result.err
    assert _files(tmp_path) == set()


def test_view_refuses_to_overwrite_its_trajectory(run_cli, tmp_path):
    traj = tmp_path / "t.json"
    traj.write_text("{}")
    result = run_cli("view", traj, "-o", traj)
    assert result.code == 3
    assert "is also an input" in result.err
    assert traj.read_text() == "{}"


def test_synth_refuses_a_truth_file_that_is_its_spec(run_cli, tmp_path):
    spec = tmp_path / "f.truth.npz"  # a spec file named like the frame's truth file
    shutil.copy(SPEC, spec)
    result = run_cli("synth", spec, "-o", tmp_path / "f.npz")
    assert result.code == 3
    assert "truth file" in result.err and "is also an input" in result.err
    assert _files(tmp_path) == {"f.truth.npz"}


@pytest.mark.parametrize("value", ["width=nan", "height=12.5", "distance=inf", "fx=abc"])
def test_synth_camera_values_that_are_not_numbers_are_usage_errors(value, run_cli, tmp_path):
    result = run_cli("synth", SPEC, "--camera", value, "-o", tmp_path / "f.npz")
    assert result.code == 2
    assert "--camera" in result.err
    assert _files(tmp_path) == set()


@pytest.mark.parametrize("args", [["check", "t.json", "--step", "nan"], ["simulate", "t.json", "--truth", "x.npz", "--grip-force", "nan"],
                                  ["simulate", "t.json", "--truth", "x.npz", "--grip-force", "inf"]])
def test_non_finite_option_values_are_usage_errors(args, run_cli):
    result = run_cli(*args)
    assert result.code == 2
    assert "Traceback" not in result.err


# ------------------------------------------------------------------------------ all or nothing, end to end


@functools.lru_cache(maxsize=1)
def _object_file(folder: str) -> Path:
    from kpamctl.object_model import save_object_json
    from tests.test_planner import mug_object

    path = Path(folder) / "mug.json"
    save_object_json(mug_object(), path)
    return path


@pytest.fixture(scope="module")
def object_file(tmp_path_factory) -> Path:
    return _object_file(str(tmp_path_factory.mktemp("object")))


def test_plan_writes_no_output_when_a_late_one_fails(run_cli, tmp_path, object_file, monkeypatch):
    import kpamctl.viz.png as png

    def broken(*args, **kwargs):
        raise InputError("the picture could not be drawn")

    monkeypatch.setattr(png, "write_png_for", broken)
    out = tmp_path / "out"
    out.mkdir()
    result = run_cli("plan", SPEC, "--object", object_file, "-o", out / "t.json", "--report", out / "r.json",
                     "--bundle", out / "b.kpam.zip", "--viz", out / "p.html", "--png", out / "p.png")
    assert result.code == 3
    assert "the picture could not be drawn" in result.err
    assert _files(out) == set()  # not the trajectory, report, bundle or page either


def test_plan_writes_every_output_when_it_succeeds(run_cli, tmp_path, object_file):
    result = run_cli("plan", SPEC, "--object", object_file, "-o", tmp_path / "t.json", "--report", tmp_path / "r.json",
                     "--bundle", tmp_path / "b.kpam.zip")
    assert result.code == 0, result.err
    assert _files(tmp_path) == {"t.json", "r.json", "b.kpam.zip"}


def test_view_leaves_no_page_when_the_png_fails(run_cli, tmp_path, monkeypatch):
    import kpamctl.viz.png as png
    from kpamctl.plan.trajectory import save_trajectory
    from tests.test_viz import planned_trajectory

    traj = tmp_path / "t.json"
    save_trajectory(planned_trajectory(), traj)

    def broken(*args, **kwargs):
        raise InputError("the picture could not be drawn")

    monkeypatch.setattr(png, "write_png_for", broken)
    result = run_cli("view", traj, "-o", tmp_path / "p.html", "--png", tmp_path / "p.png")
    assert result.code == 3
    assert _files(tmp_path) == {"t.json"}
