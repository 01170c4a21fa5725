"""The interpenetration drop mask, end to end through the training loop.

An env step flagged ``info["drop_step"]`` (the guard of section 7.4.3) must reach
the PPO update as a zero advantage, including the flag of an episode's last step,
which a same-step autoreset moves into ``info["final_info"]``.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from contactbench.envs.tasks.insert import InsertEnv
from contactbench.policies.algorithms import SimAwarePPO
from contactbench.policies.config import make_config
from contactbench.policies.runner import Trainer, _drop_flags, read_curve

SMALL = {"geometries": ("rect_12",)}
EPISODE = 5          # steps per episode here (the env truncates itself)
DROPPED = (3, 5)     # episode steps (info["t"]) flagged: a middle one and the last one


def test_drop_flags_read_the_step_infos_and_the_final_infos():
    dones = np.array([False, True, True, False])
    infos = {"drop_step": np.array([True, False, False, False]),
             "final_info": {"drop_step": np.array([False, True, False, True])}}
    # env 1 ended on a dropped step; env 3's final_info entry is stale (it did not end).
    assert _drop_flags(infos, dones, 4).tolist() == [True, True, False, False]
    assert _drop_flags({}, dones, 4).tolist() == [False] * 4
    ended = {"final_info": {"drop_step": np.array([True, True, True, True])}}
    assert _drop_flags(ended, dones, 4).tolist() == [False, True, True, False]


@pytest.fixture
def flagged_env(monkeypatch):
    """Insert-v0 truncating every 5 steps, with steps 3 and 5 of each episode flagged."""
    orig = InsertEnv.step

    def step(self, action):
        obs, reward, term, _, info = orig(self, action)
        drop = info["t"] in DROPPED
        info["drop_step"] = drop
        self._invalid = self._invalid or drop
        info["invalid_episode"] = self._invalid
        return obs, reward, term, info["t"] >= EPISODE, info

    monkeypatch.setattr(InsertEnv, "step", step)


def test_the_trainer_hands_the_drop_mask_to_the_update(tmp_path, monkeypatch, flagged_env):
    masks, seen = [], []
    orig_returns, orig_update = SimAwarePPO.compute_returns, SimAwarePPO.update

    def compute_returns(self, obs, drop=None):
        masks.append(None if drop is None else drop.clone())
        orig_returns(self, obs, drop)

    def update(self):
        st = self.storage
        seen.append((st.advantages[..., 0].clone(), st.dones[..., 0].clone()))
        return orig_update(self)

    monkeypatch.setattr(SimAwarePPO, "compute_returns", compute_returns)
    monkeypatch.setattr(SimAwarePPO, "update", update)
    cfg = make_config("contactbench/Insert-v0", "rl", "smoke", 0, env_kwargs=SMALL)
    assert (cfg.budget.num_envs, cfg.horizon, cfg.budget.iterations) == (1, 16, 2)
    Trainer(cfg, tmp_path).run()

    # Rollout step g (0-based, over both iterations) is episode step g % 5 + 1; steps 3 and 5
    # are flagged; 5 ends the episode. Iteration 1 holds g = 0..15, iteration 2 g = 16..31.
    want_drop = [[2, 4, 7, 9, 12, 14], [1, 3, 6, 8, 11, 13]]
    want_done = [[4, 9, 14], [3, 8, 13]]
    assert len(masks) == len(seen) == 2
    for it in range(2):
        assert masks[it] is not None, "the trainer called compute_returns without the mask"
        assert masks[it].shape == (16, 1)
        assert torch.nonzero(masks[it][:, 0]).flatten().tolist() == want_drop[it]
        adv, dones = seen[it]
        assert torch.nonzero(dones[:, 0]).flatten().tolist() == want_done[it]
        # What the update trains on: zero advantage exactly at the dropped steps.
        assert torch.nonzero(adv[:, 0] == 0).flatten().tolist() == want_drop[it]
    # Every episode was invalid, so none counts towards the success rate.
    rows = read_curve(tmp_path / "curve.csv")
    assert [r["episodes"] for r in rows] == ["3", "3"]
    assert [r["success_rate"] for r in rows] == ["", ""]
