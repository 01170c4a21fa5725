"""Pivot-v0 scene: table, block and the lying objects; the pusher frame, object models, plans."""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import cache, lru_cache

import numpy as np
from scipy.spatial.transform import Rotation

from contactbench.envs import features as F
from contactbench.envs.sim.backend import Body, Shape, SimBackend
from contactbench.envs.sim.panda import PAD_SIZE, PAD_TIP, Panda
from contactbench.envs.sim.scene import ParkedVariants, add_table, park_position
from contactbench.envs.tasks.pivot.context import TABLE_FRICTION, PivotContext
from contactbench.geometry.pointcloud import farthest_point_sampling, surface_points
from contactbench.planners.pivot import (
    STANDARD_MASS,
    PivotPlan,
    PivotProblem,
    pivot_object_mesh,
    plan_pivot,
    stocs_problem,
)
from contactbench.planners.result import PlanResult

BLOCK_SIZE = (0.10, 0.30)  # x (depth behind the face), y (along the face), m
BLOCK_HEIGHT = 0.08  # PivotProblem's default: taller than every object lying
# The block face sits so that the lying object's far end is FAR_END_X in front
# of the world origin (0.5 m from the robot base) before Table 7.4's offset:
# with the face at x = 0 for every object, the 20 cm box's far end came within
# 0.4 m of the base and the tilted pusher ran joint 6 into its limit (measured).
FAR_END_X = -0.05


# pybullet multiplies the two bodies' coefficients: pads at 4.0 against an
# object at 0.5 give 2.0, twice the planner's mu_mnp (a rubber fingertip).
# At exactly 1.0 the tip slid down the far face once the sim needed more
# tangential force than planned (2 of 3 box and bottle episodes, measured).
FINGER_FRICTION = 4.0
# Where c_mnp sits on the far face (PivotProblem.contact_offset). The bottle's
# far end is its cap: at 0.8 of its half-depth the point lies on the sloped
# shoulder and the fingertip slid off it in 3 of 3 episodes; at 0.4 it is on
# the cap's flat top and 7 of 7 stood up (measured, perturbation none).
CONTACT_OFFSET = {"peg": 0.8, "box": 0.8, "bottle": 0.4}
PLAN_MU_MNP = 1.0  # the thesis' finger friction; the pads have margin (FINGER_FRICTION)
TIME_SCALE = 2.0  # the 1 s STOCS plan is executed over 2 s
# Hold 1 s at the plan's end: the real box lags the plan and still leans
# 6-15 deg when the plan ends; at 0.3 s 1 of 6 stood up, at 1 s 2 of 6.
APPROACH_S, HOLD_S, RETREAT_S, SETTLE_S = 0.5, 1.0, 0.4, 0.4
PUSH_TILT = {"peg": 0.0, "box": math.radians(20.0), "bottle": math.radians(10.0)}
PRE_CONTACT = 0.010  # the pad starts this far behind the contact, m
RETREAT = 0.03  # lift after the pivot, m
SUCCESS_DEG = 5.0


def block_pose(x: float, y: float, yaw: float) -> np.ndarray:
    """(7,) block frame in the world: its +x faces the robot (world -x) turned by ``yaw``."""
    q = Rotation.from_euler("z", math.pi + yaw).as_quat()
    return np.r_[x, y, 0.0, q]




def pusher_frame(block: np.ndarray, tilt: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The grasp frame's orientation (4,) and fingertip (3,) while pushing, block frame.

    Gripper pointing down and tilted by ``tilt`` (rad, :data:`PUSH_TILT`) towards the block,
    the closed pads' 9 mm side face towards the block, so the hand's 20 cm
    width runs along the block face. The pads' lower front edge is the
    fingertip that sticks to c_mnp: the object's far face turns about it,
    and at the top it presses on the top face. The tilt keeps the hand
    behind the far face: straight down, the hand hit the top of the lying
    box and bottle (6 cm thick) and pushed the fingertip 4 mm off; at 10 deg
    it settles within 0.3 mm, and 30 deg is past joint 6's limit (measured).
    The peg keeps 0: its fingertip is 1.6 mm above the table, and a tilted
    pad's rear edge would be 3 mm lower than its front.
    Of the two side faces, the one that keeps the grasp frame's x along world
    +x is used: the other turns joint 7 past its limit (measured).

    Returns
    -------
    quaternion : (4,) grasp frame in the block frame
    edge : (3,) the fingertip in the grasp frame
    """
    s = 1.0 if F.pose_matrix(block)[0, 0] > 0 else -1.0  # block x . world x
    down = np.array([[s, 0.0, 0.0], [0.0, -s, 0.0], [0.0, 0.0, -1.0]])
    rot = Rotation.from_euler("y", tilt).as_matrix() @ down
    return Rotation.from_matrix(rot).as_quat(), np.array([-s * PAD_SIZE[0] / 2, 0.0, PAD_TIP])


def problem_for(name: str, mass: float, mu_env: float) -> PivotProblem:
    """The STOCS pivot problem the env plans for one (object, mass, friction)."""
    return PivotProblem(object=name, mass=mass, mu_env=mu_env, mu_mnp=PLAN_MU_MNP,
                        contact_offset=CONTACT_OFFSET[name])


def plan_problem(ctx_hat: PivotContext) -> PivotProblem:
    """The STOCS pivot problem of an observed context (what :func:`cached_plan` solves)."""
    return problem_for(ctx_hat.object, float(ctx_hat.object_mass), float(ctx_hat.mu_env))


@lru_cache(maxsize=64)
def cached_plan(name: str, mass: float, mu_env: float) -> PlanResult[PivotPlan]:
    """STOCS pivot for one (object, mass, friction); repeated contexts reuse the plan.

    STOCS is deterministic, so a repeated context (the same seed reset twice,
    as Gymnasium's checker does) gets the identical plan at no cost.
    """
    return plan_pivot(problem_for(name, mass, mu_env))


@cache
def object_model(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(vertices (V, 3), faces (F, 3), COM (3,), unit principal inertia (3,)) of an object."""
    mesh = pivot_object_mesh(name)
    inertia = np.diag(np.asarray(mesh.moment_inertia)) / mesh.volume
    return (np.asarray(mesh.vertices), np.asarray(mesh.faces),
            np.asarray(mesh.center_mass), inertia)


@cache
def object_samples(name: str, n: int) -> np.ndarray:
    """(n, 3) evenly spread surface points (object frame), deterministic."""
    cloud = surface_points(pivot_object_mesh(name), 0.003, seed=0)
    return cloud.points[farthest_point_sampling(cloud.points, min(n, len(cloud)))]


@cache
def start_geometry(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The plan's start and goal poses (7,) and first c_mnp (3,), block frame (mass-free)."""
    sp = stocs_problem(PivotProblem(object=name, contact_offset=CONTACT_OFFSET[name]))
    start = sp.se3(sp.start)
    contact = F.transform_points(F.pose_matrix(start), sp.contact.points[:1])[0]
    return start, sp.se3(sp.goal), contact


class PivotScene:
    """Table, block, robot and every selected object, parked (see :class:`ParkedVariants`)."""

    def __init__(self, world: SimBackend, robot: Panda, objects: Sequence[str]) -> None:
        self.world, self.robot = world, robot
        self.table = add_table(world, robot.link("link1"), TABLE_FRICTION)
        self.pool = ParkedVariants(world)
        dx, dy = BLOCK_SIZE
        self.block = world.add_compound(
            [Shape("box", (dx, dy, BLOCK_HEIGHT), (-dx / 2, 0.0, BLOCK_HEIGHT / 2))],
            rgba=(0.35, 0.55, 0.35, 1), position=(5.0, 5.0, 0.0))
        world.set_collision(self.block, self.table, False)
        for finger in ("left_finger", "right_finger"):
            world.set_friction(robot.link(finger), FINGER_FRICTION)
        self.bodies: dict[str, Body] = {}
        for i, name in enumerate(objects):
            v, f, com, _ = object_model(name)
            body = world.add_convex(v, f, mass=STANDARD_MASS[name], rgba=(0.9, 0.7, 0.2, 1),
                                    inertia_shift=com)
            world.set_pose(body, park_position(i, 0.5, 1.0), (0, 0, 0, 1))
            self.bodies[name] = self.pool.add(body)
        self.pool.seal()
        self.body = -1

    def place(self, ctx: PivotContext, ee_start: np.ndarray) -> None:
        w = self.world
        self.pool.reset()
        w.set_pose(self.block, ctx.block_pose[:3], ctx.block_pose[3:])
        w.set_friction(self.block, ctx.block_friction)
        self.body = self.bodies[ctx.object]
        _, _, _, unit = object_model(ctx.object)
        w.set_mass(self.body, ctx.object_mass, tuple(unit * ctx.object_mass))
        w.set_friction(self.body, ctx.object_friction)
        start = start_geometry(ctx.object)[0].copy()
        start[1] += ctx.object_offset
        pose = F.compose(ctx.block_pose, start)
        w.set_pose(self.body, pose[:3], pose[3:])
        self.robot.reset(self.robot.ik(ee_start), 0.0)
        self.robot.set_target(ee_start)
        self.robot.command_gripper(0.0, 20.0)
        self.robot.hold(3)
