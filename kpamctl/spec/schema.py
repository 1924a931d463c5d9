"""JSON Schema validation of loaded YAML documents, with located, human-sized messages.

The schemas in ``schemas/`` (draft 2020-12) are the authority on structure; this module turns
jsonschema's errors into :class:`~kpamctl.errors.Diagnostic`\\ s positioned on the offending YAML
node, with suggestions for likely typos.
"""

from __future__ import annotations

import difflib
import json
from functools import cache
from typing import Any, Iterable

import jsonschema
from jsonschema.exceptions import ValidationError
from referencing import Registry, Resource

from kpamctl.errors import Diagnostic
from kpamctl.resources import data_dir
from kpamctl.spec.yamldoc import PathKey, YamlDocument

SCHEMA_NAMES = ("task", "solver", "trajectory", "object", "ros_trajectory")
"""The top-level schemas ``kpamctl schema`` can print."""

_TYPE_WORDS = {
    "number": "a number",
    "integer": "a whole number",
    "string": "text",
    "array": "a list",
    "object": "a mapping (key: value)",
    "boolean": "true or false",
    "null": "nothing",
}


@cache
def _registry() -> tuple[Registry, dict[str, dict]]:
    """Every schema file under schemas/, registered by its ``$id``."""
    root = data_dir("schemas")
    resources, by_name = [], {}
    for path in sorted(root.rglob("*.schema.json")):
        contents = json.loads(path.read_text(encoding="utf-8"))
        resources.append((contents["$id"], Resource.from_contents(contents)))
        by_name[path.relative_to(root).as_posix().removesuffix(".schema.json")] = contents
    return Registry().with_resources(resources), by_name


def schema_document(name: str) -> dict:
    """The schema ``name`` (``task``, ``solver``, ``trajectory``, ``object``, ``terms/<type>``)."""
    return _registry()[1][name]


def schema_fragment_names(folder: str) -> list[str]:
    """Names of the schema files in a sub-folder, e.g. the term fragments in ``terms``."""
    prefix = folder.rstrip("/") + "/"
    return sorted(n.removeprefix(prefix) for n in _registry()[1] if n.startswith(prefix))


@cache
def _validator(name: str) -> jsonschema.Draft202012Validator:
    registry, _ = _registry()
    return jsonschema.Draft202012Validator(schema_document(name), registry=registry)


def _constraint_only_terms() -> set[str]:
    """Term types the task schema accepts as constraints but not as costs."""
    defs = schema_document("task")["$defs"]
    as_constraint = set(defs["constraint_term"]["properties"]["type"]["enum"])
    return as_constraint - set(defs["cost_term"]["properties"]["type"]["enum"])


def _type_word(value: Any) -> str:
    if isinstance(value, bool):
        return "true/false"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return f"text '{value}'"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "a mapping"
    return "nothing" if value is None else type(value).__name__


def _suggest(word: str, choices: Iterable[str]) -> str:
    close = difflib.get_close_matches(str(word), list(choices), n=1, cutoff=0.6)
    return f"; did you mean '{close[0]}'?" if close else ""


def _hint(schema: dict) -> str:
    desc = schema.get("description")
    return f" ({desc})" if desc else ""


def _bound_message(error: ValidationError) -> str:
    v, value = error.validator, error.instance
    op = {"minimum": "≥", "exclusiveMinimum": ">", "maximum": "≤", "exclusiveMaximum": "<"}[v]
    msg = f"must be {op} {error.validator_value:g}, got {value:g}"
    schema = error.schema
    if v in ("maximum", "exclusiveMaximum") and schema.get("x-unit") == "m" and value / 1000 <= error.validator_value:
        msg += " (lengths are in metres; this looks like millimetres)"
    return msg


def _messages(error: ValidationError, doc: YamlDocument) -> list[Diagnostic]:
    """Diagnostics for one jsonschema error."""
    path: PathKey = tuple(error.absolute_path)
    v, schema, inst = error.validator, error.schema, error.instance
    props = schema.get("properties", {}) if isinstance(schema, dict) else {}
    if v == "required":
        missing = [name for name in error.validator_value if isinstance(inst, dict) and name not in inst]
        return [
            doc.diagnostic(path, f"missing required field '{name}'{_hint(props.get(name, {}))}")
            for name in missing
        ]
    if v == "additionalProperties" and isinstance(inst, dict):
        out = []
        for key in inst:
            if key in props:
                continue
            if schema.get("additionalProperties") is False:
                allowed = ", ".join(props)
                tail = _suggest(key, props) or f" (allowed here: {allowed})"
                out.append(doc.diagnostic(path + (key,), f"unknown field '{key}'{tail}", key=True))
        return out
    if v == "enum":
        choices = [str(c) for c in error.validator_value]
        if path and path[-1] == "type" and len(path) >= 2 and path[-3:-2] == ("costs",) and inst in _constraint_only_terms():
            return [doc.diagnostic(path, f"'{inst}' can only be a constraint; move it under place.constraints")]
        return [doc.diagnostic(path, f"'{inst}' is not one of {', '.join(choices)}{_suggest(inst, choices)}")]
    if v == "const":
        return [doc.diagnostic(path, f"must be {json.dumps(error.validator_value)}, got {json.dumps(inst)}")]
    if v == "type":
        wanted: list[str] = error.validator_value if isinstance(error.validator_value, list) else [error.validator_value]
        words = " or ".join(_TYPE_WORDS.get(w, w) for w in wanted)
        msg = f"expected {words}, got {_type_word(inst)}"
        if isinstance(inst, str) and "number" in wanted and any(u in inst for u in ("mm", "cm", "m", "deg")):
            msg += "; write a plain number (lengths in metres, angles as the field says)"
        return [doc.diagnostic(path, msg)]
    if v in ("minItems", "maxItems") and isinstance(inst, list):
        lo, hi = schema.get("minItems"), schema.get("maxItems")
        if lo is not None and lo == hi:
            what = schema.get("description") or f"{lo} items"
            return [doc.diagnostic(path, f"expected {what} — exactly {lo} items, got {len(inst)}")]
        bound = f"at least {lo}" if v == "minItems" else f"at most {hi}"
        return [doc.diagnostic(path, f"expected {bound} items, got {len(inst)}")]
    if v in ("minimum", "exclusiveMinimum", "maximum", "exclusiveMaximum"):
        return [doc.diagnostic(path, _bound_message(error))]
    if v == "pattern":
        if "propertyNames" in error.absolute_schema_path:  # a mapping key, e.g. a scene object's name
            return [doc.diagnostic(path + (inst,), f"'{inst}' is not {schema.get('description', 'a valid name')}", key=True)]
        desc = schema.get("description", f"text matching {error.validator_value}")
        return [doc.diagnostic(path, f"'{inst}' is not {desc}")]
    if v in ("minLength", "minProperties"):
        return [doc.diagnostic(path, "must not be empty")]
    return [doc.diagnostic(path, error.message)]


def schema_diagnostics(doc: YamlDocument, schema_name: str) -> list[Diagnostic]:
    """Every schema violation in ``doc`` against the schema ``schema_name``, located."""
    seen: set[tuple] = set()
    out: list[Diagnostic] = []
    for error in _validator(schema_name).iter_errors(doc.data):
        for diag in _messages(error, doc):
            key = (diag.line, diag.column, diag.path, diag.message)
            if key not in seen:
                seen.add(key)
                out.append(diag)
    return out
