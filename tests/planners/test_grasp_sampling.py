"""The antipodal sampling baseline (planners/grasp_sampling): the epsilon metric, plans, input.

The metric is checked by what is known of it: two frictionless contacts never
close a grasp, two point contacts with friction cannot resist a spin about the
line through them (soft, torsional contacts can), contacts 90 deg apart do not
oppose, and a symmetric grasp beats a skewed one. The planner is checked on a
3 cm sphere with the Panda hand against the exact sphere, not its own figures.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

from contactbench.geometry import surface_points
from contactbench.geometry.robots import KinematicTree, Link, LinkSDFs, panda_hand
from contactbench.planners.grasp_sampling import (
    SamplingConfig,
    SamplingProblem,
    contact_wrenches,
    ferrari_canny,
    plan,
)
from contactbench.planners.ipcc import GRAVITY, IpccProblem, check_grasp
from contactbench.planners.result import PlanStatus

R, MASS = 0.03, 0.1


@pytest.fixture(scope="module")
def hand():
    tree = panda_hand()
    return tree, LinkSDFs(tree, 2e-3)


@pytest.fixture(scope="module")
def sphere(hand):
    tree, sdfs = hand
    cloud = surface_points(trimesh.creation.icosphere(4, R), 2e-3, seed=0)
    return SamplingProblem(cloud.points, cloud.normals, tree, sdfs, MASS, np.zeros(3))


@pytest.fixture(scope="module")
def sphere_plan(sphere):
    return plan(sphere)


def radial(directions):
    n = np.asarray(directions, dtype=float)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return R * n, n


def eps(directions, mu=0.7, torsion=0.0):
    p, n = radial(directions)
    return ferrari_canny(p, n, np.zeros(3), R, mu=mu, torsion=torsion)


# -- the metric --------------------------------------------------------------------------
def test_two_antipodal_contacts_need_friction_and_torsion():
    poles = [[0, 1, 0], [0, -1, 0]]
    soft = eps(poles, mu=0.7, torsion=5e-3)  # 5 mm soft-finger patch
    # Only the torsion resists the spin about the axis: the hull's support along the pure
    # spin direction, torsion / length (torques are divided by length), bounds epsilon.
    assert 0.5 * 5e-3 / R < soft <= 5e-3 / R + 1e-12
    assert eps(poles, mu=0.0, torsion=5e-3) == 0.0  # frictionless: no force closure
    assert eps(poles, mu=0.7, torsion=0.0) == 0.0  # point contacts spin about the axis
    # More friction or more torsion only enlarges the wrench hull.
    assert eps(poles, mu=1.0, torsion=5e-3) > soft
    assert eps(poles, mu=0.7, torsion=1e-2) > soft


def test_contacts_ninety_degrees_apart_do_not_oppose():
    assert eps([[1, 0, 0], [0, 1, 0]], mu=0.2, torsion=5e-3) == 0.0


def test_a_symmetric_grasp_beats_a_skewed_one():
    tetra = [[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]
    skewed = [[1, 1, 1], [1, -1, 0.2], [-1, 1, 0.2], [-0.6, -0.6, 1]]
    assert eps(tetra) > eps(skewed) > 0.0
    tri = [[np.cos(a), np.sin(a), 0.0] for a in 2 * np.pi * np.arange(3) / 3]
    tri_skew = [[np.cos(a), np.sin(a), 0.0] for a in np.radians([0, 100, 200])]
    assert eps(tri) > eps(tri_skew) > 0.0


def test_wrenches_have_unit_normal_force_and_are_the_pyramid_edges():
    p, n = radial([[0, 1, 0], [1, 0, 0]])
    w = contact_wrenches(p, n, np.zeros(3), R, mu=0.5, edges=6)
    assert w.shape == (2, 6, 6)
    assert np.allclose(np.einsum("mek,mk->me", w[..., :3], -n), 1.0)
    tangential = w[..., :3] + n[:, None]
    assert np.allclose(np.linalg.norm(tangential, axis=-1), 0.5)
    assert np.allclose(w[..., 3:] * R, np.cross(p[:, None], w[..., :3]))


# -- plans -----------------------------------------------------------------------------
def test_the_sphere_is_grasped_through_its_centre(hand, sphere, sphere_plan):
    tree, sdfs = hand
    res = sphere_plan
    assert res.status is PlanStatus.SUCCESS, res.diagnostics
    g, st = res.trajectory, res.stats
    assert st["best_epsilon"] > 0 and st["collision_free"] > 0
    assert st["char_length_m"] == pytest.approx(R, rel=0.01)
    # No cloud point in the hand beyond the tolerance, by the hand's own SDFs.
    rd = sdfs.distance(g.q, sphere.points)
    assert rd.distance.min() >= -SamplingConfig().penetration_tol
    # Each finger touches: its nearest cloud point within 1 mm, its surface within 1 mm
    # of the exact sphere (|x| = R) and not inside it.
    frames = tree.link_transforms(g.q)
    for name in ("panda_leftfinger", "panda_rightfinger"):
        k = tree.link_index(name)
        assert rd.distance[rd.link == k].min() <= 1e-3
        v = trimesh.sample.sample_surface(tree.links[k].mesh, 4000, seed=0)[0]
        world = v @ frames[k, :3, :3].T + frames[k, :3, 3]
        gap = np.linalg.norm(world, axis=1).min() - R
        assert -1e-3 <= gap <= 1e-3
    # The closing axis through the grasp target passes within 3 mm of the centre.
    hand_frame, tcp = frames[0], frames[tree.link_index("panda_grasptarget"), :3, 3]
    axis = hand_frame[:3, 1]
    assert np.linalg.norm(np.cross(-tcp, axis)) < 3e-3
    # Contacts on both fingers; forces hold the weight.
    assert {1, 2} <= set(g.links.tolist())
    assert np.allclose(g.forces.sum(axis=0), [0, 0, MASS * GRAVITY], atol=1e-3)
    assert st["gravity_residual"] < 1e-3


def test_the_sphere_grasp_passes_the_ipcc_checker(hand, sphere, sphere_plan):
    tree, sdfs = hand
    g = sphere_plan.trajectory
    prob = IpccProblem(points=sphere.points, robot=tree, link_sdfs=sdfs, q_init=g.q,
                       mass=MASS, com=np.zeros(3))
    rep = check_grasp(prob, g)
    assert rep.failures == []
    assert rep.n_contacts >= 2


def test_a_box_too_wide_for_the_hand_fails_with_a_reason(hand):
    tree, sdfs = hand
    cloud = surface_points(trimesh.creation.box(extents=[0.2, 0.2, 0.2]), 5e-3, seed=0)
    res = plan(SamplingProblem(cloud.points, cloud.normals, tree, sdfs, 1.0, np.zeros(3)))
    assert res.status is PlanStatus.INFEASIBLE
    assert res.trajectory is None
    assert "too wide" in res.diagnostics[0]
    assert res.stats["antipodal_pairs"] == 0


def test_a_sphere_in_a_closed_shell_is_not_converged(hand, sphere):
    tree, sdfs = hand
    # A 5 cm shell around the sphere (normals into the cavity): the sphere's pairs stand,
    # but no hand pose clears the shell.
    shell = surface_points(trimesh.creation.icosphere(4, 0.05), 4e-3, seed=0)
    prob = SamplingProblem(np.concatenate([sphere.points, shell.points]),
                           np.concatenate([sphere.normals, -shell.normals]), tree, sdfs, MASS,
                           np.zeros(3))
    res = plan(prob, SamplingConfig(samples=16))
    assert res.status is PlanStatus.NOT_CONVERGED
    assert res.trajectory is None
    assert res.stats["antipodal_pairs"] > 0 and res.stats["collision_free"] == 0
    assert "free of penetration" in res.diagnostics[0]


def test_the_seed_decides_the_grasp(sphere, sphere_plan):
    cfg = SamplingConfig(samples=8)
    a, b = plan(sphere, cfg), plan(sphere, cfg)
    c = plan(sphere, dataclasses.replace(cfg, seed=1))
    assert np.array_equal(a.trajectory.q, b.trajectory.q)
    assert np.array_equal(a.trajectory.forces, b.trajectory.forces)
    assert not np.allclose(a.trajectory.q, c.trajectory.q)
    assert np.array_equal(plan(sphere).trajectory.q, sphere_plan.trajectory.q)


# -- bad input -----------------------------------------------------------------------
@pytest.mark.parametrize("change, match", [
    (dict(points=np.zeros((5, 2))), "points must be a finite"),
    (dict(points=np.full((5, 3), np.nan)), "points must be a finite"),
    (dict(normals=np.zeros((5, 3))), "normals must be finite"),
    (dict(normals=np.ones((4, 3))), "normals must be finite"),
    (dict(mass=0.0), "mass must be a positive"),
    (dict(com=[0.0, 0.0]), "com must be a finite"),
])
def test_bad_problems_say_what_to_pass(hand, change, match):
    tree, sdfs = hand
    kw = dict(points=np.eye(5, 3), normals=np.ones((5, 3)), robot=tree, link_sdfs=sdfs,
              mass=1.0, com=np.zeros(3))
    with pytest.raises(ValueError, match=match):
        SamplingProblem(**{**kw, **change})


def test_a_hand_without_panda_fingers_is_refused(hand):
    box = KinematicTree((Link("palm", trimesh.creation.box(extents=[0.02] * 3)),), ())
    kw = dict(points=np.eye(5, 3), normals=np.ones((5, 3)), mass=1.0, com=np.zeros(3))
    with pytest.raises(ValueError, match="panda_finger_joint1"):
        SamplingProblem(robot=box, link_sdfs=LinkSDFs(box, 2e-3, cache=False), **kw)
    with pytest.raises(ValueError, match="same tree"):
        SamplingProblem(robot=box, link_sdfs=hand[1], **kw)


@pytest.mark.parametrize("change", [dict(samples=0), dict(approach_angles=1.5),
                                    dict(edges=2), dict(mu=-0.1), dict(max_width=0.0),
                                    dict(clearance=float("nan")), dict(seed=-1)])
def test_bad_settings_are_refused(change):
    with pytest.raises(ValueError, match="must be"):
        SamplingConfig(**change)


def test_bad_metric_input_is_refused(sphere):
    with pytest.raises(ValueError, match="finite"):
        ferrari_canny(np.zeros((2, 2)), np.ones((2, 2)), np.zeros(3), R)
    with pytest.raises(ValueError, match="non-zero"):
        contact_wrenches(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(3), R)
    with pytest.raises(ValueError, match="length > 0"):
        ferrari_canny(np.zeros((2, 3)), np.ones((2, 3)), np.zeros(3), 0.0)
    with pytest.raises(ValueError, match="SamplingProblem"):
        plan(sphere.points)
