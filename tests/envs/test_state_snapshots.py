"""get_state snapshots are freed with their EnvState, and kept ones still restore."""

import gymnasium as gym
import numpy as np

import contactbench  # noqa: F401


def test_dropped_states_free_their_pybullet_snapshot():
    env = gym.make("contactbench/Insert-v0", obs_features="rl", geometries=("rect_12",))
    env.reset(seed=0)
    u = env.unwrapped
    ids = []
    for _ in range(20):
        s = u.get_state()
        ids.append(s.sim_state)
        del s  # freed here, so the next save reuses the slot
    assert len(set(ids)) == 1
    kept = [u.get_state()]
    obs_a = None
    for _ in range(3):
        obs_a, *_ = env.step(np.full(6, 0.3, np.float32))
        kept.append(u.get_state())
    assert len({k.sim_state for k in kept}) == 4  # live states keep their own slot
    u.set_state(kept[1])
    for _ in range(2):
        obs_b, *_ = env.step(np.full(6, 0.3, np.float32))
    np.testing.assert_array_equal(obs_a["robot_config"], obs_b["robot_config"])
    env.close()
    del kept  # finalizers after close must not raise
