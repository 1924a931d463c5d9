"""Synthetic worlds: ``wide`` (default) and ``classic``, chosen everywhere a procedural object is made."""

from __future__ import annotations

import json

import numpy as np
import pytest

from kpamctl.errors import InputError
from kpamctl.synth import make_instance, synth_dataset, synth_frame
from kpamctl.synth.instance import DEFAULT_WORLD, WORLDS
from kpamctl.synth.objects import procedural_object
from tests.conftest import REPO

SPEC = REPO / "specs" / "mug_in_box.yaml"


def test_worlds_and_default():
    assert set(WORLDS) == {"wide", "classic"} and DEFAULT_WORLD == "wide"
    with pytest.raises(InputError, match="unknown synthetic world 'narrow'"):
        make_instance("mug", 1, "narrow")


@pytest.mark.parametrize("category", ["mug", "shoe"])
def test_the_wide_world_differs_from_the_classic_except_in_its_classic_family(category):
    differ = 0
    for seed in range(16):
        a, b = make_instance(category, seed, "wide"), make_instance(category, seed, "classic")
        same = a.mesh.vertices.shape == b.mesh.vertices.shape and np.array_equal(a.mesh.vertices, b.mesh.vertices)
        # a wide instance of the classic family is its seed's classic instance
        assert same == (a.params["family"] == "classic"), (seed, a.params["family"])
        differ += not same
    assert 6 <= differ <= 15, f"{differ} of 16 {category} seeds differ between the worlds"


def test_the_object_records_its_world():
    assert procedural_object("shoe", 5, "classic").params["world"] == "classic"
    assert procedural_object("shoe", 5).params["world"] == "wide"


def test_frames_and_datasets_carry_the_world(tmp_path):
    res = synth_frame(SPEC, 3, tmp_path / "f.npz", world="classic")
    truth = np.load(res.truth_path)
    assert json.loads(str(truth["params"]))["world"] == "classic"
    assert json.loads(str(truth["params"]))["radius"] == make_instance("mug", 3, "classic").params["radius"]
    out = tmp_path / "ds"
    synth_dataset("mug", "val", 1, out, workers=1, progress=False, world="classic")
    assert json.loads((out / "dataset.json").read_text())["world"] == "classic"
    with pytest.raises(InputError, match="world"):  # the folder holds the other world's samples
        synth_dataset("mug", "val", 1, out, workers=1, progress=False, world="wide")


def test_world_option_on_the_cli(tmp_path, run_cli):
    bad = run_cli("synth", SPEC, "--world", "narrow", "-o", tmp_path / "f.npz")
    assert bad.code == 2 and "unknown world" in bad.err and not (tmp_path / "f.npz").exists()
    mesh_and_world = run_cli("eval-perception", "--category", "mug", "--meshes", tmp_path, "--world", "classic")
    assert mesh_and_world.code == 2 and "--world" in mesh_and_world.err
    ok = run_cli("synth", SPEC, "--seed", "4", "--world", "classic", "-o", tmp_path / "g.npz")
    assert ok.code == 0, ok.err
    assert json.loads(str(np.load(tmp_path / "g.truth.npz")["params"]))["world"] == "classic"


def test_eval_summarises_trials_per_design_family():
    from kpamctl.eval.records import TrialResult
    from kpamctl.eval.summary import family_table, summarise_families

    trials = [TrialResult(1, "completion", "success", family="barrel", physics={"success": True}),
              TrialResult(2, "completion", "grasp failure", family="barrel", physics={"success": False}),
              TrialResult(3, "completion", "success", family="stein", physics={"success": False}),
              TrialResult(4, "completion", "success")]
    rows = summarise_families(trials)
    assert list(rows) == ["unrecorded", "barrel", "stein"]  # "" sorts first
    assert rows["barrel"] == {"trials": 2, "successes": 1, "physics_successes": 1, "failures": {"grasp failure": 1}}
    assert rows["stein"]["physics_successes"] == 0 and rows["unrecorded"]["trials"] == 1
    table = family_table(rows, physics=True)
    assert "| barrel | 2 | 1 (50%) | 1 (50%) | grasp failure 1 |" in table
