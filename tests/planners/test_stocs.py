"""STOCS end to end on small problems, and the checker on trajectories it must reject."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

from contactbench.geometry import PointCloud, surface_points
from contactbench.geometry.transforms import pose_distance, quat_to_matrix
from contactbench.planners import sip
from contactbench.planners.result import PlanStatus
from contactbench.planners.stocs import (
    CheckTolerances,
    ManipulatorContact,
    StocsConfig,
    StocsProblem,
    plan,
)
from contactbench.planners.stocs.check import check_trajectory

A = 0.05  # cube edge, m
MASS = 0.1


def _cube_push(floor_sdf, **overrides) -> StocsProblem:
    cube = trimesh.creation.box(extents=[A, A, A])
    cube.apply_translation([0, 0, A / 2])
    cloud = surface_points(cube, 1e-2, seed=0)
    contact = ManipulatorContact(
        points=[[0, -A / 2, 0.035], [-0.008, -A / 2, 0.025], [0.008, -A / 2, 0.025]],
        normals=[[0, 1, 0]] * 3)
    args = dict(cloud=cloud, env_sdf=floor_sdf, mass=MASS, com=[0, 0, A / 2],
                inertia=np.eye(3) * MASS * A * A / 6, mu_env=0.5, mu_mnp=1.0, contact=contact,
                start=[0, 0, 0, 0, 0, 0, 1], goal=[0, 0.03, 0, 0, 0, 0, 1], knots=6, dt=0.1)
    args.update(overrides)
    return StocsProblem(**args)


@pytest.fixture(scope="module")
def cube_result(floor_sdf):
    prob = _cube_push(floor_sdf)
    return prob, plan(prob, StocsConfig(exchange=sip.ExchangeConfig(time_limit=120)))


def test_cube_push_3d_is_solved_and_checked(cube_result):
    _, res = cube_result
    assert res.status is PlanStatus.SUCCESS, res.diagnostics
    assert res.stats["check_passed"]
    traj = res.trajectory
    assert traj.poses.shape == (6, 7)
    assert np.allclose(traj.poses[-1, :3], [0, 0.03, 0], atol=2e-3)
    # The manipulator pushes (+y) and the floor carries the weight.
    total_mnp = traj.manipulator_forces.sum(axis=1)
    assert np.all(total_mnp[1:, 1] > 0)
    floor_up = np.array([f[:, 2].sum() for f in traj.contact_forces])
    assert np.allclose(floor_up + total_mnp[:, 2], MASS * 9.81, atol=1e-2)
    # Sliding at mu = 0.5: friction opposes the push.
    moving = [t for t in range(1, 6) if traj.linear_velocity[t, 1] > 1e-3]
    assert moving
    for t in moving:
        assert traj.contact_forces[t][:, 1].sum() < 0
    assert res.stats["penetration_m"] <= 1e-3
    assert res.stats["outer_iters"] >= 1 and res.stats["index_points"] > 0


def test_same_problem_same_result(floor_sdf, cube_result):
    _, first = cube_result
    again = plan(_cube_push(floor_sdf), StocsConfig(exchange=sip.ExchangeConfig(time_limit=120)))
    assert again.status is first.status
    assert np.array_equal(again.trajectory.poses, first.trajectory.poses)
    assert again.stats["outer_iters"] == first.stats["outer_iters"]


def test_checker_rejects_a_trajectory_through_the_floor(cube_result):
    prob, res = cube_result
    sunk = dataclasses.replace(res.trajectory, poses=res.trajectory.poses.copy())
    sunk.poses[2:4, 2] -= 0.01
    rep = check_trajectory(prob, sunk)
    assert not rep.passed
    assert rep.max_penetration_m == pytest.approx(0.01, abs=1e-3)
    assert any(f.startswith("penetration") for f in rep.failures)


def test_checker_rejects_a_trajectory_without_balance(cube_result):
    prob, res = cube_result
    no_floor = dataclasses.replace(
        res.trajectory, contact_forces=[np.zeros_like(f) for f in res.trajectory.contact_forces])
    rep = check_trajectory(prob, no_floor)
    assert not rep.passed
    assert rep.balance_residual > 0.5  # the weight, about 1 N, is unsupported
    assert any(f.startswith("balance") for f in rep.failures)


def test_checker_rejects_friction_outside_the_cone(cube_result):
    prob, res = cube_result
    forces = [f.copy() for f in res.trajectory.contact_forces]
    forces[3][:, 0] += 5.0  # large sideways friction, same normal force
    rep = check_trajectory(prob, dataclasses.replace(res.trajectory, contact_forces=forces))
    assert rep.cone_violation > 1.0
    assert any(f.startswith("friction cone") for f in rep.failures)


def test_checker_rejects_force_at_points_off_the_floor(cube_result):
    # The thesis' epsilon_gap (section 4.3.2, 1e-4 N m per pair on average):
    # the supporting points of a knot lifted 2 mm off the floor keep their
    # forces (f_n * phi about 5e-4 N m each): over eps_gap, under 1e-2 N m summed per knot.
    prob, res = cube_result
    t = 3
    assert res.trajectory.contact_forces[t][:, 2].sum() > 0.5
    poses = res.trajectory.poses.copy()
    poses[t, 2] += 2e-3
    rep = check_trajectory(prob, dataclasses.replace(res.trajectory, poses=poses))
    assert 2e-4 < rep.complementarity_gap < 1e-2
    assert any(f.startswith("complementarity") for f in rep.failures)
    assert check_trajectory(prob, res.trajectory).passed


def _lift(traj, h):
    poses = traj.poses.copy()
    poses[:, 2] += h
    return dataclasses.replace(traj, poses=poses)


def _max_pair_gap(prob, traj) -> tuple[float, float]:
    """(largest f_n * phi over points, largest per-knot mean), computed here by hand."""
    worst, worst_mean = 0.0, 0.0
    for t, (y, f) in enumerate(zip(traj.contact_points, traj.contact_forces, strict=True)):
        # The floor's normal is +z everywhere.
        phi = prob.env_sdf.value(y @ quat_to_matrix(traj.poses[t, 3:]).T + traj.poses[t, :3])
        prod = np.maximum(f[:, 2], 0) * np.maximum(phi, 0)
        worst, worst_mean = max(worst, prod.max()), max(worst_mean, prod.mean())
    return float(worst), float(worst_mean)


def _lift_for_gap(prob, traj, target: float) -> float:
    lo, hi = 0.0, 1e-3
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _max_pair_gap(prob, _lift(traj, mid))[0] < target else (lo, mid)
    return 0.5 * (lo + hi)


def test_checker_rejects_force_held_off_the_surface_that_a_knot_mean_passes(cube_result):
    # The whole trajectory held a fraction of a millimetre above the floor with
    # its forces unchanged, and four more bottom points per knot in the index
    # set carrying nothing (as on a dense scan): balance, cone, integration,
    # start and goal all still hold; only the per-point f_n * phi says the
    # weight is carried at a distance.
    prob, res = cube_result
    extra = np.array([[x, y, 0.0] for x in (-0.01, 0.01) for y in (-0.01, 0.01)])
    diluted = dataclasses.replace(
        res.trajectory, contact_points=[np.vstack([y, extra])
                                        for y in res.trajectory.contact_points],
        contact_forces=[np.vstack([f, np.zeros((4, 3))]) for f in res.trajectory.contact_forces])
    h = _lift_for_gap(prob, diluted, 1.8e-4)
    lifted = _lift(diluted, h)
    worst, worst_mean = _max_pair_gap(prob, lifted)
    assert worst == pytest.approx(1.8e-4, rel=1e-3) and worst_mean < 1e-4
    rep = check_trajectory(prob, lifted)
    assert [f.split()[0] for f in rep.failures] == ["complementarity"], rep.failures
    assert rep.complementarity_gap == pytest.approx(1.8e-4, rel=1e-2)


@pytest.mark.parametrize(("factor", "passes"), [(0.9, True), (1.1, False)])
def test_checker_complementarity_limit_is_per_point(cube_result, factor, passes):
    prob, res = cube_result
    limit = check_trajectory(prob, res.trajectory).failures == [] and 1e-4
    lifted = _lift(res.trajectory, _lift_for_gap(prob, res.trajectory, factor * limit))
    rep = check_trajectory(prob, lifted)
    assert rep.passed is passes, rep.failures
    if not passes:
        assert rep.failures[0].startswith("complementarity")


@pytest.mark.parametrize(("force", "passes"), [(0.9e-2, True), (1.1e-2, False)])
def test_checker_rejects_force_beyond_the_activity_threshold(cube_result, force, passes):
    # A point on the cube's side, 5 mm over the floor, pushed down with the
    # activity threshold at 2 mm: f_n * phi stays under 1e-4 N m, but the point
    # is beyond the threshold and carries more than the balance tolerance.
    prob, res = cube_result
    t = 3
    pts = [p.copy() for p in res.trajectory.contact_points]
    frc = [f.copy() for f in res.trajectory.contact_forces]
    # The support moves that much force from its most loaded point, so balance holds.
    frc[t][np.argmax(frc[t][:, 2]), 2] -= force
    pts[t] = np.vstack([pts[t], [A / 2, 0.0, 5e-3]])
    frc[t] = np.vstack([frc[t], [0.0, 0.0, force]])
    tol = dataclasses.replace(CheckTolerances(), activity_m=2e-3)
    rep = check_trajectory(prob, dataclasses.replace(res.trajectory, contact_points=pts,
                                                     contact_forces=frc), tol)
    assert rep.far_force == pytest.approx(force, rel=1e-6)
    assert rep.complementarity_gap < 1e-4
    assert rep.passed is passes, rep.failures
    if not passes:
        assert [f.split()[0] for f in rep.failures] == ["force"], rep.failures


def test_checker_rejects_a_missed_goal(cube_result):
    prob, res = cube_result
    short = dataclasses.replace(prob, goal=np.array([0, 0.05, 0, 0, 0, 0, 1.0]))
    rep = check_trajectory(short, res.trajectory)
    assert rep.goal_error > 0.015
    assert any(f.startswith("goal pose") for f in rep.failures)


def test_planar_push_2d(floor_sdf):
    # A 4 cm square in the x-z plane (its contour at y = 0), pushed 3 cm along +x.
    s = np.linspace(-0.02, 0.02, 9)[:-1]
    pts, nrm = [], []
    for side, (n, f) in enumerate([((0, 0, -1), lambda u: (u, 0.0)),
                                   ((1, 0, 0), lambda u: (0.02, u + 0.02)),
                                   ((0, 0, 1), lambda u: (-u, 0.04)),
                                   ((-1, 0, 0), lambda u: (-0.02, 0.02 - u))]):
        del side
        for u in s:
            x, z = f(u)
            pts.append((x, 0.0, z))
            nrm.append(n)
    cloud = PointCloud(np.array(pts), np.array(nrm, dtype=float))
    prob = StocsProblem(
        cloud=cloud, env_sdf=floor_sdf, mass=MASS, com=[0, 0, 0.02],
        inertia=np.eye(3) * MASS * 0.04**2 / 6, mu_env=0.5, mu_mnp=1.0,
        contact=ManipulatorContact(points=[[-0.02, 0, 0.02]], normals=[[1, 0, 0]]),
        start=[0.0, 0.0, 0.0], goal=[0.03, 0.0, 0.0], knots=6, dt=0.1, planar=True,
        friction_edges=2)
    res = plan(prob, StocsConfig(oracle=sip.OracleConfig(disturbances=(1e-2,)),
                                 exchange=sip.ExchangeConfig(time_limit=60)))
    assert res.status is PlanStatus.SUCCESS, res.diagnostics
    assert np.allclose(res.trajectory.poses[:, 1], 0.0)  # stays in the plane
    assert res.trajectory.poses[-1, 0] == pytest.approx(0.03, abs=2e-3)
    assert res.trajectory.manipulator_forces[1:, 0, 0].min() > 0


def test_unreachable_goal_returns_a_status_not_an_exception(floor_sdf):
    # 0.5 m in 0.5 s needs 1 m/s per step with the velocity bound at 0.2 m/s.
    prob = _cube_push(floor_sdf, goal=[0, 0.5, 0, 0, 0, 0, 1], velocity_max=0.2)
    res = plan(prob, StocsConfig(exchange=sip.ExchangeConfig(time_limit=30, max_outer=3)))
    assert res.status in (PlanStatus.INFEASIBLE, PlanStatus.NOT_CONVERGED, PlanStatus.TIMEOUT)
    assert res.diagnostics


def test_time_limit_gives_timeout(floor_sdf):
    prob = _cube_push(floor_sdf)
    res = plan(prob, StocsConfig(exchange=sip.ExchangeConfig(time_limit=1e-9)))
    assert res.status is PlanStatus.TIMEOUT


def test_bad_problem_input_raises_value_error(floor_sdf):
    with pytest.raises(ValueError, match="start must be 7"):
        _cube_push(floor_sdf, start=[0, 0, 0])
    with pytest.raises(ValueError, match="dynamics"):
        _cube_push(floor_sdf, dynamics="fast")
    with pytest.raises(ValueError, match="manipulator contact"):
        ManipulatorContact(points=np.zeros((2, 3)), normals=np.ones((3, 3)))


def test_unknown_barrier_update_is_refused():
    with pytest.raises(ValueError, match="mu_strategy must be one of adaptive, monotone"):
        StocsConfig(mu_strategy="probing")


def test_time_split_accounts_for_derivation(cube_result):
    st = cube_result[1].stats
    parts = sum(st[f"time_{p}_s"] for p in ("oracle", "setup", "solve", "line_search"))
    assert 0 < st["time_derive_s"] < st["time_setup_s"] + st["time_solve_s"]
    assert parts <= st["time_s"]


def test_structures_are_reused_across_outer_iterations(cube_result):
    st = cube_result[1].stats
    assert 1 <= st["structures"] < st["outer_iters"], st


def test_padded_structure_solves_the_same_problem(floor_sdf, cube_result):
    # The same P(Y^k) through a structure with exactly enough slots and through
    # one with three times as many unused ones: the same solution.
    from contactbench.planners.stocs import StocsNLP
    from contactbench.planners.stocs.structure import MpccStructure

    prob, _ = cube_result
    index = sip.IndexSet(prob.knots)
    # Four bottom points around the centre, so that the floor can hold the cube.
    pts = prob.cloud.points
    on_floor = np.flatnonzero(pts[:, 2] < 1e-9)
    bottom = {int(on_floor[np.argmax(s * pts[on_floor, 0] + c * pts[on_floor, 1])])
              for s in (-1, 1) for c in (-1, 1)}
    assert len(bottom) == 4
    for t in range(prob.knots):
        for i in bottom:
            assert index.add(t, prob.cloud.points[i], int(i), 0.0)
    sols = []
    for slots in (4, 12):
        nlp = StocsNLP(prob, StocsConfig())
        fixed = MpccStructure(prob, nlp.cfg, slots)
        nlp.structure = lambda needed, fixed=fixed: fixed
        x = nlp.initial_guess()
        nlp.build(index, 3, x)
        assert nlp._built["structure"].slots == slots
        sol = nlp.solve(nlp.pack(x, nlp.zero_forces(index)), 200, 60.0)
        assert sol.success, sol.message
        traj = nlp.trajectory(sol.w)
        sols.append((traj, nlp.objective(sol.w)))
        unused = [sol.w[sl][4 * (2 + nlp.d):] for sl in nlp._built["layout"].env]
        assert all(np.all(u == 0.0) for u in unused)
    (a, fa), (b, fb) = sols
    # The split of the weight over four points is only weakly determined (by the
    # 1e-2 force regularisation), so poses and net forces are compared, at IPOPT's tol.
    assert np.allclose(a.poses, b.poses, atol=1e-4)
    net = [np.array([f.sum(axis=0) for f in t.contact_forces]) for t in (a, b)]
    assert np.allclose(*net, atol=1e-3)
    assert fa == pytest.approx(fb, rel=1e-3)


def test_proximal_term_keeps_the_inner_solution_near_the_iterate(floor_sdf):
    from contactbench.planners.stocs import StocsNLP

    prob = _cube_push(floor_sdf)
    steps = {}
    for rho in (0.0, 100.0):
        cfg = StocsConfig(proximal_weight=rho)
        nlp = StocsNLP(prob, cfg)
        x = nlp.initial_guess()
        index = sip.run_oracle(nlp.poses(x), sip.IndexSet(nlp.n_steps), nlp.closest,
                               cfg.oracle, nlp.disturb)
        nlp.build(index, 0, x)
        w0 = nlp.pack(x, nlp.zero_forces(index))
        sol = nlp.solve(w0, 200, 60.0)
        pose = slice(0, nlp.n_steps * nlp.n_pose)
        steps[rho] = float(np.linalg.norm(sol.w[pose] - w0[pose]))
    assert steps[100.0] < 0.5 * steps[0.0], steps
    with pytest.raises(ValueError, match="proximal_weight must be >= 0"):
        StocsConfig(proximal_weight=-1.0)


def test_index_activity_reads_the_normal_forces_and_true_distances(floor_sdf):
    from contactbench.planners.stocs import StocsNLP

    cfg = StocsConfig(oracle=sip.OracleConfig(kind="mvo", n_t=0, disturbances=()))
    nlp = StocsNLP(_cube_push(floor_sdf), cfg)
    x = nlp.initial_guess()
    index = sip.run_oracle(nlp.poses(x), sip.IndexSet(nlp.n_steps), nlp.closest, cfg.oracle)
    z = [np.full((m, 2 + nlp.d), 0.3) for m in index.counts()]
    forces, dist = nlp.index_activity(x, z, index)
    _, _, d_closest = nlp.closest(nlp.poses(x))
    for t in range(nlp.n_steps):
        assert forces[t].tolist() == [0.3] * index.counts()[t]
        # MVO puts every step's closest point in every step; at its own step it
        # lies at the closest distance, elsewhere no closer.
        assert np.min(dist[t]) == pytest.approx(d_closest[t], abs=1e-9)


def test_position_bounds_bound_every_knot_and_refuse_a_start_outside(floor_sdf):
    from contactbench.planners.stocs import StocsNLP

    box = np.array([[-0.01, -0.02, -0.001], [0.01, 0.05, 0.002]])
    prob = _cube_push(floor_sdf, position_bounds=box)
    nlp = StocsNLP(prob, StocsConfig())
    nlp.build(sip.IndexSet(prob.knots), 0, nlp.initial_guess())
    lo = nlp._built["lbx"][: prob.knots * 13].reshape(prob.knots, 13)
    hi = nlp._built["ubx"][: prob.knots * 13].reshape(prob.knots, 13)
    assert np.array_equal(lo[1:-1, :3], np.repeat(box[:1], prob.knots - 2, axis=0))
    assert np.array_equal(hi[1:-1, :3], np.repeat(box[1:], prob.knots - 2, axis=0))
    res = plan(prob, StocsConfig(exchange=sip.ExchangeConfig(time_limit=120)))
    assert res.status is PlanStatus.SUCCESS, res.diagnostics
    pos = res.trajectory.poses[:, :3]
    assert np.all(pos >= box[0] - 1e-3) and np.all(pos <= box[1] + 1e-3)
    with pytest.raises(ValueError, match=r"goal position .* outside position_bounds"):
        _cube_push(floor_sdf, position_bounds=[[-0.01, -0.02, -0.001], [0.01, 0.02, 0.002]])


def test_cone_excess_by_hand():
    from contactbench.planners.stocs.check import _cone_excess

    f = np.array([[0.6, 0.0, 2.0], [1.2, 0.0, 2.0], [0.0, 0.0, -1.0], [0.0, 0.8, 2.0]])
    n = np.tile([0.0, 0.0, 1.0], (4, 1))
    assert np.allclose(_cone_excess(f, n, 0.5), [0.0, 0.2, 1.0, 0.0])


def test_checker_goal_test_reads_the_last_knot_and_its_rotation(cube_result):
    prob, res = cube_result
    last = dataclasses.replace(res.trajectory, poses=res.trajectory.poses.copy())
    last.poses[-1, 1] += 0.02
    rep = check_trajectory(prob, last)
    assert rep.goal_error == pytest.approx(0.02 - np.sqrt(3) * prob.goal_tol, abs=2e-3)
    assert any(f.startswith("goal pose") for f in rep.failures)
    # The goal turned 0.1 rad about z: the angle alone fails it, by 0.1 - 4 * tol.
    turned = dataclasses.replace(prob, goal=np.r_[prob.goal[:3], np.sin(0.05), 0, 0,
                                                  np.cos(0.05)][[0, 1, 2, 5, 4, 3, 6]])
    rep = check_trajectory(turned, res.trajectory)
    _, ang = pose_distance(turned.goal, res.trajectory.poses[-1])
    assert 0.09 < ang < 0.11
    assert rep.goal_error == pytest.approx(ang - 4 * prob.goal_tol, rel=1e-9)


def test_checker_integration_covers_the_first_step(cube_result):
    prob, res = cube_result
    fast = dataclasses.replace(res.trajectory,
                               linear_velocity=res.trajectory.linear_velocity.copy())
    fast.linear_velocity[1, 0] += 0.01  # 1 mm over dt = 0.1 s between knots 0 and 1 only
    rep = check_trajectory(prob, fast)
    assert rep.kinematic_residual == pytest.approx(1e-3, rel=1e-3)
    assert any(f.startswith("integration") for f in rep.failures)


def test_checker_rejects_friction_that_drives_the_slide(cube_result):
    # The floor's friction turned to push the cube along its motion: same
    # magnitudes (so the cone holds), positive power on the contact.
    prob, res = cube_result
    t = next(t for t in range(1, prob.knots) if res.trajectory.linear_velocity[t, 1] > 1e-3)
    forces = [f.copy() for f in res.trajectory.contact_forces]
    forces[t][:, :2] *= -1.0
    rep = check_trajectory(prob, dataclasses.replace(res.trajectory, contact_forces=forces))
    assert rep.friction_power > 1e-3 and rep.cone_violation <= 1e-3
    assert any(f.startswith("friction power") for f in rep.failures)


def test_min_slots_sets_the_first_structure_and_is_validated(cube_result):
    from contactbench.planners.stocs import StocsNLP

    prob, _ = cube_result
    assert StocsNLP(prob, StocsConfig()).structure(3).slots == 4
    nlp = StocsNLP(prob, StocsConfig(min_slots=8))
    assert nlp.structure(3).slots == 8
    assert nlp.structure(7).slots == 8 and nlp.structures_built == [8]  # reused
    assert nlp.structure(9).slots == 12
    with pytest.raises(ValueError, match="min_slots must be >= 1; got 0"):
        StocsConfig(min_slots=0)


class _NoisyNormalSDF:
    """The floor whose gradient carries x, y noise of 1e-6 (as a grid's on a curved support)."""

    def __init__(self, sdf, seed: int) -> None:
        self.sdf, self.rng = sdf, np.random.default_rng(seed)

    def query(self, points):
        phi, grad = self.sdf.query(points)
        grad = grad.copy()
        grad[:, :2] += self.rng.uniform(-1e-6, 1e-6, (len(grad), 2))
        return phi, grad

    def __getattr__(self, name):
        return getattr(self.sdf, name)


def test_relinearising_at_the_same_iterate_keeps_every_contact_force(floor_sdf):
    """With keep_tangents, warm-started edge forces mean the same forces in the next P(Y^k).

    A floor's normal is (0, 0, 1) up to noise in x and y, so choosing the
    tangent axis by the normal's smallest component flips between x and y
    from one linearisation to the next and turns the edge forces by 90 deg;
    each point's tangents are carried over instead.
    """
    from contactbench.planners.stocs import StocsNLP
    from contactbench.planners.stocs.structure import tangent_basis, transported_tangents

    # The hazard: rounding noise re-picks the axis, a quarter turn.
    a, b = tangent_basis(np.array([1e-14, 2e-14, 1.0]), False)[0], \
        tangent_basis(np.array([2e-14, 1e-14, 1.0]), False)[0]
    assert abs(a @ b) < 1e-9
    # A new point's tie goes to the same axis whatever the noise.
    a, b = transported_tangents(np.array([1e-14, 2e-14, 1.0]), None)[0], \
        transported_tangents(np.array([2e-14, 1e-14, 1.0]), None)[0]
    assert np.allclose(a, b, rtol=0, atol=1e-12)
    turned = np.array([0.0, -1.0, 0.0])  # a point's t1 carried over from a tilted normal
    t1, t2 = transported_tangents(np.array([2e-14, 1e-14, 1.0]), turned)
    assert np.allclose(t1, turned) and np.allclose(t2, np.cross([0, 0, 1.0], turned))
    n = np.array([0.0, 0.6, 0.8])
    t1, t2 = transported_tangents(n, np.array([1.0, 1.0, 0.0]) / np.sqrt(2))
    assert abs(t1 @ n) < 1e-12 and abs(np.linalg.norm(t1) - 1) < 1e-12
    assert np.allclose(t2, np.cross(n, t1))

    prob = _cube_push(floor_sdf, env_sdf=_NoisyNormalSDF(floor_sdf, 0))
    cfg = StocsConfig(oracle=sip.OracleConfig(kind="mvo", n_t=0, disturbances=()),
                      keep_tangents=True)
    nlp = StocsNLP(prob, cfg)
    x = nlp.initial_guess()
    index = sip.run_oracle(nlp.poses(x), sip.IndexSet(nlp.n_steps), nlp.closest, cfg.oracle)
    assert index.total() >= 6
    rng = np.random.default_rng(1)
    z = [rng.uniform(0.0, 0.5, (m, 2 + nlp.d)) for m in index.counts()]
    nlp.build(index, 0, x)
    w = nlp.pack(x, z)
    before = [nlp._env_forces(w, t) for t in range(nlp.n_steps)]
    for k in range(1, 4):
        nlp.build(index, k, x)
        after = [nlp._env_forces(nlp.pack(x, z), t) for t in range(nlp.n_steps)]
        for f0, f1 in zip(before, after, strict=True):
            np.testing.assert_allclose(f1, f0, rtol=0, atol=1e-5)
