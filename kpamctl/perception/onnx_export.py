"""Exporting trained networks to ONNX, the format run-time perception runs (:mod:`kpamctl.perception.runtime`).

Training stays in torch; ``kpamctl train`` writes ``<category>_<kind>.onnx`` beside the ``.pt``
state_dict, and ``kpamctl export-onnx`` (re)writes the ONNX files of a weights folder from its
``.pt`` files (the shipped ones included). Each ONNX graph is the network in eval mode with one
dynamic batch axis and only what inference reads:

- keypoints: input ``grid`` (B, 2, N, N, N) float32 → ``positions`` (B, K, 3) and ``sigma`` (B, K),
  grid units (:class:`~kpamctl.perception.keypoint_net.KeypointNet`);
- completion: ``grid`` → ``prob`` (B, 2, N, N, N), the sigmoid of the logits, in [0, 1].

The mirror test-time augmentation stays outside the graph, in numpy (:mod:`kpamctl.perception.runtime`),
exactly as :mod:`kpamctl.perception.inference` does it in torch. The file's metadata records the
SHA-256 of the ``.pt`` bytes it was exported from (``source_sha256``), so stale ONNX files are
refused at load time rather than giving the answers of older weights.

The export uses torch's TorchScript-based exporter (``dynamo=False``): it needs no extra package,
writes the same bytes for the same weights, and its graphs match torch to ~1e-6
(``tests/test_onnx_runtime.py``). torch ≥ 2.9 marks it deprecated in favour of the
``torch.export`` one (which needs ``onnxscript``); the notice is silenced here, and the equivalence
tests are what would catch a change when the switch is made.
"""

from __future__ import annotations

import os
import tempfile
import warnings
from pathlib import Path
from typing import Any

from kpamctl.errors import InputError
from kpamctl.fileio import write_atomic
from kpamctl.perception.weights import KINDS, file_sha256, load_model, onnx_path, weights_paths

#: ONNX operator set of the exported graphs (onnxruntime ≥ 1.14 runs it).
OPSET = 17
ONNX_FORMAT = "kpamctl-perception-onnx-1"


def _inference_graph(model: Any, kind: str) -> Any:
    """A torch module with only the outputs inference uses (module docstring)."""
    import torch

    class KeypointHead(torch.nn.Module):
        def __init__(self, net: Any):
            super().__init__()
            self.net = net

        def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            out = self.net(x)
            return out.positions, out.sigma

    class CompletionProb(torch.nn.Module):
        def __init__(self, net: Any):
            super().__init__()
            self.net = net

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return torch.sigmoid(self.net(x))

    return (KeypointHead(model) if kind == "keypoints" else CompletionProb(model)).eval()


def export_model(model: Any, kind: str, path: str | os.PathLike[str], source_sha256: str, category: str) -> Path:
    """Write ``model`` (a KeypointNet or CompletionNet, any device) as ONNX to ``path`` (atomically)."""
    import onnx
    import torch

    if kind not in KINDS:
        raise InputError(f"unknown model kind {kind!r}; known: {', '.join(KINDS)}")
    model = model.to("cpu").eval()
    graph = _inference_graph(model, kind)
    n = int(model.config.grid_n)
    example = torch.zeros(2, int(model.config.in_channels), n, n, n)
    outputs = ["positions", "sigma"] if kind == "keypoints" else ["prob"]
    with tempfile.TemporaryDirectory() as tmp, torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # the TorchScript exporter's notice (module docstring)
        raw = Path(tmp) / "graph.onnx"
        torch.onnx.export(graph, (example,), raw, input_names=["grid"], output_names=outputs, opset_version=OPSET,
                          dynamic_axes={name: {0: "batch"} for name in ["grid", *outputs]}, dynamo=False)
        proto = onnx.load(raw)
    for key, value in {"format": ONNX_FORMAT, "category": category, "kind": kind, "source_sha256": source_sha256,
                       "torch": torch.__version__}.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(proto)
    out = Path(path)
    write_atomic(out, proto.SerializeToString())
    return out


def export_weights(weights_dir: str | os.PathLike[str] | None, category: str, kind: str) -> Path:
    """Export the trained ``.pt`` of ``category``/``kind`` in ``weights_dir`` (default: the
    category's or the shipped ones) to its ``.onnx``; the path written. InputError if missing."""
    model, _ = load_model(weights_dir, category, kind)
    pt, _ = weights_paths(weights_dir, category, kind)
    return export_model(model, kind, onnx_path(weights_dir, category, kind), file_sha256(pt), category)


def export_folder(weights_dir: str | os.PathLike[str] | None, categories: list[str]) -> list[Path]:
    """Export every ``<category>_<kind>.pt`` of ``categories`` present in ``weights_dir``; the paths
    written (InputError when none of them has trained weights there)."""
    written = []
    for category in categories:
        for kind in KINDS:
            if weights_paths(weights_dir, category, kind)[0].is_file():
                written.append(export_weights(weights_dir, category, kind))
    if not written:
        where = weights_dir if weights_dir is not None else "the default weights folders"
        raise InputError(f"no trained weights (.pt) of {', '.join(categories)} in {where}")
    return written
