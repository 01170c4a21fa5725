"""Independent check of a STOCS trajectory on the full geometry.

Nothing here reuses the NLP (this module imports only the problem types and
the geometry): contact normals, distances and penetrations come
from the SDF grid and the *whole* point cloud (not only the index points),
and the wrenches are summed again in numpy. A planner result is a SUCCESS
only if this check passes; the figures reported for a run come from here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from contactbench.geometry.queries import closest_points
from contactbench.geometry.transforms import (
    pose_distance,
    quat_multiply,
    quat_to_matrix,
    rotvec_to_quat,
)
from contactbench.planners.stocs.problem import (
    GRAVITY,
    CheckTolerances,
    StocsProblem,
    StocsTrajectory,
)


@dataclass
class CheckReport:
    """Per-run figures of the checker and the list of failed checks (empty if passed)."""

    max_penetration_m: float
    balance_residual: float
    cone_violation: float
    complementarity_gap: float  # largest f_n * max(phi, 0) of any point carrying force
    far_force: float  # largest normal force on a point beyond the activity threshold
    start_error: float  # beyond the problem's start tolerance
    goal_error: float
    kinematic_residual: float
    friction_power: float
    failures: list[str] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return not self.failures

    def figures(self) -> dict[str, float]:
        return {"penetration_m": self.max_penetration_m,
                "balance_residual": self.balance_residual,
                "cone_violation": self.cone_violation,
                "complementarity_gap": self.complementarity_gap,
                "far_force": self.far_force,
                "start_error": self.start_error, "goal_error": self.goal_error,
                "kinematic_residual": self.kinematic_residual,
                "friction_power": self.friction_power, "check_passed": self.passed}


def _cone_excess(force: np.ndarray, normal: np.ndarray, mu: float) -> np.ndarray:
    """max(|f_t| - mu f_n, -f_n, 0) per row; force, normal (M, 3)."""
    fn = np.einsum("ij,ij->i", force, normal)
    ft = np.linalg.norm(force - fn[:, None] * normal, axis=1)
    return np.maximum.reduce([ft - mu * fn, -fn, np.zeros_like(fn)])


def _pose_excess(target: np.ndarray, pose: np.ndarray, box: float) -> float:
    """How far a pose lies outside the region a +/-box bound per coordinate allows.

    A box of half-width b on the 3 position and 4 quaternion coordinates
    admits sqrt(3) b of translation and about 4 b of rotation.
    """
    trans, ang = pose_distance(target, pose)
    return float(max(trans - np.sqrt(3) * box, ang - 4.0 * box, 0.0))


def check_trajectory(problem: StocsProblem, traj: StocsTrajectory,
                     tol: CheckTolerances | None = None) -> CheckReport:
    """Re-evaluate penetration, balance, friction and complementarity at every knot.

    Parameters
    ----------
    problem
        The problem the trajectory claims to solve.
    traj
        Knot poses (N, 7), velocities, and the world forces at the index
        points and the manipulator contact.

    Returns
    -------
    CheckReport
        Worst values over knots; ``failures`` names each check that exceeds
        its tolerance in ``tol``.
    """
    tol = tol or CheckTolerances()
    p = problem
    n = len(traj.poses)
    poses = traj.poses
    rots = quat_to_matrix(poses[:, 3:])
    # Penetration of every cloud point, not only the index points.
    depth = -np.minimum(closest_points(p.cloud.points, p.env_sdf, poses).distance, 0.0)
    grav = np.array([0.0, 0.0, -GRAVITY * p.mass])
    bal, cone, comp, far, power = [], [], [], [], []
    for t in range(n):
        r, pos = rots[t], poses[t, :3]
        com_w = r @ p.com + pos
        force = grav + traj.manipulator_forces[t].sum(axis=0)
        torque = np.cross(traj.manipulator_points[t] - com_w, traj.manipulator_forces[t]).sum(0)
        mnp_normal = p.contact.normals @ r.T
        cone.append(_cone_excess(traj.manipulator_forces[t], mnp_normal, p.mu_mnp).max())
        y, f = traj.contact_points[t], traj.contact_forces[t]
        if len(y):
            pw = y @ r.T + pos
            phi, grad = p.env_sdf.query(pw)
            nrm = grad / np.maximum(np.linalg.norm(grad, axis=1, keepdims=True), 1e-12)
            force = force + f.sum(axis=0)
            torque = torque + np.cross(pw - com_w, f).sum(axis=0)
            cone.append(_cone_excess(f, nrm, p.mu_env).max())
            fn = np.maximum(np.einsum("ij,ij->i", f, nrm), 0.0)
            # Per point, as STOCS-3D bounds f_n * d: a per-knot mean lets a few
            # touching points hide force carried millimetres off the surface.
            comp.append(float(np.max(fn * np.maximum(phi, 0))))
            far.append(float(np.max(np.where(phi > tol.activity_m, fn, 0.0))))
            v_pt = traj.linear_velocity[t] + np.cross(traj.angular_velocity[t], pw - pos)
            v_tan = v_pt - np.einsum("ij,ij->i", v_pt, nrm)[:, None] * nrm
            f_tan = f - fn[:, None] * nrm
            # Friction may only resist slip: its power on the contact is <= 0.
            power.append(float(np.max(np.einsum("ij,ij->i", f_tan, v_tan))))
        if p.dynamics == "quasi_dynamic":
            force = force - p.mass * traj.linear_velocity[t] / p.dt
            torque = torque - r @ p.inertia @ r.T @ traj.angular_velocity[t] / p.dt
        bal.append(max(np.abs(force).max(), np.abs(torque).max()))
    # Backward Euler (eq. 4.7d) between consecutive knots.
    kin = [0.0]
    for t in range(1, n):
        dp = poses[t, :3] - poses[t - 1, :3] - traj.linear_velocity[t] * p.dt
        q_pred = quat_multiply(rotvec_to_quat(traj.angular_velocity[t] * p.dt),
                               poses[t - 1, 3:])
        _, ang = pose_distance(np.r_[0, 0, 0, q_pred], np.r_[0, 0, 0, poses[t, 3:]])
        kin.append(max(float(np.abs(dp).max()), float(ang)))
    s_err = _pose_excess(p.se3(p.start), poses[0], p.start_tol)
    g_err = _pose_excess(p.se3(p.goal), poses[-1], p.goal_tol)
    rep = CheckReport(
        max_penetration_m=float(depth.max()), balance_residual=float(max(bal)),
        cone_violation=float(max(cone)), complementarity_gap=float(max(comp, default=0.0)),
        far_force=float(max(far, default=0.0)),
        start_error=float(s_err), goal_error=float(g_err), kinematic_residual=float(max(kin)),
        friction_power=float(max(power, default=0.0)))
    checks = [
        ("penetration", rep.max_penetration_m, tol.penetration_m, "m"),
        ("balance", rep.balance_residual, tol.balance, "N or N m"),
        ("friction cone", rep.cone_violation, tol.cone, "N"),
        ("complementarity", rep.complementarity_gap, tol.complementarity, "N m"),
        (f"force beyond the activity threshold ({tol.activity_m:.3g} m)", rep.far_force,
         tol.balance, "N"),
        ("start pose (beyond its tolerance)", rep.start_error, 1e-6, "m or rad"),
        ("goal pose (beyond its tolerance)", rep.goal_error, 1e-6, "m or rad"),
        ("integration", rep.kinematic_residual, tol.integration, "m or rad"),
        ("friction power", rep.friction_power, tol.cone, "W"),
    ]
    rep.failures = [f"{name} {value:.3g} {unit} exceeds {limit:.3g}"
                    for name, value, limit, unit in checks if not value <= limit]
    return rep
