"""The training loop's rules: the curriculum level of every episode, and resume equality."""

from __future__ import annotations

import shutil

import pytest
import torch

from contactbench.envs.tasks.insert import InsertEnv
from contactbench.policies.config import make_config
from contactbench.policies.runner import Trainer, read_curve

SMALL = {"geometries": ["rect_12"]}
EPISODE = 4  # steps per episode here: 16-step rollouts end on an episode boundary


@pytest.fixture
def seeded_env(monkeypatch):
    """Insert-v0 whose episodes all start from seed 0 and last 4 steps; records each reset.

    Every episode then starts in the same state (given the curriculum level), so a resumed
    run that restores everything sees the rollouts an uninterrupted run sees.
    """
    resets: list[tuple[int | None, float | None]] = []
    orig_reset, orig_step = InsertEnv.reset, InsertEnv.step

    def reset(self, *, seed=None, options=None):
        resets.append((seed, self.curriculum_level))
        return orig_reset(self, seed=0, options=options)

    def step(self, action):
        obs, reward, term, _, info = orig_step(self, action)
        return obs, reward, term, info["t"] >= EPISODE, info

    monkeypatch.setattr(InsertEnv, "reset", reset)
    monkeypatch.setattr(InsertEnv, "step", step)
    return resets


def test_every_training_episode_starts_at_the_curriculum_level(tmp_path, seeded_env):
    cfg = make_config("contactbench/Insert-v0", "rl", "smoke", 0, env_kwargs=SMALL)
    Trainer(cfg, tmp_path).run()
    # The rollouts start at the last seeded reset (a reset only for the spaces may precede
    # it); 2 iterations x 16 steps / 4 = 8 episodes end there, 8 autoresets. No episode has
    # a success rate (truncated before judged), so the level stays at the start, 0.01.
    first = max(i for i, (seed, _) in enumerate(seeded_env) if seed is not None)
    run = seeded_env[first:]
    assert [level for _, level in run] == [cfg.curriculum.start] * 9


def test_a_resumed_run_equals_an_uninterrupted_one(tmp_path, seeded_env):
    cfg = make_config("contactbench/Insert-v0", "rl", "smoke", 0, env_kwargs=SMALL)
    full, resumed = tmp_path / "full", tmp_path / "resumed"
    Trainer(cfg, full).run()
    shutil.copytree(full, resumed)
    (resumed / "model_2.pt").unlink()  # as if killed after iteration 1
    del seeded_env[:]
    Trainer(cfg, resumed).run()
    # The resumed run resets at seed 0 + 7919 x 1 (the env here ignores it).
    assert [seed for seed, _ in seeded_env if seed is not None] == [0, 7919]
    a = torch.load(full / "model_2.pt", weights_only=False)
    b = torch.load(resumed / "model_2.pt", weights_only=False)
    for part in ("actor_state_dict", "critic_state_dict"):
        for k, v in a["alg"][part].items():
            torch.testing.assert_close(b["alg"][part][k], v, msg=f"{part} {k}")
    na, nb = a["reward_norm"], b["reward_norm"]
    assert nb.pop("returns") == pytest.approx(na.pop("returns")) and nb == pytest.approx(na)
    assert torch.equal(b["torch_rng"], a["torch_rng"])
    skip = {"wall_s"}
    rows_a, rows_b = read_curve(full / "curve.csv"), read_curve(resumed / "curve.csv")
    assert [{k: v for k, v in r.items() if k not in skip} for r in rows_b] == \
        [{k: v for k, v in r.items() if k not in skip} for r in rows_a]
