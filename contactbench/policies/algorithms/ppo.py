"""rsl-rl's PPO with the simulation-aware update, and the return normaliser it trains on."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from gymnasium.wrappers.utils import RunningMeanStd
from rsl_rl.algorithms import PPO
from rsl_rl.models import MLPModel
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict

from contactbench.policies.config import PPOConfig
from contactbench.policies.networks import PCIPActor


class ReturnNormalizer:
    """Scale rewards by the running std of each env's discounted return.

    gymnasium's ``NormalizeReward`` rule, on its ``RunningMeanStd``, kept
    here (not as a wrapper) so its state is checkpointed with the run.
    """

    def __init__(self, gamma: float, num_envs: int) -> None:
        self.gamma = gamma
        self.rms = RunningMeanStd(shape=())
        self.returns = np.zeros(num_envs)

    def __call__(self, rewards: np.ndarray, dones: np.ndarray) -> np.ndarray:
        self.returns = self.returns * self.gamma + rewards
        self.rms.update(self.returns)
        self.returns = np.where(dones, 0.0, self.returns)
        return rewards / math.sqrt(float(self.rms.var) + 1e-8)

    def state(self) -> dict[str, Any]:
        return {"count": float(self.rms.count), "mean": float(self.rms.mean),
                "var": float(self.rms.var), "returns": self.returns.tolist()}

    def load(self, d: dict[str, Any]) -> None:
        self.rms.count, self.rms.mean, self.rms.var = d["count"], d["mean"], d["var"]
        self.returns = np.asarray(d["returns"], dtype=np.float64)


class SimAwarePPO(PPO):
    """PPO that ignores the steps a simulation artefact decided.

    Steps the env flags in ``info["drop_step"]`` (contact interpenetration
    beyond 1 mm) get zero advantage after normalisation, so they contribute
    nothing to the policy gradient and the policy cannot learn to exploit
    the solver; the env has already scaled shallower steps' reward by
    1 - tanh(d / 1 mm).
    """

    @classmethod
    def from_config(cls, actor: PCIPActor, critic: MLPModel, storage: RolloutStorage,
                    ppo: PPOConfig, batch_size: int) -> SimAwarePPO:
        """Table 7.6's update on ``batch_size`` steps per iteration."""
        return cls(actor, critic, storage, num_learning_epochs=ppo.epochs,
                   num_mini_batches=max(1, batch_size // ppo.minibatch_size),
                   clip_param=ppo.clip, gamma=ppo.gamma, lam=ppo.lam,
                   value_loss_coef=ppo.value_coef, entropy_coef=ppo.entropy_coef,
                   learning_rate=ppo.learning_rate, max_grad_norm=ppo.max_grad_norm,
                   desired_kl=ppo.desired_kl, schedule="adaptive")

    def compute_returns(self, obs: TensorDict, drop: torch.Tensor | None = None) -> None:
        super().compute_returns(obs)
        if drop is not None and bool(drop.any()):
            self.storage.advantages[drop.unsqueeze(-1).expand_as(self.storage.advantages)] = 0.0


__all__ = ["ReturnNormalizer", "SimAwarePPO"]
