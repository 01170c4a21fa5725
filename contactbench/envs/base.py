"""The shared machinery of nominal-trajectory tasks (thesis chapter 7).

A task subclasses :class:`NominalTaskEnv`, sets ``task`` (its family's
:class:`~contactbench.envs.spec.TaskSpec`) and fills in its hooks, as
ManiSkill3 tasks do, each taking its inputs as arguments and returning a
value: ``_load_scene() -> None`` (bodies that live for the whole env),
``_sample_context(rng)``, ``_perturb(context, rng)``,
``_initialize_episode(context, context_hat) -> EpisodeSetup``,
``plan_nominal(context_hat, rng) -> NominalTrajectory``,
``_manipuland_pose() -> (7,)``, ``_evaluate() -> dict`` (holding at least
``success`` and ``penetration_m``) and ``_task_reward(evaluation) -> float``.
The base class owns everything the tasks share: the action layout, the
impedance controller loop, the Table 7.1 features and the observation space
built from the task's feature specs, the reward sum of section 7.4.3, the
interpenetration guard, the ``info`` keys of :class:`StepInfo`, state
snapshots and rendering.

A layout of two arms (``ActionLayout(arms=2)``) gets the two-arm robot
(:class:`~contactbench.envs.sim.bimanual.Bimanual`), one twist per arm in
the action and a :class:`MultiArmNominal`; the per-arm features (commands,
pose differences, wrenches, twists) hold one block per arm, left arm first,
and the manipuland, goal and point-cloud features are in the first arm's
end-effector frame.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, TypedDict

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from contactbench.envs import features as F
from contactbench.envs.context import PERTURBATIONS, SPLITS, check_choice
from contactbench.envs.nominal import (
    MultiArmNominal,
    NominalTrajectory,
    arm_nominal,
    nominal_arms,
)
from contactbench.envs.providers import make_provider
from contactbench.envs.sim.backend import PhysicsConfig, SimBackend
from contactbench.envs.sim.bimanual import Bimanual
from contactbench.envs.sim.panda import ImpedanceGains, Panda
from contactbench.envs.spec import CONTACTS, KEYPOINTS, WINDOW, FeatureSpec, TaskSpec
from contactbench.geometry.transforms import integrate, twist_between

# The presets of Table 7.3, as feature groups (FeatureSpec.group). "Nominal command"
# goes with the pose features and "command residual" with the wrench ones, as
# section 7.3.2 describes them; the critic key (Table 7.7) is in every preset.
FEATURE_GROUP_ORDER = ("standard", "planned_command", "pose", "contact", "wrench", "critic")
FEATURE_PRESETS: dict[str, tuple[str, ...]] = {
    "pcip": ("standard", "planned_command", "pose", "contact", "wrench", "critic"),
    "rl": ("standard", "critic"),
    "rrl": ("standard", "planned_command", "critic"),
    "pcip_np": ("standard", "planned_command", "contact", "wrench", "critic"),
    "pcip_nc": ("standard", "planned_command", "pose", "wrench", "critic"),
    "pcip_nw": ("standard", "planned_command", "pose", "contact", "critic"),
}
ACTION_MODES = ("residual", "absolute")


@dataclass(frozen=True)
class FeatureConfig:
    """Sizes of the trajectory features.

    Attributes
    ----------
    n_past, n_future
        Window [k* - n_p, k* + n_f] (thesis: 0 and 1).
    keypoints
        Points of the subsampled manipuland cloud P_m (eq. 7.2 and the PDE).
    contact_points
        Rows of the padded nominal contact cloud.
    """

    n_past: int = 0
    n_future: int = 1
    keypoints: int = 64
    contact_points: int = 64

    @property
    def width(self) -> int:
        return self.n_past + self.n_future + 1


@dataclass(frozen=True)
class RewardWeights:
    """Section 7.4.3 / Table 7.2: control penalty, tracking, d_track (m)."""

    control: float
    track: float
    d_track: float


class StepInfo(TypedDict, total=False):
    """The ``info`` keys every task emits at reset and at each step (tasks may add more).

    success
        The task's success test on the current state (judged at the end).
    penetration_m
        Deepest penetration between the manipuland and the scene, m.
    reward_scale, drop_step, invalid_episode
        The interpenetration guard: the factor on this step's reward, whether
        this step went deeper than the guard (its reward dropped), and
        whether any step did (the episode is left out of success rates).
    variant
        The episode's variant (geometry, object, ...).
    k_star
        The progress point of eq. 7.2 on the nominal.
    nominal_status
        The nominal's planner status (``SUCCESS``, ``INFEASIBLE``,
        ``NOT_CONVERGED``, ``TIMEOUT``), or ``provided`` from a provider
        that does not say.
    nominal_length
        Knots of the nominal.
    t
        Control steps taken.
    reward_control, reward_track, reward_task
        The reward terms of section 7.4.3 (steps only).
    """

    success: bool
    penetration_m: float
    reward_scale: float
    drop_step: bool
    invalid_episode: bool
    variant: str
    k_star: int
    nominal_status: str
    nominal_length: int
    t: int
    reward_control: float
    reward_track: float
    reward_task: float


@dataclass(frozen=True)
class EpisodeSetup:
    """What ``_initialize_episode`` hands the base class.

    Attributes
    ----------
    initial_command : (7,) the impedance set-point the scene settled under
        (the nominal starts from it too), world; A arms: (A, 7), one row per arm
    keypoints : (N, 3) the subsampled manipuland cloud P_m, manipuland frame
    camera_target : (3,) where ``render`` looks, world
    """

    initial_command: np.ndarray
    keypoints: np.ndarray
    camera_target: tuple[float, float, float]


@dataclass
class EnvState:
    """A snapshot of one env (see :meth:`NominalTaskEnv.get_state`).

    ``command_pose`` (7,), ``command_twist`` (6,) and ``last_control`` (7,)
    for one arm; (A, 7), (A, 6) and (7 A,) for A arms.
    """

    episode: int
    sim_state: int
    t: int
    command_pose: np.ndarray
    command_twist: np.ndarray
    last_control: np.ndarray
    extras: dict[str, Any] = field(default_factory=dict)


def resolve_features(obs_features: str | Sequence[str],
                     features: Sequence[FeatureSpec] | None = None) -> tuple[str, ...]:
    """A preset name or a sequence of group names -> the ordered observation keys.

    ``features`` is the task's feature list (default: Table 7.1 for the Panda).
    """
    if features is None:
        from contactbench.envs.spec import table_7_1_features

        features = table_7_1_features(Panda.dof)
    if isinstance(obs_features, str):
        if obs_features not in FEATURE_PRESETS:
            raise ValueError(f"obs_features must be a preset in {tuple(FEATURE_PRESETS)} or a "
                             f"list of groups from {FEATURE_GROUP_ORDER}; got {obs_features!r}")
        groups = FEATURE_PRESETS[obs_features]
    else:
        groups = tuple(obs_features)
        bad = [g for g in groups if g not in FEATURE_GROUP_ORDER]
        if bad or not groups:
            raise ValueError(f"unknown feature groups {bad}; choose from "
                             f"{FEATURE_GROUP_ORDER} (or a preset in {tuple(FEATURE_PRESETS)})")
    return tuple(f.key for g in FEATURE_GROUP_ORDER if g in groups
                 for f in features if f.group == g)


class NominalTaskEnv(gym.Env):
    """Base class of the tasks that hand the policy a planned nominal trajectory.

    Parameters
    ----------
    split
        ``"train"`` or ``"test"`` context distribution (Table 7.4).
    perturbation
        ``"none"``, ``"narrow"`` or ``"wide"`` sensing error psi (Table 7.5).
    obs_features
        A preset (``"pcip"``, ``"rl"``, ``"rrl"``, ``"pcip_np"``,
        ``"pcip_nc"``, ``"pcip_nw"``) or a list of feature groups.
    action_mode
        ``"residual"``: the action twist is added to the nominal one;
        ``"absolute"``: the action is the whole twist (the RL baseline).
    nominal
        ``"online"``: plan at reset with the task's planner; ``"bank:PATH"``
        or ``"bank:NAME"``: draw it from a nominal bank (a folder from
        ``contactbench dataset generate``, or a named bank such as
        ``"bank:default"``, generated on first use into
        ``$CONTACTBENCH_HOME``), the same nominal and rng stream as
        ``"online"`` for the same seed, ``ValueError`` for a reset the bank
        does not hold (:mod:`contactbench.datasets.bank`); or a callable
        ``(env, context_hat, rng) -> NominalTrajectory``.
    render_mode
        ``None`` or ``"rgb_array"``.
    physics
        Simulation rates.
    reward_weights
        Override the task's Table 7.2 weights (a :class:`RewardWeights` or a
        mapping with ``control``, ``track``, ``d_track``); ``None`` keeps the
        thesis' values, which is what every reported score uses.
    action_scale
        Six positive numbers: the twist at ``|a| = 1`` (m/s for x, y, z,
        then rad/s), overriding the task's ``action_scale`` for this
        instance (the thesis gives no scale). ``None`` keeps the default.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 50}
    task: ClassVar[TaskSpec]
    reward_weights: ClassVar[RewardWeights]
    penetration_guard: ClassVar[float | None] = None
    """Interpenetration guard depth, m: the reward is scaled by 1 - tanh(d / guard) and
    dropped past it, which marks the episode invalid; None: no guard."""
    # Action scale at |a| = 1: m/s for the first three, rad/s for the last three.
    action_scale: ClassVar[tuple[float, ...]] = (0.05, 0.05, 0.05, 0.5, 0.5, 0.5)

    def __init__(self, *, split: str = "train", perturbation: str = "narrow",
                 obs_features: str | Sequence[str] = "pcip", action_mode: str = "residual",
                 nominal: Any = "online", render_mode: str | None = None,
                 physics: PhysicsConfig | None = None,
                 feature_config: FeatureConfig | None = None,
                 reward_weights: RewardWeights | dict | None = None,
                 action_scale: Sequence[float] | None = None) -> None:
        self.split = check_choice("split", split, SPLITS)
        if action_scale is not None:
            scale = np.asarray(action_scale, dtype=np.float64).reshape(-1)
            if scale.shape != (6,) or not np.all(np.isfinite(scale)) or np.any(scale <= 0):
                raise ValueError("action_scale must be 6 positive numbers (m/s, m/s, m/s, "
                                 f"rad/s, rad/s, rad/s); got {action_scale!r}")
            self.action_scale = tuple(float(v) for v in scale)
        self.perturbation = check_choice("perturbation", perturbation, PERTURBATIONS)
        self.action_mode = check_choice("action_mode", action_mode, ACTION_MODES)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array'; got {render_mode!r}")
        self.provider = make_provider(nominal)
        if reward_weights is not None:
            if isinstance(reward_weights, dict):
                try:
                    reward_weights = RewardWeights(**reward_weights)
                except TypeError:
                    raise ValueError("reward_weights must have exactly the keys control, track, "
                                     f"d_track; got {sorted(reward_weights)}") from None
            if not isinstance(reward_weights, RewardWeights):
                raise ValueError("reward_weights must be a RewardWeights, a mapping or None; "
                                 f"got {type(reward_weights).__name__}")
            self.reward_weights = reward_weights
        self.render_mode = render_mode
        spec = self.task
        self.feature_keys = resolve_features(obs_features, spec.features)
        self.fcfg = feature_config or FeatureConfig()
        self.physics = physics or self.default_physics
        self.dt = self.physics.control_dt
        self.world = self.make_backend(self.physics)
        self.robot = self.make_robot(self.world)
        self._check_robot(spec)
        self._arms = self.robot.arms
        self._load_scene()
        self._scale = np.asarray(self.action_scale, dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (spec.action.dim,), dtype=np.float32)
        self.observation_space = self._make_observation_space()
        self._episode = -1
        self._t = 0
        self.curriculum_level: float | None = None
        self.nominal: NominalTrajectory | None = None

    # -- hooks ----------------------------------------------------------------------------
    robot_base: ClassVar[tuple[float, float, float]] = (-0.55, 0.0, 0.0)
    gains: ClassVar[ImpedanceGains] = ImpedanceGains()
    default_physics: ClassVar[PhysicsConfig] = PhysicsConfig()
    """Used when the ``physics`` kwarg is None."""

    @staticmethod
    def make_backend(physics: PhysicsConfig) -> SimBackend:
        """A new simulated scene (pybullet, the reference backend)."""
        from contactbench.envs.sim.bullet import PybulletWorld

        return PybulletWorld(physics)

    def make_robot(self, world: SimBackend) -> Panda | Bimanual:
        """The task's robot in ``world``, from the spec's action layout, with ``gains``.

        One arm: the Panda at ``robot_base``; two: :class:`Bimanual` with its
        base (between the arms) at ``robot_base``.
        """
        if self.task.action.arms == 1:
            return Panda(world, self.robot_base, self.gains)
        return Bimanual(world, self.robot_base, self.gains)

    def _check_robot(self, spec: TaskSpec) -> None:
        name = type(self).__name__
        arms = len(getattr(self.robot, "arms", ()))
        if arms != spec.action.arms:
            raise ValueError(f"{name}: its spec's action layout ({spec.action.name}) drives "
                             f"{spec.action.arms} arm(s) but make_robot() built a robot with "
                             f"{arms}; return a Panda for one arm or a Bimanual for two")
        config = next((f for f in spec.features if f.key == "robot_config"), None)
        if config is not None and config.shape != (self.robot.dof,):
            raise ValueError(f"{name}: its spec's robot_config is {config.shape} but the robot "
                             f"has {self.robot.dof} joints; declare the features with "
                             f"table_7_1_features(dof={self.robot.dof}, "
                             f"arms={spec.action.arms})")

    def set_curriculum_level(self, level: float | None) -> None:
        """Training only: the curriculum level of later episodes (``TaskSpec.train.curriculum``).

        ``None`` (the default, and what evaluation uses) turns the curriculum off.
        """
        if level is not None:
            if self.task.train.curriculum is None:
                raise ValueError(f"{type(self).__name__} has no curriculum (its TaskSpec's "
                                 "train.curriculum is None); pass None")
            if not np.isfinite(level):
                raise ValueError(f"a curriculum level is a finite number or None; got {level!r}")
        self.curriculum_level = None if level is None else float(level)

    def _load_scene(self) -> None:
        """Create the bodies that live for the whole env (table, ...)."""
        raise NotImplementedError

    def _sample_context(self, rng: np.random.Generator) -> Any:
        raise NotImplementedError

    def _perturb(self, context: Any, rng: np.random.Generator) -> Any:
        raise NotImplementedError

    def _initialize_episode(self, context: Any, context_hat: Any) -> EpisodeSetup:
        """Place the bodies for the true ``context``; the robot may start from ``context_hat``."""
        raise NotImplementedError

    def plan_nominal(self, context_hat: Any, rng: np.random.Generator) -> NominalTrajectory:
        raise NotImplementedError

    def _evaluate(self) -> dict[str, Any]:
        """Task figures of the current state; must hold ``success`` (bool) and
        ``penetration_m`` (float); keys starting with ``_`` stay out of ``info``."""
        raise NotImplementedError

    def _task_reward(self, evaluation: dict[str, Any]) -> float:
        raise NotImplementedError

    def _manipuland_pose(self) -> np.ndarray:
        raise NotImplementedError


    # -- spaces ---------------------------------------------------------------------------
    def _make_observation_space(self) -> spaces.Dict:
        sizes = {WINDOW: self.fcfg.width, KEYPOINTS: self.fcfg.keypoints,
                 CONTACTS: self.fcfg.contact_points}
        box = {}
        for k in self.feature_keys:
            f = self.task.feature(k)
            box[k] = spaces.Box(f.low, f.high, f.resolve(sizes), dtype=np.float32)
        return spaces.Dict(box)

    # -- episode --------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if options:
            # Ignoring them would run a different episode than the caller asked for.
            raise ValueError(f"{type(self).__name__}.reset() takes no options; got "
                             f"{sorted(options)}. The context is drawn from the seed: pass "
                             "seed=, and set the task's variants with gym.make keyword arguments")
        # Until this reset finishes, the previous episode is gone: a reset that raises
        # leaves nothing to step.
        self.nominal = None
        super().reset(seed=seed)
        rng = self.np_random
        self.context = self._sample_context(rng)
        self.context_hat = (self.context if self.perturbation == "none"
                            else self._perturb(self.context, rng))
        self._episode += 1
        setup = self._initialize_episode(self.context, self.context_hat)
        arms = len(self._arms)
        want = (7,) if arms == 1 else (arms, 7)
        if np.shape(setup.initial_command) != want:
            raise ValueError(f"{type(self).__name__}._initialize_episode: initial_command must "
                             f"be {want} (one (7,) pose per arm); got "
                             f"{np.shape(setup.initial_command)}")
        self.initial_command = setup.initial_command
        self.keypoints = setup.keypoints
        self.camera_target = setup.camera_target
        self.nominal = self.provider(self, self.context_hat, rng)
        if not isinstance(self.nominal, NominalTrajectory):
            raise ValueError("the nominal provider must return a NominalTrajectory; got "
                             f"{type(self.nominal).__name__}")
        self._prepare_nominal(self.nominal)
        self._t = 0
        self.command_pose = self.initial_command.copy()
        self._command_twist = np.zeros(6) if arms == 1 else np.zeros((arms, 6))
        self._last_control = np.zeros(7 * arms)
        self._invalid = False
        obs, ev = self._observe()
        return obs, self._info(ev, {})

    def _prepare_nominal(self, nom: NominalTrajectory) -> None:
        arms = len(self._arms)
        if nominal_arms(nom) != arms:
            raise ValueError(f"the nominal drives {nominal_arms(nom)} arm(s) but "
                             f"{type(self).__name__} has {arms}; return a NominalTrajectory "
                             "for one arm, a MultiArmNominal (per-arm fields (K, arms, ...), "
                             "see arm_nominal) for more")
        per_arm = [nom] if arms == 1 else [nom.arm(i) for i in range(arms)]
        self._nom_arms = per_arm
        self._nom_te = [F.pose_matrix(n.ee_poses) for n in per_arm]
        vecs = [F.vectorize(F.relative(te, F.pose_matrix(n.command_poses)))
                for te, n in zip(self._nom_te, per_arm, strict=True)]
        self._nom_command_vec = vecs[0] if arms == 1 else np.concatenate(vecs, axis=1)
        self._nom_clouds = np.ascontiguousarray(
            F.transform_points(F.pose_matrix(nom.object_poses), self.keypoints))
        self._goal_t = F.pose_matrix(nom.goal)

    def _rows(self, x: np.ndarray) -> Sequence[np.ndarray]:
        """Per-arm rows of a command, twist or position (one arm: the array itself)."""
        return (x,) if len(self._arms) == 1 else x

    def _require_reset(self, call: str) -> None:
        if self.nominal is None:
            raise ResetNeeded(f"{type(self).__name__}.{call}() before reset(), or after a "
                              "reset() that raised: call reset() first")

    def step(self, action):
        self._require_reset("step")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        layout = self.task.action
        if a.shape != (layout.dim,):
            raise ValueError(f"action must have shape ({layout.dim},) ({layout.name}); got "
                             f"{np.shape(action)}")
        if not np.all(np.isfinite(a)):
            raise ValueError("action contains NaN or inf; pass finite numbers in [-1, 1] "
                             "(values outside are clipped)")
        a = np.minimum(np.maximum(a, -1.0), 1.0)  # np.clip costs 5x more on 6 numbers
        residual = self.action_mode == "residual" and self._t < len(self.nominal)
        per, scale = layout.per_arm, self._scale
        poses, twists = [], []
        for i, (arm, command) in enumerate(zip(self._arms, self._rows(self.command_pose),
                                               strict=True)):
            ai = a[i * per:(i + 1) * per]  # this arm's twist (and gripper), in its ee frame
            rot = F.pose_matrix(arm.ee_pose())[:3, :3]
            twist = np.concatenate((rot @ (ai[:3] * scale[:3]), rot @ (ai[3:6] * scale[3:])))
            if residual:
                twist = twist + self._nom_arms[i].command_twists[self._t]
            pose = integrate(command, twist, self.dt)
            arm.set_target(pose, twist)
            if layout.gripper:
                arm.command_gripper(0.5 * (ai[6] + 1.0) * arm.max_opening)
            poses.append(pose)
            twists.append(twist)
        if len(poses) == 1:
            self.command_pose, self._command_twist = poses[0], twists[0]
        else:
            self.command_pose, self._command_twist = np.stack(poses), np.stack(twists)
        self.robot.update_model()
        control = np.zeros(7 * len(self._arms))
        for _ in range(self.physics.substeps):
            control = self.robot.apply_torques()
            self.world.step()
        self._last_control = control
        self._t += 1
        obs, ev = self._observe()
        reward, terms = self._reward(ev)
        return obs, reward, False, False, self._info(ev, terms)

    # -- observation and reward -----------------------------------------------------------
    def _observe(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        q, qd = self.robot.joint_state()
        arms = len(self._arms)
        ees = [arm.ee_pose() for arm in self._arms]
        tes = [F.pose_matrix(ee) for ee in ees]
        te_invs = [F.inverse(t) for t in tes]
        # The manipuland, goal and clouds are seen from the first arm's end effector.
        te, te_inv = tes[0], te_invs[0]
        tm = F.pose_matrix(self._manipuland_pose())
        k_star = F.progress_point(tm, self._nom_clouds, self.keypoints)
        ev = self._evaluate()
        ev["k_star"] = k_star
        ev["ee_position"] = ees[0][:3] if arms == 1 else np.stack([ee[:3] for ee in ees])
        keys = self.feature_keys
        nom_len = len(self.nominal)
        win = F.window(k_star, nom_len, self.fcfg.n_past, self.fcfg.n_future)
        # One batched rotation-vector call for every relative transform: manipuland, goal,
        # each arm's set-point, then each arm's window of nominal poses.
        rel = [te_inv @ tm, te_inv @ self._goal_t]
        rel.extend(inv @ F.pose_matrix(c) for inv, c in
                   zip(te_invs, self._rows(self.command_pose), strict=True))
        for inv, nom_te in zip(te_invs, self._nom_te, strict=True):
            rel.extend(inv @ nom_te[win])
        vec = F.vectorize(np.stack(rel))
        out: dict[str, np.ndarray] = {}
        if "robot_config" in keys:
            out["robot_config"] = q
        if "manipuland_pose" in keys:
            out["manipuland_pose"] = vec[0]
        if "manipuland_goal" in keys:
            out["manipuland_goal"] = vec[1]
        if "planned_command" in keys:
            out["planned_command"] = self._nom_command_vec[min(self._t, nom_len - 1)]
        if "nominal_command" in keys:
            out["nominal_command"] = self._nom_command_vec[win]
        if "nominal_pose_difference" in keys:
            w = len(win)
            out["nominal_pose_difference"] = (
                vec[2 + arms:].reshape(arms, w, 6).transpose(1, 0, 2).reshape(w, 6 * arms))
        if "pc_difference" in keys:
            current = self.keypoints @ tm[:3, :3].T + tm[:3, 3]
            out["pc_difference"] = (self._nom_clouds[win] - current[None]) @ te[:3, :3]
        if "contact_pc" in keys:
            out["contact_pc"] = self.nominal.contact_points[win]
            out["contact_mask"] = self.nominal.contact_mask[win]
        if "nominal_wrench" in keys:
            out["nominal_wrench"] = self.nominal.wrenches[win].reshape(len(win), 18 * arms)
            out["command_residual"] = vec[2:2 + arms].reshape(6 * arms)
        if "critic" in keys:
            out["critic"] = np.concatenate((q, vec[0], vec[1], qd,
                                            *[arm.ee_twist() for arm in self._arms]))
        return {k: np.asarray(out[k], dtype=np.float32) for k in keys}, ev

    def _reward(self, ev: dict[str, Any]) -> tuple[float, dict[str, float]]:
        w = self.reward_weights
        control = -w.control * float(self._last_control @ self._last_control)
        track = 0.0
        if w.track:
            k = ev["k_star"]
            excess = 0.0  # summed over the arms
            for nom, pos in zip(self._nom_arms, self._rows(ev["ee_position"]), strict=True):
                excess += max(float(np.linalg.norm(pos - nom.ee_poses[k, :3])) - w.d_track, 0.0)
            track = -w.track * excess
        task = self._task_reward(ev)
        terms = {"reward_control": control, "reward_track": track, "reward_task": task}
        scale, drop = 1.0, False
        if self.penetration_guard is not None:
            pen = ev["penetration_m"]
            drop = pen > self.penetration_guard
            self._invalid = self._invalid or drop
            scale = 0.0 if drop else 1.0 - math.tanh(pen / self.penetration_guard)
        terms["reward_scale"] = scale
        terms["drop_step"] = drop
        return (control + track + task) * scale, terms

    def _info(self, ev: dict[str, Any], terms: dict[str, Any]) -> StepInfo:
        info = {k: v for k, v in ev.items() if k != "ee_position" and not k.startswith("_")}
        info.update(terms)
        info["t"] = self._t
        info["nominal_length"] = len(self.nominal)
        info["invalid_episode"] = self._invalid
        info["variant"] = self.context.variant
        prov = self.nominal.provenance
        info["nominal_status"] = "provided" if prov is None else prov.status
        return info

    # -- state and rendering ----------------------------------------------------------------
    def get_state(self) -> EnvState:
        """Snapshot of the simulation and the episode bookkeeping (same env only).

        The pybullet snapshot is freed when the returned state is garbage
        collected, so saving a state every step does not grow the client.
        """
        self._require_reset("get_state")
        sim = self.world.save()
        state = EnvState(self._episode, sim, self._t, self.command_pose.copy(),
                         self._command_twist.copy(), self._last_control.copy(),
                         self._state_extras())
        weakref.finalize(state, self.world.discard_quietly, sim)
        return state

    def set_state(self, state: EnvState) -> None:
        """Restore a :meth:`get_state` snapshot of this env's current episode, bit exact."""
        if not isinstance(state, EnvState) or state.episode != self._episode:
            raise ValueError("set_state takes an EnvState from get_state() of this env's "
                             "current episode (bodies change between episodes)")
        self.world.restore(state.sim_state)
        self._t = state.t
        self.command_pose = state.command_pose.copy()
        self._command_twist = state.command_twist.copy()
        self._last_control = state.last_control.copy()
        self._restore_extras(state.extras)
        for arm, pose, twist in zip(self._arms, self._rows(self.command_pose),
                                    self._rows(self._command_twist), strict=True):
            arm.set_target(pose, twist)

    def _state_extras(self) -> dict[str, Any]:
        return {"invalid": self._invalid}

    def _restore_extras(self, extras: dict[str, Any]) -> None:
        self._invalid = extras["invalid"]

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return self.world.render(320, 240, self.camera_target)

    def close(self) -> None:
        self.world.close()


__all__ = [
    "ACTION_MODES",
    "FEATURE_GROUP_ORDER",
    "FEATURE_PRESETS",
    "EnvState",
    "EpisodeSetup",
    "FeatureConfig",
    "MultiArmNominal",
    "NominalTaskEnv",
    "RewardWeights",
    "StepInfo",
    "arm_nominal",
    "integrate",
    "nominal_arms",
    "resolve_features",
    "twist_between",
]
