"""Training the keypoint detector and the shape-completion network on synthetic datasets.

``train_keypoints`` / ``train_completion`` read a train-split folder written by
:func:`kpamctl.synth.synth_dataset` (and a val-split folder for validation), train with AdamW and a
cosine learning-rate decay, validate after every epoch with the inference code path (mirror
test-time augmentation), keep the weights of the best validation epoch, and write to ``out_dir``:

- ``<category>_<kind>.pt`` — the state_dict;
- ``<category>_<kind>.json`` — metadata (architecture, input definition, data seed ranges, settings,
  validation metrics; completion: the probability thresholds chosen on validation);
- ``<category>_<kind>.curve.json`` — the validation curve (one entry per epoch);
- ``<category>_<kind>.onnx`` — the same network for run-time inference on onnxruntime
  (:mod:`kpamctl.perception.onnx_export`).

Runs are seeded (weights init, shuffling, augmentation). Augmentation: the mirror y → −y of frame O
with probability ½ (a mirrored mug or shoe is a valid instance; see :mod:`kpamctl.perception.inference`).
A run stops after ``epochs`` or when ``max_minutes`` of wall time (counted from the call, data
loading included) are used; the learning-rate schedule follows whichever comes first, so a
time-capped run still ends at the small learning rate.
"""

from __future__ import annotations

import copy
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, TextIO

import numpy as np

from kpamctl.category import CATEGORIES
from kpamctl.errors import InputError
from kpamctl.fileio import write_atomic
from kpamctl.perception.data import SampleSet, load_samples
from kpamctl.perception.observation import input_spec
from kpamctl.perception.progress import ProgressBar
from kpamctl.perception.weights import save_weights, weights_paths

#: Default settings per model kind; with 4 000 training samples each run fits in ≈ 25 min on
#: 2 CPU cores, and ``max_minutes`` caps it anyway (docs/perception.md, "Training").
DEFAULTS: dict[str, dict[str, Any]] = {
    "keypoints": {"epochs": 12, "batch_size": 16, "lr": 2e-3},
    "completion": {"epochs": 8, "batch_size": 16, "lr": 2e-3},
}
DEFAULT_MAX_MINUTES = 28.0
WEIGHT_DECAY = 1e-4
WARMUP_FRACTION = 0.03
THRESHOLDS = tuple(np.round(np.arange(0.30, 0.71, 0.05), 2))


@dataclass(frozen=True)
class TrainResult:
    """What a training run did: files written, epochs run, the best validation epoch and its
    metrics (None without validation data), wall time (s), parameter count, whether the time cap
    stopped it, the per-epoch history and the ONNX export."""

    kind: str
    category: str
    weights: Path
    metadata: Path
    curve: Path
    epochs: int
    best_epoch: int
    validation: dict[str, Any] | None
    seconds: float
    parameters: int
    stopped_by_time: bool
    history: list[dict[str, Any]] = field(default_factory=list)
    onnx: Path | None = None


def train_keypoints(
    category: str,
    data_dir: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    val_dir: str | os.PathLike[str] | None = None,
    epochs: int = DEFAULTS["keypoints"]["epochs"],
    batch_size: int = DEFAULTS["keypoints"]["batch_size"],
    lr: float = DEFAULTS["keypoints"]["lr"],
    seed: int = 0,
    device: str = "cpu",
    progress: bool = True,
    max_minutes: float | None = DEFAULT_MAX_MINUTES,
    limit: int | None = None,
    widths: tuple[int, ...] | None = None,
    stream: TextIO | None = None,
) -> TrainResult:
    """Train the keypoint detector of ``category`` on ``data_dir`` (train split), validating on
    ``val_dir`` (val split); writes the weights, metadata and curve into ``out_dir``.
    ``limit``: use only the first ``limit`` samples of each folder (quick runs); ``widths``: U-Net
    channels per level instead of the default architecture's (stored with the weights);
    ``stream``: where progress goes (default stderr)."""
    return _train("keypoints", category, data_dir, out_dir, val_dir, epochs, batch_size, lr, seed, device,
                  progress, max_minutes, limit, widths, stream)


def train_completion(
    category: str,
    data_dir: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    val_dir: str | os.PathLike[str] | None = None,
    epochs: int = DEFAULTS["completion"]["epochs"],
    batch_size: int = DEFAULTS["completion"]["batch_size"],
    lr: float = DEFAULTS["completion"]["lr"],
    seed: int = 0,
    device: str = "cpu",
    progress: bool = True,
    max_minutes: float | None = DEFAULT_MAX_MINUTES,
    limit: int | None = None,
    widths: tuple[int, ...] | None = None,
    stream: TextIO | None = None,
) -> TrainResult:
    """Train the shape-completion network of ``category``; arguments as :func:`train_keypoints`."""
    return _train("completion", category, data_dir, out_dir, val_dir, epochs, batch_size, lr, seed, device,
                  progress, max_minutes, limit, widths, stream)


# --- the two tasks -------------------------------------------------------------------------------


@dataclass
class _Task:
    """What differs between the two trainings."""

    model: Any
    config: dict[str, Any]
    loss: Callable[[Any, Any, Any], tuple[Any, dict[str, float]]]  # (model, x, batch targets)
    targets: Callable[[SampleSet, np.ndarray, np.ndarray], Any]  # (set, indices, mirrored?) → tensor
    validate: Callable[[Any, SampleSet], dict[str, Any]]
    score_key: str  # lower is better
    extra_meta: Callable[[dict[str, Any]], dict[str, Any]]


def _keypoint_task(category: str, device: str, widths: tuple[int, ...] | None) -> _Task:
    import torch

    from kpamctl.perception.keypoint_net import KeypointNet, KeypointNetConfig, keypoint_loss

    names = list(CATEGORIES[category].keypoints)
    given: dict[str, Any] = {"widths": tuple(widths)} if widths else {}
    cfg = KeypointNetConfig(n_keypoints=len(names), **given)
    model = KeypointNet(cfg)

    def targets(data: SampleSet, idx: np.ndarray, mirror: np.ndarray) -> Any:
        kp = data.keypoints[idx].copy()
        n = data.inputs.shape[-1]
        kp[mirror, :, 1] = n - kp[mirror, :, 1]
        return torch.as_tensor(kp, device=device)

    def loss(model: Any, x: Any, y: Any) -> tuple[Any, dict[str, float]]:
        return keypoint_loss(model(x), y)

    def validate(model: Any, data: SampleSet) -> dict[str, Any]:
        from kpamctl.perception.inference import predict_keypoints
        from kpamctl.perception.metrics import error_stats

        h = float(input_spec(category)["voxel_size"])
        preds, sigmas = [], []
        for s in range(0, len(data), 16):
            p, sg = predict_keypoints(model, data.inputs[s : s + 16], device)
            preds.append(p)
            sigmas.append(sg)
        err_mm = np.linalg.norm(np.concatenate(preds) - data.keypoints, axis=-1) * h * 1000.0
        sig_mm = np.concatenate(sigmas) * h * 1000.0
        per = {n: error_stats(err_mm[:, i]) for i, n in enumerate(names)}
        return {"kp_mean_mm": float(err_mm.mean()), "all": error_stats(err_mm.ravel()), "per_keypoint": per,
                "sigma_mean_mm": float(sig_mm.mean()), "samples": len(data)}

    return _Task(model, {"class": "KeypointNet", "config": cfg.to_dict()}, loss, targets, validate, "kp_mean_mm",
                 lambda v: {"keypoint_names": names})


def _completion_task(category: str, device: str, widths: tuple[int, ...] | None) -> _Task:
    import torch

    from kpamctl.perception.completion_net import CompletionNet, CompletionNetConfig, completion_loss

    given: dict[str, Any] = {"widths": tuple(widths)} if widths else {}
    cfg = CompletionNetConfig(**given)
    model = CompletionNet(cfg)

    def targets(data: SampleSet, idx: np.ndarray, mirror: np.ndarray) -> Any:
        t = torch.as_tensor(data.targets[idx], device=device).float()
        m = torch.as_tensor(mirror, device=device)
        return torch.where(m[:, None, None, None, None], t.flip(3), t)

    def validate(model: Any, data: SampleSet) -> dict[str, Any]:
        from kpamctl.perception.inference import predict_occupancy
        from kpamctl.perception.metrics import iou

        probs = np.concatenate([predict_occupancy(model, data.inputs[s : s + 16], device) for s in range(0, len(data), 16)])
        out: dict[str, Any] = {"samples": len(data)}
        for c, name in enumerate(("envelope", "walls")):
            truth = data.targets[:, c].astype(bool)
            by_t = {float(t): float(np.mean([iou(p > t, g) for p, g in zip(probs[:, c], truth)])) for t in THRESHOLDS}
            best = max(by_t, key=lambda t: by_t[t])
            out[f"threshold_{name}"] = best
            out["iou" if name == "envelope" else "iou_walls"] = by_t[best]
            out[f"iou_{name}_by_threshold"] = by_t
        out["neg_iou"] = -out["iou"]
        return out

    return _Task(model, {"class": "CompletionNet", "config": cfg.to_dict()}, lambda m, x, y: completion_loss(m(x), y),
                 targets, validate, "neg_iou",
                 lambda v: {"thresholds": {"envelope": v.get("threshold_envelope", 0.5), "walls": v.get("threshold_walls", 0.5)}})


# --- the loop ------------------------------------------------------------------------------------


def _check_args(kind: str, category: str, epochs: int, batch_size: int, lr: float, device: str, max_minutes: float | None) -> None:
    import torch

    if category not in CATEGORIES:
        raise InputError(f"unknown category '{category}'; known: {', '.join(CATEGORIES)}")
    if epochs < 1 or batch_size < 2:
        raise InputError(f"epochs must be ≥ 1 and batch_size ≥ 2 (batch norm), got {epochs} and {batch_size}")
    if not (math.isfinite(lr) and lr > 0):
        raise InputError(f"lr must be a positive number, got {lr}")
    if max_minutes is not None and not max_minutes > 0:
        raise InputError(f"max_minutes must be positive, got {max_minutes}")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise InputError(f"--device {device}: no CUDA GPU is available here (torch {torch.__version__}); use --device cpu")
    if not (device == "cpu" or device.startswith("cuda")):
        raise InputError(f"device must be cpu or cuda[:N], got {device!r}")


def _lr_at(base: float, progress: float) -> float:
    """Linear warm-up over the first :data:`WARMUP_FRACTION`, then cosine decay to 1 % of ``base``."""
    if progress < WARMUP_FRACTION:
        return base * (0.1 + 0.9 * progress / WARMUP_FRACTION)
    t = min((progress - WARMUP_FRACTION) / (1.0 - WARMUP_FRACTION), 1.0)
    return base * (0.01 + 0.99 * 0.5 * (1.0 + math.cos(math.pi * t)))


def _train(kind: str, category: str, data_dir: Any, out_dir: Any, val_dir: Any, epochs: int, batch_size: int, lr: float,
           seed: int, device: str, progress: bool, max_minutes: float | None, limit: int | None,
           widths: tuple[int, ...] | None, stream: TextIO | None) -> TrainResult:
    import torch

    start = time.monotonic()
    deadline = start + 60.0 * max_minutes if max_minutes is not None else math.inf
    _check_args(kind, category, epochs, batch_size, lr, device, max_minutes)
    if widths is not None and (len(widths) < 2 or any(int(w) < 1 for w in widths)):
        raise InputError(f"widths must be ≥ 2 positive channel counts, got {widths}")
    out = sys.stderr if stream is None else stream
    train = load_samples(data_dir, category, ("train",), limit=limit, progress=progress, stream=out)
    val = load_samples(val_dir, category, ("val",), limit=limit, progress=progress, stream=out) if val_dir is not None else None
    if len(train) < 2:
        raise InputError(f"{data_dir}: training needs at least 2 samples, found {len(train)}")
    batch_size = min(batch_size, len(train))
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    task = (_keypoint_task if kind == "keypoints" else _completion_task)(category, device, widths)
    fmt = torch.channels_last_3d
    model = task.model.to(device).to(memory_format=fmt)
    params = sum(p.numel() for p in model.parameters() if p.requires_grad)
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=WEIGHT_DECAY)
    steps_per_epoch = len(train) // batch_size
    total_steps = epochs * steps_per_epoch
    history: list[dict[str, Any]] = []
    best: tuple[float, int, dict[str, Any], dict[str, Any] | None] | None = None
    step, stopped = 0, False
    train_start = time.monotonic()
    budget = max(deadline - train_start, 1e-3)
    for epoch in range(1, epochs + 1):
        model.train()
        perm = rng.permutation(len(train))
        bar = ProgressBar(f"train {kind} {category} epoch {epoch}/{epochs}", steps_per_epoch, enabled=progress,
                          stream=out, unit="batches")
        losses: list[float] = []
        parts_sum: dict[str, float] = {}
        for b in range(steps_per_epoch):
            idx = np.sort(perm[b * batch_size : (b + 1) * batch_size])
            mirror = rng.random(len(idx)) < 0.5
            x = torch.as_tensor(train.inputs[idx], device=device).float()
            x = torch.where(torch.as_tensor(mirror, device=device)[:, None, None, None, None], x.flip(3), x)
            x = x.contiguous(memory_format=fmt)
            y = task.targets(train, idx, mirror)
            frac = max(step / max(total_steps, 1), (time.monotonic() - train_start) / budget if math.isfinite(budget) else 0.0)
            for g in opt.param_groups:
                g["lr"] = _lr_at(lr, frac)
            loss, parts = task.loss(model, x, y)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            step += 1
            losses.append(float(loss.detach()))
            for k, v in parts.items():
                parts_sum[k] = parts_sum.get(k, 0.0) + v
            bar.step(extra=f"loss {np.mean(losses[-20:]):.4f}")
            if time.monotonic() > deadline - _reserve(val):
                stopped = True
                break
        bar.close()
        model.eval()
        metrics = task.validate(model, val) if val is not None else None
        entry = {"epoch": epoch, "steps": step, "train_loss": float(np.mean(losses)) if losses else None,
                 "train_parts": {k: v / max(len(losses), 1) for k, v in parts_sum.items()},
                 "lr": opt.param_groups[0]["lr"], "seconds": round(time.monotonic() - start, 1), "val": metrics}
        history.append(entry)
        score = metrics[task.score_key] if metrics is not None else -epoch
        if progress:
            out.write(f"epoch {epoch}: train loss {entry['train_loss']:.4f}"
                      + (f", val {task.score_key} {score:.4f}" if metrics is not None else "") + "\n")
        if best is None or score < best[0]:
            best = (score, epoch, copy.deepcopy(model.state_dict()), metrics)
        if stopped:
            break
    assert best is not None
    _, best_epoch, state, best_metrics = best
    model.load_state_dict(state)
    seconds = time.monotonic() - start
    metadata = {
        "kind": kind,
        "category": category,
        **task.extra_meta(best_metrics or {}),
        "model": {**task.config, "parameters": params},
        "input": input_spec(category),
        "data": {"train": train.describe(), "val": val.describe() if val is not None else None},
        "training": {"epochs_requested": epochs, "epochs_run": len(history), "steps": step, "batch_size": batch_size,
                     "lr": lr, "schedule": "linear warm-up 3 %, cosine to 1 %", "optimizer": f"AdamW (weight decay {WEIGHT_DECAY})",
                     "augmentation": "mirror y → −y of frame O, p = 0.5", "seed": seed, "device": device,
                     "threads": torch.get_num_threads(), "max_minutes": max_minutes, "stopped_by_time": stopped,
                     "seconds": round(seconds, 1), "torch": torch.__version__},
        "validation": {"best_epoch": best_epoch, "metrics": best_metrics} if best_metrics is not None else None,
        "curve": weights_paths(out_dir, category, kind)[1].name.replace(".json", ".curve.json"),
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }
    from kpamctl.perception.onnx_export import export_model, file_sha256

    pt, meta = save_weights(model.to(memory_format=torch.contiguous_format), metadata, out_dir, category, kind)
    onnx = export_model(model, kind, pt.with_suffix(".onnx"), file_sha256(pt), category)
    curve = meta.with_name(metadata["curve"])
    write_atomic(curve, json.dumps({"kind": kind, "category": category, "score": task.score_key, "epochs": history}, indent=2) + "\n")
    return TrainResult(kind, category, pt, meta, curve, len(history), best_epoch, best_metrics, seconds, params, stopped, history, onnx)


def _reserve(val: SampleSet | None) -> float:
    """Seconds kept for the last validation and saving when a run is time-capped."""
    return 5.0 + (0.05 * len(val) if val is not None else 0.0)
