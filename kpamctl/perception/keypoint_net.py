"""Keypoint detector: integral voting on a 3D grid (every keypoint of the category, occluded ones too).

Input: the 2-channel observation grid (:mod:`kpamctl.perception.observation`), ``(B, 2, N, N, N)``.
A 3D U-Net (:class:`~kpamctl.perception.unet3d.UNet3d`) whose decoder stops at N/2 gives features on
M = (N/2)³ cells. Per keypoint k, two 1×1×1 heads give at every cell v a score and a 3D offset, so
each cell *votes* for a position ``c_v + o_k(v)`` (c_v: the cell centre); the prediction is the
softmax-weighted mean of the votes (integral regression, as kPAM's integral heatmaps, in 3D and with
offsets for sub-cell precision):

    p_k = softmax_v(s_k(v)),   x̂_k = Σ_v p_k(v) · (c_v + o_k(v)).

Positions are in *grid units*: g ↔ frame-O point ``origin + g · h`` (voxel i spans [i, i + 1]).
The network also predicts the expected error σ_k (grid units) of each keypoint from the features
pooled with p_k and the spread of the votes; it is trained with the negative log-likelihood of an
exponential distribution of the error, whose minimiser is σ_k = E‖x̂_k − x_k‖. The confidence reported
to users is the probability of an error under τ in that model: 1 − exp(−τ/σ_k).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import NamedTuple

import torch
from torch import nn

from kpamctl.perception.unet3d import UNet3d


@dataclass(frozen=True)
class KeypointNetConfig:
    """Architecture of :class:`KeypointNet` (stored with the weights)."""

    n_keypoints: int
    in_channels: int = 2
    grid_n: int = 32
    widths: tuple[int, ...] = (8, 16, 32, 64)
    top_convs: int = 1

    def to_dict(self) -> dict:
        d = asdict(self)
        d["widths"] = list(self.widths)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "KeypointNetConfig":
        return cls(**{**d, "widths": tuple(d["widths"])})


class KeypointOutput(NamedTuple):
    """``positions`` (B, K, 3) and ``sigma`` (B, K) in grid units; ``log_sigma`` (B, K);
    ``weights`` (B, K, M) softmax over cells; ``votes`` (B, K, M, 3) grid units."""

    positions: torch.Tensor
    sigma: torch.Tensor
    log_sigma: torch.Tensor
    weights: torch.Tensor
    votes: torch.Tensor


class KeypointNet(nn.Module):
    """Integral-voting keypoint network (module docstring)."""

    def __init__(self, config: KeypointNetConfig):
        super().__init__()
        self.config = config
        k = config.n_keypoints
        self.backbone = UNet3d(config.in_channels, config.widths, out_level=1, top_convs=config.top_convs)
        c = self.backbone.out_channels
        self.score = nn.Conv3d(c, k, 1)
        self.offset = nn.Conv3d(c, 3 * k, 1)
        nn.init.zeros_(self.offset.weight)
        assert self.offset.bias is not None  # Conv3d's bias is on by default
        nn.init.zeros_(self.offset.bias)
        self.sigma_w = nn.Parameter(torch.zeros(k, c + 1))
        self.sigma_b = nn.Parameter(torch.zeros(k))
        m = config.grid_n // 2
        idx = torch.stack(torch.meshgrid(*(torch.arange(m),) * 3, indexing="ij"), dim=-1).reshape(-1, 3)
        self.register_buffer("centres", (2.0 * idx + 1.0).float(), persistent=False)  # cell centres, grid units

    def forward(self, x: torch.Tensor) -> KeypointOutput:
        feats, _ = self.backbone(x)
        b, c = feats.shape[:2]
        k = self.config.n_keypoints
        scores = self.score(feats).reshape(b, k, -1)
        weights = torch.softmax(scores, dim=-1)  # (B, K, M)
        offsets = self.offset(feats).reshape(b, k, 3, -1).transpose(2, 3)  # (B, K, M, 3)
        votes = self.centres + offsets
        positions = torch.einsum("bkm,bkmd->bkd", weights, votes)
        spread = torch.einsum("bkm,bkm->bk", weights, ((votes - positions[:, :, None]) ** 2).sum(-1))
        pooled = torch.einsum("bkm,bcm->bkc", weights, feats.reshape(b, c, -1))
        z = torch.cat([pooled, 0.5 * torch.log(spread + 1e-4)[..., None]], dim=-1)
        log_sigma = (z * self.sigma_w).sum(-1) + self.sigma_b
        return KeypointOutput(positions, torch.exp(log_sigma), log_sigma, weights, votes)


def keypoint_loss(out: KeypointOutput, target: torch.Tensor, vote_weight: float = 0.5,
                  sigma_weight: float = 0.1) -> tuple[torch.Tensor, dict[str, float]]:
    """Training loss for targets ``target`` (B, K, 3, grid units).

    ``position``: mean distance ‖x̂ − x‖ (smoothed at 0); ``vote``: the softmax-weighted mean distance
    of the votes, which makes the weight concentrate on cells that vote well; ``nll``: the
    exponential negative log-likelihood e/σ + log σ of the (detached) error e, training σ.
    """
    err = torch.sqrt(((out.positions - target) ** 2).sum(-1) + 1e-6)
    vote_err = torch.sqrt(((out.votes - target[:, :, None]) ** 2).sum(-1) + 1e-6)
    vote = (out.weights * vote_err).sum(-1)
    nll = err.detach() / out.sigma + out.log_sigma
    total = err.mean() + vote_weight * vote.mean() + sigma_weight * nll.mean()
    return total, {"position": float(err.detach().mean()), "vote": float(vote.detach().mean()), "nll": float(nll.detach().mean())}
