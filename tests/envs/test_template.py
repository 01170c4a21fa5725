"""The template family works as a task, not only as an API: its open loop pushes the cube home."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded

from contactbench.envs.tasks._template import register_template


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_template_open_loop_pushes_the_cube_to_the_goal(seed):
    env = gym.make(register_template(), perturbation="none", disable_env_checker=True)
    _, info = env.reset(seed=seed)
    start = info["goal_distance_m"]
    close = np.zeros(7)
    close[6] = -1.0
    for _ in range(info["nominal_length"]):
        _, _, _, _, info = env.step(close)
    env.close()
    assert start > 0.07  # the cube starts its 8 cm push away
    assert info["success"] and info["goal_distance_m"] < 0.015
    assert info["penetration_m"] < 1e-3


def test_template_fails_without_the_nominal():
    env = gym.make(register_template(), perturbation="none", action_mode="absolute",
                   disable_env_checker=True)
    _, info = env.reset(seed=0)
    for _ in range(info["nominal_length"]):
        _, _, _, _, info = env.step(np.zeros(7))
    env.close()
    assert not info["success"]


def test_step_before_reset_says_to_call_reset():
    env = gym.make(register_template(), disable_env_checker=True).unwrapped
    with pytest.raises(ResetNeeded, match=r"PushCubeEnv\.step\(\) before reset\(\), or after "
                                          r"a reset\(\) that raised: call reset\(\) first"):
        env.step(np.zeros(7))
    env.reset(seed=0)
    env.step(np.zeros(7))  # fine once reset
    env.close()
