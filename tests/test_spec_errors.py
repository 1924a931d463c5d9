"""Broken specs, written the way new users break them: each gets exact LINE:COL, message, exit 3."""

from __future__ import annotations

import pytest

BASE = """\
task: demo
category: mug
keypoints: [bottom_center, top_center, handle_center]
robot: iiwa14_wsg50
start: {q: [0, 0.4, 0, -1.4, 0, 1.3, 0]}
scene:
  table:
    box: {size: [0.9, 1.2, 0.04]}
    pose: {xyz: [0.65, 0, -0.02]}
  container:
    container: {inner: [0.2, 0.2, 0.1], wall: 0.008}
    pose: {xyz: [0.55, 0.35, 0]}
place:
  approach: {direction: [0, 0, -1], distance: 0.1}
  constraints:
    - type: point_to_point
      keypoint: bottom_center
      target: container.floor_center
      tolerance: 0.01
    - {type: keypoint_axis_alignment, from: bottom_center, to: top_center, target_axis: [0, 0, 1], tolerance_deg: 5}
    - {type: containment, container: container, margin: 0.005}
  costs:
    - {type: point_to_plane, keypoint: handle_center, target: container.center, plane_normal: [0, 1, 0], weight: 1.0}
trajectory: {knots: 30, profile: sqp_default}
"""


def mutate(old: str, new: str) -> str:
    assert BASE.count(old) == 1, f"mutation anchor {old!r} must occur once"
    return BASE.replace(old, new)


CASES = {
    "typo in a term type": (
        mutate("type: point_to_point", "type: point_to_pont"),
        ["16:13: error: $.place.constraints[0].type: 'point_to_pont' is not one of point_to_point, point_to_plane, "
         "keypoint_axis_alignment, axis_alignment, containment, clearance, support; did you mean 'point_to_point'?"],
    ),
    "missing tolerance": (
        mutate("      tolerance: 0.01\n", ""),
        ["16:7: error: $.place.constraints[0]: missing required field 'tolerance' "
         "(ball radius in metres, or box half-widths [x, y, z] in metres)"],
    ),
    "misspelt field": (
        mutate("tolerance: 0.01", "tolerence: 0.01"),
        ["16:7: error: $.place.constraints[0]: missing required field 'tolerance' "
         "(ball radius in metres, or box half-widths [x, y, z] in metres)",
         "19:7: error: $.place.constraints[0].tolerence: unknown field 'tolerence'; did you mean 'tolerance'?"],
    ),
    "unknown keypoint": (
        mutate("keypoint: bottom_center", "keypoint: bottom_centre"),
        ["17:17: error: $.place.constraints[0].keypoint: unknown keypoint 'bottom_centre'; did you mean 'bottom_center'?"],
    ),
    "keypoint not listed under keypoints": (
        mutate("keypoints: [bottom_center, top_center, handle_center]", "keypoints: [bottom_center, top_center]"),
        ["23:40: error: $.place.costs[0].keypoint: keypoint 'handle_center' is not listed under 'keypoints'; add it there"],
    ),
    "keypoint the category does not have": (
        mutate("keypoints: [bottom_center, top_center, handle_center]", "keypoints: [bottom_center, top_center, handle_center, spout]"),
        ["3:55: error: $.keypoints[3]: category 'mug' has no keypoint 'spout'; its keypoints: bottom_center, top_center, handle_center"],
    ),
    "wrong vector length": (
        mutate("target_axis: [0, 0, 1]", "target_axis: [0, 1]"),
        ["20:89: error: $.place.constraints[1].target_axis: expected a non-zero direction [x, y, z] — exactly 3 items, got 2"],
    ),
    "zero axis": (
        mutate("target_axis: [0, 0, 1]", "target_axis: [0, 0, 0]"),
        ["20:89: error: $.place.constraints[1].target_axis: must be a non-zero direction"],
    ),
    "tab indentation": (
        mutate("      keypoint: bottom_center", "\tkeypoint: bottom_center"),
        ["17:1: error: $: tab character in indentation; YAML indents with spaces only"],
    ),
    "negative tolerance": (
        mutate("tolerance: 0.01", "tolerance: -0.01"),
        ["19:18: error: $.place.constraints[0].tolerance: must be > 0, got -0.01"],
    ),
    "tolerance in millimetres": (
        mutate("tolerance: 0.01", "tolerance: 10"),
        ["19:18: error: $.place.constraints[0].tolerance: must be ≤ 0.5, got 10 (lengths are in metres; this looks like millimetres)"],
    ),
    "number with a unit": (
        mutate("tolerance: 0.01", "tolerance: 1cm"),
        ["19:18: error: $.place.constraints[0].tolerance: expected a number or a list, got text '1cm'; write a plain "
         "number (lengths in metres, angles as the field says)"],
    ),
    "angle tolerance out of range": (
        mutate("tolerance_deg: 5", "tolerance_deg: 270"),
        ["20:115: error: $.place.constraints[1].tolerance_deg: must be ≤ 180, got 270"],
    ),
    "unknown anchor": (
        mutate("target: container.floor_center", "target: container.floor"),
        ["18:15: error: $.place.constraints[0].target: scene object 'container' (container) has no anchor 'floor'; "
         "its anchors: origin, floor_center, center, rim_center"],
    ),
    "anchor on an object the scene lacks": (
        mutate("target: container.floor_center", "target: box.floor_center"),
        ["18:15: error: $.place.constraints[0].target: 'box.floor_center' refers to scene object 'box', which the "
         "scene does not have (it has: container, table)"],
    ),
    "duplicate scene name": (
        mutate("  container:\n    container:", "  table:\n    container:"),
        ["10:3: error: $.scene.table: duplicate key 'table' (first defined at line 7, column 3)"],
    ),
    "unknown robot": (
        mutate("robot: iiwa14_wsg50", "robot: iiwa7"),
        ["4:8: error: $.robot: unknown robot 'iiwa7'; built-in robots: iiwa14_wsg50, panda (or give {urdf: FILE, ee_frame: NAME})"],
    ),
    "start with the wrong number of joints": (
        mutate("q: [0, 0.4, 0, -1.4, 0, 1.3, 0]", "q: [0, 0.4, 0, -1.4, 0, 1.3]"),
        ["5:12: error: $.start.q: robot 'iiwa14_wsg50' has 7 joints; start.q has 6 values"],
    ),
    "unknown category": (
        mutate("category: mug", "category: mugs"),
        ["2:11: error: $.category: unknown category 'mugs'; known: mug, shoe; did you mean 'mug'?"],
    ),
    "unknown solver profile": (
        mutate("profile: sqp_default", "profile: sqp_defualt"),
        ["24:34: error: $.trajectory.profile: unknown solver profile 'sqp_defualt'; bundled: sqp_default, sqp_fast, "
         "sqp_reorient, sqp_robust; did you mean 'sqp_default'?"],
    ),
    "constraint-only term used as a cost": (
        mutate("    - {type: point_to_plane, keypoint: handle_center", "    - {type: containment, container: container}\n"
               "    - {type: point_to_plane, keypoint: handle_center"),
        ["23:14: error: $.place.costs[0].type: 'containment' can only be a constraint; move it under place.constraints"],
    ),
    "containment in something that is not a container": (
        mutate("{type: containment, container: container", "{type: containment, container: table"),
        ["21:38: error: $.place.constraints[2].container: scene object 'table' is a box, not a container"],
    ),
    "axis between a keypoint and itself": (
        mutate("to: top_center, target_axis", "to: bottom_center, target_axis"),
        ["20:64: error: $.place.constraints[1].to: 'from' and 'to' are the same keypoint 'bottom_center'; an axis needs two"],
    ),
    "reserved scene name": (
        mutate("  container:\n    container:", "  robot:\n    container:"),
        ["10:3: error: $.scene.robot: 'robot' is reserved (gripper, object, robot, world); choose another name",
         "18:15: error: $.place.constraints[0].target: 'container.floor_center' refers to scene object 'container', "
         "which the scene does not have (it has: robot, table)",
         "21:38: error: $.place.constraints[2].container: unknown scene object 'container' (containers in the scene: robot)",
         "23:63: error: $.place.costs[0].target: 'container.center' refers to scene object 'container', which the scene "
         "does not have (it has: robot, table)"],
    ),
    "two orientations in one pose": (
        mutate("pose: {xyz: [0.65, 0, -0.02]}", "pose: {xyz: [0.65, 0, -0.02], rpy: [0, 0, 0], quat: [1, 0, 0, 0]}"),
        ["9:51: error: $.scene.table.pose.quat: give one orientation, not rpy and quat"],
    ),
    "missing place": (
        BASE[: BASE.index("place:")] + "trajectory: {knots: 30, profile: sqp_default}\n",
        ["1:1: error: $: missing required field 'place' (the target configuration)"],
    ),
    "unclosed bracket": (
        mutate("keypoints: [bottom_center, top_center, handle_center]", "keypoints: [bottom_center, top_center, handle_center"),
        ["4:6: error: $: YAML syntax error: expected ',' or ']', but got ':' (while parsing a flow sequence at line 3)"],
    ),
    "key without a space after the colon": (
        mutate("category: mug", "category:mug"),
        ["2:1: error: $: expected 'key: value' (is the space after ':' missing?)"],
    ),
}


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_broken_spec_is_located(case, tmp_path, run_cli):
    text, expected = CASES[case]
    spec = tmp_path / "spec.yaml"
    spec.write_text(text, encoding="utf-8")
    result = run_cli("validate", spec)
    assert result.code == 3
    assert "Traceback" not in result.err
    lines = [line.removeprefix(f"{spec}:") for line in result.err.splitlines() if line.startswith(str(spec))]
    assert lines == expected


def test_base_spec_is_valid(tmp_path, run_cli):
    spec = tmp_path / "spec.yaml"
    spec.write_text(BASE, encoding="utf-8")
    result = run_cli("validate", spec)
    assert result.code == 0, result.err
    assert result.out.strip() == f"{spec}: ok"


@pytest.mark.parametrize(
    "content, expected",
    [
        (b"", "1:1: error: $: file is empty; expected a mapping of spec fields"),
        (b"# only a comment\n", "1:1: error: $: file is empty; expected a mapping of spec fields"),
        (b"- task: demo\n", "1:1: error: $: top level is a list; expected a mapping of spec fields (key: value)"),
        (b"mug_in_box\n", "1:1: error: $: top level is a single value 'mug_in_box'; expected a mapping of spec fields (key: value)"),
        (b"task: a\n\x89PNG\x00\x00", "2:1: error: $: not a text file (binary or not UTF-8); a spec is UTF-8 YAML"),
        (b"task: a\n---\ntask: b\n", "2:1: error: $: more than one YAML document ('---'); a file holds one"),
    ],
    ids=["empty", "comment only", "list", "scalar", "binary", "two documents"],
)
def test_unusable_files(content, expected, tmp_path, run_cli):
    spec = tmp_path / "spec.yaml"
    spec.write_bytes(content)
    result = run_cli("validate", spec)
    assert result.code == 3
    assert result.err.splitlines()[0] == f"{spec}:{expected}"


def test_missing_file_and_directory(tmp_path, run_cli):
    result = run_cli("validate", tmp_path / "nope.yaml", tmp_path)
    assert result.code == 3
    assert result.err.splitlines()[:2] == [
        f"{tmp_path / 'nope.yaml'}:1:1: error: $: file not found",
        f"{tmp_path}:1:1: error: $: is a directory, not a file",
    ]


def test_all_errors_of_all_files_at_once(tmp_path, run_cli):
    a, b, good = tmp_path / "a.yaml", tmp_path / "b.yaml", tmp_path / "good.yaml"
    a.write_text(mutate("category: mug", "category: mugs").replace("tolerance: 0.01", "tolerance: -1"))
    b.write_text(mutate("robot: iiwa14_wsg50", "robot: iiwa7"))
    good.write_text(BASE)
    result = run_cli("validate", a, good, b)
    assert result.code == 3
    errors = [line for line in result.err.splitlines() if ": error: " in line]
    assert [e.split(":")[0:3] for e in errors] == [[str(a), "2", "11"], [str(a), "19", "18"], [str(b), "4", "8"]]
    assert f"{good}: ok" in result.out
    assert result.err.splitlines()[-1] == "2 of 3 file(s) invalid"


def test_json_format(tmp_path, run_cli):
    import json

    spec = tmp_path / "spec.yaml"
    spec.write_text(mutate("tolerance: 0.01", "tolerance: 0"))
    result = run_cli("validate", "--format", "json", spec)
    assert result.code == 3
    payload = json.loads(result.out)
    assert payload["files"][0]["valid"] is False
    assert payload["files"][0]["errors"] == [
        {"file": str(spec), "line": 19, "column": 18, "path": "$.place.constraints[0].tolerance", "message": "must be > 0, got 0"}
    ]


def test_exponent_without_dot_is_a_number(tmp_path, run_cli):
    spec = tmp_path / "spec.yaml"
    spec.write_text(mutate("tolerance: 0.01", "tolerance: 1e-2"))
    assert run_cli("validate", spec).code == 0


def test_profile_by_path_is_validated(tmp_path, run_cli):
    (tmp_path / "mine.yaml").write_text("name: mine\nsqp: {max_iterations: 0}\n")
    spec = tmp_path / "spec.yaml"
    spec.write_text(mutate("profile: sqp_default", "profile: mine.yaml"))
    result = run_cli("validate", spec)
    assert result.code == 3
    lines = [l for l in result.err.splitlines() if "mine.yaml:" in l]
    assert f"{tmp_path / 'mine.yaml'}:2:23: error: $.sqp.max_iterations: must be ≥ 1, got 0" in lines
    assert any("missing required field 'trust_region'" in l for l in lines)
