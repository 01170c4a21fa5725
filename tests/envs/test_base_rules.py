"""NominalTaskEnv's shared rules against values worked out by hand (fast: no physics).

The env is built on a stub world and stub robot (``make_backend`` / ``make_robot`` are
hooks), with a hand-made four-knot nominal whose knots are 1 cm apart along x, so the
progress point k* is set by where the stub manipuland is put, and every observation,
reward term and info key is a hand computation: the window of knots at each step
(including the end of the nominal), the tracking term and its dead band, the
control term, the interpenetration guard on its 1 mm threshold (on it, just past it),
the residual / absolute twist, state snapshots and every argument check's message.
"""

from __future__ import annotations

import gc
import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils import seeding

from contactbench.envs import base
from contactbench.envs.base import (
    FEATURE_PRESETS,
    EnvState,
    EpisodeSetup,
    FeatureConfig,
    NominalTaskEnv,
    RewardWeights,
    integrate,
    resolve_features,
)
from contactbench.envs.nominal import Provenance, arm_nominal
from contactbench.envs.sim.backend import PhysicsConfig
from contactbench.envs.spec import (
    ActionLayout,
    CurriculumSpec,
    TaskSpec,
    TrainSpec,
    table_7_1_features,
)
from tests.envs.helpers import relative_vector

K = 4  # knots of the stub nominal
IDQ = (0.0, 0.0, 0.0, 1.0)
RZ90 = (0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4))  # 90 deg about z
# The ee's x axis is world y, its y axis world -x: R = [[0, -1, 0], [1, 0, 0], [0, 0, 1]].
EE = np.r_[0.3, 0.0, 0.2, RZ90]
KEYPOINTS = np.array([[0.01, 0.0, 0.0], [0.0, 0.01, 0.0]])
FCFG = FeatureConfig(n_past=0, n_future=1, keypoints=2, contact_points=2)
DOF = 3

SPEC1 = TaskSpec(family="_stub", variant_kwarg=None, variants=("v",), robot="panda",
                 action=ActionLayout(arms=1, gripper=True),
                 features=table_7_1_features(dof=DOF), planner="stub")
SPEC2 = TaskSpec(family="_stub", variant_kwarg=None, variants=("v",), robot="bimanual",
                 action=ActionLayout(arms=2, gripper=False),
                 features=table_7_1_features(dof=2 * DOF, arms=2), planner="stub")
CURRICULUM = TaskSpec(family="_stub", variant_kwarg=None, variants=("v",), robot="panda",
                      action=ActionLayout(arms=1, gripper=True),
                      features=table_7_1_features(dof=DOF), planner="stub",
                      train=TrainSpec(curriculum=CurriculumSpec(low=0.0, start=1.0,
                                                                harder=-0.1, easier=0.1)))


# -- stubs ----------------------------------------------------------------------------------
class StubWorld:
    def __init__(self, physics):
        self.physics = physics
        self.steps = 0
        self.saved = 0
        self.restored: list[int] = []
        self.discarded: list[int] = []
        self.closed = False

    def step(self):
        self.steps += 1

    def save(self):
        self.saved += 1
        return 100 + self.saved

    def restore(self, sid):
        self.restored.append(sid)

    def discard_quietly(self, sid):
        self.discarded.append(sid)

    def render(self, width, height, target):
        return ("image", width, height, target)

    def close(self):
        self.closed = True


class StubArm:
    max_opening = 0.08

    def __init__(self, ee, twist):
        self.ee = np.asarray(ee, dtype=np.float64)
        self.twist = np.asarray(twist, dtype=np.float64)
        self.targets: list[tuple] = []
        self.grippers: list[float] = []

    def ee_pose(self):
        return self.ee.copy()

    def ee_twist(self):
        return self.twist.copy()

    def set_target(self, pose, twist=None):
        self.targets.append((np.array(pose), None if twist is None else np.array(twist)))

    def command_gripper(self, width, force=None):
        self.grippers.append(width)


class StubRobot:
    def __init__(self, arms, dof):
        self.arms = arms
        self.dof = dof
        self.calls = 0
        self.updates = 0
        self.q = np.arange(1.0, dof + 1.0)
        self.qd = -np.arange(1.0, dof + 1.0)

    def joint_state(self):
        return self.q.copy(), self.qd.copy()

    def update_model(self):
        self.updates += 1

    def apply_torques(self):
        # Counts its calls: the first entry says which substep the control came from.
        self.calls += 1
        out = np.zeros(7 * len(self.arms))
        out[0], out[1] = self.calls, 1.0
        return out


@dataclass(frozen=True)
class Ctx:
    variant: str
    hat: bool = False


def nominal_arrays(x0=0.3, arms=1, dy=0.0):
    """Per-arm fields with an arm axis: knot k's ee at x0 + 0.01 k, its command 1 mm * (k+1)
    to the side, the twist 0.01 (k+1) m/s along x; wrenches and contacts hold k."""
    ee = np.zeros((K, arms, 7))
    cmd = np.zeros((K, arms, 7))
    tw = np.zeros((K, arms, 6))
    for k in range(K):
        for a in range(arms):
            ee[k, a] = np.r_[x0 + 0.01 * k, dy * a, 0.2, IDQ]
            cmd[k, a] = np.r_[x0 + 0.01 * k, dy * a + 0.001 * (k + 1) * (a + 1), 0.2, IDQ]
            tw[k, a, 0] = 0.01 * (k + 1) * (a + 1)
    wrench = np.stack([np.full((arms, 3, 6), 10.0 * k + np.arange(arms)[:, None, None])
                       for k in range(K)])
    return ee, cmd, tw, wrench


STATUS = Provenance("stub", status="NOT_CONVERGED")


def make_nominal(arms=1, provenance=STATUS):
    ee, cmd, tw, wrench = nominal_arrays(arms=arms, dy=0.4)
    obj = np.stack([np.r_[0.5 + 0.01 * k, 0.0, 0.0, IDQ] for k in range(K)])
    cp = np.stack([np.full((2, 3), float(k)) for k in range(K)])
    mask = np.stack([np.array([1.0, float(k % 2)]) for k in range(K)])
    return arm_nominal(dt=0.02, ee_poses=ee, command_poses=cmd, command_twists=tw,
                       wrenches=wrench, object_poses=obj, contact_points=cp,
                       contact_mask=mask, goal=np.r_[0.6, 0.1, 0.0, IDQ],
                       provenance=provenance)


def obj_at(k: float) -> np.ndarray:
    """The manipuland where knot k puts it (k* = round(k))."""
    return np.r_[0.5 + 0.01 * k, 0.0, 0.0, IDQ]


class StubEnv(NominalTaskEnv):
    task = SPEC1
    reward_weights = RewardWeights(control=0.5, track=2.0, d_track=0.02)
    penetration_guard = 1e-3
    n_arms = 1
    robot_dof = DOF

    def __init__(self, **kw):
        kw.setdefault("feature_config", FCFG)
        self.loaded = 0
        self.perturbed: list = []
        self.nom = make_nominal(self.n_arms)
        self.obj = obj_at(0)
        self.pen = 0.0
        self.task_r = 0.25
        self.init_cmd = (np.r_[0.3, 0.0, 0.2, RZ90] if self.n_arms == 1 else
                         np.stack([np.r_[0.3, 0.4 * a, 0.2, RZ90] for a in range(self.n_arms)]))
        super().__init__(**kw)

    @staticmethod
    def make_backend(physics):
        return StubWorld(physics)

    def make_robot(self, world):
        arms = [StubArm(np.r_[0.3, 0.4 * a, 0.2, RZ90], np.full(6, 0.5 + a))
                for a in range(self.n_arms)]
        robot = StubRobot(arms, self.robot_dof)
        robot.world = world
        return robot

    def _load_scene(self):
        self.loaded += 1

    def _sample_context(self, rng):
        return Ctx(f"v{int(rng.integers(10))}")

    def _perturb(self, context, rng):
        self.perturbed.append(context)
        self.perturb_rng = rng
        return Ctx(context.variant, hat=True)

    def _initialize_episode(self, context, context_hat):
        self.initialized = (context, context_hat)
        return EpisodeSetup(self.init_cmd.copy(), KEYPOINTS.copy(), (0.1, 0.2, 0.0))

    def plan_nominal(self, context_hat, rng):
        self.planned_for = context_hat
        return self.nom

    def _manipuland_pose(self):
        return self.obj.copy()

    def _evaluate(self):
        return {"success": False, "penetration_m": self.pen, "extra": 7, "_hidden": 1}

    def _task_reward(self, evaluation):
        self.task_ev = evaluation
        return self.task_r


class StubEnv2(StubEnv):
    task = SPEC2
    n_arms = 2
    robot_dof = 2 * DOF


def fresh(cls=StubEnv, **kw):
    env = cls(**kw)
    env.reset(seed=0)
    return env


# -- construction and its argument checks ---------------------------------------------------
def test_construction_state_and_spaces():
    env = StubEnv()
    assert env.loaded == 1 and env.nominal is None
    assert env._episode == -1 and env._t == 0 and env.curriculum_level is None
    assert env.split == "train" and env.perturbation == "narrow"
    assert env.action_mode == "residual" and env.render_mode is None
    assert env.physics == PhysicsConfig() and env.dt == 5 / 250  # 5 substeps at 250 Hz
    assert env.world.physics is env.physics
    assert env.reward_weights == RewardWeights(0.5, 2.0, 0.02)
    np.testing.assert_array_equal(env._scale, (0.05, 0.05, 0.05, 0.5, 0.5, 0.5))
    assert env.action_space.shape == (7,) and env.action_space.dtype == np.float32
    assert env.action_space.low.tolist() == [-1.0] * 7 and env.action_space.high.tolist() == [
        1.0] * 7
    sp = env.observation_space
    assert sorted(sp.spaces) == sorted(env.feature_keys) and len(env.feature_keys) == 12
    # Width n_p + n_f + 1 = 2, 2 keypoints, 2 contact rows; critic 2 * 3 + 12 + 6 = 24.
    shapes = {"robot_config": (3,), "manipuland_pose": (6,), "nominal_command": (2, 6),
              "pc_difference": (2, 2, 3), "contact_pc": (2, 2, 3), "contact_mask": (2, 2),
              "nominal_wrench": (2, 18), "critic": (24,)}
    for key, shape in shapes.items():
        assert sp[key].shape == shape and sp[key].dtype == np.float32
    assert sp["contact_mask"].low.max() == 0.0 and sp["contact_mask"].high.min() == 1.0
    assert sp["critic"].low.max() == -np.inf and sp["critic"].high.min() == np.inf


def test_physics_feature_config_and_weights_arguments():
    physics = PhysicsConfig(physics_hz=500.0, substeps=4)
    env = StubEnv(physics=physics, feature_config=None, reward_weights={
        "control": 1.0, "track": 3.0, "d_track": 0.5}, split="test", perturbation="wide",
        action_mode="absolute", render_mode="rgb_array")
    assert env.physics is physics and env.dt == 4 / 500
    assert env.fcfg == FeatureConfig() and FeatureConfig().width == 2
    assert env.observation_space["pc_difference"].shape == (2, 64, 3)
    assert env.reward_weights == RewardWeights(1.0, 3.0, 0.5)
    assert StubEnv.reward_weights == RewardWeights(0.5, 2.0, 0.02)  # the class keeps its own
    weights = RewardWeights(0.0, 1.0, 0.0)
    assert StubEnv(reward_weights=weights).reward_weights is weights
    assert (env.split, env.perturbation, env.action_mode, env.render_mode) == (
        "test", "wide", "absolute", "rgb_array")
    assert FeatureConfig(n_past=2, n_future=3).width == 6  # 2 + 3 + 1


def test_action_scale_override_and_its_check():
    env = StubEnv(action_scale=[1, 2, 3, 4, 5, 1e-9])
    assert env.action_scale == (1.0, 2.0, 3.0, 4.0, 5.0, 1e-9)
    assert all(type(v) is float for v in env.action_scale)
    assert StubEnv.action_scale == (0.05, 0.05, 0.05, 0.5, 0.5, 0.5)
    assert StubEnv(action_scale=[[1, 2, 3], [4, 5, 6]]).action_scale == (1, 2, 3, 4, 5, 6)
    for bad in ([1, 2, 3, 4, 5], [1, 2, 3, 4, 5, 0], [1, 2, 3, 4, 5, -1],
                [1, 2, 3, 4, 5, float("nan")], [1, 2, 3, 4, 5, float("inf")],
                [1, 2, 3, 4, 5, None]):
        with pytest.raises(ValueError) as err:
            StubEnv(action_scale=bad)
        assert str(err.value) == ("action_scale must be 6 positive numbers (m/s, m/s, m/s, "
                                  f"rad/s, rad/s, rad/s); got {bad!r}")


def test_choice_render_and_weight_checks_name_the_allowed_values():
    with pytest.raises(ValueError, match=r"^split must be one of \('train', 'test'\); got 'x'$"):
        StubEnv(split="x")
    with pytest.raises(ValueError, match=r"^perturbation must be one of .*; got 'x'$"):
        StubEnv(perturbation="x")
    with pytest.raises(ValueError, match=r"^action_mode must be one of \('residual', "
                                         r"'absolute'\); got 'x'$"):
        StubEnv(action_mode="x")
    with pytest.raises(ValueError) as err:
        StubEnv(render_mode="human")
    assert str(err.value) == "render_mode must be None or 'rgb_array'; got 'human'"
    with pytest.raises(ValueError) as err:
        StubEnv(reward_weights={"control": 1.0, "track": 1.0})
    assert str(err.value) == ("reward_weights must have exactly the keys control, track, "
                              "d_track; got ['control', 'track']")
    with pytest.raises(ValueError) as err:
        StubEnv(reward_weights=(1.0, 1.0, 0.0))
    assert str(err.value) == ("reward_weights must be a RewardWeights, a mapping or None; "
                              "got tuple")


def test_robot_check_names_the_layout_and_the_joints():
    class NoArms(StubEnv):
        def make_robot(self, world):
            return SimpleNamespace(dof=DOF)

    with pytest.raises(ValueError) as err:
        NoArms()
    assert str(err.value) == (f"NoArms: its spec's action layout ({SPEC1.action.name}) drives "
                              "1 arm(s) but make_robot() built a robot with 0; return a Panda "
                              "for one arm or a Bimanual for two")

    class TwoArms(StubEnv):
        n_arms = 2

    with pytest.raises(ValueError) as err:
        TwoArms()
    assert str(err.value) == (f"TwoArms: its spec's action layout ({SPEC1.action.name}) drives "
                              "1 arm(s) but make_robot() built a robot with 2; return a Panda "
                              "for one arm or a Bimanual for two")

    class WrongDof(StubEnv):
        robot_dof = 4

    with pytest.raises(ValueError) as err:
        WrongDof()
    assert str(err.value) == ("WrongDof: its spec's robot_config is (3,) but the robot has 4 "
                              "joints; declare the features with table_7_1_features(dof=4, "
                              "arms=1)")

    class NoConfig(StubEnv):
        task = TaskSpec(family="_stub", variant_kwarg=None, variants=("v",), robot="panda",
                        action=ActionLayout(arms=1, gripper=True),
                        features=tuple(f for f in SPEC1.features if f.key != "robot_config"),
                        planner="stub")
        robot_dof = 4

    assert "robot_config" not in NoConfig(obs_features="rl").feature_keys


def test_base_hooks_build_the_robot_and_the_world(monkeypatch):
    monkeypatch.setattr(base, "Panda", lambda *a: ("panda", a))
    monkeypatch.setattr(base, "Bimanual", lambda *a: ("bimanual", a))
    one = SimpleNamespace(task=SPEC1, robot_base=(1, 2, 3), gains="g")
    two = SimpleNamespace(task=SPEC2, robot_base=(1, 2, 3), gains="g")
    assert NominalTaskEnv.make_robot(one, "w") == ("panda", ("w", (1, 2, 3), "g"))
    assert NominalTaskEnv.make_robot(two, "w") == ("bimanual", ("w", (1, 2, 3), "g"))
    from contactbench.envs.sim import bullet

    monkeypatch.setattr(bullet, "PybulletWorld", lambda physics: ("bullet", physics))
    assert NominalTaskEnv.make_backend("phys") == ("bullet", "phys")
    assert NominalTaskEnv.robot_base == (-0.55, 0.0, 0.0)


def test_unimplemented_hooks_raise():
    env = StubEnv()
    for name, args in (("_load_scene", ()), ("_sample_context", (None,)),
                       ("_perturb", (None, None)), ("_initialize_episode", (None, None)),
                       ("plan_nominal", (None, None)), ("_evaluate", ()),
                       ("_task_reward", ({},)), ("_manipuland_pose", ())):
        with pytest.raises(NotImplementedError):
            getattr(NominalTaskEnv, name)(env, *args)


def test_curriculum_level_checks():
    env = StubEnv()
    with pytest.raises(ValueError) as err:
        env.set_curriculum_level(0.5)
    assert str(err.value) == ("StubEnv has no curriculum (its TaskSpec's train.curriculum is "
                              "None); pass None")
    env.set_curriculum_level(None)
    assert env.curriculum_level is None

    class Curr(StubEnv):
        task = CURRICULUM

    env = Curr()
    env.set_curriculum_level(1)
    assert env.curriculum_level == 1.0 and type(env.curriculum_level) is float
    with pytest.raises(ValueError) as err:
        env.set_curriculum_level(float("nan"))
    assert str(err.value) == "a curriculum level is a finite number or None; got nan"
    assert env.curriculum_level == 1.0
    env.set_curriculum_level(None)
    assert env.curriculum_level is None


# -- resolve_features -----------------------------------------------------------------------
def test_resolve_features_orders_the_groups_and_checks_them():
    assert resolve_features("rl", SPEC1.features) == (
        "robot_config", "manipuland_pose", "manipuland_goal", "critic")
    # Given out of order, the keys come in FEATURE_GROUP_ORDER.
    assert resolve_features(["critic", "planned_command"], SPEC1.features) == (
        "planned_command", "critic")
    assert resolve_features("pcip_nw", SPEC1.features) == (
        "robot_config", "manipuland_pose", "manipuland_goal", "planned_command",
        "nominal_command", "nominal_pose_difference", "pc_difference", "contact_pc",
        "contact_mask", "critic")  # no wrench group
    default = resolve_features("rl")
    assert default == resolve_features("rl", table_7_1_features(9))
    presets = tuple(FEATURE_PRESETS)
    with pytest.raises(ValueError) as err:
        resolve_features("pcipx")
    assert str(err.value) == (
        f"obs_features must be a preset in {presets} or a list of groups from "
        "('standard', 'planned_command', 'pose', 'contact', 'wrench', 'critic'); got 'pcipx'")
    for bad, names in ((["pose", "nope"], ["nope"]), ([], [])):
        with pytest.raises(ValueError) as err:
            resolve_features(bad)
        assert str(err.value) == (
            f"unknown feature groups {names}; choose from ('standard', 'planned_command', "
            f"'pose', 'contact', 'wrench', 'critic') (or a preset in {presets})")


# -- reset ----------------------------------------------------------------------------------
def test_reset_observation_at_the_first_knot():
    env = StubEnv()
    obs, info = env.reset(seed=0)
    assert env._episode == 0 and env._t == 0
    assert env.perturbed == [env.context] and env.context_hat == Ctx(env.context.variant, True)
    assert env.perturb_rng is env.np_random and env.robot.world is env.world
    assert env.initialized[0] is env.context and env.initialized[1] is env.context_hat
    assert env.planned_for is env.context_hat
    assert env.camera_target == (0.1, 0.2, 0.0)
    np.testing.assert_array_equal(env.command_pose, env.init_cmd)
    np.testing.assert_array_equal(env._command_twist, np.zeros(6))
    np.testing.assert_array_equal(env._last_control, np.zeros(7))
    assert set(obs) == set(env.feature_keys)
    assert all(v.dtype == np.float32 for v in obs.values())
    assert set(info) == {"success", "penetration_m", "extra", "k_star", "t", "nominal_length",
                         "invalid_episode", "variant", "nominal_status"}
    assert info["k_star"] == 0 and info["t"] == 0 and info["nominal_length"] == K
    assert info["invalid_episode"] is False and info["variant"] == env.context.variant
    assert info["nominal_status"] == "NOT_CONVERGED" and info["extra"] == 7
    # k* = 0: the window is knots 0 and 1.
    nom = env.nominal
    np.testing.assert_allclose(obs["robot_config"], (1, 2, 3))
    np.testing.assert_allclose(obs["manipuland_pose"], relative_vector(EE, obj_at(0)),
                               atol=1e-6)
    # The goal (0.6, 0.1, 0) seen from the ee at (0.3, 0, 0.2) turned 90 deg: the world
    # offset (0.3, 0.1, -0.2) is (0.1, -0.3, -0.2) in the ee frame, rotation -90 deg about z.
    np.testing.assert_allclose(obs["manipuland_goal"], (0, 0, -math.pi / 2, 0.1, -0.3, -0.2),
                               atol=1e-6)
    # Command k is 1 mm (k + 1) to the side of ee k (identity rotations).
    np.testing.assert_allclose(obs["planned_command"], (0, 0, 0, 0, 0.001, 0), atol=1e-7)
    np.testing.assert_allclose(obs["nominal_command"], [(0, 0, 0, 0, 0.001, 0),
                                                        (0, 0, 0, 0, 0.002, 0)], atol=1e-7)
    np.testing.assert_allclose(obs["nominal_pose_difference"],
                               [relative_vector(EE, nom.ee_poses[0]),
                                relative_vector(EE, nom.ee_poses[1])], atol=1e-6)
    # Knot 0's cloud is the current one; knot 1's is 1 cm further along world x, which is
    # -y in the ee frame.
    np.testing.assert_allclose(obs["pc_difference"],
                               [np.zeros((2, 3)), [(0, -0.01, 0), (0, -0.01, 0)]], atol=1e-7)
    np.testing.assert_array_equal(obs["contact_pc"], [np.zeros((2, 3)), np.ones((2, 3))])
    np.testing.assert_array_equal(obs["contact_mask"], [(1, 0), (1, 1)])
    np.testing.assert_array_equal(obs["nominal_wrench"], [np.zeros(18), np.full(18, 10.0)])
    # The set-point is the ee itself at reset: no residual.
    np.testing.assert_allclose(obs["command_residual"], np.zeros(6), atol=1e-7)
    np.testing.assert_allclose(obs["critic"], np.r_[(1, 2, 3), obs["manipuland_pose"],
                                                    obs["manipuland_goal"], (-1, -2, -3),
                                                    np.full(6, 0.5)], atol=1e-6)


def test_reset_seeds_the_context_draw():
    env = StubEnv()
    for seed in (5, 6):
        env.reset(seed=seed)
        # gymnasium's seeding: the context is the first draw of np_random(seed).
        assert env.context.variant == f"v{seeding.np_random(seed)[0].integers(10)}"


def test_reset_without_perturbation_observes_the_true_context():
    env = StubEnv(perturbation="none")
    _, info = env.reset(seed=3)
    assert env.perturbed == [] and env.context_hat is env.context
    assert env.planned_for is env.context
    env.nom = make_nominal(provenance=None)
    _, info = env.reset(seed=3)
    assert info["nominal_status"] == "provided" and env._episode == 1


def test_reset_checks_options_the_initial_command_and_the_nominal():
    env = StubEnv()
    with pytest.raises(ValueError) as err:
        env.reset(seed=0, options={"b": 1, "a": 2})
    assert str(err.value) == ("StubEnv.reset() takes no options; got ['a', 'b']. The context "
                              "is drawn from the seed: pass seed=, and set the task's variants "
                              "with gym.make keyword arguments")
    env.reset(seed=0, options={})  # empty options are fine
    env.init_cmd = np.zeros(6)
    with pytest.raises(ValueError) as err:
        env.reset(seed=0)
    assert str(err.value) == ("StubEnv._initialize_episode: initial_command must be (7,) (one "
                              "(7,) pose per arm); got (6,)")
    env.init_cmd = np.zeros(7)
    env.nom = "not a nominal"
    with pytest.raises(ValueError) as err:
        env.reset(seed=0)
    assert str(err.value) == "the nominal provider must return a NominalTrajectory; got str"
    env.nom = make_nominal(arms=2)
    with pytest.raises(ValueError) as err:
        env.reset(seed=0)
    assert str(err.value) == (
        "the nominal drives 2 arm(s) but StubEnv has 1; return a NominalTrajectory for one "
        "arm, a MultiArmNominal (per-arm fields (K, arms, ...), see arm_nominal) for more")
    env2 = StubEnv2()
    env2.init_cmd = np.zeros(7)
    with pytest.raises(ValueError, match=r"initial_command must be \(2, 7\) \(one \(7,\) pose "
                                         r"per arm\); got \(7,\)$"):
        env2.reset(seed=0)


def test_a_callable_nominal_provider_gets_the_env_the_observed_context_and_the_rng():
    seen = []

    def provider(env, context_hat, rng):
        seen.append((env, context_hat, rng))
        return make_nominal()

    env = StubEnv(nominal=provider)
    env.reset(seed=0)
    assert seen == [(env, env.context_hat, env.np_random)]


# -- step -----------------------------------------------------------------------------------
def test_step_before_reset_and_bad_actions():
    env = StubEnv()
    with pytest.raises(ResetNeeded) as err:
        env.step(np.zeros(7))
    assert str(err.value) == ("StubEnv.step() before reset(), or after a reset() that raised: "
                              "call reset() first")
    with pytest.raises(ResetNeeded) as err:
        env.get_state()
    assert str(err.value) == ("StubEnv.get_state() before reset(), or after a reset() that "
                              "raised: call reset() first")
    env.reset(seed=0)
    with pytest.raises(ValueError) as err:
        env.step(np.zeros((2, 3)))
    assert str(err.value) == (f"action must have shape (7,) ({SPEC1.action.name}); got (2, 3)")
    for bad in (np.r_[np.zeros(6), np.nan], np.r_[np.inf, np.zeros(6)], [0] * 6 + [None]):
        with pytest.raises(ValueError) as err:
            env.step(bad)
        assert str(err.value) == ("action contains NaN or inf; pass finite numbers in [-1, 1] "
                                  "(values outside are clipped)")
    assert env._t == 0
    env.step(np.zeros((1, 7)))  # any shape of 7 numbers is flattened
    assert env._t == 1


def test_residual_step_adds_the_nominal_twist_in_the_ee_frame_and_clips():
    env = fresh()
    arm = env._arms[0]
    _, _, terminated, truncated, info = env.step([3.0, 0.0, 0.0, 0.0, 0.0, 0.5, 2.0])
    assert terminated is False and truncated is False
    # a clipped to (1, 0, 0, 0, 0, 0.5, 1): linear R (0.05, 0, 0) = (0, 0.05, 0), angular
    # R (0, 0, 0.25) = (0, 0, 0.25); plus knot 0's nominal twist (0.01, 0, 0, 0, 0, 0).
    want = np.array([0.01, 0.05, 0.0, 0.0, 0.0, 0.25])
    pose, twist = arm.targets[-1]
    np.testing.assert_allclose(twist, want, atol=1e-15)
    np.testing.assert_allclose(pose, integrate(env.init_cmd, want, 0.02), atol=1e-15)
    np.testing.assert_array_equal(env.command_pose, pose)
    np.testing.assert_array_equal(env._command_twist, twist)
    assert arm.grippers == [0.08]  # 0.5 (1 + 1) 0.08
    assert env.world.steps == 5 and env.robot.calls == 5 and env.robot.updates == 1
    assert info["t"] == 1 and env._t == 1
    env.step([0.0, -1.5, 0.0, 0.0, 0.0, 0.0, -0.5])
    # y clipped to -1: R (0, -0.05, 0) = (0.05, 0, 0); knot 1's twist 0.02 along x.
    _, twist = arm.targets[-1]
    np.testing.assert_allclose(twist, (0.07, 0.0, 0.0, 0.0, 0.0, 0.0), atol=1e-15)
    assert arm.grippers == [0.08, pytest.approx(0.02, abs=1e-15)]  # 0.5 (1 - 0.5) 0.08
    assert env.world.steps == 10 and env.robot.updates == 2


def test_residual_uses_the_last_knot_then_stops_at_the_end_of_the_nominal():
    env = fresh()
    arm = env._arms[0]
    zero = np.zeros(7)
    for _ in range(K):  # steps at t = 0 .. 3 add knots 0 .. 3: 0.01 (t + 1) m/s along x
        env.step(zero)
    np.testing.assert_allclose(arm.targets[-1][1], (0.04, 0, 0, 0, 0, 0), atol=1e-15)
    obs, *_ = env.step(zero)  # t = 4 = K: past the nominal, no residual
    np.testing.assert_array_equal(arm.targets[-1][1], np.zeros(6))
    # planned_command stays on the last knot: 1 mm * 4 to the side.
    np.testing.assert_allclose(obs["planned_command"], (0, 0, 0, 0, 0.004, 0), atol=1e-7)


def test_absolute_mode_takes_the_action_as_the_whole_twist():
    env = fresh(action_mode="absolute")
    env.step([0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    # R (0, 0, 0.05) = (0, 0, 0.05); R (0.5, 0, 0) = (0, 0.5, 0).
    np.testing.assert_allclose(env._arms[0].targets[-1][1], (0, 0, 0.05, 0, 0.5, 0),
                               atol=1e-15)


def test_planned_command_follows_t_not_k_star():
    env = fresh()
    env.obj = obj_at(3)
    obs, *_ = env.step(np.zeros(7))
    # t = 1: command 1 (2 mm to the side); k* = 3: window [3, 3].
    np.testing.assert_allclose(obs["planned_command"], (0, 0, 0, 0, 0.002, 0), atol=1e-7)
    np.testing.assert_allclose(obs["nominal_command"], [(0, 0, 0, 0, 0.004, 0)] * 2, atol=1e-7)


@pytest.mark.parametrize("k, window", [(1, (1, 2)), (2, (2, 3)), (3, (3, 3))])
def test_window_holds_k_star_and_the_next_knot_clamped_at_the_end(k, window):
    env = fresh()
    env.obj = obj_at(k + 0.3)  # nearer knot k than k + 1
    obs, _, _, _, info = env.step(np.zeros(7))
    assert info["k_star"] == k
    np.testing.assert_array_equal(obs["contact_pc"][:, 0, 0], window)
    np.testing.assert_array_equal(obs["nominal_wrench"][:, 0], [10.0 * j for j in window])
    np.testing.assert_allclose(obs["nominal_command"][:, 4], [0.001 * (j + 1) for j in window],
                               atol=1e-7)
    np.testing.assert_allclose(obs["nominal_pose_difference"],
                               [relative_vector(EE, env.nominal.ee_poses[j]) for j in window],
                               atol=1e-6)
    # Knot j's cloud is 0.01 (j - k - 0.3) along world x from the current one: -y in the ee.
    for row, j in zip(obs["pc_difference"], window, strict=True):
        np.testing.assert_allclose(row, [(0, -0.01 * (j - k - 0.3), 0)] * 2, atol=1e-7)


def test_wider_window_clamps_at_both_ends():
    env = fresh(feature_config=FeatureConfig(n_past=1, n_future=2, keypoints=2,
                                             contact_points=2))
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs["contact_pc"][:, 0, 0], (0, 0, 1, 2))  # k* = 0
    env.obj = obj_at(3)
    obs, *_ = env.step(np.zeros(7))
    np.testing.assert_array_equal(obs["contact_pc"][:, 0, 0], (2, 3, 3, 3))  # k* = 3


def test_command_residual_is_the_set_point_in_the_ee_frame():
    env = fresh(action_mode="absolute")
    obs, *_ = env.step([1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    # The set-point moved 0.05 m/s * 0.02 s = 1 mm along the ee's x (world y).
    np.testing.assert_allclose(obs["command_residual"], (0, 0, 0, 0.001, 0, 0), atol=1e-7)


# -- reward ---------------------------------------------------------------------------------
def test_reward_terms_with_the_weights():
    env = fresh()
    env.obj = obj_at(3)  # k* = 3: the nominal ee is 3 cm ahead of the stub ee
    env.pen = 0.0
    _, reward, _, _, info = env.step(np.zeros(7))
    # The 5th substep's control (5, 1, 0, ...): -0.5 * 26 = -13.
    assert info["reward_control"] == pytest.approx(-13.0, abs=1e-12)
    # -2 * max(0.03 - 0.02, 0) = -0.02.
    assert info["reward_track"] == pytest.approx(-0.02, abs=1e-12)
    assert info["reward_task"] == 0.25
    assert env.task_ev["k_star"] == 3 and env.task_ev["extra"] == 7  # this step's evaluation
    assert info["reward_scale"] == 1.0 and info["drop_step"] is False
    assert reward == pytest.approx(-13.0 - 0.02 + 0.25, abs=1e-12)
    np.testing.assert_array_equal(env._last_control, [5, 1, 0, 0, 0, 0, 0])
    assert set(info) >= {"reward_control", "reward_track", "reward_task", "reward_scale",
                         "drop_step"}


@pytest.mark.parametrize("k, track", [(1, 0.0), (2, 0.0), (3, -0.02)])
def test_tracking_dead_band_d_track(k, track):
    # The distance is 1 cm * k; within d_track = 2 cm nothing is charged.
    env = fresh(reward_weights=RewardWeights(control=0.0, track=2.0, d_track=0.02))
    env.obj = obj_at(k)
    _, reward, _, _, info = env.step(np.zeros(7))
    assert info["reward_control"] == 0.0
    assert info["reward_track"] == pytest.approx(track, abs=1e-12)
    assert reward == pytest.approx(track + 0.25, abs=1e-12)


def test_zero_track_weight_skips_the_term():
    env = fresh(reward_weights=RewardWeights(control=1.0, track=0.0, d_track=0.0))
    env.obj = obj_at(3)
    _, reward, _, _, info = env.step(np.zeros(7))
    assert info["reward_track"] == 0.0 and info["reward_control"] == -26.0  # -(25 + 1)
    assert reward == pytest.approx(-26.0 + 0.25, abs=1e-12)


def test_guard_scale_below_on_and_past_the_1_mm_threshold():
    env = fresh()
    env.task_r = 1.0
    env.reward_weights = RewardWeights(0.0, 0.0, 0.0)
    env.pen = 0.5e-3
    _, reward, _, _, info = env.step(np.zeros(7))
    assert info["reward_scale"] == pytest.approx(1 - math.tanh(0.5), abs=1e-15)  # 0.46212
    assert reward == pytest.approx(0.5378828427399902, abs=1e-12)
    assert info["drop_step"] is False and info["invalid_episode"] is False
    env.pen = 1e-3  # on the guard: scaled, not dropped
    _, reward, _, _, info = env.step(np.zeros(7))
    assert reward == pytest.approx(1 - math.tanh(1.0), abs=1e-12)  # 0.23841
    assert info["drop_step"] is False and info["invalid_episode"] is False
    env.pen = 1e-3 * (1 + 1e-9)  # just past: dropped, the episode invalid
    _, reward, _, _, info = env.step(np.zeros(7))
    assert reward == 0.0 and info["reward_scale"] == 0.0
    assert info["drop_step"] is True and info["invalid_episode"] is True
    env.pen = 0.0  # invalid for the rest of the episode
    _, reward, _, _, info = env.step(np.zeros(7))
    assert reward == 1.0 and info["reward_scale"] == 1.0
    assert info["drop_step"] is False and info["invalid_episode"] is True
    _, info = env.reset(seed=1)
    assert info["invalid_episode"] is False


def test_no_guard_keeps_the_reward_whole():
    class NoGuard(StubEnv):
        penetration_guard = None

    env = fresh(NoGuard, reward_weights=RewardWeights(0.0, 0.0, 0.0))
    env.pen = 0.5
    _, reward, _, _, info = env.step(np.zeros(7))
    assert reward == 0.25 and info["reward_scale"] == 1.0
    assert info["drop_step"] is False and info["invalid_episode"] is False


def test_step_never_ends_the_episode_itself():
    env = fresh()
    for _ in range(K + 2):
        _, _, terminated, truncated, info = env.step(np.zeros(7))
        assert terminated is False and truncated is False
    assert info["t"] == K + 2 and env._t == K + 2


# -- two arms -------------------------------------------------------------------------------
def test_two_arms_split_the_action_and_stack_the_features():
    env = StubEnv2()
    obs, info = env.reset(seed=0)
    assert env.action_space.shape == (12,)
    np.testing.assert_array_equal(env._command_twist, np.zeros((2, 6)))
    np.testing.assert_array_equal(env._last_control, np.zeros(14))
    # Arm a's command is 1 mm (k + 1)(a + 1) to its ee's side: left block, then right.
    np.testing.assert_allclose(obs["planned_command"], (0, 0, 0, 0, 0.001, 0,
                                                        0, 0, 0, 0, 0.002, 0), atol=1e-7)
    np.testing.assert_allclose(obs["nominal_command"][1], (0, 0, 0, 0, 0.002, 0,
                                                           0, 0, 0, 0, 0.004, 0), atol=1e-7)
    ees = [arm.ee for arm in env._arms]
    nom = env.nominal
    want = [np.r_[relative_vector(ees[0], nom.ee_poses[j, 0]),
                  relative_vector(ees[1], nom.ee_poses[j, 1])] for j in (0, 1)]
    np.testing.assert_allclose(obs["nominal_pose_difference"], want, atol=1e-6)
    # Wrench rows hold 10 k + arm.
    np.testing.assert_array_equal(obs["nominal_wrench"][1], np.r_[np.full(18, 10.0),
                                                                  np.full(18, 11.0)])
    np.testing.assert_allclose(obs["command_residual"], np.zeros(12), atol=1e-7)
    assert obs["critic"].shape == (2 * 6 + 12 + 12,)
    np.testing.assert_allclose(obs["critic"][-12:], np.r_[np.full(6, 0.5), np.full(6, 1.5)])
    env.obj = obj_at(3)
    a = np.zeros(12)
    a[0], a[7] = 1.0, -1.0
    _, reward, _, _, info = env.step(a)
    # Left: R (0.05, 0, 0) = (0, 0.05, 0) + (0.01, 0, ...); right: R (0, -0.05, 0) =
    # (0.05, 0, 0) + (0.02, 0, ...).
    np.testing.assert_allclose(env._arms[0].targets[-1][1], (0.01, 0.05, 0, 0, 0, 0),
                               atol=1e-15)
    np.testing.assert_allclose(env._arms[1].targets[-1][1], (0.07, 0, 0, 0, 0, 0), atol=1e-15)
    assert env.command_pose.shape == (2, 7) and env._command_twist.shape == (2, 6)
    np.testing.assert_allclose(env.command_pose[1],
                               integrate(env.init_cmd[1], (0.07, 0, 0, 0, 0, 0), 0.02),
                               atol=1e-15)
    assert env._arms[0].grippers == [] and env._arms[1].grippers == []
    # Both arms 3 cm from their knot-3 ee: -2 * (0.01 + 0.01); control -0.5 (25 + 1).
    assert info["reward_track"] == pytest.approx(-0.04, abs=1e-12)
    assert info["reward_control"] == pytest.approx(-13.0, abs=1e-12)
    assert reward == pytest.approx(-13.0 - 0.04 + 0.25, abs=1e-12)


# -- state snapshots, rendering, close ------------------------------------------------------
def test_state_snapshot_round_trip():
    env = fresh()
    env.step(np.r_[0.5, np.zeros(6)])
    env.pen = 0.002
    env.step(np.zeros(7))  # dropped: invalid
    state = env.get_state()
    assert isinstance(state, EnvState)
    assert (state.episode, state.sim_state, state.t) == (0, 101, 2)
    assert state.extras == {"invalid": True}
    np.testing.assert_array_equal(state.command_pose, env.command_pose)
    np.testing.assert_array_equal(state.command_twist, env._command_twist)
    np.testing.assert_array_equal(state.last_control, [10, 1, 0, 0, 0, 0, 0])
    pose, twist = env.command_pose.copy(), env._command_twist.copy()
    env.command_pose[:] = 0.0  # the snapshot holds copies
    env._last_control[:] = 0.0
    np.testing.assert_array_equal(state.command_pose, pose)
    np.testing.assert_array_equal(state.last_control, [10, 1, 0, 0, 0, 0, 0])
    env.pen = 0.0
    env.step(np.zeros(7))
    env._invalid = False
    env.set_state(state)
    assert env.world.restored == [101] and env._t == 2 and env._invalid is True
    np.testing.assert_array_equal(env.command_pose, pose)
    np.testing.assert_array_equal(env._command_twist, twist)
    np.testing.assert_array_equal(env._last_control, [10, 1, 0, 0, 0, 0, 0])
    target_pose, target_twist = env._arms[0].targets[-1]
    np.testing.assert_array_equal(target_pose, pose)
    np.testing.assert_array_equal(target_twist, twist)
    env.command_pose[:] = 1.0  # restored copies too
    np.testing.assert_array_equal(state.command_pose, pose)
    assert env.world.discarded == []
    del state
    gc.collect()
    assert env.world.discarded == [101]


def test_set_state_rejects_other_episodes_and_other_objects():
    env = fresh()
    old = env.get_state()
    env.reset(seed=1)
    msg = ("set_state takes an EnvState from get_state() of this env's current episode "
           "(bodies change between episodes)")
    for bad in (old, "state"):
        with pytest.raises(ValueError) as err:
            env.set_state(bad)
        assert str(err.value) == msg
    assert env.world.restored == []
    assert env.get_state().episode == 1


def test_two_arm_state_restores_each_arms_target():
    env = fresh(StubEnv2)
    env.step(np.r_[1.0, np.zeros(11)])
    state = env.get_state()
    env.step(np.zeros(12))
    env.set_state(state)
    for i, arm in enumerate(env._arms):
        np.testing.assert_array_equal(arm.targets[-1][0], state.command_pose[i])
        np.testing.assert_array_equal(arm.targets[-1][1], state.command_twist[i])


def test_two_arm_state_with_a_third_arm_row_is_rejected():
    env = fresh(StubEnv2)
    state = env.get_state()
    state.command_pose = np.zeros((3, 7))
    state.command_twist = np.zeros((3, 6))
    with pytest.raises(ValueError, match=r"argument 2 is longer than argument 1"):
        env.set_state(state)  # not silently cut to the two arms


def test_render_and_close():
    env = fresh()
    assert env.render() is None
    env = fresh(render_mode="rgb_array")
    assert env.render() == ("image", 320, 240, (0.1, 0.2, 0.0))
    env.close()
    assert env.world.closed is True


def test_step_after_a_failed_reset_needs_a_reset():
    # It once ran on as t = 3 of the old episode in the new episode's scene.
    env = fresh()
    env.step(np.zeros(7))
    env.step(np.zeros(7))
    env.init_cmd = np.zeros(6)  # the next reset fails its initial_command check
    with pytest.raises(ValueError):
        env.reset(seed=2)
    with pytest.raises(ResetNeeded):
        env.step(np.zeros(7))
