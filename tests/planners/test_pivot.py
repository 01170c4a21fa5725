"""The Pivot planner (thesis section 7.4.1): end-to-end plans, determinism, interpolation, input."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from contactbench.geometry.transforms import quat_to_matrix
from contactbench.planners.pivot import (
    DEFAULT_CONTACT_OFFSET,
    STANDARD_MASS,
    PivotProblem,
    environment_sdf,
    pivot_object_mesh,
    plan_pivot,
    section_cloud,
    section_vertices,
    stocs_problem,
)
from contactbench.planners.result import PlanStatus

BLOCK_H = 0.08


def depth_in_scene(points: np.ndarray, block_height: float = BLOCK_H) -> np.ndarray:
    """(N,) how deep block-frame points lie inside the table (z < 0) or the block (x < 0)."""
    x, z = points[:, 0], points[:, 2]
    table = np.maximum(-z, 0.0)
    in_block = (x < 0) & (z < block_height)
    block = np.where(in_block, np.minimum(-x, block_height - z), 0.0)
    return np.maximum(table, block)


def world_section(mesh, poses: np.ndarray) -> np.ndarray:
    """(N, V, 3): the real section's vertices (not the planner's cloud) at each pose."""
    v = section_vertices(mesh)
    v3 = np.stack([v[:, 0], np.zeros(len(v)), v[:, 1]], axis=1)
    return np.einsum("nij,vj->nvi", quat_to_matrix(poses[:, 3:]), v3) + poses[:, None, :3]


@pytest.fixture(scope="module")
def peg():
    prob = PivotProblem("peg")
    return prob, plan_pivot(prob)


@pytest.fixture(scope="module")
def bottle():
    prob = PivotProblem("bottle", mass=STANDARD_MASS["bottle"] * 1.1, mu_env=0.45)
    return prob, plan_pivot(prob)


def check_pivot(prob: PivotProblem, res) -> None:
    assert res.status is PlanStatus.SUCCESS, res.diagnostics
    plan = res.trajectory
    n = prob.knots
    assert plan.times.shape == (n,) and plan.poses.shape == (n, 7)
    assert plan.poses_planar.shape == (n, 3) and plan.robot_forces.shape == (n, 3)
    assert np.allclose(plan.poses[:, 1], 0.0)  # in the plane
    # Lying at the start, upright at the end: +90 deg about -y.
    theta = np.degrees(plan.poses_planar[:, 2])
    assert theta[0] == pytest.approx(-90.0, abs=0.1)
    assert theta[-1] == pytest.approx(0.0, abs=1.0)
    assert np.all(np.diff(theta) > -1.0)  # no turning back
    # The real section (not the planner's cloud) stays out of table and block.
    pts = world_section(prob.mesh, plan.poses)
    assert depth_in_scene(pts.reshape(-1, 3)).max() <= 1e-3
    # Touching the block face (x = 0) and the table (z = 0) at start and end.
    for t in (0, -1):
        assert pts[t, :, 0].min() == pytest.approx(0.0, abs=1e-3)
        assert pts[t, :, 2].min() == pytest.approx(0.0, abs=1e-3)
    # c_mnp rides on the object; the robot only pushes, inside its cone (eq. 4.5).
    rots = quat_to_matrix(plan.poses[:, 3:])
    assert np.allclose(plan.robot_points, rots @ plan.robot_point_object + plan.poses[:, :3])
    normal = rots @ plan.robot_normal_object
    fn = np.einsum("ij,ij->i", plan.robot_forces, normal)
    ft = np.linalg.norm(plan.robot_forces - fn[:, None] * normal, axis=1)
    assert np.all(fn >= -1e-9)
    assert np.all(ft <= prob.mu_mnp * fn + 1e-6)
    assert fn[1:5].min() > 0.05  # it does push while standing the object up
    # The environment carries the rest: per knot, contacts and their forces.
    assert len(plan.env_points) == n and all(p.shape == f.shape for p, f in
                                             zip(plan.env_points, plan.env_forces, strict=True))
    assert all(len(p) > 0 for p in plan.env_points)
    assert res.stats["check_passed"] and res.stats["penetration_m"] <= 1e-3


def test_peg_pivot_end_to_end(peg):
    prob, res = peg
    check_pivot(prob, res)
    # The top face is the pushed one: c_mnp at z = 50 mm, pushing along -z.
    assert res.trajectory.robot_point_object[2] == pytest.approx(0.05)
    assert np.allclose(res.trajectory.robot_normal_object, [0, 0, -1])


def test_bottle_pivot_end_to_end(bottle):
    check_pivot(*bottle)


def test_same_problem_same_plan(peg):
    _, first = peg
    again = plan_pivot(PivotProblem("peg"))
    a, b = first.trajectory, again.trajectory
    assert again.status is first.status
    for name in ("times", "poses", "poses_planar", "robot_points", "robot_forces"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    for pa, pb in zip(a.env_forces, b.env_forces, strict=True):
        assert np.array_equal(pa, pb)


def test_interpolation_hits_knots_and_stays_between(peg):
    _, res = peg
    plan = res.trajectory
    at = plan.at(plan.times)
    assert np.array_equal(at.pose, plan.poses)
    assert np.array_equal(at.pose_planar, plan.poses_planar)
    assert np.array_equal(at.robot_point, plan.robot_points)
    assert np.array_equal(at.robot_force, plan.robot_forces)
    mid = 0.5 * (plan.times[:-1] + plan.times[1:])
    smp = plan.at(mid)
    assert smp.pose.shape == (len(mid), 7) and smp.robot_force.shape == (len(mid), 3)
    for name, knots in (("pose_planar", plan.poses_planar), ("robot_force", plan.robot_forces)):
        v = getattr(smp, name)
        lo = np.minimum(knots[:-1], knots[1:]) - 1e-12
        hi = np.maximum(knots[:-1], knots[1:]) + 1e-12
        assert np.all((lo <= v) & (v <= hi)), name
    # The contact point is c_mnp carried by the interpolated pose, near the chord.
    rots = quat_to_matrix(smp.pose[:, 3:])
    assert np.allclose(smp.robot_point, rots @ plan.robot_point_object + smp.pose[:, :3])
    chord = 0.5 * (plan.robot_points[:-1] + plan.robot_points[1:])
    assert np.abs(smp.robot_point - chord).max() < 2e-3
    # Scalars give scalars; times outside the plan are clipped to its ends.
    one = plan.at(0.05)
    assert one.pose.shape == (7,) and one.time.shape == ()
    assert np.array_equal(plan.at(-1.0).pose, plan.poses[0])
    assert np.array_equal(plan.at(plan.duration + 5).robot_force, plan.robot_forces[-1])
    with pytest.raises(ValueError, match="finite"):
        plan.at(np.nan)


def test_start_and_goal_geometry_without_planning():
    for name in ("peg", "box", "bottle"):
        prob = PivotProblem(name)
        sp = stocs_problem(prob)
        for pose, theta in ((sp.start, -math.pi / 2), (sp.goal, 0.0)):
            assert pose[2] == pytest.approx(theta)
            pts = world_section(prob.mesh, sp.se3(pose)[None])[0]
            assert pts[:, 0].min() == pytest.approx(0.0, abs=1e-9)
            assert pts[:, 2].min() == pytest.approx(0.0, abs=1e-9)
        # c_mnp is on the top face (the highest point of the section there).
        assert sp.contact.points[0, 2] == pytest.approx(prob.mesh.bounds[1, 2], abs=0.02)
        assert sp.contact.normals[0, 2] < -0.5  # pushing on the far end (bottle: its cone)
        assert prob.offset == DEFAULT_CONTACT_OFFSET[name]
    # A mesh given directly plans the same problem as its name.
    mesh_prob = PivotProblem(pivot_object_mesh("peg"), mass=STANDARD_MASS["peg"])
    a, b = stocs_problem(mesh_prob), stocs_problem(PivotProblem("peg", contact_offset=0.0))
    assert np.allclose(a.start, b.start) and np.allclose(a.goal, b.goal)
    assert np.allclose(a.contact.points, b.contact.points)


def test_section_cloud_has_the_corners_and_the_sdf_is_cached():
    mesh = pivot_object_mesh("peg")
    cloud = section_cloud(mesh, 0.002, 1e-3)
    assert np.allclose(cloud.points[:, 1], 0.0)
    half = mesh.bounds[1, 0]
    # Each of the 4 corners has a point 1 mm from it along both edges.
    for cx, cz in ((half, 0.0), (-half, 0.0), (half, 0.05), (-half, 0.05)):
        d = np.linalg.norm(cloud.points[:, [0, 2]] - [cx, cz], axis=1)
        assert np.sum(np.isclose(d, 1e-3, atol=1e-9)) == 2
    assert environment_sdf(BLOCK_H, 0.001, 0.3) is environment_sdf(BLOCK_H, 0.001, 0.3)


def test_failure_is_a_status_not_an_exception():
    res = plan_pivot(PivotProblem("peg", time_limit=1e-6))
    assert res.status is PlanStatus.TIMEOUT
    assert res.diagnostics and res.trajectory is None


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"mass": -0.1}, "mass"),
    ({"mass": float("nan")}, "mass"),
    ({"object": "mug"}, "object"),
    ({"object": 3}, "object"),
    ({"mu_env": -0.5}, "mu_env"),
    ({"mu_mnp": 0.0}, "mu_mnp"),
    ({"block_height": 0.01}, "block_height"),
    ({"knots": 1}, "knots"),
    ({"knots": 5.5}, "knots"),
    ({"dt": 0.0}, "dt"),
    ({"contact_offset": 1.5}, "contact_offset"),
    ({"cloud_resolution": -1e-3}, "cloud_resolution"),
    ({"goal_tol": 0.0}, "goal_tol"),
    ({"time_limit": float("inf")}, "time_limit"),
])
def test_bad_input_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        PivotProblem(**kwargs)


def test_bad_mesh_input():
    with pytest.raises(ValueError, match="mass"):
        PivotProblem(pivot_object_mesh("box"))  # a mesh needs its mass
    off_plane = pivot_object_mesh("peg")
    off_plane.apply_translation([0.0, 0.1, 0.0])
    with pytest.raises(ValueError, match="y = 0"):
        PivotProblem(off_plane, mass=0.1)
    # A valid problem is a frozen dataclass that replace() re-validates.
    prob = PivotProblem("box")
    assert dataclasses.replace(prob, mass=0.25).object_mass == 0.25
    with pytest.raises(ValueError, match="mass"):
        dataclasses.replace(prob, mass=0.0)
