"""contactbench/Insert-v0: peg-in-hole insertion with IndustReal pegs (thesis section 7.4.1)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cache
from typing import Any, ClassVar

import numpy as np
from scipy.spatial.transform import Rotation

from contactbench.envs import features as F
from contactbench.envs.base import NominalTaskEnv, RewardWeights, integrate, twist_between
from contactbench.envs.context import Normal, Uniform, draw, uniform
from contactbench.envs.nominal import CONTACT_DISTANCE_M, NominalTrajectory
from contactbench.envs.sim.panda import LEFT_FINGER, RIGHT_FINGER, Panda
from contactbench.envs.sim.world import PhysicsConfig, Shape, World
from contactbench.geometry.assets import INDUSTREAL, PegHoleDims, make_peg
from contactbench.geometry.pointcloud import farthest_point_sampling, surface_points
from contactbench.geometry.primitives import box_sdf, cylinder_sdf, mean_outside_distance
from contactbench.planners.scripted import InsertionScript, ScriptedInsertion, pre_insertion_pose

GEOMETRIES = tuple(INDUSTREAL)  # round_8 ... rect_16
DENSITY = 8000.0  # kg/m^3 (IndustReal)
PEG_FRICTION, SOCKET_FRICTION = 1.0, 0.5  # IndustReal; pybullet multiplies the pair
SOCKET_WALL = 0.010
ROUND_SEGMENTS = 32
# Peg tip 40 mm below the grasp frame: 21 mm of the peg sits between the
# fingers and the fingertips stay 6 mm above the socket at full depth.
GRASP_DEPTH = 0.040
START_HEIGHT = 0.010  # peg tip above the socket top before the Table 7.4 offset
FINGER_INSET = 0.0022  # joint opening minus the gap between the finger pads (measured)
GRIP_FORCE = 40.0  # N per finger: 40 N of friction grip on a 0.1 kg peg
SUCCESS_TOLERANCE = 1e-3
CURRICULUM_LOW = -0.01  # REFERENCE.md: offsets in [-0.01, depth_max]
SDF_POINTS = 1000
SDF_EPS = 1e-4  # m, keeps -log(mean sdf) finite once the peg is home (r <= 9.2)
PENETRATION_GUARD = 1e-3


@dataclass(frozen=True)
class InsertContext:
    """One Insert episode's setup c (Table 7.4), world frame.

    Attributes
    ----------
    geometry
        IndustReal peg/socket key, e.g. ``"rect_16"``.
    socket_pose : (7,) socket frame (origin at its bottom centre, +z up the hole)
    socket_friction, peg_friction
        Lateral friction coefficients.
    peg_start : (7,) initial peg pose in the socket frame (tip origin, +z along the peg)
    peg_in_hand : (7,) peg pose in the grasp frame
    peg_mass
        kg.
    """

    geometry: str
    socket_pose: np.ndarray
    socket_friction: float
    peg_friction: float
    peg_start: np.ndarray
    peg_in_hand: np.ndarray
    peg_mass: float


@dataclass(frozen=True)
class InsertDistributions:
    """Table 7.4 (train / test) and Table 7.5 (narrow / wide), SI units.

    Table 7.4's socket position for training lists two intervals; we read
    them as x in [-0.10, 0.10] and y in [0.00, 0.05] with z = 0, relative to
    the workspace centre 0.55 m in front of the robot. Peg position is the
    initial tip offset above the pre-insertion point, added to a 10 mm
    clearance. The peg's perturbation is its observed pose in the hand: the
    robot knows its own pose, so an error in the peg's observed position is
    an in-hand error. Rotations are moment vectors; friction perturbations
    add, the multipliers of Table 7.4 scale IndustReal's 0.5 and 1.0.
    """

    socket_position: dict[str, Uniform]
    socket_rotation: dict[str, Normal]
    socket_friction: dict[str, Uniform]
    peg_position: dict[str, Uniform]
    peg_rotation: dict[str, Normal]
    peg_friction: dict[str, Uniform]
    psi_position: dict[str, Uniform]
    psi_rotation: dict[str, Normal]
    psi_friction: dict[str, Normal]




def _n(std, dim=3):
    return Normal((0.0,) * dim, (std,) * dim)


MM = 1e-3
DISTRIBUTIONS = InsertDistributions(
    socket_position={"train": uniform((-0.10, 0.10), (0.00, 0.05), (0.0, 0.0)),
                     "test": uniform((-0.10, 0.20), (-0.20, 0.20), (0.00, 0.10))},
    socket_rotation={"train": _n(0.05), "test": _n(0.10)},
    socket_friction={"train": uniform((0.8, 1.2)), "test": uniform((0.6, 1.4))},
    peg_position={"train": uniform((-0.01, 0.01), (-0.01, 0.01), (0.00, 0.01)),
                  "test": uniform((-0.05, 0.05), (-0.05, 0.05), (0.00, 0.05))},
    peg_rotation={"train": _n(0.05), "test": _n(0.10)},
    peg_friction={"train": uniform((0.9, 1.1)), "test": uniform((0.8, 1.2))},
    psi_position={"narrow": uniform((-0.5 * MM, 0.5 * MM), (-0.5 * MM, 0.5 * MM), (0.0, 0.5 * MM)),
                  "wide": uniform((-1.0 * MM, 1.0 * MM), (-1.0 * MM, 1.0 * MM), (0.0, 1.0 * MM))},
    psi_rotation={"narrow": _n(0.001), "wide": _n(0.01)},
    psi_friction={"narrow": _n(0.03, 1), "wide": _n(0.08, 1)},
)
WORKSPACE_CENTRE = np.array([0.0, 0.0, 0.0])










def socket_shapes(d: PegHoleDims, wall: float = SOCKET_WALL) -> list[Shape]:
    """Primitives of a socket: a floor slab and walls (4 boxes, or a ring of 32)."""
    side = d.hole_size_m + 2 * wall
    floor = d.hole_bottom_z_m
    shapes = [Shape("box", (side, side, floor), (0.0, 0.0, floor / 2))]
    zc = floor + d.hole_depth_m / 2
    r = d.hole_size_m / 2
    if d.kind == "rect":
        for s in (1, -1):
            shapes.append(Shape("box", (wall, side, d.hole_depth_m), (s * (r + wall / 2), 0, zc)))
            shapes.append(Shape("box", (2 * r, wall, d.hole_depth_m), (0, s * (r + wall / 2), zc)))
        return shapes
    # The ring's inner faces are tangent to the hole circle: the peg meets flat
    # faces exactly at the hole radius, as the clearance table says.
    n = ROUND_SEGMENTS
    width = 2 * (r + wall) * math.tan(math.pi / n) + 1e-4
    for i in range(n):
        a = 2 * math.pi * i / n
        c = r + wall / 2
        q = Rotation.from_euler("z", a).as_quat()
        shapes.append(Shape("box", (wall, width, d.hole_depth_m),
                            (c * math.cos(a), c * math.sin(a), zc), tuple(q)))
    return shapes


def peg_shape(d: PegHoleDims) -> Shape:
    if d.kind == "rect":
        return Shape("box", (d.peg_size_m, d.peg_size_m, d.peg_length_m),
                     (0.0, 0.0, d.peg_length_m / 2))
    return Shape("cylinder", (d.peg_size_m / 2, d.peg_length_m), (0.0, 0.0, d.peg_length_m / 2))


def peg_volume(d: PegHoleDims) -> float:
    area = d.peg_size_m**2 if d.kind == "rect" else math.pi * (d.peg_size_m / 2) ** 2
    return area * d.peg_length_m


@cache
def peg_samples(geometry: str, n: int) -> np.ndarray:
    """(n, 3) evenly spread surface points of a peg (peg frame), deterministic."""
    mesh = make_peg(*_split_key(geometry))
    cloud = surface_points(mesh, 0.0015, seed=0)
    idx = farthest_point_sampling(cloud.points, min(n, len(cloud)))
    return cloud.points[idx]


def _split_key(geometry: str) -> tuple[str, int]:
    kind, size = geometry.split("_")
    return kind, int(size)


def peg_sdf(d: PegHoleDims, points: np.ndarray) -> np.ndarray:
    """Exact SDF of the peg (peg frame: tip at the origin, +z along the peg)."""
    p = points - np.array([0.0, 0.0, d.peg_length_m / 2])
    if d.kind == "rect":
        return box_sdf(p, (d.peg_size_m, d.peg_size_m, d.peg_length_m))
    return cylinder_sdf(p, d.peg_size_m / 2, d.peg_length_m)


def peg_inertia(d: PegHoleDims, mass: float) -> tuple[float, float, float]:
    """Principal inertia (3,) about the peg's centre of mass, kg m^2."""
    length = d.peg_length_m
    if d.kind == "rect":
        w = d.peg_size_m
        side = mass * (w * w + length * length) / 12
        return (side, side, mass * 2 * w * w / 12)
    r = d.peg_size_m / 2
    side = mass * (3 * r * r + length * length) / 12
    return (side, side, mass * r * r / 2)


class InsertScene:
    """Table, robot, and every selected peg/socket pair in a :class:`World`.

    All pairs are built once, in a fixed order, and the inactive ones are
    parked far away with zero mass (static). Every episode starts from the
    snapshot taken after construction, so a rollout depends on its seed
    only, not on the episodes before it (bodies and contact caches are the
    same each time).
    """

    def __init__(self, world: World, robot: Panda, geometries: Sequence[str]) -> None:
        self.world, self.robot = world, robot
        self.table = world.add_compound([Shape("box", (1.4, 1.2, 0.05), (0.2, 0.0, -0.025))],
                                        rgba=(0.8, 0.75, 0.65, 1))
        world.set_collision(robot.body, 0, self.table, -1, False)
        self.pairs: dict[str, tuple[int, int]] = {}
        for i, g in enumerate(geometries):
            d = INDUSTREAL[g]
            socket = world.add_compound(socket_shapes(d), rgba=(0.3, 0.5, 0.8, 1),
                                        position=self._park(i, 0.0))
            peg = world.add_compound([peg_shape(d)], mass=DENSITY * peg_volume(d),
                                     rgba=(0.9, 0.4, 0.2, 1), position=self._park(i, 0.5),
                                     inertia_shift=(0.0, 0.0, d.peg_length_m / 2))
            world.set_collision(socket, -1, self.table, -1, False)
            world.set_dynamics(peg, -1, mass=0.0)
            self.pairs[g] = (peg, socket)
        self.order = tuple(geometries)
        self.clean = world.save()
        self.geometry: str | None = None
        self.peg = self.socket = -1

    @staticmethod
    def _park(i: int, z: float) -> tuple[float, float, float]:
        return (20.0 + 2.0 * i, 20.0, z)

    def place(self, ctx: InsertContext, ee_start: np.ndarray) -> None:
        """Reset to the clean snapshot, then set up ``ctx`` and close the grip."""
        w = self.world
        w.restore(self.clean)
        for g in self.order:  # dynamics are not part of a snapshot: set them every time
            w.set_dynamics(self.pairs[g][0], -1, mass=0.0)
        self.geometry = ctx.geometry
        self.peg, self.socket = self.pairs[ctx.geometry]
        d = self.dims = INDUSTREAL[ctx.geometry]
        w.set_pose(self.socket, ctx.socket_pose[:3], ctx.socket_pose[3:])
        w.set_dynamics(self.socket, -1, lateralFriction=ctx.socket_friction)
        w.set_dynamics(self.peg, -1, lateralFriction=ctx.peg_friction, mass=ctx.peg_mass,
                       localInertiaDiagonal=peg_inertia(d, ctx.peg_mass))
        q = self.robot.ik(ee_start)
        # Fingers start touching the peg so the grip holds from the first step.
        self.robot.reset(q, d.peg_size_m + FINGER_INSET)
        peg = F.compose(ee_start, ctx.peg_in_hand)
        w.set_pose(self.peg, peg[:3], peg[3:])
        self.robot.set_target(ee_start)
        # Squeeze 2 mm past the peg so the position motors hold GRIP_FORCE.
        self.robot.command_gripper(d.peg_size_m + FINGER_INSET - 0.002, GRIP_FORCE)
        self.robot.hold(3)

    def contact_cloud(self) -> np.ndarray:
        """(M, 3) world points on the peg and what touches it within 1 mm."""
        pts = []
        for other, link in ((self.socket, None), (self.table, None),
                            (self.robot.body, LEFT_FINGER), (self.robot.body, RIGHT_FINGER)):
            c = self.world.closest(self.peg, other, CONTACT_DISTANCE_M, link_b=link)
            pts.extend((c.points_a, c.points_b))
        return np.concatenate(pts, axis=0) if pts else np.zeros((0, 3))

    def wrenches(self, ee: np.ndarray) -> np.ndarray:
        """(3, 6): right finger, left finger, wrist, in the grasp frame ``ee``.

        The wrist row is the load the peg puts on the hand (the fingers' sum),
        i.e. a wrist sensor's reading less the hand's own weight.
        """
        out = np.zeros((3, 6))
        for i, link in enumerate((RIGHT_FINGER, LEFT_FINGER)):
            out[i] = self.robot.finger_wrench(link, self.peg, ee)
        out[2] = out[0] + out[1]
        return out


class InsertEnv(NominalTaskEnv):
    """Insert a grasped IndustReal peg into its socket.

    **Description.** Thesis chapter 7's Insert task type: the Panda starts
    holding one of the six IndustReal pegs (round or square, 8, 12 or 16 mm,
    clearances 0.11-0.52 mm) above its socket and must insert it fully. The
    nominal trajectory is the thesis' scripted controller (section 7.4.1)
    run in a separate nominal simulation of the observed context c^: move
    to a pre-insertion pose above the socket, wait for the arm to stop,
    insert straight down.

    **Randomizations.** Per episode: the geometry (uniform over
    ``geometries``), the socket pose and friction, the peg's initial offset
    and rotation, and the peg friction, from Table 7.4 (``split``); the
    observed context's socket pose, peg-in-hand pose and frictions are
    perturbed by Table 7.5 (``perturbation``). See
    :class:`InsertDistributions` for how the tables are read.

    **Observations.** A Dict with the keys of the chosen ``obs_features``
    (Table 7.1): ``robot_config`` (9,), ``manipuland_pose`` (6,),
    ``manipuland_goal`` (6,), ``planned_command`` (6,), ``nominal_command``
    (2, 6), ``nominal_pose_difference`` (2, 6), ``pc_difference`` (2, 64, 3),
    ``contact_pc`` (2, 64, 3) with ``contact_mask`` (2, 64),
    ``nominal_wrench`` (2, 18), ``command_residual`` (6,) and ``critic``
    (36,) (Table 7.7). Transforms are [rotation vector, translation] in the
    current end-effector frame.

    **Actions.** Box(-1, 1, (6,)): a twist in the end-effector frame, scaled
    to 0.05 m/s and 0.5 rad/s, clipped to [-1, 1]; NaN or inf raise
    ValueError. ``action_mode="residual"`` adds it to the nominal twist;
    ``"absolute"`` uses it alone. The twist is Euler-integrated into the
    impedance set-point.

    **Rewards.** Section 7.4.3 with Table 7.2: -1 * u^T u (u the torque
    above gravity compensation) plus the SDF reward of eq. 7.5 (1000 peg
    surface points against the exact SDF of the peg at its goal,
    -log(mean(max(sdf, 0)) + 1e-4)). The interpenetration guard: with a
    peg-socket penetration d <= 1 mm the reward is scaled by
    1 - tanh(d / 1 mm); deeper, ``info["drop_step"]`` is set and the episode
    is marked ``info["invalid_episode"]`` (excluded from success rates).

    **Success.** The peg tip is within 1 mm of the hole floor and inside
    the hole (``info["success"]``), judged at the end of the episode.

    **Version History.** v0: first release (pybullet, 250 Hz physics, 50 Hz
    control). Revised before any release on 2026-12-15: two-direction
    friction (was Bullet's cone).
    """

    reward_weights: ClassVar[RewardWeights] = RewardWeights(control=1.0, track=0.0,
                                                            d_track=0.0)
    # Two-direction friction: a third off a physics step with a grasped peg
    # under random actions (152 -> 104 us, median of 6 episodes, same
    # process; benchmarks/insert_friction.py), and the open loop unchanged
    # (40/40 unperturbed, 19/40 narrow either way, seeds 0-39). Pivot keeps
    # the cone: without it the sticking pusher left the object lying in 2 of
    # 3 episodes (measured).
    default_physics: ClassVar[PhysicsConfig] = PhysicsConfig(cone_friction=False)

    def __init__(self, *, geometries: Sequence[str] | str = GEOMETRIES,
                 script: InsertionScript | None = None, **kwargs: Any) -> None:
        geoms = (geometries,) if isinstance(geometries, str) else tuple(geometries)
        bad = [g for g in geoms if g not in INDUSTREAL]
        if bad or not geoms:
            raise ValueError(f"geometries must be a non-empty subset of {GEOMETRIES}; got "
                             f"{geometries!r}")
        self.geometries = geoms
        self.script = script or InsertionScript()
        self.curriculum_depth: float | None = None
        super().__init__(**kwargs)

    def set_curriculum_depth(self, depth_max: float | None) -> None:
        """Training only: start later episodes up to ``depth_max`` m inside the hole.

        ``None`` (the default, and what evaluation uses) turns the curriculum
        off. See :class:`contactbench.policies.ppo.InsertCurriculum`.
        """
        if depth_max is not None and not np.isfinite(depth_max):
            raise ValueError(f"depth_max must be a finite number of metres or None; got "
                             f"{depth_max!r}")
        self.curriculum_depth = None if depth_max is None else float(depth_max)

    # -- hooks ----------------------------------------------------------------------------
    def _load_scene(self) -> None:
        self.scene = InsertScene(self.world, self.robot, self.geometries)
        self._nominal_world: World | None = None

    def _nominal_scene(self) -> InsertScene:
        if self._nominal_world is None:
            self._nominal_world = World(self.physics)
            self._nominal_robot = Panda(self._nominal_world, self.robot_base)
            self._nominal = InsertScene(self._nominal_world, self._nominal_robot,
                                        self.geometries)
        return self._nominal

    def _sample_context(self, rng: np.random.Generator) -> InsertContext:
        dist, split = DISTRIBUTIONS, self.split
        geometry = self.geometries[int(rng.integers(len(self.geometries)))]
        d = INDUSTREAL[geometry]
        socket = F.pose(WORKSPACE_CENTRE + draw(dist.socket_position, split, rng),
                       draw(dist.socket_rotation, split, rng))
        offset = draw(dist.peg_position, split, rng) + np.array(
            [0.0, 0.0, d.hole_height_m + START_HEIGHT])
        peg_start = F.pose(offset, draw(dist.peg_rotation, split, rng))
        if self.curriculum_depth is not None:
            # Section 7.4.2's curriculum: a downward offset drawn from
            # U[-0.01, depth_max]; a positive one starts the peg that deep in
            # the hole, on its axis (a lateral offset would start it in the wall).
            depth = float(rng.uniform(CURRICULUM_LOW, max(self.curriculum_depth,
                                                          CURRICULUM_LOW)))
            if depth > 0:
                peg_start = F.pose((0.0, 0.0, d.hole_height_m - depth), (0.0, 0.0, 0.0))
        return InsertContext(
            geometry=geometry, socket_pose=socket,
            socket_friction=SOCKET_FRICTION * float(draw(dist.socket_friction, split, rng)[0]),
            peg_friction=PEG_FRICTION * float(draw(dist.peg_friction, split, rng)[0]),
            peg_start=peg_start, peg_in_hand=F.pose((0.0, 0.0, GRASP_DEPTH), (math.pi, 0, 0)),
            peg_mass=DENSITY * peg_volume(d))

    def _perturb(self, ctx: InsertContext, rng: np.random.Generator) -> InsertContext:
        dist, level = DISTRIBUTIONS, self.perturbation
        ds = F.pose(dist.psi_position[level].sample(rng), dist.psi_rotation[level].sample(rng))
        dp = F.pose(dist.psi_position[level].sample(rng), dist.psi_rotation[level].sample(rng))
        return replace(
            ctx, socket_pose=F.compose(ctx.socket_pose, ds),
            socket_friction=max(0.0, ctx.socket_friction
                                + float(dist.psi_friction[level].sample(rng)[0])),
            peg_friction=max(0.0, ctx.peg_friction
                             + float(dist.psi_friction[level].sample(rng)[0])),
            peg_in_hand=F.compose(ctx.peg_in_hand, dp))

    def _ee_start(self, ctx: InsertContext) -> np.ndarray:
        peg_world = F.compose(ctx.socket_pose, ctx.peg_start)
        return F.compose(peg_world, F.invert(ctx.peg_in_hand))

    def _initialize_episode(self, ctx: InsertContext) -> None:
        self._ee0 = self._ee_start(ctx)
        self.initial_command = self._ee0
        self.scene.place(ctx, self._ee0)
        d = self.scene.dims
        self.dims = d
        self.keypoints = peg_samples(ctx.geometry, self.fcfg.keypoints)
        self._sdf_points = peg_samples(ctx.geometry, SDF_POINTS)
        self.goal_pose = F.compose(ctx.socket_pose, F.pose((0, 0, d.hole_bottom_z_m), (0, 0, 0)))
        self._socket_inv = F.inverse(F.pose_matrix(ctx.socket_pose))
        self.camera_target = tuple(ctx.socket_pose[:3] + np.array([0, 0, 0.03]))

    def _manipuland_pose(self) -> np.ndarray:
        return self.world.pose(self.scene.peg)

    def plan_nominal(self, ctx_hat: InsertContext, rng: np.random.Generator
                      ) -> NominalTrajectory:
        scene = self._nominal_scene()
        w, robot = scene.world, scene.robot
        scene.place(ctx_hat, self._ee0)
        d = scene.dims
        pre, peg_target = pre_insertion_pose(
            ctx_hat.socket_pose, ctx_hat.peg_in_hand, d.hole_height_m,
            self.script.pre_insert_height, w.pose(scene.peg), 0 if d.kind == "round" else 4)
        axis = F.pose_matrix(ctx_hat.socket_pose)[:3, 2]
        ctrl = ScriptedInsertion(self.script, self._ee0, pre, peg_target, axis,
                                 self.script.pre_insert_height + d.hole_depth_m, self.dt)
        cmd = self._ee0.copy()
        rec: dict[str, list] = {k: [] for k in ("ee", "cmd", "tw", "obj", "cp", "wr")}
        while True:
            ee = robot.ee_pose()
            nxt = ctrl.target(float(np.linalg.norm(robot.ee_twist()[:3])), w.pose(scene.peg))
            if nxt is None:
                break
            twist = twist_between(cmd, nxt, self.dt)
            cmd = integrate(cmd, twist, self.dt)
            rec["ee"].append(ee)
            rec["obj"].append(w.pose(scene.peg))
            rec["cp"].append(scene.contact_cloud())
            rec["wr"].append(scene.wrenches(ee))
            rec["cmd"].append(cmd)
            rec["tw"].append(twist)
            robot.set_target(cmd, twist)
            robot.update_model()
            for _ in range(self.physics.substeps):
                robot.apply_torques()
                w.step()
        ee_poses = np.asarray(rec["ee"])
        te_inv = F.inverse(F.pose_matrix(ee_poses))
        n = self.fcfg.contact_points
        cps, masks = zip(*(F.pad_points(F.transform_points(ti, p) if len(p) else p, n)
                           for ti, p in zip(te_inv, rec["cp"], strict=True)), strict=True)
        goal = F.compose(ctx_hat.socket_pose, F.pose((0, 0, d.hole_bottom_z_m), (0, 0, 0)))
        return NominalTrajectory(
            dt=self.dt, ee_poses=ee_poses, command_poses=np.asarray(rec["cmd"]),
            command_twists=np.asarray(rec["tw"]), object_poses=np.asarray(rec["obj"]),
            contact_points=np.stack(cps), contact_mask=np.stack(masks),
            wrenches=np.asarray(rec["wr"]), goal=goal)

    def _evaluate(self) -> dict[str, Any]:
        d = self.dims
        peg = F.pose_matrix(self.world.pose(self.scene.peg))
        in_socket = self._socket_inv @ peg
        tip = in_socket[:3, 3]
        lateral = float(np.hypot(tip[0], tip[1]))
        height = float(tip[2] - d.hole_bottom_z_m)
        success = bool(height <= SUCCESS_TOLERANCE and lateral <= d.hole_size_m / 2)
        pen = self.world.contacts(self.scene.peg, self.scene.socket).penetration
        return {"success": success, "tip_height_m": height, "tip_lateral_m": lateral,
                "penetration_m": pen, "_peg": peg}

    def _prepare_nominal(self, nom: NominalTrajectory) -> None:
        super()._prepare_nominal(nom)
        # Peg samples -> the goal peg's primitive frame (centred: see peg_sdf).
        centre = np.eye(4)
        centre[2, 3] = -self.dims.peg_length_m / 2
        self._sdf_frame = centre @ F.inverse(self._goal_t)
        shape = peg_shape(self.dims)
        self._sdf_shape = (shape.kind, shape.size)

    def _task_reward(self, ev: dict[str, Any]) -> float:
        """Eq. 7.5: -log of the mean positive SDF of the goal peg at the peg's samples."""
        mean = mean_outside_distance(self._sdf_points, self._sdf_frame @ ev["_peg"],
                                     *self._sdf_shape)
        return float(-np.log(mean + SDF_EPS))

    def _reward(self, ev: dict[str, Any]) -> tuple[float, dict[str, float]]:
        reward, terms = super()._reward(ev)
        pen = ev["penetration_m"]
        drop = pen > PENETRATION_GUARD
        self._invalid = self._invalid or drop
        scale = 0.0 if drop else 1.0 - math.tanh(pen / PENETRATION_GUARD)
        terms["reward_scale"] = scale
        terms["drop_step"] = drop
        return reward * scale, terms

    def _info(self, ev: dict[str, Any], terms: dict[str, Any]) -> dict[str, Any]:
        info = super()._info(ev, terms)
        info.pop("_peg", None)
        info["invalid_episode"] = self._invalid
        info["geometry"] = info["variant"] = self.context.geometry
        return info


__all__ = ["DISTRIBUTIONS", "GEOMETRIES", "InsertContext", "InsertDistributions", "InsertEnv"]
