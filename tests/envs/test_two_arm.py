"""Two-arm support: the bimanual robot, the action dispatch, the two-arm features and the
two-arm template under the registry harness."""

from __future__ import annotations

import inspect
from dataclasses import replace

import numpy as np
import pytest
from gymnasium.error import ResetNeeded

import tests.envs.test_registry_harness as harness
from contactbench.envs.nominal import MultiArmNominal, NominalTrajectory, arm_nominal
from contactbench.envs.sim.bimanual import BIMANUAL_LAYOUT, Bimanual
from contactbench.envs.sim.bullet import PybulletWorld
from contactbench.envs.sim.panda import ARM_JOINTS, FINGER_JOINTS, Panda
from contactbench.envs.spec import ActionLayout, table_7_1_features
from contactbench.envs.tasks._template import BIMANUAL_SPEC, register_bimanual_template
from contactbench.envs.tasks._template.env import BiPushBoxEnv
from contactbench.geometry.transforms import (
    quat_angle,
    quat_inverse,
    quat_multiply,
    quat_to_matrix,
    transform_points,
)
from tests.envs.helpers import relative_vector

ENV_ID = register_bimanual_template()
ARMS = ("left", "right")


def _env(**kwargs) -> BiPushBoxEnv:
    kwargs.setdefault("sizes", ("small",))
    return BiPushBoxEnv(**kwargs)


@pytest.fixture(scope="module")
def env():
    e = _env(perturbation="none", action_mode="absolute")
    yield e
    e.close()


def _grasp(env, arm: str) -> np.ndarray:
    return env.world.link_pose(env.robot.link(f"{arm}/grasp"))


# -- the robot model -------------------------------------------------------------------------
def test_the_bimanual_robot_mounts_two_named_pandas_at_its_layout():
    world = PybulletWorld()
    robot = Bimanual(world, (-0.55, 0.0, 0.0))
    assert robot.names == ARMS and robot.dof == 2 * Panda.dof
    assert all(isinstance(a, Panda) for a in robot.arms)
    assert robot.arms[0].body != robot.arms[1].body
    for name, arm in zip(ARMS, robot.arms, strict=True):
        assert robot.arm(name) is arm
        assert robot.link(f"{name}/grasp") == arm.link("grasp")
        # Joint 1 turns about the base's vertical axis: its frame sits above the mount.
        x, y, _ = world.link_pose(robot.link(f"{name}/link1"))[:3]
        assert x == pytest.approx(-0.55, abs=1e-6)
        assert y == pytest.approx(BIMANUAL_LAYOUT[name][1], abs=1e-6)
    q, qd = robot.joint_state()
    assert q.shape == qd.shape == (18,)
    np.testing.assert_array_equal(q[9:], robot.arms[1].joint_state()[0])
    for bad in ("grasp", "middle/grasp", "left/elbow"):
        with pytest.raises(ValueError, match="'<arm>/<link>'"):
            robot.link(bad)
    with pytest.raises(ValueError, match="pass one of"):
        robot.arm("middle")
    with pytest.raises(ValueError, match="use Panda"):
        Bimanual(world, layout={"only": (0.0, 0.0, 0.0)})
    world.close()


# -- spaces and dispatch ---------------------------------------------------------------------
def test_two_arms_give_a_twelve_dim_action_and_the_two_arm_features(env):
    assert env.action_space.shape == (12,)
    assert BIMANUAL_SPEC.features == table_7_1_features(18, arms=2)
    sizes = {"window": env.fcfg.width, "keypoints": env.fcfg.keypoints,
             "contacts": env.fcfg.contact_points}
    obs, _ = env.reset(seed=0)
    for f in BIMANUAL_SPEC.features:
        assert obs[f.key].shape == f.resolve(sizes), f.key
    w = env.fcfg.width
    assert obs["robot_config"].shape == (18,)
    assert obs["nominal_command"].shape == (w, 12)
    assert obs["nominal_wrench"].shape == (w, 36)
    assert obs["critic"].shape == (2 * 18 + 12 + 12,)


# (arm, action index, world direction at the start's DOWN grasp frame: ee y and z are -y, -z)
MOVES = [("left", 0, (1, 0, 0)), ("left", 1, (0, -1, 0)), ("left", 2, (0, 0, -1)),
         ("right", 0, (1, 0, 0)), ("right", 1, (0, -1, 0)), ("right", 2, (0, 0, -1))]


@pytest.mark.parametrize(("arm", "axis", "direction"), MOVES)
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_twist_moves_only_its_own_arm_in_the_commanded_direction(env, arm, axis,
                                                                   direction, sign):
    env.reset(seed=1)
    other = ARMS[1 - ARMS.index(arm)]
    start = {a: _grasp(env, a) for a in ARMS}
    action = np.zeros(12)
    action[6 * ARMS.index(arm) + axis] = sign
    for _ in range(10):  # 0.2 s at 0.05 m/s: 1 cm
        env.step(action)
    moved = _grasp(env, arm)[:3] - start[arm][:3]
    want = sign * np.asarray(direction, dtype=float)
    assert moved @ want > 0.006
    assert np.linalg.norm(moved - (moved @ want) * want) < 0.1 * np.linalg.norm(moved)
    assert np.linalg.norm(_grasp(env, other)[:3] - start[other][:3]) < 2e-4


@pytest.mark.parametrize("arm", ARMS)
def test_an_angular_twist_turns_only_its_own_arm(env, arm):
    env.reset(seed=1)
    other = ARMS[1 - ARMS.index(arm)]
    start = {a: _grasp(env, a) for a in ARMS}
    action = np.zeros(12)
    action[6 * ARMS.index(arm) + 5] = 1.0  # about the ee's z: 0.5 rad/s
    for _ in range(10):
        env.step(action)

    def turned(a: str) -> float:
        q = _grasp(env, a)[3:]
        return float(quat_angle(quat_multiply(q, quat_inverse(start[a][3:]))))

    assert 0.05 < turned(arm) < 0.15
    assert turned(other) < 2e-3


def test_a_gripper_command_per_arm_drives_only_that_arms_fingers():
    class GripperBiPush(BiPushBoxEnv):
        task = replace(BIMANUAL_SPEC, action=ActionLayout(arms=2, gripper=True))

    e = GripperBiPush(sizes=("small",), perturbation="none", action_mode="absolute")
    assert e.action_space.shape == (14,)
    e.reset(seed=0)
    action = np.zeros(14)
    action[6], action[13] = 1.0, -1.0  # open the left hand, keep the right one closed
    for _ in range(20):
        e.step(action)
    left, right = (sum(a.finger_positions()) for a in e.robot.arms)
    e.close()
    assert left > 0.06 and right < 0.005


# -- the observation ---------------------------------------------------------------------------
def test_the_two_arm_observation_matches_the_robot_link_poses(env):
    env.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(8):
        obs, _, _, _, info = env.step(rng.uniform(-0.5, 0.5, 12))
    ee = {a: _grasp(env, a) for a in ARMS}
    nom = env.nominal
    box, goal = env.world.pose(env.cube), nom.goal
    tol = {"atol": 2e-6, "rtol": 1e-5}
    # Manipuland and goal: one, seen from the first (left) arm.
    np.testing.assert_allclose(obs["manipuland_pose"], relative_vector(ee["left"], box), **tol)
    np.testing.assert_allclose(obs["manipuland_goal"], relative_vector(ee["left"], goal), **tol)
    arms = env.robot.arms
    q = np.concatenate([env.world.joint_states(a.body, ARM_JOINTS + FINGER_JOINTS)[0]
                        for a in arms])
    np.testing.assert_allclose(obs["robot_config"], q, **tol)
    # Per-arm blocks, left then right.
    k, t = info["k_star"], info["t"]
    win = [min(k + d, len(nom) - 1) for d in range(env.fcfg.width)]
    for i, a in enumerate(ARMS):
        block = slice(6 * i, 6 * i + 6)
        np.testing.assert_allclose(obs["command_residual"][block],
                                   relative_vector(ee[a], env.command_pose[i]), **tol)
        np.testing.assert_allclose(
            obs["planned_command"][block],
            relative_vector(nom.ee_poses[t, i], nom.command_poses[t, i]), **tol)
        for row, kk in enumerate(win):
            np.testing.assert_allclose(obs["nominal_pose_difference"][row, block],
                                       relative_vector(ee[a], nom.ee_poses[kk, i]), **tol)
        twist = env.world.link_velocity(env.robot.link(f"{a}/grasp"))
        np.testing.assert_allclose(obs["critic"][48 + 6 * i:54 + 6 * i], twist, atol=1e-5)
    assert not np.allclose(obs["command_residual"][:6], obs["command_residual"][6:])
    # The point-cloud difference is in the left grasp frame.
    rot = env.world.link_pose(env.robot.link("left/grasp"))
    current = transform_points(box, env.keypoints)
    for row, kk in enumerate(win):
        diff = transform_points(nom.object_poses[kk], env.keypoints) - current
        np.testing.assert_allclose(obs["pc_difference"][row],
                                   diff @ quat_to_matrix(rot[3:]), atol=2e-6)
    np.testing.assert_array_equal(obs["nominal_wrench"], 0.0)
    np.testing.assert_allclose(obs["critic"][:18], obs["robot_config"])
    np.testing.assert_allclose(obs["critic"][18:24], obs["manipuland_pose"])


def test_the_control_and_tracking_rewards_sum_over_both_arms():
    e = _env(reward_weights={"control": 1e-3, "track": 1.0, "d_track": 0.001})
    e.reset(seed=4)
    rng = np.random.default_rng(1)
    for _ in range(5):
        _, _, _, _, info = e.step(rng.uniform(-1, 1, 12))
    k = info["k_star"]
    torque = sum(float(a.last_torque @ a.last_torque) for a in e.robot.arms)
    excess = [max(float(np.linalg.norm(_grasp(e, a)[:3] - e.nominal.ee_poses[k, i, :3]))
                  - 0.001, 0.0) for i, a in enumerate(ARMS)]
    e.close()
    assert min(excess) > 0  # both arms are off their nominal
    assert info["reward_control"] == pytest.approx(-1e-3 * torque, rel=1e-12)
    assert info["reward_track"] == pytest.approx(-sum(excess), rel=1e-9)


def test_the_two_arm_open_loop_pushes_the_box_with_both_fingertips():
    e = _env(perturbation="none")
    _, info = e.reset(seed=0)
    touched = set()
    for _ in range(info["nominal_length"]):
        _, _, _, _, info = e.step(np.zeros(12))
        for a in ARMS:
            if len(e.world.contacts(e.robot.link(f"{a}/left_finger"), e.cube).distances) or len(
                    e.world.contacts(e.robot.link(f"{a}/right_finger"), e.cube).distances):
                touched.add(a)
    e.close()
    assert touched == set(ARMS)
    assert info["success"] and info["goal_distance_m"] < 0.015
    assert info["penetration_m"] < 1e-3


def test_the_same_seed_gives_the_same_two_arm_rollout():
    envs = [_env() for _ in range(2)]
    actions = np.random.default_rng(3).uniform(-1, 1, (30, 12))
    runs = []
    for e in envs:
        obs, _ = e.reset(seed=11)
        trace = [obs]
        for a in actions:
            trace.append(e.step(a)[0])
        runs.append(trace)
    other, _ = envs[0].reset(seed=12)
    for e in envs:
        e.close()
    for x, y in zip(*runs, strict=True):
        assert all(np.array_equal(x[k], y[k]) for k in x)
    assert not np.array_equal(other["manipuland_pose"], runs[0][0]["manipuland_pose"])


# -- errors ------------------------------------------------------------------------------------
@pytest.mark.parametrize("arms", [0, 3, 2.0, True])
def test_an_unsupported_layout_is_refused(arms):
    with pytest.raises(ValueError, match=r"arms=1 .* or arms=2"):
        ActionLayout(arms=arms)


def test_a_robot_that_does_not_fit_the_layout_is_refused():
    class OneArmRobot(BiPushBoxEnv):
        def make_robot(self, world):
            return Panda(world, self.robot_base)

    with pytest.raises(ValueError, match=r"drives 2 arm.*Bimanual for two"):
        OneArmRobot(sizes=("small",))

    class WrongDof(BiPushBoxEnv):
        task = replace(BIMANUAL_SPEC, features=table_7_1_features(9, arms=2))

    with pytest.raises(ValueError, match=r"table_7_1_features\(dof=18, arms=2\)"):
        WrongDof(sizes=("small",))


def test_a_one_arm_nominal_for_two_arms_is_refused():
    e = _env()
    e.reset(seed=0)
    one = e.nominal.arm(0)

    def provider(env, ctx, rng):
        return one

    e2 = _env(nominal=provider)
    with pytest.raises(ValueError, match="MultiArmNominal"):
        e2.reset(seed=0)
    e.close()
    e2.close()


def test_step_and_get_state_before_reset_say_to_reset():
    e = _env()
    with pytest.raises(ResetNeeded, match=r"call reset\(\) first"):
        e.step(np.zeros(12))
    with pytest.raises(ResetNeeded, match=r"call reset\(\) first"):
        e.get_state()
    e.close()


def test_multi_arm_nominals_check_their_arm_axis():
    k = 4
    ee = np.tile(np.r_[0.0, 0, 0, 0, 0, 0, 1], (k, 2, 1))
    shared = {"dt": 0.02, "object_poses": ee[:, 0], "contact_points": np.zeros((k, 2, 3)),
              "contact_mask": np.zeros((k, 2)), "goal": ee[0, 0]}
    nom = arm_nominal(ee_poses=ee, command_poses=ee, command_twists=np.zeros((k, 2, 6)),
                      wrenches=np.zeros((k, 2, 3, 6)), **shared)
    assert isinstance(nom, MultiArmNominal) and nom.arms == 2 and len(nom) == k
    assert nom.arm(1).ee_poses.shape == (k, 7)
    one = arm_nominal(ee_poses=ee[:, :1], command_poses=ee[:, :1],
                      command_twists=np.zeros((k, 1, 6)), wrenches=np.zeros((k, 1, 3, 6)),
                      **shared)
    assert type(one) is NominalTrajectory and one.ee_poses.shape == (k, 7)
    with pytest.raises(ValueError, match=r"command_twists must be finite with shape \(4, 2, 6\)"):
        MultiArmNominal(ee_poses=ee, command_poses=ee, command_twists=np.zeros((k, 6)),
                        wrenches=np.zeros((k, 2, 3, 6)), **shared)
    with pytest.raises(ValueError, match="one arm: NominalTrajectory"):
        MultiArmNominal(ee_poses=ee[:, 0], command_poses=ee[:, 0],
                        command_twists=np.zeros((k, 6)), wrenches=np.zeros((k, 3, 6)), **shared)
    with pytest.raises(ValueError, match="contact_points"):
        MultiArmNominal(ee_poses=ee, command_poses=ee, command_twists=np.zeros((k, 2, 6)),
                        wrenches=np.zeros((k, 2, 3, 6)),
                        **(shared | {"contact_points": np.zeros((k, 3))}))


# -- the registry harness on the two-arm template -----------------------------------------------
HARNESS = [f for name, f in sorted(vars(harness).items())
           if name.startswith("test_") and "env_id" in inspect.signature(f).parameters]


def test_the_harness_checks_were_found():
    assert len(HARNESS) >= 7


@pytest.mark.parametrize("check", HARNESS, ids=[f.__name__ for f in HARNESS])
def test_the_registry_harness_passes_on_the_two_arm_template(check):
    if ENV_ID in harness.IDS:
        pytest.skip("the harness runs on this id itself")
    check(ENV_ID)
