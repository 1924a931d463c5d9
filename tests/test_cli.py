"""The command line as a user meets it: help, version, exit codes, schemas, no tracebacks."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest

from kpamctl import __version__
from tests.conftest import REPO

SPECS = sorted((REPO / "specs").glob("*.yaml"))


def test_version(run_cli):
    result = run_cli("--version")
    assert result.code == 0
    assert result.out.strip() == f"kpamctl {__version__}"


@pytest.mark.parametrize("command", [[], ["validate"], ["schema"], ["import-kpam"]])
def test_help_everywhere(command, run_cli):
    result = run_cli(*command, "--help")
    assert result.code == 0
    assert "Usage" in result.out


@pytest.mark.parametrize(
    "args",
    [["validate"], ["schema", "nope"], ["validate", "--format", "xml", "x.yaml"], ["frobnicate"], ["import-kpam", "x.yaml"]],
    ids=["no spec", "unknown schema", "bad format", "unknown command", "missing -o"],
)
def test_usage_errors_exit_2(args, run_cli):
    result = run_cli(*args)
    assert result.code == 2
    assert "Traceback" not in result.err


def test_bundled_specs_validate(run_cli):
    assert len(SPECS) >= 3
    result = run_cli("validate", *SPECS)
    assert result.code == 0, result.err
    assert result.out.count(": ok") == len(SPECS)


@pytest.mark.parametrize("name", ["task", "solver", "trajectory", "object"])
def test_schema_command_prints_a_valid_schema(name, run_cli):
    result = run_cli("schema", name)
    assert result.code == 0
    schema = json.loads(result.out)
    jsonschema.Draft202012Validator.check_schema(schema)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"


def test_internal_error_is_exit_1_without_traceback(monkeypatch, run_cli, tmp_path):
    import kpamctl.spec.validate as validate

    def broken(path):
        raise RuntimeError("boom")

    monkeypatch.setattr(validate, "validate_spec_file", broken)
    monkeypatch.delenv("KPAMCTL_DEBUG", raising=False)
    result = run_cli("validate", tmp_path / "x.yaml")
    assert result.code == 1
    assert "internal error: RuntimeError: boom" in result.err
    assert "Traceback" not in result.err


def test_console_script_exit_codes(tmp_path):
    """The installed entry point, as a separate process (what `make demo` runs)."""
    exe = Path(sys.executable).with_name("kpamctl")
    ok = subprocess.run([exe, "validate", *SPECS], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text("task: [unclosed\n")
    fail = subprocess.run([exe, "validate", bad], capture_output=True, text=True)
    assert fail.returncode == 3
    assert fail.stderr.startswith(f"{bad}:2:1: error: $: YAML syntax error")
    assert "Traceback" not in fail.stderr


def test_category_help_lists_the_category_table(run_cli):
    from kpamctl.category import CATEGORIES

    result = run_cli("train", "--help")
    assert result.code == 0
    text = " ".join(result.out.replace("│", " ").split())
    assert f"Object category: {', '.join(sorted(CATEGORIES))}." in text


def test_loading_the_command_line_imports_no_numerical_library():
    code = "import sys, kpamctl.cli; print(sorted(m for m in ('numpy', 'torch', 'open3d', 'scipy') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO).stdout
    assert out.strip() == "[]"
