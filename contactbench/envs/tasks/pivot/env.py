"""contactbench/Pivot-v0: pivot a lying object upright against a block (thesis section 7.4.1)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import fields, replace
from typing import Any, ClassVar

import numpy as np
from scipy.spatial.transform import Rotation

from contactbench.envs import features as F
from contactbench.envs.base import EpisodeSetup, NominalTaskEnv, RewardWeights
from contactbench.envs.context import draw
from contactbench.envs.nominal import NominalTrajectory, Provenance
from contactbench.envs.sim.panda import ImpedanceGains
from contactbench.envs.spec import TaskSpec
from contactbench.envs.tasks.pivot.context import DISTRIBUTIONS, PivotContext
from contactbench.envs.tasks.pivot.nominal import hold_nominal, nominal_from_plan
from contactbench.envs.tasks.pivot.scene import (
    FAR_END_X,
    PRE_CONTACT,
    PUSH_TILT,
    SUCCESS_DEG,
    PivotScene,
    block_pose,
    cached_plan,
    object_model,
    object_samples,
    plan_problem,
    pusher_frame,
    start_geometry,
)
from contactbench.envs.tasks.pivot.spec import SPEC
from contactbench.planners.pivot import (
    OBJECTS,
    STANDARD_MASS,
    STANDARD_MU_ENV,
)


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
    control, STOCS planned online at reset).
    """

    task: ClassVar[TaskSpec] = SPEC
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

    @staticmethod
    def _contact_ee(block: np.ndarray, contact_b: np.ndarray, name: str) -> np.ndarray:
        """Grasp-frame pose (7,) whose fingertip sits at ``contact_b`` (3,, block frame)."""
        quat, edge = pusher_frame(block, PUSH_TILT[name])
        return F.compose(block, np.r_[contact_b - Rotation.from_quat(quat).apply(edge), quat])

    def _initialize_episode(self, ctx: PivotContext, hat: PivotContext) -> EpisodeSetup:
        # The robot starts behind the contact it believes in (the observed context).
        contact = start_geometry(hat.object)[2]
        pre = contact + np.array([PRE_CONTACT, hat.object_offset, 0.0])
        start = self._contact_ee(hat.block_pose, pre, hat.object)
        self.scene.place(ctx, start)
        self.block_axis = F.pose_matrix(ctx.block_pose)[:3, 2]
        return EpisodeSetup(start, object_samples(ctx.object, self.fcfg.keypoints),
                            tuple(ctx.block_pose[:3] + np.array([0.0, 0.0, 0.05])))

    def _manipuland_pose(self) -> np.ndarray:
        return self.world.pose(self.scene.body)

    def plan_nominal(self, ctx_hat: PivotContext, rng: np.random.Generator
                     ) -> NominalTrajectory:
        problem = plan_problem(ctx_hat)
        res = cached_plan(ctx_hat.object, float(ctx_hat.object_mass), float(ctx_hat.mu_env))
        iters = res.stats.get("outer_iters")
        prov = Provenance(
            self.task.planner, {f.name: getattr(problem, f.name) for f in fields(problem)
                                if f.init},
            res.status.value, None if iters is None else int(iters),
            {k: v for k, v in res.stats.items() if "time" not in k}, res.stats.get("time_s"))
        if res.trajectory is None:
            nom = hold_nominal(self.initial_command, ctx_hat, self.dt, self.fcfg.contact_points)
        else:
            nom = nominal_from_plan(res.trajectory, ctx_hat, self.initial_command, self.dt,
                                    self.robot.stiffness[:3], self.fcfg.contact_points)
        return replace(nom, provenance=prov)

    def _evaluate(self) -> dict[str, Any]:
        tm = F.pose_matrix(self._manipuland_pose())
        cos = float(np.clip(tm[:3, 2] @ self.block_axis, -1.0, 1.0))
        angle = math.degrees(math.acos(cos))
        sc = self.scene
        pen = max(self.world.contacts(sc.body, sc.table).penetration,
                  self.world.contacts(sc.body, sc.block).penetration)
        return {"success": angle <= SUCCESS_DEG, "tilt_deg": angle, "angle_reward": cos,
                "penetration_m": pen, "object": self.context.object}

    def _task_reward(self, ev: dict[str, Any]) -> float:
        return ev["angle_reward"]
