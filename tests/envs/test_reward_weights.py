"""reward_weights overrides Table 7.2 for one env instance only, and checks its input."""

import gymnasium as gym
import numpy as np
import pytest

import contactbench  # noqa: F401
from contactbench.envs.tasks.insert import InsertEnv


def _first_terms(**kw):
    env = gym.make("contactbench/Insert-v0", obs_features="rl", geometries=("rect_12",), **kw)
    env.reset(seed=4)
    _, reward, *_, info = env.step(np.full(6, 0.5, np.float32))
    env.close()
    return reward, info


def test_override_scales_the_control_term_and_leaves_the_class_alone():
    _, base = _first_terms()
    _, low = _first_terms(reward_weights={"control": 0.01, "track": 0.0, "d_track": 0.0})
    assert base["reward_control"] < 0
    assert low["reward_control"] == pytest.approx(0.01 * base["reward_control"], rel=1e-9)
    assert low["reward_task"] == pytest.approx(base["reward_task"], rel=1e-12)
    assert InsertEnv.reward_weights.control == 1.0  # Table 7.2, untouched


@pytest.mark.parametrize("bad, message", [({"control": 1.0}, "exactly the keys"),
                                          (3.0, "RewardWeights")])
def test_bad_reward_weights_are_refused(bad, message):
    with pytest.raises(ValueError, match=message):
        gym.make("contactbench/Insert-v0", obs_features="rl", geometries=("rect_12",),
                 reward_weights=bad)
