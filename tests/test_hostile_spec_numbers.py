"""Numbers in a spec that no robot task means: positions, directions, targets and joint values are
bounded by the schema (at most kpamctl.limits.MAX_COORDINATE_M in magnitude), located exit 3."""

from __future__ import annotations

import json

import pytest

from kpamctl.limits import MAX_COORDINATE_M
from tests.conftest import REPO

SPEC = (REPO / "specs" / "mug_in_box.yaml").read_text()


@pytest.mark.parametrize("old, new, where", [
    ("pose: {xyz: [0.65, 0.0, -0.02]}", "pose: {xyz: [1.0e300, 0.0, -0.02]}", "$.scene.table.pose.xyz[0]"),
    ("direction: [0, 0, -1]", "direction: [0, 0, -1e9]", "$.place.approach.direction[2]"),
    ("offset: [0, 0, 0.015]", "offset: [0, 0, 5000]", "$.place.constraints[0].offset[2]"),
    ("start: {q: [0.0, 0.4,", "start: {q: [1e30, 0.4,", "$.start.q[0]"),
    ("target_axis: [0, 0, 1]", "target_axis: [0, -2e3, 1]", "$.place.constraints[1].target_axis[1]"),
], ids=["scene pose", "approach direction", "offset", "start joint", "target axis"])
def test_a_number_beyond_any_workspace_is_refused_where_it_stands(old, new, where, run_cli, tmp_path):
    assert old in SPEC
    path = tmp_path / "s.yaml"
    path.write_text(SPEC.replace(old, new))
    line = next(i for i, text in enumerate(SPEC.replace(old, new).splitlines(), 1) if new in text)
    result = run_cli("validate", path)
    assert result.code == 3
    assert f"{path}:{line}:" in result.err
    assert where in result.err and "1000" in result.err


def test_the_schema_bound_is_the_documented_limit():
    common = json.loads((REPO / "schemas" / "common.schema.json").read_text())
    coordinate = common["$defs"]["coordinate"]
    assert coordinate["maximum"] == MAX_COORDINATE_M == -coordinate["minimum"]
