"""A sweep of malformed inputs across every input kind: each is one valid file with one value
replaced (NaN, infinity, a huge number, the wrong type, an empty list, a missing key, a lying
shape). Whatever the command makes of it, it never ends in an internal error (exit 1), never shows a
traceback and never takes long. The fast cases run by default; ``-m slow`` runs the whole sweep."""

from __future__ import annotations

import copy
import functools
import io
import json
import time
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pytest
import yaml

from tests.conftest import REPO

SPEC = REPO / "specs" / "mug_in_box.yaml"
FRAME = REPO / "examples" / "mug_in_box.npz"
TRUTH = REPO / "examples" / "mug_in_box.truth.npz"
ALLOWED = {0, 2, 3, 4}
"""Exit codes a malformed input may give: ok (a harmless change), usage, invalid input, infeasible."""
MAX_SECONDS = 30.0
"""Wall seconds one malformed input may take (planning included) on this 2-core machine."""

JSON_VALUES: list[tuple[str, Any]] = [
    ("nan", float("nan")), ("inf", float("inf")), ("-inf", float("-inf")), ("huge", 1e300), ("bigint", 10 ** 400),
    ("negative", -1), ("zero", 0), ("text", "x"), ("empty list", []), ("empty map", {}), ("null", None), ("true", True),
    ("nested", [[[[1.0]]]]),
]


def _paths(data: Any, prefix: tuple = ()) -> Iterator[tuple]:
    """Every path to a value inside ``data`` (keys and list indices)."""
    yield prefix
    if isinstance(data, dict):
        for k, v in data.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            yield from _paths(v, prefix + (i,))


def _replaced(data: Any, path: tuple, value: Any, *, delete: bool = False) -> Any:
    out = copy.deepcopy(data)
    node = out
    for part in path[:-1]:
        node = node[part]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return out


def _sampled_paths(data: Any, n: int, seed: int, skip: tuple[str, ...] = ()) -> list[tuple]:
    """``n`` paths spread over the document (always the top-level keys), deterministic by seed."""
    paths = [p for p in _paths(data) if p and not any(str(part) in skip for part in p)]
    top = [p for p in paths if len(p) == 1]
    rest = [p for p in paths if len(p) > 1]
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(rest), size=min(n, len(rest)), replace=False) if rest else []
    return top + [rest[i] for i in sorted(pick)]


def _cases(data: Any, n_paths: int, seed: int, skip: tuple[str, ...] = ()) -> list[tuple[str, Any]]:
    """(name, mutated document) pairs: each sampled path given each hostile value, and deleted."""
    out = []
    for i, path in enumerate(_sampled_paths(data, n_paths, seed, skip)):
        where = "/".join(map(str, path))
        name, value = JSON_VALUES[i % len(JSON_VALUES)]
        out.append((f"{where}={name}", _replaced(data, path, value)))
        if isinstance(path[-1], str):
            out.append((f"{where} deleted", _replaced(data, path, None, delete=True)))
    return out


def _problem(result, seconds: float, what: str) -> str | None:
    """What is wrong with how a command met a malformed input, or None."""
    if result.code not in ALLOWED or "internal error" in result.err or "Traceback" in result.err:
        return f"{what}: exit {result.code}: {result.err.strip()[-300:]}"
    if seconds >= MAX_SECONDS:
        return f"{what}: took {seconds:.1f} s"
    return None


def _timed(run_cli, *args):
    t = time.perf_counter()
    result = run_cli(*args)
    return result, time.perf_counter() - t


# ------------------------------------------------------------------------------ inputs to mutate


@functools.lru_cache(maxsize=1)
def _trajectory_data() -> dict:
    from tests.test_viz import planned_trajectory

    return json.loads(json.dumps(planned_trajectory().to_dict()))


@functools.lru_cache(maxsize=1)
def _spec_data() -> dict:
    return yaml.safe_load(SPEC.read_text())


def _object_data() -> dict:
    from tests.test_planner import mug_object

    obj = mug_object()
    return {"category": obj.category, "keypoints": {k: np.asarray(v).tolist() for k, v in obj.keypoints.items()},
            "geometry": {"occupancy": {"file": "mug.occupancy.npy", "origin": obj.occupancy.origin.tolist(),
                                       "voxel_size": obj.occupancy.voxel_size}}}


def _write_object(folder: Path, data: dict) -> Path:
    from tests.test_planner import mug_object

    np.save(folder / "mug.occupancy.npy", mug_object().occupancy.occupancy)
    path = folder / "mug.json"
    path.write_text(json.dumps(data))
    return path


def _npz_cases(path: Path, seed: int, n: int) -> list[tuple[str, dict]]:
    """(name, arrays) pairs: one array of the file replaced by NaNs, a lying shape, text, or dropped."""
    with np.load(path, allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files}
    rng = np.random.default_rng(seed)
    keys = sorted(arrays)
    out = []
    for i, key in enumerate(rng.permutation(keys)[:n]):
        a = arrays[key]
        kind = ("nan", "shape", "text", "drop", "empty", "huge")[i % 6]
        b = dict(arrays)
        if kind == "nan":
            b[key] = np.full(a.shape, np.nan) if a.size else np.array(np.nan)
        elif kind == "shape":
            b[key] = a.reshape(-1)[: max(1, a.size // 2)]
        elif kind == "text":
            b[key] = np.array("x")
        elif kind == "drop":
            del b[key]
        elif kind == "empty":
            b[key] = np.zeros((0,) + a.shape[1:], dtype=a.dtype) if a.ndim else np.zeros(0)
        else:
            b[key] = np.full(a.shape, 1e30) if a.size else np.array(1e30)
        out.append((f"{key}:{kind}", b))
    return out


def _save_npz(path: Path, arrays: dict) -> Path:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    path.write_bytes(buf.getvalue())
    return path


# ------------------------------------------------------------------------------ the sweep

FAST, FULL = 12, 80
"""Sampled paths per document in the default run and in the ``slow`` sweep."""


def _run_cases(run_cli, cases, write, command, label: str) -> list[str]:
    """Write each malformed case with ``write(data) -> path``, run ``kpamctl *command(path)`` on it;
    what went wrong with the runs (:func:`_problem`)."""
    problems = []
    for name, data in cases:
        result, secs = _timed(run_cli, *command(write(data)))
        problems.append(_problem(result, secs, f"{label} with {name}"))
    return [p for p in problems if p]


def _write_text(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _trajectory_sweep(run_cli, tmp_path, n: int) -> list[str]:
    return _run_cases(run_cli, _cases(_trajectory_data(), n, seed=1, skip=("spec_yaml", "report")),
                      lambda d: _write_text(tmp_path / "t.json", json.dumps(d)), lambda p: ("check", p), "check")


def _spec_sweep(run_cli, tmp_path, n: int) -> list[str]:
    return _run_cases(run_cli, _cases(_spec_data(), n, seed=2),
                      lambda d: _write_text(tmp_path / "s.yaml", yaml.safe_dump(d)), lambda p: ("validate", p), "validate")


def _object_sweep(run_cli, tmp_path, n: int) -> list[str]:
    return _run_cases(run_cli, _cases(_object_data(), n, seed=3), lambda d: _write_object(tmp_path, d),
                      lambda p: ("plan", SPEC, "--object", p, "-o", tmp_path / "t.json"), "plan --object")


def _frame_sweep(run_cli, tmp_path, n: int) -> list[str]:
    return _run_cases(run_cli, _npz_cases(FRAME, seed=4, n=n), lambda a: _save_npz(tmp_path / "f.npz", a),
                      lambda p: ("perceive", p, "--category", "mug", "-o", tmp_path / "o.npz"), "perceive")


def _truth_sweep(run_cli, tmp_path, n: int) -> list[str]:
    traj = _write_text(tmp_path / "t.json", json.dumps(_trajectory_data()))
    return _run_cases(run_cli, _npz_cases(TRUTH, seed=5, n=n), lambda a: _save_npz(tmp_path / "f.truth.npz", a),
                      lambda p: ("check", traj, "--truth", p), "check --truth")


SWEEPS = {"trajectory": _trajectory_sweep, "spec": _spec_sweep, "object": _object_sweep, "frame": _frame_sweep,
          "truth": _truth_sweep}


@pytest.mark.parametrize("kind", sorted(SWEEPS))
def test_malformed_inputs_never_end_in_an_internal_error(kind, run_cli, tmp_path):
    problems = SWEEPS[kind](run_cli, tmp_path, FAST if kind not in ("object",) else 4)
    assert not problems, "\n".join(problems)


@pytest.mark.slow
@pytest.mark.parametrize("kind", sorted(SWEEPS))
def test_the_whole_sweep_never_ends_in_an_internal_error(kind, run_cli, tmp_path):
    problems = SWEEPS[kind](run_cli, tmp_path, FULL if kind not in ("object", "frame", "truth") else 30)
    assert not problems, "\n".join(problems)
