"""Pivot-v0: contexts, success and reward on hand-built states, the nominal mapping, open loop."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from contactbench.envs import features as F
from contactbench.envs.base import integrate
from contactbench.envs.tasks.pivot import (
    DISTRIBUTIONS,
    TIME_SCALE,
    PivotEnv,
    cached_plan,
    pusher_frame,
)
from tests.envs.helpers import run_open_loop


@pytest.fixture(scope="module")
def env():
    e = PivotEnv(perturbation="none", objects=("peg",))
    e.reset(seed=0)
    yield e
    e.close()



def test_block_context_tables():
    rng = np.random.default_rng(0)
    d = DISTRIBUTIONS
    e = PivotEnv(split="test", perturbation="narrow", objects=("peg",))
    for _ in range(50):
        c = e._sample_context(rng)
        assert not d.block_position["train"].contains(c.block_pose[:2])
        hat = e._perturb(c, rng)
        # The block is observed 0-5 mm out along its own x (Table 7.5, narrow).
        local = F.relative(F.pose_matrix(c.block_pose), F.pose_matrix(hat.block_pose))[:3, 3]
        assert -1e-12 <= local[0] <= 5e-3 + 1e-12 and abs(local[1]) <= 1e-3 + 1e-12
        assert abs(hat.object_offset) <= 0.5e-3
        assert c.object_mass * 0.7 < hat.object_mass < c.object_mass * 1.3
    e.close()


def test_success_and_angle_reward_on_hand_built_states(env):
    block = env.context.block_pose
    body = env.scene.body
    goal = env.nominal.goal
    env.world.set_pose(body, goal[:3], goal[3:])
    ev = env._evaluate()
    assert ev["success"] and ev["tilt_deg"] < 0.1  # within the plan's goal tolerance
    assert env._task_reward(ev) == pytest.approx(1, abs=1e-5)
    for deg, ok in ((4.0, True), (6.0, False), (90.0, False)):
        tilt = Rotation.from_euler("y", math.radians(deg))
        upright = np.r_[goal[:3], 0.0, 0.0, 0.0, 1.0]
        pose = F.compose(upright, np.r_[0.0, 0.0, 0.0, tilt.as_quat()])
        env.world.set_pose(body, pose[:3], pose[3:])
        ev = env._evaluate()
        assert ev["success"] is ok
        assert env._task_reward(ev) == pytest.approx(math.cos(math.radians(deg)), abs=1e-9)
    assert np.allclose(F.pose_matrix(block)[:3, 2], [0, 0, 1])


def test_nominal_follows_the_plan_with_the_force_lead(env):
    env.reset(seed=1)
    hat = env.context_hat
    res = cached_plan(hat.object, float(hat.object_mass), float(hat.mu_env))
    nom, plan = env.nominal, res.trajectory
    assert res.status.value == "SUCCESS" and nom.provenance.status == "SUCCESS"
    assert nom.provenance.planner == "stocs-pivot-2d"
    assert nom.provenance.iterations == res.stats["outer_iters"]
    tb = F.pose_matrix(env.context.block_pose)
    _, edge = pusher_frame(env.context.block_pose)
    tips = F.transform_points(F.pose_matrix(nom.ee_poses), edge[None])[:, 0]
    n_app = round(0.5 / nom.dt)
    # Each plan knot t_k is reached at step n_app + t_k * TIME_SCALE / dt.
    for k, t in enumerate(plan.times):
        step = n_app + round((t - plan.times[0]) * TIME_SCALE / nom.dt)
        want = F.transform_points(tb, plan.robot_points[k][None])[0]
        assert np.allclose(tips[step], want, atol=1e-9), k
        # The set-point leads the fingertip by F / K (world frame).
        lead = nom.command_poses[step - 1, :3] - nom.ee_poses[step, :3]
        force = tb[:3, :3] @ plan.robot_forces[k]
        assert np.allclose(lead, force / env.robot.stiffness[:3], atol=1e-9), k
        # The wrist feels the object's push back.
        if k > 0:
            r = F.pose_matrix(nom.ee_poses[step])[:3, :3]
            assert np.allclose(r @ nom.wrenches[step, 2, :3], -force, atol=1e-9)
    # The recorded twists integrate into the recorded set-points.
    cmd = env.initial_command.copy()
    for t in range(len(nom)):
        cmd = integrate(cmd, nom.command_twists[t], nom.dt)
        assert np.allclose(cmd, nom.command_poses[t], atol=1e-12)
    # After the lift the finger is off the object.
    assert np.all(nom.wrenches[-1] == 0) and nom.contact_mask[-1].sum() >= 1


def test_open_loop_pivots_and_a_wrong_block_fails(env):
    assert all(run_open_loop(env, s)["success"] for s in (0, 2))

    def far_block(env_, ctx_hat, rng):
        moved = F.compose(ctx_hat.block_pose, np.r_[0.03, 0.0, 0.0, 0, 0, 0, 1])
        return env_.plan_nominal(replace(ctx_hat, block_pose=moved), rng)

    wrong = PivotEnv(perturbation="none", objects=("peg",), nominal=far_block)
    info = run_open_loop(wrong, 0)
    assert not info["success"] and info["tilt_deg"] > 60
    wrong.close()


def test_bad_objects_raise():
    with pytest.raises(ValueError, match="objects"):
        PivotEnv(objects=("mug",))


def test_a_provided_nominal_is_not_reported_as_planned():
    from contactbench.envs.tasks.pivot import hold_nominal

    def hold(env_, ctx_hat, rng):
        return hold_nominal(env_.initial_command, ctx_hat, env_.dt, env_.fcfg.contact_points)

    e = PivotEnv(perturbation="none", objects=("peg",), nominal=hold)
    _, info = e.reset(seed=0)
    assert info["nominal_status"] == "provided" and info["nominal_length"] == 1
    e.close()
