"""The docs say what the code does: every field is documented, the tutorial's spec and errors are real."""

from __future__ import annotations

import re

import pytest

from kpamctl.spec.schema import schema_document
from kpamctl.terms import TERM_TYPES
from tests.conftest import REPO

REFERENCE = (REPO / "docs" / "spec-reference.md").read_text(encoding="utf-8")
TUTORIAL = (REPO / "docs" / "tutorial-add-a-task.md").read_text(encoding="utf-8")
EXAMPLE = REPO / "specs" / "mug_on_shelf.yaml"  # the tutorial writes the shipped fourth task


def _section(heading: str) -> str:
    return REFERENCE.split(heading, 1)[1].split("\n### ", 1)[0]


def test_every_top_level_field_is_documented():
    for field in schema_document("task")["properties"]:
        assert f"| `{field}` |" in REFERENCE, field


@pytest.mark.parametrize("term", list(TERM_TYPES))
def test_every_term_field_is_documented(term):
    section = _section(f"### `{term}`")
    fragment = schema_document(f"terms/{term}")["$defs"]
    fields = set()
    for role in fragment.values():
        fields |= set(role["properties"]) - {"type", "name"}
    for field in fields:
        assert f"| `{field}` |" in section, f"{term}.{field}"


def test_tutorial_example_validates(run_cli):
    result = run_cli("validate", EXAMPLE)
    assert result.code == 0, result.err


def test_tutorial_snippets_are_in_the_example():
    example = EXAMPLE.read_text(encoding="utf-8")
    for block in re.findall(r"```yaml\n(.*?)```", TUTORIAL, flags=re.S):
        for line in block.strip().splitlines():
            assert line in example, line


def test_tutorial_error_messages_are_real(tmp_path, run_cli):
    text = EXAMPLE.read_text(encoding="utf-8")
    text = text.replace("target: shelf.board_center, offset: [0, 0, 0.012]", "target: shelf.board, offset: [0, 0, 0.012]")
    text = text.replace("to: top_center, target_axis", "to: top_centre, target_axis")
    broken = tmp_path / "mug_on_shelf.yaml"
    broken.write_text(text, encoding="utf-8")
    result = run_cli("validate", broken)
    assert result.code == 3
    shown = [l.removeprefix("specs/mug_on_shelf.yaml:") for l in TUTORIAL.splitlines() if l.startswith("specs/mug_on_shelf.yaml:")]
    got = [l.removeprefix(f"{broken}:") for l in result.err.splitlines() if l.startswith(str(broken))]
    assert got == shown
