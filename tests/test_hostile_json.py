"""Small JSON inputs (keypoints for `synth --mesh`, dataset manifests, eval's trial records) read
through one bounded reader: NaN, deep nesting, huge files and the wrong top-level type are exit 3
(or, for a campaign's own damaged trial record, a trial that runs again), never exit 1."""

from __future__ import annotations

import json

import pytest

from kpamctl.errors import InputError
from kpamctl.eval.trials import _config, _load_done
from kpamctl.fileio import read_json
from kpamctl.perception.data import read_manifest
from kpamctl.synth.objects import load_keypoints_json


@pytest.mark.parametrize("text, words", [
    ('{"a": NaN}', "NaN is not a number"),
    ('{"a": Infinity}', "Infinity is not a number"),
    ("[" * 100_000 + "]" * 100_000, "nests too deeply"),
    ('{"a": 1,}', ":1:9: invalid JSON"),
    ("9" * 5000, "invalid JSON"),
])
def test_read_json_refuses_what_json_should_not_hold(text, words, tmp_path):
    path = tmp_path / "k.json"
    path.write_text(text)
    with pytest.raises(InputError) as exc:
        read_json(path, "keypoints file")
    assert str(path) in str(exc.value) and words in str(exc.value)


def test_read_json_refuses_a_file_past_its_limit_without_reading_it_all(tmp_path):
    path = tmp_path / "k.json"
    path.write_text("[" + "0," * 1000 + "0]")
    with pytest.raises(InputError, match="at most 100 bytes"):
        read_json(path, "keypoints file", max_bytes=100)


def test_keypoints_json_that_is_a_list_or_nan_is_refused(tmp_path):
    path = tmp_path / "k.json"
    path.write_text('{"top_center": [0, 0, NaN]}')
    with pytest.raises(InputError, match="NaN"):
        load_keypoints_json(path, "mug")
    path.write_text("[1, 2, 3]")
    with pytest.raises(InputError, match="must be a JSON object"):
        load_keypoints_json(path, "mug")


@pytest.mark.parametrize("text", ["[1, 2]", '{"format": 1, "grid": [1]}', "[" * 50_000])
def test_a_dataset_manifest_that_is_not_one_is_refused(text, tmp_path):
    (tmp_path / "dataset.json").write_text(text)
    with pytest.raises(InputError) as exc:
        read_manifest(tmp_path, "mug", ("train",))
    assert "dataset.json" in str(exc.value)


@pytest.mark.parametrize("text", ["[1, 2]", '{"config": 1}', "[" * 50_000, "{}", "not json"])
def test_a_damaged_trial_record_is_run_again(text, tmp_path):
    config = _config(str(tmp_path / "s.yaml"), physics=False)
    path = tmp_path / "7.json"
    path.write_text(text if text != '{"config": 1}' else json.dumps({"config": config, "unknown_field": 1}))
    assert _load_done(path, config) is None
