"""Pivot-v0 nominal: the 2-D STOCS plan mapped to the Panda fingertip (thesis section 7.4.1)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from contactbench.envs import features as F
from contactbench.envs.base import integrate, twist_between
from contactbench.envs.nominal import NominalTrajectory
from contactbench.envs.sim.panda import wrench_in_frame
from contactbench.envs.tasks.pivot.context import PivotContext
from contactbench.envs.tasks.pivot.scene import (
    APPROACH_S,
    HOLD_S,
    PUSH_TILT,
    RETREAT,
    RETREAT_S,
    SETTLE_S,
    TIME_SCALE,
    pusher_frame,
    start_geometry,
)
from contactbench.planners.pivot import (
    PivotPlan,
)
from contactbench.planners.scripted import min_jerk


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
