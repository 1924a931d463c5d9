"""Trained weights on disk: ``<dir>/<category>_<kind>.pt`` (a state_dict) + ``<category>_<kind>.json``
+ ``<category>_<kind>.onnx`` (the same network for run-time inference, :mod:`kpamctl.perception.onnx_export`).

``kind`` is ``keypoints`` or ``completion``. The JSON metadata holds the architecture (enough to
rebuild the module), the input definition it was trained on (:func:`kpamctl.perception.observation.input_spec`),
the data (folders, seed ranges), the training settings and the validation metrics. Shipped weights
live in ``kpamctl/perception/weights/`` (:data:`PACKAGE_WEIGHTS`), produced by ``kpamctl train …``.
"""

from __future__ import annotations

import hashlib
import json
import os
from functools import lru_cache
from pathlib import Path
from typing import Any

from kpamctl.category import CATEGORIES
from kpamctl.errors import InputError
from kpamctl.fileio import write_atomic

PACKAGE_WEIGHTS = Path(__file__).resolve().parent / "weights"
KINDS = ("keypoints", "completion")
WEIGHTS_FORMAT = "kpamctl-perception-weights-1"


def weights_paths(weights_dir: str | os.PathLike[str] | None, category: str, kind: str) -> tuple[Path, Path]:
    """(state_dict ``.pt``, metadata ``.json``) of ``category``/``kind`` in ``weights_dir`` (default:
    the category's own, ``Category.weights_dir``, else the shipped ones)."""
    if kind not in KINDS:
        raise InputError(f"unknown model kind {kind!r}; known: {', '.join(KINDS)}")
    record = CATEGORIES.get(category)
    own = record.weights_dir if record is not None else ""
    d = Path(weights_dir) if weights_dir is not None else Path(own) if own else PACKAGE_WEIGHTS
    return d / f"{category}_{kind}.pt", d / f"{category}_{kind}.json"


def file_sha256(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a file's bytes (an ONNX export records its ``.pt``'s)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def onnx_path(weights_dir: str | os.PathLike[str] | None, category: str, kind: str) -> Path:
    """The ``.onnx`` export beside ``category``/``kind``'s ``.pt`` (same folder rules as :func:`weights_paths`)."""
    return weights_paths(weights_dir, category, kind)[0].with_suffix(".onnx")


def save_weights(model: Any, metadata: dict[str, Any], weights_dir: str | os.PathLike[str], category: str, kind: str) -> tuple[Path, Path]:
    """Write ``model``'s state_dict and ``metadata`` (atomically); returns both paths."""
    import io

    import torch

    pt, meta = weights_paths(weights_dir, category, kind)
    pt.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    torch.save({k: v.detach().cpu() for k, v in model.state_dict().items()}, buf)
    write_atomic(pt, buf.getvalue())
    write_atomic(meta, json.dumps({"format": WEIGHTS_FORMAT, **metadata}, indent=2) + "\n")
    return pt, meta


def read_metadata(weights_dir: str | os.PathLike[str] | None, category: str, kind: str) -> dict[str, Any]:
    """The metadata of trained weights; InputError (with the command that makes them) if missing."""
    pt, meta = weights_paths(weights_dir, category, kind)
    if category not in CATEGORIES:
        raise InputError(f"unknown category '{category}'; known: {', '.join(CATEGORIES)}")
    if not pt.is_file() or not meta.is_file():
        raise InputError(
            f"no trained {kind} model for '{category}' in {pt.parent} (missing {pt.name if not pt.is_file() else meta.name}); "
            f"run `kpamctl train {kind} --category {category}` first (writing its weights to that folder)"
        )
    try:
        data = json.loads(meta.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"{meta}: unreadable weights metadata ({exc})") from None
    if data.get("format") != WEIGHTS_FORMAT or data.get("kind") != kind or data.get("category") != category:
        raise InputError(f"{meta}: not {kind} weights for '{category}' (format {data.get('format')!r}, "
                         f"kind {data.get('kind')!r}, category {data.get('category')!r})")
    return data


def load_model(weights_dir: str | os.PathLike[str] | None, category: str, kind: str, device: str = "cpu") -> tuple[Any, dict[str, Any]]:
    """The trained network (eval mode) and its metadata; InputError if missing, stale or unreadable.

    Weights are checked against the current input definition, so a model trained on another grid or
    frame is refused instead of silently giving wrong answers. Loaded models are cached per file.
    """
    pt, _ = weights_paths(weights_dir, category, kind)
    meta = read_metadata(weights_dir, category, kind)
    return _load_cached(str(pt.resolve()), pt.stat().st_mtime_ns, category, kind, device, json.dumps(meta)), meta


def check_input_definition(path: str | os.PathLike[str], meta: dict[str, Any], category: str, kind: str) -> None:
    """InputError unless ``meta`` was trained on the code's input definition of ``category``."""
    from kpamctl.perception.observation import input_spec

    if meta.get("input") != input_spec(category):
        raise InputError(f"{path}: these weights were trained on another input definition "
                         f"({meta.get('input')}); retrain with `kpamctl train {kind} --category {category}`")


@lru_cache(maxsize=8)
def _load_cached(pt: str, mtime_ns: int, category: str, kind: str, device: str, meta_json: str) -> Any:
    import torch

    from kpamctl.perception.completion_net import CompletionNet, CompletionNetConfig
    from kpamctl.perception.keypoint_net import KeypointNet, KeypointNetConfig

    meta = json.loads(meta_json)
    check_input_definition(pt, meta, category, kind)
    try:
        if kind == "keypoints":
            model: KeypointNet | CompletionNet = KeypointNet(KeypointNetConfig.from_dict(meta["model"]["config"]))
        else:
            model = CompletionNet(CompletionNetConfig.from_dict(meta["model"]["config"]))
        state = torch.load(pt, map_location="cpu", weights_only=True)
        model.load_state_dict(state)
    except (KeyError, TypeError, RuntimeError, OSError, ValueError) as exc:
        raise InputError(f"{pt}: cannot load the {kind} weights ({exc})") from None
    return model.to(device).eval()
