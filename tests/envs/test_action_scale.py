"""action_scale sets the twist at |a| = 1 for one env instance, and checks its input."""

import gymnasium as gym
import numpy as np
import pytest

import contactbench  # noqa: F401
from contactbench.envs.base import NominalTaskEnv


def _first_command(**kw):
    env = gym.make("contactbench/Insert-v0", obs_features="rl", geometries=("rect_12",),
                   action_mode="absolute", **kw)
    env.reset(seed=4)
    start = env.unwrapped.command_pose.copy()
    env.step(np.array([1.0, 0, 0, 0, 0, 0], np.float32))
    moved = env.unwrapped.command_pose[:3] - start[:3]
    dt = env.unwrapped.dt
    env.close()
    return np.linalg.norm(moved) / dt


def test_scale_sets_the_speed_and_leaves_the_class_alone():
    assert _first_command() == pytest.approx(0.05, rel=1e-9)
    assert _first_command(action_scale=[0.01, 0.01, 0.01, 0.1, 0.1, 0.1]) == pytest.approx(
        0.01, rel=1e-9)
    assert NominalTaskEnv.action_scale[0] == 0.05


@pytest.mark.parametrize("bad", [[0.01] * 5, [0.01] * 5 + [0.0], [np.nan] * 6])
def test_bad_scales_are_refused(bad):
    with pytest.raises(ValueError, match="6 positive numbers"):
        gym.make("contactbench/Insert-v0", geometries=("rect_12",), action_scale=bad)
