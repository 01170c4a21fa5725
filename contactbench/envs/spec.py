"""The task-family contract: one typed spec per registered env.

A family's spec owns everything the other layers need to know about it, so
trainer, datasets, leaderboard and reproduce read the spec and never name a
task: the variant kwarg, the robot and action layout, the observation
features, training defaults and curriculum, protocol sizes, smoke kwargs and
asset needs. Specs are frozen dataclasses; the registry table
(:mod:`contactbench.envs.registry`) holds one per env id.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any


def _frozen(m: Mapping[str, Any]) -> Mapping[str, Any]:
    return MappingProxyType(dict(m))


@dataclass(frozen=True)
class ActionLayout:
    """What one action vector drives: arms with a twist each, optionally a gripper each.

    The action is the concatenation, per arm, of a 6-D end-effector twist
    (linear then angular, in that arm's end-effector frame) and, when
    ``gripper`` is set, one gripper command in [-1, 1] (closed to open):
    ``dim = arms * (6 + gripper)``. Two arms are the left arm's block, then
    the right arm's (the order of
    :data:`~contactbench.envs.sim.bimanual.BIMANUAL_LAYOUT`).

    Attributes
    ----------
    arms
        1 (the Panda) or 2 (the bimanual robot,
        :class:`~contactbench.envs.sim.bimanual.Bimanual`).
    gripper
        One gripper command per arm after its twist.
    """

    arms: int = 1
    gripper: bool = False

    def __post_init__(self) -> None:
        if (not isinstance(self.arms, int) or isinstance(self.arms, bool)
                or self.arms not in (1, 2)):
            raise ValueError(f"an action layout has arms=1 (one Panda) or arms=2 (the bimanual "
                             f"robot); got arms={self.arms!r}")
        if not isinstance(self.gripper, bool):
            raise ValueError(f"gripper is True or False; got {self.gripper!r}")

    @property
    def per_arm(self) -> int:
        return 6 + int(self.gripper)

    @property
    def dim(self) -> int:
        return self.arms * self.per_arm

    @property
    def name(self) -> str:
        arm = "twist+gripper" if self.gripper else "twist"
        return arm if self.arms == 1 else f"{self.arms}x {arm}"


# Symbolic sizes in feature shapes, resolved from the env's FeatureConfig.
WINDOW, KEYPOINTS, CONTACTS = "window", "keypoints", "contacts"


@dataclass(frozen=True)
class FeatureSpec:
    """One observation key.

    Attributes
    ----------
    key
        The Dict observation key.
    group
        The Table 7.1 / 7.3 feature group it belongs to (``standard``,
        ``planned_command``, ``pose``, ``contact``, ``wrench``, ``critic``).
    shape
        Ints and the symbolic sizes ``"window"`` (the k* window),
        ``"keypoints"`` and ``"contacts"``.
    low, high
        Box bounds.
    """

    key: str
    group: str
    shape: tuple[int | str, ...]
    low: float = float("-inf")
    high: float = float("inf")

    def resolve(self, sizes: Mapping[str, int]) -> tuple[int, ...]:
        return tuple(sizes[d] if isinstance(d, str) else int(d) for d in self.shape)


def table_7_1_features(dof: int, arms: int = 1) -> tuple[FeatureSpec, ...]:
    """The features of thesis Table 7.1 (and the critic of Table 7.7) for a robot.

    Parameters
    ----------
    dof
        Joint positions in ``robot_config`` (all arms and fingers: 9 for the
        Panda, 18 for the bimanual robot).
    arms
        End effectors: commands, twists and wrenches are per arm, one block
        per arm in the action's order; the manipuland, goal and point-cloud
        features stay one, seen from the first arm's end effector.
    """
    a6 = 6 * arms
    return (
        FeatureSpec("robot_config", "standard", (dof,)),
        FeatureSpec("manipuland_pose", "standard", (6,)),
        FeatureSpec("manipuland_goal", "standard", (6,)),
        FeatureSpec("planned_command", "planned_command", (a6,)),
        FeatureSpec("nominal_command", "pose", (WINDOW, a6)),
        FeatureSpec("nominal_pose_difference", "pose", (WINDOW, a6)),
        FeatureSpec("pc_difference", "pose", (WINDOW, KEYPOINTS, 3)),
        FeatureSpec("contact_pc", "contact", (WINDOW, CONTACTS, 3)),
        FeatureSpec("contact_mask", "contact", (WINDOW, CONTACTS), 0.0, 1.0),
        FeatureSpec("nominal_wrench", "wrench", (WINDOW, 18 * arms)),
        FeatureSpec("command_residual", "wrench", (a6,)),
        FeatureSpec("critic", "critic", (2 * dof + 12 + a6,)),
    )


@dataclass(frozen=True)
class CurriculumSpec:
    """A success-driven curriculum level (thesis section 7.4.2, after Tang et al.).

    The trainer starts at ``start`` and, after each iteration, moves the
    level by ``harder`` when the finished episodes succeeded more than
    ``up`` of the time and by ``easier`` below ``down``, kept in
    [min(low, start), max(low, start)]; at ``low`` every episode is the real
    task. The env reads the level through its ``set_curriculum_level`` hook.
    """

    low: float
    start: float
    harder: float
    easier: float
    up: float = 0.75
    down: float = 0.5

    def update(self, level: float, success_rate: float | None) -> float:
        if success_rate is None:
            return level
        if success_rate > self.up:
            level += self.harder
        elif success_rate < self.down:
            level += self.easier
        lo, hi = min(self.low, self.start), max(self.low, self.start)
        return float(min(max(level, lo), hi))


@dataclass(frozen=True)
class TrainSpec:
    """A family's training defaults (thesis Table 7.6 and measured deviations).

    ``None`` keeps the trainer's default. The reason for each value lives
    where the family sets it.

    Attributes
    ----------
    entropy_coef, init_std, max_std
        PPO's entropy bonus and the policy std at the start and its cap.
    curriculum
        A curriculum, or None.
    """

    entropy_coef: float | None = None
    init_std: float | None = None
    max_std: float | None = None
    curriculum: CurriculumSpec | None = None

    def ppo_overrides(self) -> dict[str, float]:
        """The fields set here, for ``dataclasses.replace`` on the trainer's config."""
        return {k: v for k, v in (("entropy_coef", self.entropy_coef),
                                  ("init_std", self.init_std), ("max_std", self.max_std))
                if v is not None}


@dataclass(frozen=True)
class ProtocolSpec:
    """How the leaderboard and the reproductions run a family.

    Attributes
    ----------
    episodes_per_condition
        Episodes per (split, perturbation) condition of the standard protocol.
    smoke_kwargs
        Env kwargs for a quick instance (one variant of several): the registry
        harness, the smoke protocol and smoke reproductions use them.
    smoke_time_limit_s
        The smoke protocol's time limit for verifying one policy.
    reproduce
        The thesis figures this family appears in (e.g. ``("7.7", "7.8")``,
        read by ``contactbench reproduce pcip``).
    """

    episodes_per_condition: int = 50
    smoke_kwargs: Mapping[str, Any] = field(default_factory=dict)
    smoke_time_limit_s: float = 300.0
    reproduce: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "smoke_kwargs", _frozen(self.smoke_kwargs))


@dataclass(frozen=True)
class TaskSpec:
    """Everything other layers know about a task family.

    Attributes
    ----------
    family
        The folder under ``envs/tasks/``.
    variant_kwarg
        The env kwarg that selects the variants (``"geometries"``,
        ``"objects"``), or None; it changes the contexts, so banks are keyed
        by it.
    variants
        Its allowed values (the default is all of them).
    robot
        The robot model, e.g. ``"panda"``.
    action
        The action layout.
    features
        The observation keys the family provides (the space is built from them).
    planner
        The nominal's planner as datasets record it, e.g. ``"stocs-pivot-2d"``.
    train, protocol
        Training defaults and the protocol sizes.
    assets
        Names from :func:`contactbench.geometry.assets.list_assets` the family
        builds its scenes from (the registry harness checks they exist).
    """

    family: str
    variant_kwarg: str | None
    variants: tuple[str, ...]
    robot: str
    action: ActionLayout
    features: tuple[FeatureSpec, ...]
    planner: str
    train: TrainSpec = field(default_factory=TrainSpec)
    protocol: ProtocolSpec = field(default_factory=ProtocolSpec)
    assets: tuple[str, ...] = ()

    def feature(self, key: str) -> FeatureSpec:
        for f in self.features:
            if f.key == key:
                return f
        raise KeyError(key)

    @property
    def context_kwargs(self) -> tuple[str, ...]:
        """Env kwargs that change the contexts (and so select a nominal bank)."""
        return () if self.variant_kwarg is None else (self.variant_kwarg,)


__all__ = ["CONTACTS", "KEYPOINTS", "WINDOW", "ActionLayout", "CurriculumSpec", "FeatureSpec",
           "ProtocolSpec", "TaskSpec", "TrainSpec", "table_7_1_features"]
