"""contactbench/Insert-v0: peg-in-hole insertion with IndustReal pegs (thesis section 7.4.1)."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any, ClassVar

import numpy as np

from contactbench.envs import features as F
from contactbench.envs.base import (
    EpisodeSetup,
    NominalTaskEnv,
    RewardWeights,
    integrate,
    twist_between,
)
from contactbench.envs.context import draw
from contactbench.envs.nominal import NominalTrajectory, Provenance, to_jsonable
from contactbench.envs.sim.backend import PhysicsConfig, SimBackend
from contactbench.envs.sim.panda import Panda
from contactbench.envs.spec import TaskSpec
from contactbench.envs.tasks.insert.context import DISTRIBUTIONS, WORKSPACE_CENTRE, InsertContext
from contactbench.envs.tasks.insert.scene import (
    DENSITY,
    GRASP_DEPTH,
    PEG_FRICTION,
    SOCKET_FRICTION,
    START_HEIGHT,
    InsertScene,
    peg_samples,
    peg_shape,
    peg_volume,
)
from contactbench.envs.tasks.insert.spec import GEOMETRIES, SPEC
from contactbench.geometry.assets import INDUSTREAL
from contactbench.geometry.primitives import mean_outside_distance
from contactbench.planners.scripted import InsertionScript, ScriptedInsertion, pre_insertion_pose

SUCCESS_TOLERANCE = 1e-3
SDF_POINTS = 1000
SDF_EPS = 1e-4  # m, keeps -log(mean sdf) finite once the peg is home (r <= 9.2)
PENETRATION_GUARD = 1e-3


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
    control).
    """

    task: ClassVar[TaskSpec] = SPEC
    penetration_guard: ClassVar[float | None] = PENETRATION_GUARD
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
        super().__init__(**kwargs)

    # -- hooks ----------------------------------------------------------------------------
    def _load_scene(self) -> None:
        self.scene = InsertScene(self.world, self.robot, self.geometries)
        self._nominal_world: SimBackend | None = None

    def _nominal_scene(self) -> InsertScene:
        if self._nominal_world is None:
            self._nominal_world = self.make_backend(self.physics)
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
        if self.curriculum_level is not None:
            # Section 7.4.2's curriculum: a downward offset drawn from
            # U[low, level]; a positive one starts the peg that deep in the
            # hole, on its axis (a lateral offset would start it in the wall).
            low = self.task.train.curriculum.low
            depth = float(rng.uniform(low, max(self.curriculum_level, low)))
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

    def _initialize_episode(self, ctx: InsertContext, ctx_hat: InsertContext) -> EpisodeSetup:
        # The grasp is where the true context puts it: the robot knows its own pose.
        self._ee0 = self._ee_start(ctx)
        self.scene.place(ctx, self._ee0)
        self.dims = self.scene.dims
        self._sdf_points = peg_samples(ctx.geometry, SDF_POINTS)
        self._socket_inv = F.inverse(F.pose_matrix(ctx.socket_pose))
        return EpisodeSetup(self._ee0, peg_samples(ctx.geometry, self.fcfg.keypoints),
                            tuple(ctx.socket_pose[:3] + np.array([0, 0, 0.03])))

    def _manipuland_pose(self) -> np.ndarray:
        return self.world.pose(self.scene.peg)

    def plan_nominal(self, ctx_hat: InsertContext, rng: np.random.Generator
                      ) -> NominalTrajectory:
        t0 = time.perf_counter()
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
            wrenches=np.asarray(rec["wr"]), goal=goal,
            # The scripted controller always returns its trajectory: nothing can fail.
            provenance=Provenance(self.task.planner, to_jsonable(self.script), "SUCCESS",
                                  time_s=time.perf_counter() - t0))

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
                "penetration_m": pen, "geometry": self.context.geometry, "_peg": peg}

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
