"""contactbench/Pivot-v0: pivot a lying object upright against a block (thesis section 7.4.1)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cache, lru_cache
from typing import Any, ClassVar

import numpy as np
from scipy.spatial.transform import Rotation

from contactbench.envs import features as F
from contactbench.envs.base import NominalTaskEnv, RewardWeights, integrate, twist_between
from contactbench.envs.context import Normal, Uniform, draw, uniform
from contactbench.envs.nominal import NominalTrajectory
from contactbench.envs.sim.panda import (
    LEFT_FINGER,
    PAD_SIZE,
    PAD_TIP,
    RIGHT_FINGER,
    ImpedanceGains,
    Panda,
    wrench_in_frame,
)
from contactbench.envs.sim.world import Shape, World
from contactbench.geometry.pointcloud import farthest_point_sampling, surface_points
from contactbench.planners.pivot import (
    OBJECTS,
    STANDARD_MASS,
    STANDARD_MU_ENV,
    PivotPlan,
    PivotProblem,
    pivot_object_mesh,
    plan_pivot,
    stocs_problem,
)
from contactbench.planners.result import PlanResult
from contactbench.planners.scripted import min_jerk

BLOCK_SIZE = (0.10, 0.30)  # x (depth behind the face), y (along the face), m
BLOCK_HEIGHT = 0.08  # PivotProblem's default: taller than every object lying
# The block face sits so that the lying object's far end is FAR_END_X in front
# of the world origin (0.5 m from the robot base) before Table 7.4's offset:
# with the face at x = 0 for every object, the 20 cm box's far end came within
# 0.4 m of the base and the tilted pusher ran joint 6 into its limit (measured).
FAR_END_X = -0.05
TABLE_FRICTION = 1.0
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


@dataclass(frozen=True)
class PivotContext:
    """One Pivot episode's setup c (Table 7.4), world frame.

    Attributes
    ----------
    object
        ``"peg"``, ``"box"`` or ``"bottle"``.
    block_pose : (7,) block frame: origin at the bottom of the face the object
        is pushed against, +x out of that face (towards the robot), +z up
    block_friction, object_friction
        pybullet lateral friction coefficients of the block and the object
        (pairs multiply; the table has 1.0).
    object_mass
        kg.
    object_offset
        The object's position along the block face (block y), m.
    """

    object: str
    block_pose: np.ndarray
    block_friction: float
    object_friction: float
    object_mass: float
    object_offset: float

    @property
    def mu_env(self) -> float:
        """The planner's one environment friction: the lower of table and block contacts."""
        return self.object_friction * min(TABLE_FRICTION, self.block_friction)


@dataclass(frozen=True)
class PivotDistributions:
    """Table 7.4 (train / test) and Table 7.5 (narrow / wide), SI units.

    Table 7.4's Pivot rows read as: object friction and mass multipliers
    (its "Peg" rows), block position (world x, y offsets), block rotation
    (only the yaw applies: the block stands on the table) and block
    friction multiplier. Table 7.5's Pivot rows are shifted by one row in the
    thesis (the block position row holds a mass-like N(1, 0.03)); read
    cyclically they are: block position U[[0, 5] x [-1, 1] x 0] mm, block
    rotation N(0, (0, 0, 0.001)), object position along the face
    U[-0.5, 0.5] mm, block friction N(0, 0.03) added, object mass
    multiplier N(1, 0.03) (narrow; wide doubles the ranges as listed).
    """

    object_friction: dict[str, Uniform]
    object_mass: dict[str, Uniform]
    block_position: dict[str, Uniform]
    block_yaw: dict[str, Normal]
    block_friction: dict[str, Uniform]
    psi_block_position: dict[str, Uniform]
    psi_block_yaw: dict[str, Normal]
    psi_object_offset: dict[str, Uniform]
    psi_block_friction: dict[str, Normal]
    psi_object_mass: dict[str, Normal]




MM = 1e-3
DISTRIBUTIONS = PivotDistributions(
    object_friction={"train": uniform((0.9, 1.1)), "test": uniform((0.8, 1.2))},
    object_mass={"train": uniform((0.9, 1.1)), "test": uniform((0.8, 1.2))},
    block_position={"train": uniform((0.0, 0.1), (-0.1, 0.1)),
                    "test": uniform((0.0, 0.2), (-0.2, 0.2))},
    block_yaw={"train": Normal((0.0,), (0.1,)), "test": Normal((0.0,), (0.2,))},
    block_friction={"train": uniform((0.9, 1.1)), "test": uniform((0.8, 1.2))},
    psi_block_position={"narrow": uniform((0.0, 5 * MM), (-1 * MM, 1 * MM)),
                        "wide": uniform((0.0, 10 * MM), (-1 * MM, 1 * MM))},
    psi_block_yaw={"narrow": Normal((0.0,), (0.001,)), "wide": Normal((0.0,), (0.01,))},
    psi_object_offset={"narrow": uniform((-0.5 * MM, 0.5 * MM)),
                       "wide": uniform((-1 * MM, 1 * MM))},
    psi_block_friction={"narrow": Normal((0.0,), (0.03,)), "wide": Normal((0.0,), (0.08,))},
    psi_object_mass={"narrow": Normal((1.0,), (0.03,)), "wide": Normal((1.0,), (0.08,))},
)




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


@lru_cache(maxsize=64)
def cached_plan(name: str, mass: float, mu_env: float) -> PlanResult[PivotPlan]:
    """STOCS pivot for one (object, mass, friction); repeated contexts reuse the plan.

    STOCS is deterministic, so a repeated context (the same seed reset twice,
    as Gymnasium's checker does) gets the identical plan at no cost.
    """
    return plan_pivot(PivotProblem(object=name, mass=mass, mu_env=mu_env, mu_mnp=PLAN_MU_MNP,
                                   contact_offset=CONTACT_OFFSET[name]))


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
    """Table, block, robot and every selected object in a :class:`World`."""

    def __init__(self, world: World, robot: Panda, objects: Sequence[str]) -> None:
        self.world, self.robot = world, robot
        self.table = world.add_compound([Shape("box", (1.4, 1.2, 0.05), (0.2, 0.0, -0.025))],
                                        rgba=(0.8, 0.75, 0.65, 1))
        world.set_collision(robot.body, 0, self.table, -1, False)
        world.set_dynamics(self.table, -1, lateralFriction=TABLE_FRICTION)
        dx, dy = BLOCK_SIZE
        self.block = world.add_compound(
            [Shape("box", (dx, dy, BLOCK_HEIGHT), (-dx / 2, 0.0, BLOCK_HEIGHT / 2))],
            rgba=(0.35, 0.55, 0.35, 1), position=(5.0, 5.0, 0.0))
        world.set_collision(self.block, -1, self.table, -1, False)
        for link in (LEFT_FINGER, RIGHT_FINGER):
            world.set_dynamics(robot.body, link, lateralFriction=FINGER_FRICTION)
        self.bodies: dict[str, int] = {}
        for i, name in enumerate(objects):
            v, f, com, _ = object_model(name)
            body = world.add_convex(v, f, mass=STANDARD_MASS[name], rgba=(0.9, 0.7, 0.2, 1),
                                    inertia_shift=com)
            world.set_pose(body, (20.0 + i, 20.0, 0.5), (0, 0, 0, 1))
            world.set_dynamics(body, -1, mass=0.0)
            self.bodies[name] = body
        self.order = tuple(objects)
        self.clean = world.save()
        self.body = -1

    def place(self, ctx: PivotContext, ee_start: np.ndarray) -> None:
        w = self.world
        w.restore(self.clean)
        for name in self.order:
            w.set_dynamics(self.bodies[name], -1, mass=0.0)
        w.set_pose(self.block, ctx.block_pose[:3], ctx.block_pose[3:])
        w.set_dynamics(self.block, -1, lateralFriction=ctx.block_friction)
        self.body = self.bodies[ctx.object]
        _, _, _, unit = object_model(ctx.object)
        w.set_dynamics(self.body, -1, mass=ctx.object_mass, lateralFriction=ctx.object_friction,
                       localInertiaDiagonal=tuple(unit * ctx.object_mass))
        start = start_geometry(ctx.object)[0].copy()
        start[1] += ctx.object_offset
        pose = F.compose(ctx.block_pose, start)
        w.set_pose(self.body, pose[:3], pose[3:])
        self.robot.reset(self.robot.ik(ee_start), 0.0)
        self.robot.set_target(ee_start)
        self.robot.command_gripper(0.0, 20.0)
        self.robot.hold(3)


class PivotEnv(NominalTaskEnv):
    """Pivot a lying object upright against a static block.

    **Description.** Thesis chapter 7's Pivot task type: the object (the
    16 mm IndustReal peg, a 6 x 10 x 20 cm box, or the mustard-like bottle)
    lies on the table against a block; the Panda's closed fingertip pushes
    its far end so that it turns 90 degrees and stands upright against the
    block. The nominal is a 2-D STOCS pivot (:mod:`contactbench.planners.pivot`)
    planned for the observed context, with the planned contact force at each
    knot, mapped to 3-D with the robot's kinematics and the impedance gains:
    the pad's lower outer edge follows the planned contact point, and the
    set-point leads it by F / K so the impedance pushes with the planned
    force F. Approach (0.5 s), the plan (2 s, twice the planned 1 s), hold
    (0.3 s), lift the finger 3 cm (0.4 s), settle (0.4 s).

    **Randomizations.** Per episode: the object (uniform over ``objects``),
    its friction and mass multipliers, the block position, yaw and friction
    (Table 7.4, ``split``); the observed block pose, block friction, object
    position along the block and mass are perturbed (Table 7.5,
    ``perturbation``). See :class:`PivotDistributions`.

    **Observations.** The Dict of Table 7.1 (as Insert-v0): ``robot_config``
    (9,), ``manipuland_pose`` (6,), ``manipuland_goal`` (6,),
    ``planned_command`` (6,), ``nominal_command`` (2, 6),
    ``nominal_pose_difference`` (2, 6), ``pc_difference`` (2, 64, 3),
    ``contact_pc`` (2, 64, 3), ``contact_mask`` (2, 64), ``nominal_wrench``
    (2, 18), ``command_residual`` (6,), ``critic`` (36,).

    **Actions.** Box(-1, 1, (6,)): an end-effector twist scaled to 0.05 m/s
    and 0.5 rad/s, clipped; NaN or inf raise ValueError; residual (default)
    or absolute.

    **Rewards.** Section 7.4.3 with Table 7.2: tracking
    -100 * max(|p_e - p^_e[k*]| - 2 cm, 0) plus the angle reward of eq. 7.6,
    z_m . z_block; no control penalty.

    **Success.** The object's axis is within 5 degrees of vertical at the
    end of the episode (``info["success"]``).

    **Version History.** v0: first release (pybullet, 250 Hz physics, 50 Hz
    control, STOCS planned online at reset). Revised before any release on
    2026-12-15: 5000 N/m horizontal impedance (was 3000).
    """

    reward_weights: ClassVar[RewardWeights] = RewardWeights(control=0.0, track=100.0,
                                                            d_track=0.02)
    # Stiffer than Insert's 1000 N/m (IndustReal's). At 1000 the fingertip
    # lagged 8 mm below the plan under the box's 10 N and lost it. At 3000 the
    # box's far end, dragged off the plan, wedged its base on the block face,
    # 8-14 mm up, at 10-15 deg: 7 of 33 boxes stood up in 100 seeds. 5000 in
    # the horizontal plane (yaw-invariant) holds the fingertip on the planned
    # arc: 9 of the first 14 box seeds stood up (at 3000, 2 of the first 6),
    # peg and bottle 7 of 7 each; z stays 3000 (1000 sank the pad: 0 of 6).
    gains: ClassVar[ImpedanceGains] = ImpedanceGains(
        stiffness=(5000.0, 5000.0, 3000.0, 50.0, 50.0, 50.0))

    def __init__(self, *, objects: Sequence[str] | str = OBJECTS, **kwargs: Any) -> None:
        objs = (objects,) if isinstance(objects, str) else tuple(objects)
        bad = [o for o in objs if o not in OBJECTS]
        if bad or not objs:
            raise ValueError(f"objects must be a non-empty subset of {OBJECTS}; got {objects!r}")
        self.objects = objs
        super().__init__(**kwargs)

    # -- hooks ----------------------------------------------------------------------------
    def _load_scene(self) -> None:
        self.scene = PivotScene(self.world, self.robot, self.objects)

    def _sample_context(self, rng: np.random.Generator) -> PivotContext:
        d, split = DISTRIBUTIONS, self.split
        name = self.objects[int(rng.integers(len(self.objects)))]
        length = float(np.ptp(object_model(name)[0][:, 2]))
        xy = np.array([FAR_END_X + length, 0.0]) + draw(d.block_position, split, rng)
        yaw = float(draw(d.block_yaw, split, rng)[0])
        return PivotContext(
            object=name, block_pose=block_pose(xy[0], xy[1], yaw),
            block_friction=float(draw(d.block_friction, split, rng)[0]),
            object_friction=STANDARD_MU_ENV * float(draw(d.object_friction, split, rng)[0]),
            object_mass=STANDARD_MASS[name] * float(draw(d.object_mass, split, rng)[0]),
            object_offset=0.0)

    def _perturb(self, ctx: PivotContext, rng: np.random.Generator) -> PivotContext:
        d, level = DISTRIBUTIONS, self.perturbation
        dxy = d.psi_block_position[level].sample(rng)
        dyaw = float(d.psi_block_yaw[level].sample(rng)[0])
        # The position error is along the block's own axes (x: out of its face).
        shifted = F.compose(ctx.block_pose, np.r_[dxy, 0.0, Rotation.from_euler(
            "z", dyaw).as_quat()])
        return replace(
            ctx, block_pose=shifted,
            block_friction=max(0.0, ctx.block_friction
                               + float(d.psi_block_friction[level].sample(rng)[0])),
            object_mass=ctx.object_mass * max(0.1, float(d.psi_object_mass[level].sample(
                rng)[0])),
            object_offset=ctx.object_offset + float(d.psi_object_offset[level].sample(rng)[0]))

    def _contact_ee(self, block: np.ndarray, contact_b: np.ndarray) -> np.ndarray:
        """Grasp-frame pose (7,) whose fingertip sits at ``contact_b`` (3,, block frame)."""
        quat, edge = pusher_frame(block, PUSH_TILT[self.context_hat.object])
        return F.compose(block, np.r_[contact_b - Rotation.from_quat(quat).apply(edge), quat])

    def _initialize_episode(self, ctx: PivotContext) -> None:
        self.plan_result = None  # set by plan_nominal when it plans online
        # The robot starts behind the contact it believes in (the observed context).
        hat = self.context_hat
        contact = start_geometry(hat.object)[2]
        pre = contact + np.array([PRE_CONTACT, hat.object_offset, 0.0])
        self.initial_command = self._contact_ee(hat.block_pose, pre)
        self.scene.place(ctx, self.initial_command)
        self.keypoints = object_samples(ctx.object, self.fcfg.keypoints)
        self.block_axis = F.pose_matrix(ctx.block_pose)[:3, 2]
        self.camera_target = tuple(ctx.block_pose[:3] + np.array([0.0, 0.0, 0.05]))

    def _manipuland_pose(self) -> np.ndarray:
        return self.world.pose(self.scene.body)

    def plan_nominal(self, ctx_hat: PivotContext, rng: np.random.Generator
                     ) -> NominalTrajectory:
        res = cached_plan(ctx_hat.object, float(ctx_hat.object_mass), float(ctx_hat.mu_env))
        self.plan_result = res
        if res.trajectory is None:
            return hold_nominal(self.initial_command, ctx_hat, self.dt,
                                self.fcfg.contact_points)
        return nominal_from_plan(res.trajectory, ctx_hat, self.initial_command, self.dt,
                                 self.robot.stiffness[:3], self.fcfg.contact_points)

    def _evaluate(self) -> dict[str, Any]:
        tm = F.pose_matrix(self._manipuland_pose())
        cos = float(np.clip(tm[:3, 2] @ self.block_axis, -1.0, 1.0))
        angle = math.degrees(math.acos(cos))
        sc = self.scene
        pen = max(self.world.contacts(sc.body, sc.table).penetration,
                  self.world.contacts(sc.body, sc.block).penetration)
        return {"success": angle <= SUCCESS_DEG, "tilt_deg": angle, "angle_reward": cos,
                "penetration_m": pen,
                # Not the planner's word when a provider gave the nominal.
                "nominal_status": "provided" if self.plan_result is None
                else self.plan_result.status.value}

    def _task_reward(self, ev: dict[str, Any]) -> float:
        return ev["angle_reward"]

    def _info(self, ev: dict[str, Any], terms: dict[str, Any]) -> dict[str, Any]:
        info = super()._info(ev, terms)
        info["object"] = info["variant"] = self.context.object
        return info


def hold_nominal(start: np.ndarray, ctx: PivotContext, dt: float,
                 capacity: int) -> NominalTrajectory:
    """A one-step nominal that stays put: what the env runs when STOCS returned no plan.

    ``info["nominal_status"]`` then reports the planner's status, so such
    episodes can be told apart.
    """
    start_b, goal_b, _ = start_geometry(ctx.object)
    offset = np.array([0.0, ctx.object_offset, 0.0])
    obj = F.compose(ctx.block_pose, np.r_[start_b[:3] + offset, start_b[3:]])
    goal = F.compose(ctx.block_pose, np.r_[goal_b[:3] + offset, goal_b[3:]])
    return NominalTrajectory(
        dt=dt, ee_poses=start[None], command_poses=start[None], command_twists=np.zeros((1, 6)),
        object_poses=obj[None], contact_points=np.zeros((1, capacity, 3)),
        contact_mask=np.zeros((1, capacity)), wrenches=np.zeros((1, 3, 6)), goal=goal)


@dataclass(frozen=True)
class _State:
    """The planned state after one control step (block frame unless noted)."""

    ee: np.ndarray  # (7,) grasp frame, world
    force: np.ndarray  # (3,) robot force on the object, world
    pose: np.ndarray  # (7,) object pose, block frame
    knot: int
    touching: bool


def nominal_from_plan(plan: PivotPlan, ctx: PivotContext, start: np.ndarray, dt: float,
                      stiffness: np.ndarray, capacity: int) -> NominalTrajectory:
    """Map a 2-D STOCS pivot to the robot: poses, set-points, contacts, wrenches (section 7.4.1).

    The fingertip (the pad's lower outer edge) follows the planned contact
    point; the set-point leads it by F / K so that the impedance pushes with
    the planned force F. Phases: approach from ``start`` to the first
    contact, the plan slowed by :data:`TIME_SCALE`, hold, lift, settle.

    Parameters
    ----------
    plan
        Block-frame plan.
    ctx
        The (observed) context it was planned for: block pose, object offset.
    start : (7,) the initial set-point and grasp-frame pose, world
    dt
        Control period, s.
    stiffness : (3,) translational impedance stiffness, N/m
    capacity
        Rows of the padded contact cloud.
    """
    block = ctx.block_pose
    tb = F.pose_matrix(block)
    offset = np.array([0.0, ctx.object_offset, 0.0])
    quat, edge_ee = pusher_frame(block, PUSH_TILT[ctx.object])
    shift = Rotation.from_quat(quat).apply(edge_ee)

    def ee_at(contact_b: np.ndarray) -> np.ndarray:
        return F.compose(block, np.r_[contact_b + offset - shift, quat])

    last_knot = len(plan.times) - 1
    first, last = plan.at(plan.times[0]), plan.at(plan.times[-1])
    f0, f1 = tb[:3, :3] @ first.robot_force, tb[:3, :3] @ last.robot_force
    contact0 = ee_at(first.robot_point)
    states = [_State(start, np.zeros(3), first.pose, 0, False)]
    n_app = round(APPROACH_S / dt)
    for k in range(n_app):
        s = min_jerk((k + 1) / n_app)
        ee = start.copy()
        ee[:3] = start[:3] + s * (contact0[:3] - start[:3])
        states.append(_State(ee, s * f0, first.pose, 0, k == n_app - 1))
    for k in range(math.ceil(plan.duration * TIME_SCALE / dt)):
        t = plan.times[0] + min((k + 1) * dt / TIME_SCALE, plan.duration)
        smp = plan.at(t)
        knot = int(np.argmin(np.abs(plan.times - t)))
        states.append(_State(ee_at(smp.robot_point), tb[:3, :3] @ smp.robot_force, smp.pose,
                             knot, True))
    top = ee_at(last.robot_point)
    states += [_State(top, f1, last.pose, last_knot, True)] * round(HOLD_S / dt)
    n_ret = round(RETREAT_S / dt)
    for k in range(n_ret + round(SETTLE_S / dt)):
        s = min_jerk((k + 1) / n_ret)
        ee = top.copy()
        ee[:3] += s * RETREAT * tb[:3, 2]
        states.append(_State(ee, (1 - s) * f1, last.pose, last_knot, False))

    cmd = start.copy()
    commands, twists = [], []
    for st in states[1:]:
        target = st.ee.copy()
        target[:3] += st.force / stiffness
        tw = twist_between(cmd, target, dt)
        cmd = integrate(cmd, tw, dt)
        commands.append(cmd)
        twists.append(tw)
    recorded = states[:-1]  # the state at the start of each step
    objects, clouds, wrenches = [], [], []
    for st in recorded:
        objects.append(F.compose(block, np.r_[st.pose[:3] + offset, st.pose[3:]]))
        pts = [F.transform_points(tb, plan.env_points[st.knot] + offset)]
        wr = np.zeros((3, 6))
        if st.touching:
            edge = F.transform_points(F.pose_matrix(st.ee), edge_ee[None])
            pts.append(edge)
            # The object pushes back on both pads (side by side along the edge).
            wr[2] = wrench_in_frame(-st.force[None], edge, st.ee)
            wr[0] = wr[1] = 0.5 * wr[2]
        te_inv = F.inverse(F.pose_matrix(st.ee))
        clouds.append(F.pad_points(F.transform_points(te_inv, np.concatenate(pts)), capacity))
        wrenches.append(wr)
    cps, masks = zip(*clouds, strict=True)
    goal = F.compose(block, np.r_[last.pose[:3] + offset, last.pose[3:]])
    return NominalTrajectory(
        dt=dt, ee_poses=np.asarray([st.ee for st in recorded]),
        command_poses=np.asarray(commands), command_twists=np.asarray(twists),
        object_poses=np.asarray(objects), contact_points=np.stack(cps),
        contact_mask=np.stack(masks), wrenches=np.asarray(wrenches), goal=goal)


__all__ = ["DISTRIBUTIONS", "PivotContext", "PivotDistributions", "PivotEnv", "hold_nominal",
           "nominal_from_plan"]
