"""The PCIP networks of thesis Fig. 7.3 and Table 7.6, as rsl-rl models.

The actor is rsl-rl's LSTM model with two PointNet encoders in front: one
for the manipuland point-cloud difference (the pose-difference encoder, PDE)
and one for the nominal contact patch (the contact-patch encoder, CPE). Each
encodes every window slot to 8 numbers with shared weights; the codes join
the flat features (normalised) as the LSTM input. Methods without point
clouds (RL, RRL, the NP and NC ablations) use the same class with fewer
inputs, so every method has the Table 7.6 sizes.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from rsl_rl.models import RNNModel
from rsl_rl.modules import EmpiricalNormalization, HiddenState
from tensordict import TensorDict
from torch import nn


@dataclass(frozen=True)
class PointNetConfig:
    """Table 7.6: pointwise channels [64, 64, 64], MLP [64, 64]; Fig. 7.3: 8-dim code."""

    pointwise: tuple[int, ...] = (64, 64, 64)
    mlp: tuple[int, ...] = (64, 64)
    out_dim: int = 8


class PointNet(nn.Module):
    """A PointNet (shared per-point MLP, masked max-pool, MLP head).

    Invariant to the order of the points: the pool is a max over them.

    Parameters
    ----------
    cfg
        Layer sizes.
    in_dim
        Coordinates per point.
    """

    def __init__(self, cfg: PointNetConfig = PointNetConfig(), in_dim: int = 3) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        d = in_dim
        for c in cfg.pointwise:
            layers += [nn.Linear(d, c), nn.ReLU()]
            d = c
        self.pointwise = nn.Sequential(*layers)
        head: list[nn.Module] = []
        for c in cfg.mlp:
            head += [nn.Linear(d, c), nn.ELU()]
            d = c
        head.append(nn.Linear(d, cfg.out_dim))
        self.head = nn.Sequential(*head)
        self.out_dim = cfg.out_dim

    def forward(self, points: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """Encode clouds.

        Parameters
        ----------
        points : (..., N, 3)
        mask : (..., N), optional
            1 for real points, 0 for padding. A cloud with no real point
            (no nominal contact) pools to zeros.

        Returns
        -------
        (..., out_dim)
        """
        if mask is None:
            return self.head(self.pointwise(points).max(dim=-2).values)
        points, keep = compact(points, mask > 0.5)
        feats = self.pointwise(points)
        keep = keep.unsqueeze(-1)
        pooled = torch.where(keep, feats, torch.full_like(feats, -torch.inf)).max(dim=-2).values
        pooled = torch.where(keep.any(dim=-2), pooled, torch.zeros_like(pooled))
        return self.head(pooled)


def compact(points: torch.Tensor, keep: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The real points of each cloud first, cut to the batch's largest real count.

    A masked max-pool ignores padding, so the cut changes no code and no
    gradient, but the per-point MLP runs on that many rows instead of all:
    the envs pad 4-6 nominal contacts to 64 rows, and encoding the padding
    was most of the contact encoder's work in the PPO update.

    Parameters
    ----------
    points : (..., N, D)
    keep : (..., N) bool

    Returns
    -------
    points : (..., n, D), n = max(1, the largest count of real points)
    keep : (..., n) bool
    """
    n = max(1, int(keep.sum(dim=-1).max())) if keep.numel() else 1
    if n >= keep.shape[-1]:
        return points, keep
    order = torch.argsort((~keep).to(torch.uint8), dim=-1, stable=True)[..., :n]
    points = torch.gather(points, -2, order.unsqueeze(-1).expand(*order.shape, points.shape[-1]))
    return points, torch.gather(keep, -1, order)


# Point-cloud observation keys and the mask that goes with each.
CLOUD_KEYS: dict[str, str | None] = {"pc_difference": None, "contact_pc": "contact_mask"}


class PCIPActor(RNNModel):
    """rsl-rl's recurrent model with PointNet encoders for the cloud keys.

    Flat keys (any trailing shape, flattened) are normalised with running
    statistics; cloud keys are encoded by :class:`PointNet` per window slot.
    Mask keys only gate their cloud.
    """

    def __init__(self, obs: TensorDict, obs_groups: dict[str, list[str]], obs_set: str,
                 output_dim: int, *, pointnet: PointNetConfig = PointNetConfig(),
                 obs_normalization: bool = True, **kwargs) -> None:
        self._pointnet_cfg = pointnet
        self._normalize_flat = obs_normalization
        super().__init__(obs, obs_groups, obs_set, output_dim, obs_normalization=False, **kwargs)
        self.encoders = nn.ModuleDict({k: PointNet(pointnet) for k in self.cloud_keys})
        self.flat_normalizer = (EmpiricalNormalization(self.flat_dim) if obs_normalization
                                else nn.Identity())

    def _get_obs_dim(self, obs: TensorDict, obs_groups: dict[str, list[str]],
                     obs_set: str) -> tuple[list[str], int]:
        groups = list(obs_groups[obs_set])
        masks = {m for k, m in CLOUD_KEYS.items() if k in groups and m is not None}
        self.cloud_keys = [k for k in groups if k in CLOUD_KEYS]
        self.flat_keys = [k for k in groups if k not in CLOUD_KEYS and k not in masks]
        self.flat_dim = int(sum(obs[k][0].numel() for k in self.flat_keys))
        cloud_dim = sum(obs[k].shape[1] * self._pointnet_cfg.out_dim for k in self.cloud_keys)
        return groups, self.flat_dim + cloud_dim

    def _flat(self, obs: TensorDict) -> torch.Tensor:
        lead = obs[self.flat_keys[0]].shape[: obs.batch_dims]
        return torch.cat([obs[k].reshape(*lead, -1) for k in self.flat_keys], dim=-1)

    def encode(self, obs: TensorDict) -> torch.Tensor:
        """The LSTM input: normalised flat features then the cloud codes, (..., obs_dim)."""
        parts = [self.flat_normalizer(self._flat(obs))]
        for k in self.cloud_keys:
            mask_key = CLOUD_KEYS[k]
            code = self.encoders[k](obs[k], obs[mask_key] if mask_key else None)
            parts.append(code.flatten(-2))
        return torch.cat(parts, dim=-1)

    def get_latent(self, obs: TensorDict, masks: torch.Tensor | None = None,
                   hidden_state: HiddenState = None) -> torch.Tensor:
        return self.rnn(self.encode(obs), masks, hidden_state).squeeze(0)

    def update_normalization(self, obs: TensorDict) -> None:
        if self._normalize_flat:
            self.flat_normalizer.update(self._flat(obs).reshape(-1, self.flat_dim))


__all__ = ["CLOUD_KEYS", "PCIPActor", "PointNet", "PointNetConfig", "compact"]
