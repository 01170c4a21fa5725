"""Insert-v0: context draws, success and reward on hand-built states, the nominal, open loop."""

from __future__ import annotations

import math
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import contactbench  # noqa: F401
from contactbench.envs import features as F
from contactbench.envs.context import Uniform, sample_outside
from contactbench.envs.tasks.insert import DISTRIBUTIONS, SDF_EPS, InsertEnv, peg_sdf
from contactbench.geometry.assets import INDUSTREAL
from tests.envs.helpers import run_open_loop


@pytest.fixture(scope="module")
def env():
    e = InsertEnv(perturbation="none", geometries=("rect_16",))
    yield e
    e.close()



def test_context_distributions_follow_tables_7_4_and_7_5():
    rng = np.random.default_rng(0)
    train = DISTRIBUTIONS.socket_position["train"]
    test = DISTRIBUTIONS.socket_position["test"]
    for _ in range(200):
        assert train.contains(train.sample(rng))
        assert not train.contains(sample_outside(test, train, rng))
    with pytest.raises(RuntimeError, match="training support"):
        sample_outside(Uniform((0.0,), (0.1,)), Uniform((-1.0,), (1.0,)), rng, max_tries=10)
    narrow = DISTRIBUTIONS.psi_position["narrow"]
    x = np.array([narrow.sample(rng) for _ in range(500)])
    assert np.abs(x[:, :2]).max() <= 0.5e-3 and x[:, 2].min() >= 0 and x[:, 2].max() <= 0.5e-3


def test_perturbation_changes_only_the_observed_context():
    e = InsertEnv(perturbation="wide", geometries=("round_12",))
    e.reset(seed=3)
    c, ch = e.context, e.context_hat
    d = np.linalg.norm(c.socket_pose[:3] - ch.socket_pose[:3])
    assert 0 < d <= math.sqrt(3) * 1e-3
    assert np.array_equal(c.peg_start, ch.peg_start)  # the robot knows its own pose
    assert not np.array_equal(c.peg_in_hand, ch.peg_in_hand)
    e.reset(seed=3)
    assert np.array_equal(e.context_hat.socket_pose, ch.socket_pose)  # seeded
    e.close()
    none = InsertEnv(perturbation="none", geometries=("round_12",))
    none.reset(seed=3)
    assert none.context_hat is none.context
    none.close()


def _goal(ctx) -> np.ndarray:
    """The peg's pose on the floor of the context's socket (7,)."""
    floor = INDUSTREAL[ctx.geometry].hole_bottom_z_m
    return F.compose(ctx.socket_pose, F.pose((0, 0, floor), (0, 0, 0)))


def test_success_and_sdf_reward_on_hand_built_states(env):
    env.reset(seed=0)
    peg = env.scene.peg
    goal = _goal(env.context)
    env.world.set_pose(peg, goal[:3], goal[3:])
    ev = env._evaluate()
    assert ev["success"] and abs(ev["tip_height_m"]) < 1e-9
    at_goal = env._task_reward(ev)
    assert at_goal == pytest.approx(-math.log(1e-4), abs=1e-6)
    axis = F.pose_matrix(env.context.socket_pose)[:3, 2]
    lifted = goal.copy()
    lifted[:3] += 0.010 * axis
    env.world.set_pose(peg, lifted[:3], lifted[3:])
    ev = env._evaluate()
    assert not ev["success"] and ev["tip_height_m"] == pytest.approx(0.010, abs=1e-9)
    r_lifted = env._task_reward(ev)
    higher = goal.copy()
    higher[:3] += 0.030 * axis
    env.world.set_pose(peg, higher[:3], higher[3:])
    r_higher = env._task_reward(env._evaluate())
    assert at_goal > r_lifted > r_higher
    # Eq. 7.5 written out: the goal peg's exact SDF at the peg's own samples.
    rel = F.inverse(F.pose_matrix(env.nominal.goal)) @ F.pose_matrix(higher)
    pts = F.transform_points(rel, env._sdf_points)
    want = -math.log(np.maximum(peg_sdf(env.dims, pts), 0.0).mean() + SDF_EPS)
    assert r_higher == pytest.approx(want, rel=1e-12)
    # Inside the hole depth-wise but off the axis: not a success.
    off = F.compose(env.context.socket_pose, F.pose((0.02, 0.0, 0.005), (0, 0, 0)))
    env.world.set_pose(peg, off[:3], off[3:])
    assert not env._evaluate()["success"]


def test_interpenetration_guard(env):
    env.reset(seed=1)
    ev = env._evaluate()
    ev["k_star"], ev["ee_position"] = 0, np.zeros(3)
    env._last_control = np.zeros(7)
    ev["penetration_m"] = 0.5e-3
    r, terms = env._reward(ev)
    assert terms["reward_scale"] == pytest.approx(1 - math.tanh(0.5))
    assert r == pytest.approx(terms["reward_task"] * terms["reward_scale"])
    assert not terms["drop_step"] and not env._invalid
    ev["penetration_m"] = 2e-3
    r, terms = env._reward(ev)
    assert r == 0.0 and terms["drop_step"] and env._invalid
    ev["penetration_m"] = 0.0
    env._reward(ev)
    assert env._invalid  # sticky for the episode


def test_nominal_records_contacts_wrenches_and_integrates(env):
    env.reset(seed=2)
    nom = env.nominal
    k = len(nom)
    assert 100 < k < 300
    # The recorded twists integrate exactly into the recorded set-points.
    from contactbench.envs.base import integrate

    cmd = env.initial_command.copy()
    for t in range(k):
        cmd = integrate(cmd, nom.command_twists[t], nom.dt)
        assert np.allclose(cmd, nom.command_poses[t], atol=1e-12)
    # The grip: both fingers press on the peg from the first knot on.
    grip = np.linalg.norm(nom.wrenches[0, :2, :3], axis=1)
    assert np.all(grip > 10.0)
    # At the end the peg rests on the hole floor: contact points near the tip.
    assert nom.contact_mask[-1].sum() > 0
    tip_in_ee = F.transform_points(F.inverse(F.pose_matrix(nom.ee_poses[-1])),
                                   nom.object_poses[-1:, :3])[0]
    pts = nom.contact_points[-1][nom.contact_mask[-1] > 0]
    assert np.min(np.linalg.norm(pts - tip_in_ee, axis=1)) < 0.012
    # The goal is the peg's pose on the floor of the observed socket.
    assert np.allclose(nom.goal, _goal(env.context_hat))


def test_open_loop_succeeds_and_a_wrong_nominal_fails():
    e = InsertEnv(perturbation="none", geometries=("rect_12", "round_16"))
    assert all(run_open_loop(e, s)["success"] for s in range(3))

    def shifted(env_, ctx_hat, rng):
        moved = ctx_hat.socket_pose.copy()
        moved[:3] += F.pose_matrix(moved)[:3, 0] * 0.004  # 4 mm off: more than any clearance
        return env_.plan_nominal(replace(ctx_hat, socket_pose=moved), rng)

    wrong = InsertEnv(perturbation="none", geometries=("rect_12",), nominal=shifted)
    info = run_open_loop(wrong, 0)
    assert not info["success"] and info["tip_height_m"] > 0.01
    e.close()
    wrong.close()


def test_nominal_is_identical_for_the_same_seed():
    a = gym.make("contactbench/Insert-v0", disable_env_checker=True).unwrapped
    b = gym.make("contactbench/Insert-v0", disable_env_checker=True).unwrapped
    a.reset(seed=11)
    b.reset(seed=0)
    b.reset(seed=11)
    for key, value in a.nominal.arrays().items():
        assert np.array_equal(value, b.nominal.arrays()[key]), key


def test_bad_kwargs_raise_clear_errors():
    for kwargs, match in (({"split": "val"}, "split"), ({"perturbation": "huge"}, "perturbation"),
                          ({"geometries": ("hex_8",)}, "geometries"),
                          ({"action_mode": "delta"}, "action_mode"),
                          ({"obs_features": "all"}, "obs_features"),
                          ({"render_mode": "human"}, "render_mode"),
                          ({"nominal": "bank"}, "nominal")):
        with pytest.raises(ValueError, match=match):
            InsertEnv(**kwargs)


def test_round_socket_is_drawn():
    # 33 primitives: more than one visual-shape array takes, so it is one mesh.
    env = InsertEnv(perturbation="none", geometries=("round_8",), render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render().astype(int)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    socket_blue = (b > r + 40) & (b > g + 10)  # rgba (0.3, 0.5, 0.8) under shading
    assert socket_blue.sum() > 100  # 200 here; 0 before the socket had a visual
    env.close()
