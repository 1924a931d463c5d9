"""Run-time inference: the trained networks' ONNX exports on onnxruntime, without torch.

Why onnxruntime: torch is ≈ 2 s of imports and ≈ 150 MB of resident memory for two small 3D
U-Nets; onnxruntime loads in ≈ 0.1–0.2 s, runs the same graphs (exported by
:mod:`kpamctl.perception.onnx_export`) in float32 to ~1e-5 of torch's answers, about as fast as
torch on one thread, and is the standard CPU runtime for exported PyTorch models. Torch stays for
training only.

Sessions run sequentially with 1 intra-op thread by default (``KPAMCTL_ORT_THREADS`` sets
another count): a plan has one frame, and evaluation campaigns run one worker per core.

The mirror test-time augmentation is the one of :mod:`kpamctl.perception.inference`: every grid is
run together with its mirror (y → −y, grid index j → N − 1 − j) and the two answers are averaged
after mirroring the second back, in float32 as torch does.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from kpamctl.errors import InputError
from kpamctl.perception.weights import check_input_definition, file_sha256, onnx_path, read_metadata, weights_paths

THREADS_ENV = "KPAMCTL_ORT_THREADS"


@dataclass(frozen=True, eq=False)
class Session:
    """An onnxruntime session of one exported network; ``kind`` is ``keypoints`` or ``completion``."""

    kind: str
    session: Any

    def run(self, batch: np.ndarray) -> list[np.ndarray]:
        """The graph's outputs for a float32 ``(B, 2, N, N, N)`` batch."""
        return self.session.run(None, {"grid": batch})


def threads() -> int:
    """Intra-op threads of new sessions: ``KPAMCTL_ORT_THREADS`` (≥ 1), else 1."""
    raw = os.environ.get(THREADS_ENV, "1")
    try:
        n = int(raw)
    except ValueError:
        n = 0
    if n < 1:
        raise InputError(f"{THREADS_ENV}={raw!r}: want a whole number ≥ 1")
    return n


def load_session(weights_dir: str | os.PathLike[str] | None, category: str, kind: str) -> tuple[Session, dict[str, Any]]:
    """The ONNX session of ``category``/``kind`` and its metadata; InputError when the ``.onnx`` is
    missing, was exported from other ``.pt`` weights, or the weights are stale. Cached per file."""
    meta = read_metadata(weights_dir, category, kind)
    pt, _ = weights_paths(weights_dir, category, kind)
    path = onnx_path(weights_dir, category, kind)
    if not path.is_file():
        raise InputError(f"no ONNX export of the {kind} model for '{category}' ({path} is missing); "
                         f"run `kpamctl export-onnx --weights {path.parent}` to write it from {pt.name}")
    check_input_definition(pt, meta, category, kind)
    stamp = (path.stat().st_mtime_ns, pt.stat().st_mtime_ns)
    return _session_cached(str(path.resolve()), str(pt.resolve()), stamp, category, kind, threads()), meta


@lru_cache(maxsize=8)
def _session_cached(path: str, pt: str, stamp: tuple[int, int], category: str, kind: str, n_threads: int) -> Session:
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = n_threads
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.log_severity_level = 3
    try:
        session = ort.InferenceSession(path, sess_options=opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own, unexported exception types
        raise InputError(f"{path}: cannot load the ONNX {kind} model ({exc})") from None
    props = session.get_modelmeta().custom_metadata_map
    if props.get("kind") != kind or props.get("category") != category:
        raise InputError(f"{path}: not the {kind} model of '{category}' (kind {props.get('kind')!r}, category {props.get('category')!r})")
    if props.get("source_sha256") != file_sha256(pt):
        raise InputError(f"{path} was exported from other weights than {pt}; "
                         f"run `kpamctl export-onnx --weights {os.path.dirname(path)}` to export it again")
    return Session(kind, session)


def _batch(grids: np.ndarray) -> np.ndarray:
    x = np.asarray(grids, dtype=np.float32)
    return np.ascontiguousarray(np.concatenate([x, x[:, :, :, ::-1]], axis=0))


def predict_keypoints(session: Session, grids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Keypoints ``(B, K, 3)`` and expected errors σ ``(B, K)``, both in grid units (float64), of
    ``grids`` (B, 2, N, N, N)."""
    n = grids.shape[-2]
    positions, sigma = session.run(_batch(grids))
    b = len(grids)
    pos, mir = positions[:b], positions[b:].copy()
    mir[..., 1] = n - mir[..., 1]
    mean = np.float32(0.5) * (pos + mir)
    sig = np.float32(0.5) * (sigma[:b] + sigma[b:])
    return mean.astype(np.float64), sig.astype(np.float64)


def predict_occupancy(session: Session, grids: np.ndarray) -> np.ndarray:
    """Occupancy probabilities ``(B, 2, N, N, N)`` float32 (envelope, walls) of ``grids``; walls ≤ envelope."""
    (prob,) = session.run(_batch(grids))
    b = len(grids)
    out = np.float32(0.5) * (prob[:b] + prob[b:, :, :, ::-1])
    np.minimum(out[:, 1], out[:, 0], out=out[:, 1])
    return out.astype(np.float32, copy=False)
