"""The term and scene-kind registries, the schemas and the docs list the same types."""

from __future__ import annotations

import re

from kpamctl.scene import SCENE_KINDS
from kpamctl.spec.schema import schema_document, schema_fragment_names
from kpamctl.terms import TERM_TYPES
from tests.conftest import REPO

DOC = (REPO / "docs" / "spec-reference.md").read_text(encoding="utf-8")


def _doc_sections(prefix: str) -> list[str]:
    """Names of the '### `name`' sections under a '## prefix' heading of the spec reference."""
    part = DOC.split(f"## {prefix}", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"^### `([a-z_]+)`", part, flags=re.M)


def test_term_registry_schema_and_docs_agree():
    task = schema_document("task")["$defs"]
    registry = set(TERM_TYPES)
    assert registry == set(task["constraint_term"]["properties"]["type"]["enum"])
    assert registry == set(schema_fragment_names("terms"))
    assert registry == set(_doc_sections("Term types"))
    for name, cls in TERM_TYPES.items():
        assert cls.type_name == name


def test_cost_capability_agrees():
    task = schema_document("task")["$defs"]
    as_cost = set(task["cost_term"]["properties"]["type"]["enum"])
    for name, cls in TERM_TYPES.items():
        fragment = schema_document(f"terms/{name}")["$defs"]
        assert cls.can_be_cost == ("cost" in fragment) == (name in as_cost), name
        assert "constraint" in fragment


def test_dispatch_covers_every_type_once():
    task = schema_document("task")["$defs"]
    for role in ("constraint", "cost"):
        term = task[f"{role}_term"]
        branches = [b["if"]["properties"]["type"]["const"] for b in term["allOf"]]
        assert sorted(branches) == sorted(term["properties"]["type"]["enum"])
        for b in term["allOf"]:
            assert b["then"]["$ref"] == f"terms/{b['if']['properties']['type']['const']}.schema.json#/$defs/{role}"


def test_scene_kinds_agree():
    task = schema_document("task")
    kinds = set(task["$defs"]["scene_object"]["properties"]) - {"pose"}
    assert kinds == set(SCENE_KINDS)
    assert kinds == set(_doc_sections("Scene objects"))
    for key, cls in SCENE_KINDS.items():
        assert cls.key == key


def test_path_constraint_capability_agrees():
    task = schema_document("task")["$defs"]
    path = task["path_term"]
    assert set(path["properties"]["type"]["enum"]) == {n for n, c in TERM_TYPES.items() if c.path_constraint}
    branches = [b["if"]["properties"]["type"]["const"] for b in path["allOf"]]
    assert sorted(branches) == sorted(path["properties"]["type"]["enum"])
    for b in path["allOf"]:
        assert b["then"]["$ref"] == f"terms/{b['if']['properties']['type']['const']}.schema.json#/$defs/constraint"
