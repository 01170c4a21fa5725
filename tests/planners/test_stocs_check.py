"""The STOCS checker on trajectories built by hand: exact figures and exact reasons.

Each trajectory is a 5 cm cube on the floor z = 0 (``floor_sdf``) whose forces
are worked out below, so every figure the checker reports is known: a
balanced one passes with zero residuals, and each broken one fails with the
one reason (and the value) that names what was broken.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

from contactbench.geometry import SDFGrid, surface_points
from contactbench.planners.stocs import CheckTolerances, ManipulatorContact, StocsProblem
from contactbench.planners.stocs.check import _pose_excess, check_trajectory
from contactbench.planners.stocs.problem import GRAVITY, StocsTrajectory

A = 0.05  # cube edge, m
KNOTS, DT = 6, 0.1
# The bottom corners, object frame (the object frame sits at the bottom face's centre).
CORNERS = np.array([[sx * A / 2, sy * A / 2, 0.0] for sx in (1, -1) for sy in (1, -1)])


def _problem(floor_sdf, mass=0.1, contact=None, start=(0, 0, 0), goal=None, **kw):
    cube = trimesh.creation.box(extents=[A, A, A])
    cube.apply_translation([0, 0, A / 2])
    contact = contact or ManipulatorContact(points=[[0, -A / 2, 0.035]], normals=[[0, 1, 0]])
    pose = lambda p: [*p, 0, 0, 0, 1]  # noqa: E731
    return StocsProblem(cloud=surface_points(cube, 1e-2, seed=0), env_sdf=floor_sdf, mass=mass,
                        com=[0, 0, A / 2], inertia=np.eye(3) * mass * A * A / 6, mu_env=0.5,
                        mu_mnp=1.0, contact=contact, start=pose(start),
                        goal=pose(goal if goal is not None else start), knots=KNOTS, dt=DT,
                        **kw)


def _traj(prob, positions, corner_forces, mnp_forces=None, velocity=None) -> StocsTrajectory:
    """Identity orientation at ``positions`` (N, 3); the same forces at every knot."""
    positions = np.broadcast_to(np.asarray(positions, float), (KNOTS, 3))
    k = len(prob.contact.points)
    mnp = np.zeros((k, 3)) if mnp_forces is None else np.asarray(mnp_forces, float)
    forces = np.asarray(corner_forces, float).reshape(-1, 3)
    points = CORNERS if len(forces) else np.zeros((0, 3))
    v = np.zeros((KNOTS, 3)) if velocity is None else np.broadcast_to(velocity, (KNOTS, 3))
    return StocsTrajectory(
        times=np.arange(KNOTS) * DT,
        poses=np.c_[positions, np.tile([0, 0, 0, 1.0], (KNOTS, 1))],
        linear_velocity=np.array(v, float), angular_velocity=np.zeros((KNOTS, 3)),
        manipulator_points=np.stack([prob.contact.points + p for p in positions]),
        manipulator_forces=np.tile(mnp, (KNOTS, 1, 1)),
        contact_points=[points] * KNOTS, contact_forces=[forces] * KNOTS)


def _resting(floor_sdf, lift=0.0, scale=1.0, **kw):
    prob = _problem(floor_sdf, start=(0, 0, lift), **kw)
    w = prob.mass * GRAVITY / 4  # each corner carries a quarter of the weight
    return prob, _traj(prob, [0, 0, lift], [[0, 0, scale * w]] * 4)


def test_a_balanced_rest_passes_with_zero_figures(floor_sdf):
    prob, traj = _resting(floor_sdf)
    rep = check_trajectory(prob, traj)
    assert rep.failures == []
    assert rep.max_penetration_m == pytest.approx(0.0, abs=1e-12)
    assert rep.balance_residual == pytest.approx(0.0, abs=1e-12)
    assert rep.figures() == {
        "penetration_m": rep.max_penetration_m, "balance_residual": rep.balance_residual,
        "cone_violation": rep.cone_violation, "complementarity_gap": rep.complementarity_gap,
        "far_force": rep.far_force, "start_error": 0.0, "goal_error": 0.0,
        "kinematic_residual": rep.kinematic_residual, "friction_power": rep.friction_power,
        "check_passed": True}
    assert rep.cone_violation == 0.0 and rep.friction_power == 0.0


def test_a_cube_held_in_the_air_by_two_fingers(floor_sdf):
    # Fingers on the -y and +y faces at the COM's height, each lifting half the weight
    # (0.4905 N) and squeezing with 0.981 N (|f_t| / f_n = 0.5 < mu_mnp = 1). Their
    # torques about the COM, (-/+ A/2) e_y x (0, +/-0.981, 0.4905) = -/+ 0.0123 e_x, cancel.
    fingers = ManipulatorContact(points=[[0, -A / 2, A / 2], [0, A / 2, A / 2]],
                                 normals=[[0, 1, 0], [0, -1, 0]])
    prob = _problem(floor_sdf, contact=fingers, start=(0, 0, 0.01))
    mg = prob.mass * GRAVITY
    traj = _traj(prob, [0, 0, 0.01], [], mnp_forces=[[0, mg, mg / 2], [0, -mg, mg / 2]])
    rep = check_trajectory(prob, traj)
    assert rep.failures == []
    # 1 cm above the floor: nothing penetrates, and no point carries floor force.
    assert rep.max_penetration_m == 0.0
    assert (rep.complementarity_gap, rep.far_force, rep.friction_power) == (0.0, 0.0, 0.0)
    assert rep.balance_residual == pytest.approx(0.0, abs=1e-12)


def test_a_static_push_balanced_by_friction_and_tilted_normal_forces(floor_sdf):
    # 1 kg cube pushed +y with 2 N at (0, -A/2, 0.035), 1 cm above the COM; friction
    # -0.5 N at each corner. Torque about the COM, x components: finger -0.01 * 2 = -0.02,
    # friction 4 * -(-A/2)(-0.5) = -0.05; the normal forces +/- d on the y = +/-A/2
    # corners add 2 A d, so d = 0.07 / 0.1 = 0.7 N on 9.81 / 4 = 2.4525 N.
    prob = _problem(floor_sdf, mass=1.0)
    d, w = 0.7, 1.0 * GRAVITY / 4
    fz = [w + d * np.sign(c[1]) for c in CORNERS]
    traj = _traj(prob, [0, 0, 0], [[0, -0.5, z] for z in fz], mnp_forces=[[0, 2.0, 0]])
    rep = check_trajectory(prob, traj)
    assert rep.failures == []
    assert rep.balance_residual == pytest.approx(0.0, abs=1e-12)
    # Friction 0.5 N against the cone mu f_n >= 0.5 * 1.7525: inside.
    assert rep.cone_violation == 0.0


@pytest.mark.parametrize(("depth", "fails"), [(1.5e-3, True), (0.5e-3, False)])
def test_penetration_is_named_above_its_limit_only(floor_sdf, depth, fails):
    prob, traj = _resting(floor_sdf, lift=-depth)
    rep = check_trajectory(prob, traj)
    assert rep.max_penetration_m == pytest.approx(depth, abs=1e-9)
    want = [f"penetration {depth:.3g} m exceeds 0.001"] if fails else []
    assert rep.failures == want


def test_a_value_exactly_at_its_limit_passes(floor_sdf):
    prob, traj = _resting(floor_sdf, lift=-1.5e-3)
    depth = check_trajectory(prob, traj).max_penetration_m
    assert check_trajectory(prob, traj, CheckTolerances(penetration_m=depth)).failures == []
    below = CheckTolerances(penetration_m=np.nextafter(depth, 0))
    assert check_trajectory(prob, traj, below).failures[0].startswith("penetration")


@pytest.mark.parametrize(("scale", "fails"), [(1.1, True), (1.03, False)])
def test_balance_is_named_above_its_limit_only(floor_sdf, scale, fails):
    # Floor forces 10% over the weight: 0.1 * 0.981 = 0.0981 N unbalanced (3%: 0.0294,
    # over 0.01 too, so 1.03 uses a 0.05 limit).
    prob, traj = _resting(floor_sdf, scale=scale)
    tol = CheckTolerances() if fails else CheckTolerances(balance=0.05)
    rep = check_trajectory(prob, traj, tol)
    assert rep.balance_residual == pytest.approx((scale - 1) * 0.1 * GRAVITY, rel=1e-9)
    assert rep.failures == (["balance 0.0981 N or N m exceeds 0.01"] if fails else [])


@pytest.mark.parametrize(("ratio", "fails"), [(0.6, True), (0.45, False)])
def test_friction_cone_is_named_above_mu_only(floor_sdf, ratio, fails):
    # Tangential floor forces ratio * f_n, +x on the x = +A/2 corners and -x on the
    # others: they cancel, and so do their torques. Excess (0.6 - 0.5) * 0.24525.
    prob = _problem(floor_sdf)
    w = prob.mass * GRAVITY / 4
    traj = _traj(prob, [0, 0, 0], [[np.sign(c[0]) * ratio * w, 0, w] for c in CORNERS])
    rep = check_trajectory(prob, traj)
    assert rep.balance_residual == pytest.approx(0.0, abs=1e-12)
    assert rep.cone_violation == pytest.approx(max(ratio - 0.5, 0) * w, abs=1e-12)
    assert rep.failures == (["friction cone 0.0245 N exceeds 0.001"] if fails else [])


@pytest.mark.parametrize(("lift", "fails"), [(0.5e-3, True), (0.35e-3, False)])
def test_complementarity_is_named_above_its_limit_only(floor_sdf, lift, fails):
    # The weight carried 0.5 mm above the floor: 0.24525 N * 0.5 mm = 1.23e-4 N m per point.
    prob, traj = _resting(floor_sdf, lift=lift)
    rep = check_trajectory(prob, traj)
    assert rep.complementarity_gap == pytest.approx(prob.mass * GRAVITY / 4 * lift, rel=1e-6)
    assert rep.failures == (["complementarity 0.000123 N m exceeds 0.0001"] if fails else [])


def test_force_beyond_the_activity_threshold_is_named(floor_sdf):
    prob, traj = _resting(floor_sdf, lift=0.5e-3)
    loose = dict(complementarity=1.0)
    rep = check_trajectory(prob, traj, CheckTolerances(activity_m=4e-4, **loose))
    assert rep.far_force == pytest.approx(prob.mass * GRAVITY / 4, rel=1e-12)
    assert rep.failures == ["force beyond the activity threshold (0.0004 m) 0.245 N exceeds 0.01"]
    # A point exactly at the threshold may still carry force.
    phi = floor_sdf.query(CORNERS + np.array([0, 0, 0.5e-3]))[0].max()
    assert check_trajectory(prob, traj, CheckTolerances(activity_m=phi, **loose)).failures == []


@pytest.mark.parametrize(("excess", "fails"), [(2e-6, True), (0.5e-6, False)])
def test_start_pose_is_named_just_beyond_its_tolerance(floor_sdf, excess, fails):
    # A +/-1 mm box admits sqrt(3) mm of translation.
    x = np.sqrt(3) * 1e-3 + excess
    prob, traj = _resting(floor_sdf)
    prob = dataclasses.replace(prob, start=np.array([x, 0, 0, 0, 0, 0, 1.0]))
    rep = check_trajectory(prob, traj)
    assert rep.start_error == pytest.approx(excess, abs=1e-12)
    assert rep.failures == ([f"start pose (beyond its tolerance) {excess:.3g} m or rad exceeds "
                             "1e-06"] if fails else [])


def test_goal_pose_is_named_beyond_its_tolerance(floor_sdf):
    prob, traj = _resting(floor_sdf)
    prob = dataclasses.replace(prob, goal=np.array([0.003, 0, 0, 0, 0, 0, 1.0]))
    rep = check_trajectory(prob, traj)
    assert rep.failures == ["goal pose (beyond its tolerance) 0.00127 m or rad exceeds 1e-06"]


def test_velocity_without_motion_is_an_integration_failure(floor_sdf):
    # v = 1 mm/s at every knot, poses still: |dp - v dt| = 1e-4 m; the quasi-dynamic
    # term m v / dt = 1e-3 N stays within the balance limit.
    prob, traj = _resting(floor_sdf)
    traj = dataclasses.replace(traj, linear_velocity=np.tile([1e-3, 0, 0], (KNOTS, 1)))
    rep = check_trajectory(prob, traj)
    assert rep.kinematic_residual == pytest.approx(1e-4, rel=1e-9)
    assert rep.balance_residual == pytest.approx(1e-3, rel=1e-9)
    assert rep.failures == ["integration 0.0001 m or rad exceeds 1e-06"]


@pytest.mark.parametrize(("v", "fails"), [(0.1, True), (0.05, False)])
def test_friction_that_drives_the_slide_is_named(floor_sdf, v, fails):
    # Sliding +x at v with floor friction +x (with the motion) of m v / dt / 4 per corner,
    # which is what the quasi-dynamic balance asks: power (0.1 v / 0.1 / 4) * v per point
    # = 0.0025 W at 0.1 m/s, 6.25e-4 W at 0.05 m/s (limit 1e-3). Its torque about the COM
    # (A/2 * m v / dt = 0.0025 N m at most) stays within the balance limit.
    prob = _problem(floor_sdf, start=(0, 0, 0), goal=((KNOTS - 1) * v * DT, 0, 0))
    w, fx = prob.mass * GRAVITY / 4, prob.mass * v / DT / 4
    positions = np.c_[np.arange(KNOTS) * v * DT, np.zeros((KNOTS, 2))]
    traj = _traj(prob, positions, [[fx, 0, w]] * 4, velocity=[v, 0, 0])
    rep = check_trajectory(prob, traj)
    assert rep.friction_power == pytest.approx(fx * v, rel=1e-9)
    assert rep.kinematic_residual == pytest.approx(0.0, abs=1e-12)
    assert rep.failures == ([f"friction power {fx * v:.3g} W exceeds 0.001"] if fails else [])


@pytest.mark.parametrize(("trans", "ang", "want"), [
    (2e-3, 0.0, 2e-3 - np.sqrt(3) * 1e-3),   # translation past sqrt(3) b
    (1e-3, 0.0, 0.0),                        # inside: no excess, never negative
    (0.0, 5e-3, 5e-3 - 4e-3),                # rotation past 4 b
])
def test_pose_excess_by_hand(trans, ang, want):
    half = np.sin(ang / 2)
    pose = np.array([trans, 0, 0, 0, 0, half, np.cos(ang / 2)])
    got = _pose_excess(np.array([0, 0, 0, 0, 0, 0, 1.0]), pose, 1e-3)
    assert got == pytest.approx(want, abs=1e-12)


def test_a_spin_up_by_floor_friction_balances_the_quasi_dynamic_torque(floor_sdf):
    # Spinning up about z at w = 1 rad/s in one step asks for I w / dt =
    # (0.1 * 0.05^2 / 6) * 1 / 0.1 = 4.17e-4 N m. Floor friction at each corner r, along
    # (-r_y, r_x) with magnitude tau / (4 |r|), gives tau / 4 each about z, and cancels in
    # force and in x / y torque. The corners move at w x r, along their friction: power
    # (tau / (4 |r|)) * w |r| = tau w / 4 per corner. The cube sits 5 cm off the origin so
    # that velocities taken about the world origin would differ.
    prob = _problem(floor_sdf, start=(0.05, 0, 0))
    w_z, mg4 = 1.0, prob.mass * GRAVITY / 4
    tau = prob.inertia[2, 2] * w_z / DT
    forces = [[-c[1] * tau / (4 * (c[:2] @ c[:2])), c[0] * tau / (4 * (c[:2] @ c[:2])), mg4]
              for c in CORNERS]
    traj = _traj(prob, [0.05, 0, 0], forces)
    traj = dataclasses.replace(traj, angular_velocity=np.tile([0, 0, w_z], (KNOTS, 1)))
    rep = check_trajectory(prob, traj)
    assert tau == pytest.approx(4.1667e-4, rel=1e-4)
    assert rep.balance_residual == pytest.approx(0.0, abs=1e-12)
    assert rep.friction_power == pytest.approx(tau * w_z / 4, rel=1e-9)


@pytest.mark.parametrize("scale", [0.5, 2.0])
@pytest.mark.parametrize(("ratio", "fails"), [(0.6, True), (0.45, False)])
def test_the_cone_uses_unit_normals_whatever_the_gradient_length(floor_sdf, scale, ratio, fails):
    # A field that is not a unit-gradient distance (a scaled grid, as interpolation gives
    # near edges): the normal is the gradient made unit, so the cone test is the same as
    # on the true floor. Using the raw gradient, or not dividing by a norm below 1, is not.
    field = SDFGrid(values=floor_sdf.values * scale, gradients=floor_sdf.gradients * scale,
                    origin=floor_sdf.origin, resolution=floor_sdf.resolution)
    prob = _problem(field)
    w = prob.mass * GRAVITY / 4
    traj = _traj(prob, [0, 0, 0], [[np.sign(c[0]) * ratio * w, 0, w] for c in CORNERS])
    rep = check_trajectory(prob, traj)
    assert rep.cone_violation == pytest.approx(max(ratio - 0.5, 0) * w, abs=1e-9)
    assert rep.complementarity_gap == pytest.approx(0.0, abs=1e-12)
    assert rep.failures == (["friction cone 0.0245 N exceeds 0.001"] if fails else [])
