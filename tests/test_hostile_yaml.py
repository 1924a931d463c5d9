"""Hostile YAML and JSON text: alias bombs, deep nesting, oversized files, tags, huge integers, and
the YAML 1.2 numbers users write. Each refusal is a located exit 3 that names the limit, fast; valid
numbers are numbers."""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

import pytest

from kpamctl.errors import SpecError
from kpamctl.limits import MAX_INTEGER_DIGITS, MAX_SPEC_BYTES, MAX_YAML_ALIASES, MAX_YAML_DEPTH, MAX_YAML_NODES
from kpamctl.spec.yamldoc import load_yaml, parse_yaml
from tests.conftest import REPO

SPEC = (REPO / "specs" / "mug_in_box.yaml").read_text(encoding="utf-8")
FAST_S = 5.0
"""Seconds: the most a refusal of a hostile file of a few kB may take."""


def spec_with(old: str, new: str) -> str:
    """The shipped mug_in_box spec with ``old`` (which occurs once) replaced by ``new``."""
    assert SPEC.count(old) == 1, f"mutation anchor {old!r} must occur once"
    return SPEC.replace(old, new)


def write(tmp_path: Path, text: str, name: str = "spec.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def location(err: str, path: Path) -> tuple[int, int]:
    """(line, column) of the first diagnostic about ``path`` in ``err``."""
    match = re.search(rf"^{re.escape(str(path))}:(\d+):(\d+): error: ", err, re.M)
    assert match, err
    return int(match[1]), int(match[2])


def where(text: str, needle: str, occurrence: int = 1) -> tuple[int, int]:
    """1-based (line, column) of the ``occurrence``-th ``needle`` in ``text``."""
    index = -1
    for _ in range(occurrence):
        index = text.index(needle, index + 1)
    before = text[:index]
    return before.count("\n") + 1, index - (before.rfind("\n") + 1) + 1


def alias_bomb(levels: int = 7, width: int = 10) -> str:
    """``width ** levels`` leaves from a few hundred bytes: each level lists the one before ``width`` times."""
    lines = [f"l0: &l0 [{', '.join(['x'] * width)}]"]
    lines += [f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * width)}]" for i in range(1, levels)]
    return "\n".join(lines) + "\n"


def refused(text: str, **kwargs) -> str:
    """The one diagnostic parse_yaml gives ``text``, as 'LINE:COL: MESSAGE'."""
    with pytest.raises(SpecError) as caught:
        parse_yaml(text, "t.yaml", **kwargs)
    [diag] = caught.value.diagnostics
    return f"{diag.line}:{diag.column}: {diag.message}"


# ------------------------------------------------------------------------------ aliases


def test_an_alias_bomb_is_refused_fast_at_the_alias_that_crosses_the_limit(run_cli, tmp_path):
    bomb = alias_bomb()
    assert len(bomb.encode()) < 2048  # 10⁷ leaves
    text = bomb + SPEC
    path = write(tmp_path, text)
    start = time.perf_counter()
    result = run_cli("validate", path)
    assert time.perf_counter() - start < FAST_S
    assert result.code == 3
    line, column = location(result.err, path)
    assert text.splitlines()[line - 1][column - 1:].startswith("*l")
    assert f"alias expansion exceeds {MAX_YAML_NODES} values" in result.err
    assert "Traceback" not in result.err


def test_an_alias_bomb_as_a_kpam_config_writes_nothing(run_cli, tmp_path):
    path = write(tmp_path, alias_bomb() + "task_name: t\n", "kpam.yaml")
    out = tmp_path / "spec.yaml"
    result = run_cli("import-kpam", path, "-o", out)
    assert result.code == 3
    assert f"alias expansion exceeds {MAX_YAML_NODES} values" in result.err
    assert location(result.err, path)[0] == 6
    assert not out.exists()


def test_an_alias_bomb_as_a_solver_profile_is_refused_in_the_profile(run_cli, tmp_path):
    profile = write(tmp_path, alias_bomb() + "name: bomb\n", "bomb.yaml")
    spec = write(tmp_path, spec_with("profile: sqp_default", "profile: bomb.yaml"))
    result = run_cli("validate", spec)
    assert result.code == 3
    assert f"{profile}:6:" in result.err and f"alias expansion exceeds {MAX_YAML_NODES} values" in result.err


def test_more_aliases_than_the_limit_are_refused_at_the_first_one_too_many(run_cli, tmp_path):
    uses = ", ".join(["*one"] * (MAX_YAML_ALIASES + 1))
    text = spec_with("version: 1\n", f"version: &one 1\nextra: [{uses}]\n")
    path = write(tmp_path, text)
    result = run_cli("validate", path)
    assert result.code == 3
    assert location(result.err, path) == where(text, "*one", MAX_YAML_ALIASES + 1)
    assert f"more than {MAX_YAML_ALIASES} aliases" in result.err


def test_an_alias_inside_the_node_it_names_is_refused(run_cli, tmp_path):
    text = spec_with("keypoints: [bottom_center, top_center, handle_center]", "keypoints: &k [bottom_center, *k]")
    path = write(tmp_path, text)
    result = run_cli("validate", path)
    assert result.code == 3
    assert location(result.err, path) == where(text, "*k")
    assert "alias '*k' is inside the node it names" in result.err


def test_an_alias_counts_at_the_depth_it_expands_to():
    anchored = "[" * (MAX_YAML_DEPTH - 2) + "]" * (MAX_YAML_DEPTH - 2)  # in the root mapping: 1 level short
    assert parse_yaml(f"a: &a {anchored}\nb: [*a]\n", "t.yaml").data["b"][0] is not None
    text = f"a: &a {anchored}\nb: [[*a]]\n"
    assert refused(text) == f"2:6: alias '*a' nests lists and mappings deeper than {MAX_YAML_DEPTH} levels"


def test_values_up_to_the_limit_load_and_one_alias_more_is_refused(monkeypatch):
    limit = 5_000  # the counting, at a limit small enough to load quickly
    monkeypatch.setattr("kpamctl.spec.yamldoc.MAX_YAML_NODES", limit)
    head = "a: &a [" + ", ".join(["0"] * 98) + "]\nb: ["  # root, 2 keys, b's list, a's list of 98: 103 values
    most = (limit - 103) // 99
    assert len(parse_yaml(head + ", ".join(["*a"] * most) + "]\n", "t.yaml").data["b"]) == most
    text = head + ", ".join(["*a"] * (most + 1)) + "]\n"
    line, column = where(text, "*a", most + 1)
    assert refused(text) == f"{line}:{column}: alias expansion exceeds {limit} values"
    text = "a: [" + "0, " * limit + "]\n"  # no aliases: the value that crosses is refused
    line, column = where(text, "0", limit - 2)  # root, key and list count too
    assert refused(text) == f"{line}:{column}: document has more than {limit} values"


# ------------------------------------------------------------------------------ nesting depth


@pytest.mark.parametrize("text, line, column", [
    ("a: " + "[" * 100_000 + "]" * 100_000 + "\n", 1, 3 + MAX_YAML_DEPTH),
    ("".join(f"{'  ' * i}k{i}:\n" for i in range(MAX_YAML_DEPTH + 10)) + "  " * (MAX_YAML_DEPTH + 10) + "x\n",
     MAX_YAML_DEPTH + 1, 2 * MAX_YAML_DEPTH + 1),
    ("a:\n" + "".join(f"{'  ' * i}-\n" for i in range(1, MAX_YAML_DEPTH + 10)), MAX_YAML_DEPTH + 1, 2 * MAX_YAML_DEPTH + 1),
], ids=["flow lists 100000 deep", "block mappings", "block lists"])
def test_nesting_past_the_limit_is_refused_fast_where_it_crosses(text, line, column, run_cli, tmp_path):
    path = write(tmp_path, text)
    start = time.perf_counter()
    result = run_cli("validate", path)
    assert time.perf_counter() - start < FAST_S
    assert result.code == 3
    assert location(result.err, path) == (line, column)
    assert f"lists and mappings nest deeper than {MAX_YAML_DEPTH} levels" in result.err


def test_nesting_up_to_the_limit_loads():
    levels = MAX_YAML_DEPTH - 1  # the root mapping is the first level
    data = parse_yaml("a: " + "[" * levels + "1" + "]" * levels + "\n", "t.yaml").data["a"]
    for _ in range(levels):
        data = data[0]
    assert data == 1


# ------------------------------------------------------------------------------ file size


def test_a_spec_larger_than_the_limit_is_refused_unread(run_cli, tmp_path):
    path = write(tmp_path, SPEC + "#" * (MAX_SPEC_BYTES - len(SPEC.encode())) + "\n")
    result = run_cli("validate", path)
    assert result.code == 3
    assert f"{path}:1:1: error: $: file is larger than {MAX_SPEC_BYTES} bytes" in result.err


def test_a_huge_sparse_file_is_refused_from_its_size(run_cli, tmp_path):
    path = tmp_path / "huge.yaml"
    with path.open("wb") as f:
        f.truncate(8 << 30)  # 8 GiB of holes: reading it would take the machine
    start = time.perf_counter()
    result = run_cli("validate", path)
    assert time.perf_counter() - start < FAST_S
    assert result.code == 3
    assert f"{path}:1:1: error: $: file is larger than {MAX_SPEC_BYTES} bytes" in result.err


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="no /dev/zero")
def test_an_endless_device_is_read_no_further_than_the_limit(run_cli):
    result = run_cli("validate", "/dev/zero")
    assert result.code == 3
    assert f"/dev/zero:1:1: error: $: file is larger than {MAX_SPEC_BYTES} bytes" in result.err


def test_the_size_limit_is_the_callers(tmp_path):
    path = write(tmp_path, '{"a": [' + ", ".join(["1.5"] * 40) + "]}", "doc.json")
    size = path.stat().st_size
    assert len(load_yaml(path, max_bytes=size).data["a"]) == 40
    with pytest.raises(SpecError, match=f"file is larger than {size - 1} bytes"):
        load_yaml(path, max_bytes=size - 1)


def test_spec_text_larger_than_the_limit_is_refused():
    assert refused("a: 1\n" + "#" * MAX_SPEC_BYTES) == f"1:1: file is larger than {MAX_SPEC_BYTES} bytes (0.25 MiB), the most accepted for this kind of file"


# ------------------------------------------------------------------------------ tags


@pytest.mark.parametrize("old, new, tagged, path, message", [
    ("weight: 1.0", "weight: !!python/object:os.system 1.0", "!!python", "$.place.costs[0].weight",
     "tag '!!python/object:os.system' is not supported"),
    ("description: Pick", "description: !!binary Pick", "!!binary", "$.description", "tag '!!binary' is not supported"),
    ("robot: iiwa14_wsg50", "robot: !foo iiwa14_wsg50", "!foo", "$.robot", "tag '!foo' is not supported"),
    ("task: mug_in_box", "task: !!timestamp nonsense", "!!timestamp", "$.task", "tag '!!timestamp' is not supported"),
    ("knots: 30", "knots: !!int abc", "!!int", "$.trajectory.knots", "'abc' is not a valid !!int"),
    ("weight: 1.0", "weight: !!float x", "!!float", "$.place.costs[0].weight", "'x' is not a valid !!float"),
    ("task: mug_in_box", "task: !!bool maybe", "!!bool", "$.task", "'maybe' is not a valid !!bool"),
    ("keypoints: [bottom_center, top_center, handle_center]", "keypoints: !!set {bottom_center, top_center, handle_center}",
     "!!set", "$.keypoints", "tag '!!set' is not supported"),
], ids=["python object", "binary", "local tag", "timestamp", "int", "float", "bool", "set"])
def test_a_tag_kpamctl_does_not_read_is_a_located_error(old, new, tagged, path, message, run_cli, tmp_path):
    text = spec_with(old, new)
    spec = write(tmp_path, text)
    result = run_cli("validate", spec)
    assert result.code == 3
    line, column = where(text, tagged)
    assert f"{spec}:{line}:{column}: error: {path}: {message}" in result.err


def test_core_tags_are_honoured(run_cli, tmp_path):
    assert run_cli("validate", write(tmp_path, spec_with("weight: 1.0", "weight: !!float 1"), "a.yaml")).code == 0
    text = spec_with("margin: 0.005", "margin: !!str 0.005")
    spec = write(tmp_path, text, "b.yaml")
    result = run_cli("validate", spec)
    assert result.code == 3
    assert f"{spec}:{where(text, '!!str')[0]}:" in result.err and "expected a number, got text '0.005'" in result.err


@pytest.mark.parametrize("value", ["2001-13-45", "=", "2001-12-14 21:59:43.10 -5"], ids=["impossible date", "equals sign", "timestamp"])
def test_plain_text_yaml_1_1_would_construct_stays_text(value, run_cli, tmp_path):
    spec = write(tmp_path, spec_with("description: Pick a mug", f"description: {value}\nx_: Pick a mug").replace("x_: ", "# "))
    assert run_cli("validate", spec).code == 0
    assert load_yaml(spec).data["description"] == value


# ------------------------------------------------------------------------------ integers


@pytest.mark.parametrize("old, field", [("knots: 30", "$.trajectory.knots"), ("weight: 1.0", "$.place.costs[0].weight")])
def test_a_400_digit_integer_is_refused_where_it_stands(old, field, run_cli, tmp_path):
    text = spec_with(old, old.split(":")[0] + ": " + "9" * 400)
    spec = write(tmp_path, text)
    result = run_cli("validate", spec)
    assert result.code == 3
    line, column = where(text, "9" * 400)
    assert f"{spec}:{line}:{column}: error: {field}: integer with 400 digits; at most {MAX_INTEGER_DIGITS} digits are accepted" in result.err


def test_integer_digits_up_to_the_limit_load():
    assert parse_yaml(f"a: -{'9' * MAX_INTEGER_DIGITS}\n", "t.yaml").data["a"] == -(10 ** MAX_INTEGER_DIGITS - 1)
    assert "digits" in refused(f"a: {'1' * (MAX_INTEGER_DIGITS + 1)}\n")
    assert "digits" in refused(f"a: 0x{'f' * (MAX_INTEGER_DIGITS + 1)}\n")
    assert "digits" in refused(f"{'1' * (MAX_INTEGER_DIGITS + 1)}: a\n")


# ------------------------------------------------------------------------------ numbers (YAML 1.2)


@pytest.mark.parametrize("literal, value", [
    ("1e-3", 1e-3), ("1.0e0", 1.0), ("1e308", 1e308), ("1.0E+3", 1000.0), (".5", 0.5), ("-1.5e-3", -1.5e-3),
    ("+2.", 2.0), ("12", 12), ("-7", -7), ("010", 10), ("0o17", 15), ("0x1F", 31),
    ("1_000", "1_000"), ("0b101", "0b101"), ("1:30", "1:30"), ("2001-12-14", "2001-12-14"), ("1e", "1e"),
    ('"1e3"', "1e3"), ("'1.0'", "1.0"), ("~", None), ("null", None),
    ("true", True), ("False", False), ("yes", True), ("off", False),
], ids=lambda v: repr(v))
def test_plain_scalars_read_as_yaml_1_2_core_with_yaml_1_1_booleans(literal, value):
    got = parse_yaml(f"a: {literal}\n", "t.yaml").data["a"]
    assert got == value and type(got) is type(value)


def test_json_numbers_read_as_json_reads_them():
    text = '{"a": [1e-3, 1.0e0, 1E+3, 1e308, -0.5, 12, -7, 0, true, false, null, "1e3"]}'
    assert parse_yaml(text, "t.json").data == json.loads(text)


def test_the_documented_number_forms_are_numbers():
    line = next(t for t in (REPO / "docs" / "spec-reference.md").read_text().splitlines() if t.startswith("Numbers like"))
    literals = re.findall(r"`([^`]+)`", line)
    assert literals
    for literal in literals:
        assert isinstance(parse_yaml(f"a: {literal}\n", "t.yaml").data["a"], float), literal


@pytest.mark.parametrize("old, new", [("weight: 1.0", "weight: 1.0e0"), ("tolerance: 0.005", "tolerance: 5.0e-3"),
                                      ("margin: 0.005", "margin: .5E-2")])
def test_exponent_numbers_validate_in_a_spec(old, new, run_cli, tmp_path):
    result = run_cli("validate", write(tmp_path, spec_with(old, new)))
    assert result.code == 0, result.err


def test_1e308_is_a_number_and_judged_by_its_range(run_cli, tmp_path):
    text = spec_with("weight: 1.0", "weight: 1.0e308")
    spec = write(tmp_path, text)
    result = run_cli("validate", spec)
    assert result.code == 3
    line, column = where(text, "1.0e308")
    assert f"{spec}:{line}:{column}: error: $.place.costs[0].weight: must be ≤" in result.err and "got 1e+308" in result.err


@pytest.mark.parametrize("literal", ["1e309", "-1e309", ".inf", "-.Inf", ".NaN", "!!float .nan"])
def test_non_finite_numbers_are_refused(literal, run_cli, tmp_path):
    text = spec_with("weight: 1.0", f"weight: {literal}")
    spec = write(tmp_path, text)
    result = run_cli("validate", spec)
    assert result.code == 3
    line, column = where(text, literal)
    assert f"{spec}:{line}:{column}: error: $.place.costs[0].weight: '{literal.split()[-1]}' is not a finite number" in result.err
