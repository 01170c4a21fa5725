"""The template tasks: push a box 8 cm along +x with closed fingertips, one arm or two.

:class:`PushCubeEnv` is the one-arm family to copy; :class:`BiPushBoxEnv`
is the same task for the two-arm robot, and shows everything a two-arm
family changes: its spec (``ActionLayout(arms=2)``), one fingertip per arm
(:attr:`PushCubeEnv.tip_offsets`) and a nominal with an arm axis
(:func:`~contactbench.envs.base.arm_nominal`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from functools import cache
from typing import Any, ClassVar

import numpy as np

from contactbench.envs import features as F
from contactbench.envs.base import EpisodeSetup, NominalTaskEnv, RewardWeights
from contactbench.envs.context import Uniform, draw, uniform
from contactbench.envs.nominal import NominalTrajectory, Provenance, arm_nominal
from contactbench.envs.sim.backend import Shape
from contactbench.envs.sim.panda import PAD_TIP
from contactbench.envs.sim.scene import ParkedVariants, add_table, park_position
from contactbench.envs.spec import TaskSpec
from contactbench.envs.tasks._template.spec import BIMANUAL_SPEC, SIZES, SPEC
from contactbench.geometry.assets import make_box
from contactbench.geometry.pointcloud import farthest_point_sampling, surface_points
from contactbench.geometry.transforms import integrate, twist_between

EDGE = {"small": 0.04, "large": 0.05}  # m
MASS = 0.2  # kg
PUSH = 0.08  # m along +x
TIP_HEIGHT = 0.015  # fingertip above the table while pushing, m
GAP = 0.02  # fingertip behind the cube face at the start, m
PUSH_S = 2.0
SUCCESS_M = 0.02
DOWN = np.array([1.0, 0.0, 0.0, 0.0])  # grasp frame pointing down

# The bimanual box is wide enough for both hands behind it: a Panda hand is 0.21 m
# across its fingers' axis (world y here), so fingertips 0.24 m apart leave 3 cm.
BOX = {"small": (0.06, 0.28, 0.05), "large": (0.08, 0.32, 0.06)}  # x, y, z, m
BOX_MASS = 0.4  # kg
BOX_TIPS = (0.12, -0.12)  # left and right fingertip from the box's centre line, y, m


@dataclass(frozen=True)
class CubeContext:
    """One episode: the box's size, its start (x, y) on the table and its friction."""

    size: str
    position: np.ndarray
    friction: float

    @property
    def variant(self) -> str:
        return self.size


DISTRIBUTIONS: dict[str, dict[str, Uniform]] = {
    "position": {"train": uniform((-0.02, 0.02), (-0.05, 0.05)),
                 "test": uniform((-0.05, 0.05), (-0.10, 0.10))},
    "friction": {"train": uniform((0.4, 0.6)), "test": uniform((0.3, 0.7))},
}
PSI = {"narrow": uniform((-0.002, 0.002), (-0.002, 0.002)),
       "wide": uniform((-0.005, 0.005), (-0.005, 0.005))}


@cache
def box_samples(extents: tuple[float, float, float], n: int) -> np.ndarray:
    """(n, 3) surface points of a box, box frame (origin at its centre)."""
    cloud = surface_points(make_box(extents, frame="center"), 0.004, seed=0)
    return cloud.points[farthest_point_sampling(cloud.points, min(n, len(cloud)))]


class PushCubeEnv(NominalTaskEnv):
    """Push a cube to a goal 8 cm ahead with the closed fingertip.

    **Description.** The template family: the smallest task that uses every
    hook. The Panda's closed fingertip starts behind a cube on the table
    and pushes it 8 cm along +x; the nominal is a straight line planned for
    the observed cube position (no simulation), with the cube carried
    along once the fingertip reaches it.

    **Randomizations.** The cube size (``sizes``), its start position and
    friction; the observed position is perturbed by 2 mm (narrow) or 5 mm
    (wide).

    **Observations.** Table 7.1's Dict (as Insert-v0).

    **Actions.** Box(-1, 1, (7,)): the end-effector twist (scaled as
    Insert-v0) and a gripper command (-1 closed, 1 open).

    **Rewards.** Minus the cube's distance to its goal (m), no control or
    tracking terms.

    **Success.** The cube within 2 cm of the goal (x, y).

    **Version History.** v0: the template.
    """

    task: ClassVar[TaskSpec] = SPEC
    reward_weights: ClassVar[RewardWeights] = RewardWeights(control=0.0, track=0.0,
                                                            d_track=0.0)
    extents: ClassVar[Mapping[str, tuple[float, float, float]]] = {
        s: (e, e, e) for s, e in EDGE.items()}
    """The pushed box's (x, y, z) size per variant, m."""
    mass: ClassVar[float] = MASS
    tip_offsets: ClassVar[tuple[float, ...]] = (0.0,)
    """One fingertip per arm (``robot.arms`` order): its y from the box's centre line, m."""

    def __init__(self, *, sizes: Sequence[str] | str = SIZES, **kwargs: Any) -> None:
        chosen = (sizes,) if isinstance(sizes, str) else tuple(sizes)
        if not chosen or any(s not in SIZES for s in chosen):
            raise ValueError(f"sizes must be a non-empty subset of {SIZES}; got {sizes!r}")
        self.sizes = chosen
        super().__init__(**kwargs)

    def _load_scene(self) -> None:
        w = self.world
        self.table = add_table(w, [arm.link("link1") for arm in self.robot.arms])
        self.pool = ParkedVariants(w)
        self.cubes = {}
        for i, s in enumerate(self.sizes):
            cube = w.add_compound([Shape("box", self.extents[s])], mass=self.mass,
                                  position=park_position(i, 0.5, 1.0), rgba=(0.2, 0.6, 0.9, 1))
            self.cubes[s] = self.pool.add(cube)
        self.pool.seal()

    def _sample_context(self, rng: np.random.Generator) -> CubeContext:
        size = self.sizes[int(rng.integers(len(self.sizes)))]
        return CubeContext(size, draw(DISTRIBUTIONS["position"], self.split, rng),
                           float(draw(DISTRIBUTIONS["friction"], self.split, rng)[0]))

    def _perturb(self, ctx: CubeContext, rng: np.random.Generator) -> CubeContext:
        return replace(ctx, position=ctx.position + PSI[self.perturbation].sample(rng))

    def _cube_pose(self, ctx: CubeContext, dx: float = 0.0) -> np.ndarray:
        return np.r_[ctx.position[0] + dx, ctx.position[1], self.extents[ctx.size][2] / 2,
                     0, 0, 0, 1.0]

    @staticmethod
    def _tip_ee(ctx: CubeContext, x: float, dy: float = 0.0) -> np.ndarray:
        """Grasp-frame pose (7,) with the fingertip at ``x``, ``dy`` off the box's centre line."""
        return np.r_[x, ctx.position[1] + dy, TIP_HEIGHT + PAD_TIP, DOWN]

    def _start_x(self, ctx: CubeContext) -> float:
        return float(ctx.position[0] - self.extents[ctx.size][0] / 2 - GAP)

    def _initialize_episode(self, ctx: CubeContext, hat: CubeContext) -> EpisodeSetup:
        self.pool.reset()
        self.cube = self.cubes[ctx.size]
        w = self.world
        w.set_mass(self.cube, self.mass)
        w.set_friction(self.cube, ctx.friction)
        pose = self._cube_pose(ctx)
        w.set_pose(self.cube, pose[:3], pose[3:])
        starts = [self._tip_ee(hat, self._start_x(hat), dy) for dy in self.tip_offsets]
        for arm, start in zip(self.robot.arms, starts, strict=True):
            arm.reset(arm.ik(start), 0.0)
            arm.set_target(start)
            arm.command_gripper(0.0, 20.0)
        self.robot.hold(3)
        self._goal = self._cube_pose(ctx, PUSH)
        return EpisodeSetup(starts[0] if len(starts) == 1 else np.stack(starts),
                            box_samples(self.extents[ctx.size], self.fcfg.keypoints),
                            (float(ctx.position[0]), float(ctx.position[1]), 0.0))

    def _manipuland_pose(self) -> np.ndarray:
        return self.world.pose(self.cube)

    def plan_nominal(self, hat: CubeContext, rng: np.random.Generator) -> NominalTrajectory:
        t0 = time.perf_counter()
        n = round(PUSH_S / self.dt)
        x0 = self._start_x(hat)
        x1 = x0 + GAP + PUSH
        starts = self.initial_command.reshape(-1, 7)
        # (n + 1, arms, 7): every fingertip on its straight line, from the settled set-point.
        ee = np.stack([np.concatenate([start[None], np.stack(
            [self._tip_ee(hat, x0 + (x1 - x0) * (k + 1) / n, dy) for k in range(n)])])
            for start, dy in zip(starts, self.tip_offsets, strict=True)], axis=1)
        carried = np.maximum(ee[:, 0, 0] - x0 - GAP, 0.0)
        obj = np.stack([self._cube_pose(hat, d) for d in carried])
        commands, twists = [], []
        for track in ee.transpose(1, 0, 2):
            cmd, arm_twists, arm_commands = track[0].copy(), [], []
            for target in track[1:]:
                tw = twist_between(cmd, target, self.dt)
                cmd = integrate(cmd, tw, self.dt)
                arm_commands.append(cmd)
                arm_twists.append(tw)
            commands.append(arm_commands)
            twists.append(arm_twists)
        arms = len(self.tip_offsets)
        c = self.fcfg.contact_points
        pads = [F.pad_points(np.zeros((0, 3)), c) for _ in range(n)]
        return arm_nominal(
            dt=self.dt, ee_poses=ee[:-1], command_poses=np.asarray(commands).transpose(1, 0, 2),
            command_twists=np.asarray(twists).transpose(1, 0, 2), object_poses=obj[:-1],
            contact_points=np.stack([p for p, _ in pads]),
            contact_mask=np.stack([m for _, m in pads]), wrenches=np.zeros((n, arms, 3, 6)),
            goal=self._cube_pose(hat, PUSH),
            provenance=Provenance(self.task.planner, {"push_m": PUSH, "duration_s": PUSH_S},
                                  time_s=time.perf_counter() - t0))

    def _evaluate(self) -> dict[str, Any]:
        pose = self._manipuland_pose()
        dist = float(math.hypot(*(pose[:2] - self._goal[:2])))
        return {"success": dist <= SUCCESS_M, "goal_distance_m": dist,
                "penetration_m": self.world.contacts(self.cube, self.table).penetration}

    def _task_reward(self, ev: dict[str, Any]) -> float:
        return -ev["goal_distance_m"]


class BiPushBoxEnv(PushCubeEnv):
    """Push a wide box to a goal 8 cm ahead with both arms' closed fingertips.

    **Description.** The two-arm template: :class:`PushCubeEnv` on the
    bimanual robot (two Pandas at y = +-0.27 m). Each arm's fingertip starts
    behind the box, 12 cm to its side of the centre line, and both push it
    8 cm along +x on parallel straight-line nominals.

    **Randomizations.** As :class:`PushCubeEnv`: the box size (``sizes``:
    28 or 32 cm wide), its start position and friction, and the observed
    position's perturbation.

    **Observations.** Table 7.1's Dict for two arms
    (``table_7_1_features(18, arms=2)``).

    **Actions.** Box(-1, 1, (12,)): the left arm's end-effector twist, then
    the right arm's, each in its own end-effector frame.

    **Rewards.** Minus the box's distance to its goal (m).

    **Success.** The box within 2 cm of the goal (x, y).

    **Version History.** v0: the two-arm template.
    """

    task: ClassVar[TaskSpec] = BIMANUAL_SPEC
    extents: ClassVar[Mapping[str, tuple[float, float, float]]] = BOX
    mass: ClassVar[float] = BOX_MASS
    tip_offsets: ClassVar[tuple[float, ...]] = BOX_TIPS


__all__ = ["BiPushBoxEnv", "CubeContext", "PushCubeEnv", "box_samples"]
