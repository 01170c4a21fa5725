"""The pybullet hold test of planned grasps (envs/sim/grasp_hold).

The grasp is the Panda hand upside down pinching a 3 cm sphere (0.1 kg) at
its +-y poles, as in ``tests/planners/test_ipcc.py``. Each finger pushes with
its 20 N motor limit, so the pinch's friction holds ``2 x 20 N x mu``: at
mu = 0.7 far more than the weight plus any 10 m N push; at mu = 0.04 (1.6 N)
the weight (0.98 N) but not the weight plus the -z push (1.96 N); at 0.06
(2.4 N) both. A 3 kg sphere (29.4 N) is more than mu = 0.7 holds (28 N).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pybullet as pb
import pytest
import trimesh

from contactbench.envs.sim.bullet import PybulletWorld
from contactbench.envs.sim.grasp_hold import (
    DIRECTIONS,
    HoldTestConfig,
    hold_test,
    judge_track,
    load_hand,
    squeeze_step,
)
from contactbench.geometry.robots import panda_hand, three_finger_gripper
from contactbench.geometry.robots.panda_hand import hand_down_at
from contactbench.geometry.transforms import (
    matrix_to_quat,
    pose_to_matrix,
    rotvec_to_matrix,
    rotvec_to_quat,
)

R, MASS, MU = 0.03, 0.1, 0.7
POLES = np.array([[0.0, -R, 0.0], [0.0, R, 0.0]])
FINGERS = ["panda_leftfinger", "panda_rightfinger"]  # at the -y and +y poles (hand upside down)


def _q(tree, finger):
    """Hand upside down, its grasp target at the sphere's centre, both fingers at ``finger``."""
    return hand_down_at(tree, np.zeros(3), finger)


def _touch(tree):
    """The finger travel at which both finger meshes touch the poles (the pads are flat)."""
    q = _q(tree, 0.035)
    t = tree.link_transforms(q)
    gaps = []
    for name, pole in zip(FINGERS, POLES, strict=True):
        i = tree.link_index(name)
        mesh = tree.links[i].mesh.copy()
        mesh.apply_transform(t[i])
        gaps.append(trimesh.proximity.closest_point(mesh, pole[None])[1][0])
    assert gaps[0] == pytest.approx(gaps[1], abs=1e-9)
    return 0.035 - gaps[0]


@pytest.fixture(scope="module")
def panda():
    tree = panda_hand()
    return tree, _touch(tree)


@pytest.fixture(scope="module")
def sphere():
    return trimesh.creation.icosphere(3, R)


@pytest.fixture(scope="module")
def held(panda, sphere):
    tree, touch = panda
    return hold_test(tree, _q(tree, touch), sphere, MASS, MU)


def test_the_panda_pinch_holds_the_sphere_through_every_phase(held):
    assert held.held, held.reason
    assert (held.reason, held.failed_phase) == ("held", None)
    assert list(held.disturbance_displacement_m) == list(DIRECTIONS)
    # Hull margins overlap 2 mm at touch, far from the 1 cm refusal.
    assert 0.0 < held.initial_penetration_m < 3e-3
    # The pinch yields about 3 mm along its axis (y) and stays put along x and z.
    assert held.max_displacement_m < 5e-3 and held.max_rotation_deg < 1.0
    assert max(held.disturbance_displacement_m[k] for k in ("+x", "-x", "+z", "-z")) < 1e-4
    assert held.sim_s == pytest.approx(0.25 + 1.0 + 2.0 + 6 * 2.0)


def test_the_same_grasp_twice_gives_the_same_result(panda, sphere, held):
    tree, touch = panda
    again = hold_test(tree, _q(tree, touch), sphere, MASS, MU)
    assert dataclasses.replace(again, wall_s=0.0) == dataclasses.replace(held, wall_s=0.0)


def test_planned_contacts_squeeze_the_grasp_too(panda, sphere):
    # IpccGrasp.points and .links; the normals come from the mesh.
    tree, touch = panda
    res = hold_test(tree, _q(tree, touch), sphere, MASS, MU, contact_points=POLES,
                    contact_links=FINGERS)
    assert res.held, res.reason


def test_the_squeeze_closes_each_finger_by_the_squeeze_distance(panda):
    tree, touch = panda
    links = np.array([tree.link_index(n) for n in FINGERS])
    inward = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    dq = squeeze_step(tree, _q(tree, touch), links, POLES, inward, 1e-3)
    np.testing.assert_allclose(dq, [-1e-3, -1e-3], atol=1e-12)  # travel 0 is closed


def test_fingers_open_off_the_sphere_drop_it(panda, sphere):
    tree, touch = panda
    res = hold_test(tree, _q(tree, touch + 5e-3), sphere, MASS, MU)
    assert not res.held
    assert res.failed_phase == "squeeze"
    assert res.reason.startswith("dropped during squeeze"), res.reason
    assert res.initial_penetration_m == 0.0


@pytest.mark.parametrize(("mass", "mu", "phase", "reason"), [
    (MASS, 0.04, "disturb", "under -z disturbance"),  # holds its weight, not twice it
    (MASS, 0.06, None, "held"),
    (3.0, MU, "lift", "dropped during lift"),
])
def test_friction_and_weight_decide_where_the_grasp_fails(panda, sphere, mass, mu, phase,
                                                          reason):
    tree, touch = panda
    res = hold_test(tree, _q(tree, touch), sphere, mass, mu)
    assert res.failed_phase == phase, res.reason
    assert reason in res.reason
    if phase == "disturb":  # every direction before -z held
        assert list(res.disturbance_displacement_m) == list(DIRECTIONS)
        assert max(list(res.disturbance_displacement_m.values())[:-1]) < 5e-3


def test_a_grasp_deep_in_the_object_is_refused_before_simulating(panda, sphere):
    tree, touch = panda
    res = hold_test(tree, _q(tree, touch - 12e-3), sphere, MASS, MU)
    assert (res.held, res.failed_phase, res.sim_s) == (False, "penetration", 0.0)
    assert res.reason.startswith("initial penetration 1.") and res.reason.endswith(" cm")


@pytest.mark.parametrize(("shift_m", "turn_deg", "ok"), [
    (0.049, 0.0, True), (0.051, 0.0, False), (0.0, 14.9, True), (0.0, 15.1, False)])
def test_the_judge_passes_just_below_and_fails_just_above_the_thresholds(shift_m, turn_deg, ok):
    ref = np.array([0.1, -0.2, 0.3, *rotvec_to_quat(np.array([0.3, -0.5, 0.2]))])
    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    moved = ref.copy()
    moved[:3] += shift_m * axis
    turn = rotvec_to_matrix(np.radians(turn_deg) * axis)  # a world turn of the pose
    moved[3:] = matrix_to_quat(turn @ rotvec_to_matrix(np.array([0.3, -0.5, 0.2])))
    j = judge_track(ref, np.stack([ref, moved, ref]), 0.05, 15.0)
    assert j.ok is ok
    assert j.first_bad == (-1 if ok else 1)
    assert j.max_displacement_m == pytest.approx(shift_m, abs=1e-12)
    assert j.max_rotation_deg == pytest.approx(turn_deg, abs=1e-9)
    np.testing.assert_allclose(j.displacement_m, [0.0, shift_m, 0.0], atol=1e-12)


@pytest.mark.parametrize("make", [three_finger_gripper, panda_hand])
def test_the_loader_puts_every_link_where_the_tree_says(make):
    tree = make()
    rng = np.random.default_rng(0)
    q = tree.neutral()
    q[:6] = [0.1, -0.2, 0.4, 0.5, -0.3, 1.2]
    lo, hi = tree.q_lower[6:], tree.q_upper[6:]
    q[6:] = lo + rng.uniform(0.1, 0.9, len(lo)) * (hi - lo)
    world = PybulletWorld()
    try:
        hand = load_hand(world, tree, q)
        c = world.client
        assert len(hand.joints) == tree.dof - 6 and len(hand.links) == tree.n_links
        got_q = [s[0] for s in pb.getJointStates(hand.body, list(hand.joints),
                                                 physicsClientId=c)]
        np.testing.assert_allclose(got_q, q[6:], atol=1e-12)
        want = tree.link_transforms(q)
        for i, link in enumerate(hand.links):
            # Centre-of-mass frames keep double precision (urdf.py's docstring).
            if link < 0:
                com = pb.getBasePositionAndOrientation(hand.body, physicsClientId=c)
                local = pb.getDynamicsInfo(hand.body, -1, physicsClientId=c)[3:5]
            else:
                s = pb.getLinkState(hand.body, link, computeForwardKinematics=1,
                                    physicsClientId=c)
                com, local = s[0:2], s[2:4]
            # (pybullet's multiplyTransforms rounds to about 1e-8: compose here.)
            got = (pose_to_matrix(np.array([*com[0], *com[1]]))
                   @ np.linalg.inv(pose_to_matrix(np.array([*local[0], *local[1]]))))
            np.testing.assert_allclose(got, want[i], atol=1e-9, err_msg=tree.link_names[i])
    finally:
        world.close()


@pytest.mark.parametrize(("change", "message"), [
    ({"q": np.zeros(7)}, "q must be 8 finite numbers"),
    ({"q": np.full(8, np.nan)}, "q must be 8 finite numbers"),
    ({"mass": 0.0}, "mass must be a finite number > 0"),
    ({"mass": -1.0}, "mass must be a finite number > 0"),
    ({"mu": float("inf")}, "mu must be a finite number > 0"),
    ({"object_mesh": "open"}, "object_mesh must be a watertight"),
    ({"contact_points": POLES}, "pass contact_points with contact_links"),
    ({"contact_points": POLES, "contact_links": FINGERS[:1]}, "one link per contact point"),
    ({"contact_points": POLES, "contact_links": FINGERS, "contact_normals": np.zeros((2, 3))},
     "contact_normals must be (M, 3)"),
])
def test_bad_input_says_what_to_pass(panda, sphere, change, message):
    tree, touch = panda
    kw = {"tree": tree, "q": _q(tree, touch), "object_mesh": sphere, "mass": MASS, "mu": MU}
    kw.update(change)
    if kw["object_mesh"] == "open":
        kw["object_mesh"] = trimesh.Trimesh(sphere.vertices, sphere.faces[:-3], process=False)
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        hold_test(**kw)


def test_bad_settings_and_poses_are_refused():
    with pytest.raises(ValueError, match=r"HoldTestConfig\.physics_hz must be a finite number > 0"):
        HoldTestConfig(physics_hz=0.0)
    with pytest.raises(ValueError, match=r"HoldTestConfig\.squeeze_m must be a finite number >= 0"):
        HoldTestConfig(squeeze_m=-1e-3)
    with pytest.raises(ValueError, match="cfg must be a HoldTestConfig"):
        hold_test(panda_hand(), np.zeros(8), trimesh.creation.box(), 1.0, 0.5, cfg={})
    with pytest.raises(ValueError, match="reference must be a finite"):
        judge_track(np.zeros(6), np.zeros((1, 7)), 0.05, 15.0)


def test_the_open_three_finger_hand_drops_the_sweep_sphere():
    # The sweep's start from above (0.12 m, 90 deg): open fingers round a 1 kg
    # sphere they do not hold. A hold test that passed this would pass anything.
    from contactbench.geometry.assets.grasp import make_grasp_sphere
    from contactbench.reproduce.ipcc import sphere_start

    tree = three_finger_gripper()
    ball = make_grasp_sphere()
    ball.apply_translation(-ball.bounds.mean(axis=0))
    res = hold_test(tree, sphere_start(tree, 0.12, 90.0), ball, 1.0, 0.7)
    assert not res.held and res.failed_phase == "squeeze"
    assert res.reason.endswith("during squeeze")  # it rolls out or falls
