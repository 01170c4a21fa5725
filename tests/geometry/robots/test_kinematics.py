"""Forward kinematics by hand, Jacobians against finite differences, limits and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from contactbench.geometry.robots import (
    Joint,
    KinematicTree,
    Link,
    base_coordinates,
    base_transform,
    panda_hand,
    three_finger_gripper,
)


def _translation(x=0.0, y=0.0, z=0.0) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = [x, y, z]
    return t


L1, L2 = 0.3, 0.2


def _planar_arm(floating: bool = False) -> KinematicTree:
    """Two revolute joints about z, links of L1 and L2 along x, and a tip frame."""
    links = (Link("base"), Link("upper"), Link("lower"), Link("tip"))
    joints = (Joint("shoulder", "revolute", 0, 1, np.eye(4), [0, 0, 1], -3.0, 3.0),
              Joint("elbow", "revolute", 1, 2, _translation(L1), [0, 0, 1], -2.5, 2.5),
              Joint("tip_fixed", "fixed", 2, 3, _translation(L2)))
    return KinematicTree(links, joints, floating_base=floating, name="arm")


@pytest.fixture(scope="module")
def hand() -> KinematicTree:
    return panda_hand()


@pytest.fixture(scope="module")
def gripper() -> KinematicTree:
    return three_finger_gripper()


def _random_q(tree: KinematicTree, rng: np.random.Generator) -> np.ndarray:
    q = np.empty(tree.dof)
    q[:3] = rng.normal(scale=0.1, size=3)
    q[3:6] = rng.normal(size=3)
    q[6:] = rng.uniform(tree.q_lower[6:], tree.q_upper[6:])
    return q


def test_planar_arm_by_hand():
    arm = _planar_arm()
    a, b = 0.7, -1.1
    t = arm.link_transforms(np.array([a, b]))
    tip = t[arm.link_index("tip")]
    expect = [L1 * np.cos(a) + L2 * np.cos(a + b), L1 * np.sin(a) + L2 * np.sin(a + b), 0.0]
    np.testing.assert_allclose(tip[:3, 3], expect, atol=1e-15)
    np.testing.assert_allclose(tip[:2, :2], [[np.cos(a + b), -np.sin(a + b)],
                                             [np.sin(a + b), np.cos(a + b)]], atol=1e-15)
    np.testing.assert_allclose(t[2, :3, 3], [L1 * np.cos(a), L1 * np.sin(a), 0.0], atol=1e-15)
    assert arm.dof == 2 and arm.joint_names == ["shoulder", "elbow"]
    # The Jacobian of the tip, by hand.
    pos, jac = arm.point_jacobian(np.array([a, b]), "lower", np.array([[L2, 0.0, 0.0]]))
    np.testing.assert_allclose(pos[0], expect, atol=1e-15)
    np.testing.assert_allclose(jac[0, :2], [[-expect[1], -L2 * np.sin(a + b)],
                                            [expect[0], L2 * np.cos(a + b)]], atol=1e-15)


def test_floating_base_moves_everything():
    arm = _planar_arm(floating=True)
    base = np.array([0.1, -0.2, 0.3, 0.4, -0.5, 0.6])
    q = np.r_[base, 0.3, 0.2]
    t = arm.link_transforms(q)
    rel = _planar_arm().link_transforms(q[6:])
    np.testing.assert_allclose(t, base_transform(base) @ rel, atol=1e-15)
    np.testing.assert_allclose(base_coordinates(t[0]), base, atol=1e-14)
    assert arm.coordinate_names[:6] == ["base_x", "base_y", "base_z", "base_rx", "base_ry",
                                        "base_rz"]


def test_prismatic_moves_along_axis(hand):
    q = np.zeros(hand.dof)
    q[6:] = [0.01, 0.03]
    t = hand.link_transforms(q)
    np.testing.assert_allclose(t[hand.link_index("panda_leftfinger"), :3, 3], [0, 0.01, 0.0584])
    np.testing.assert_allclose(t[hand.link_index("panda_rightfinger"), :3, 3],
                               [0, -0.03, 0.0584])


@pytest.mark.parametrize("name", ["hand", "gripper"])
def test_batch_equals_single(name, request):
    tree = request.getfixturevalue(name)
    rng = np.random.default_rng(3)
    qs = np.stack([_random_q(tree, rng) for _ in range(5)])
    batch = tree.link_transforms(qs)
    assert batch.shape == (5, tree.n_links, 4, 4)
    for q, t in zip(qs, batch, strict=True):
        np.testing.assert_array_equal(tree.link_transforms(q), t)


def _fd_jacobian(tree, q, link, pts, h=1e-6):
    cols = []
    for c in range(tree.dof):
        dq = np.zeros(tree.dof)
        dq[c] = h
        plus = tree.point_jacobian(q + dq, link, pts)[0]
        minus = tree.point_jacobian(q - dq, link, pts)[0]
        cols.append((plus - minus) / (2 * h))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("name", ["hand", "gripper"])
def test_jacobian_matches_finite_differences(name, request):
    tree = request.getfixturevalue(name)
    rng = np.random.default_rng(7)
    for trial in range(3):
        q = _random_q(tree, rng)
        if trial == 2:
            q[3:6] *= 3.0 / np.linalg.norm(q[3:6])  # near pi: the left Jacobian's far end
        links = rng.integers(0, tree.n_links, size=40)
        pts = rng.uniform(-0.05, 0.05, size=(40, 3))
        pos, jac = tree.point_jacobian(q, links, pts)
        fd = _fd_jacobian(tree, q, links, pts)
        assert jac.shape == (40, 3, tree.dof)
        assert np.abs(jac - fd).max() <= 1e-6 * np.abs(jac).max()
        t = tree.link_transforms(q)[links]
        np.testing.assert_allclose(pos, np.einsum("mij,mj->mi", t[:, :3, :3], pts)
                                   + t[:, :3, 3], atol=1e-15)


def test_jacobian_at_zero_rotation(gripper):
    q = gripper.neutral()
    q[3:6] = [1e-9, -2e-9, 0.0]
    pts = np.array([[0.0, 0.0, 0.02]])
    _, jac = gripper.point_jacobian(q, "finger_1_link_3", pts)
    fd = _fd_jacobian(gripper, q, "finger_1_link_3", pts)
    assert np.abs(jac - fd).max() <= 1e-6 * np.abs(jac).max()


def test_jacobian_zero_for_joints_not_on_the_path(gripper):
    q = gripper.neutral()
    _, jac = gripper.point_jacobian(q, "finger_1_link_2", np.zeros((1, 3)))
    moved = gripper.moved_by("finger_1_link_2")
    assert not np.any(jac[0][:, ~moved])
    names = np.array(gripper.coordinate_names)[moved]
    assert list(names[6:]) == ["palm_finger_1_joint", "finger_1_joint_1", "finger_1_joint_2"]


def test_limits_and_clip(hand, gripper):
    assert np.all(np.isinf(hand.q_lower[:6])) and np.all(np.isinf(hand.q_upper[:6]))
    np.testing.assert_array_equal(hand.q_lower[6:], [0.0, 0.0])
    np.testing.assert_array_equal(hand.q_upper[6:], [0.04, 0.04])
    j = gripper.coordinate_index("finger_2_joint_1")
    assert (gripper.q_lower[j], gripper.q_upper[j]) == (-0.25, 1.2218)
    q = gripper.neutral()
    assert gripper.within_limits(q)
    q[j] = 2.0  # outside its limits: allowed, and clip brings it back
    t = gripper.link_transforms(q)
    assert np.all(np.isfinite(t)) and not gripper.within_limits(q)
    clipped = gripper.clip(q)
    assert clipped[j] == 1.2218 and gripper.within_limits(clipped)
    np.testing.assert_array_equal(gripper.clip(np.stack([q, q]))[:, j], [1.2218, 1.2218])
    lo = hand.q_lower
    lo[:] = 0.0  # a copy: the tree's limits stay
    assert np.isinf(hand.q_lower[0])


def test_deterministic(gripper):
    rng = np.random.default_rng(11)
    q = _random_q(gripper, rng)
    pts = rng.uniform(-0.02, 0.02, size=(10, 3))
    a = gripper.point_jacobian(q, "finger_middle_link_3", pts)
    again = three_finger_gripper()
    b = again.point_jacobian(q, "finger_middle_link_3", pts)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    for la, lb in zip(gripper.links, again.links, strict=True):
        np.testing.assert_array_equal(la.mesh.vertices, lb.mesh.vertices)


# ----------------------------------------------------------------------------- bad input


def test_bad_q_messages(hand):
    with pytest.raises(ValueError, match=r"shape \(8,\) or \(B, 8\).*panda_finger_joint1"):
        hand.link_transforms(np.zeros(7))
    with pytest.raises(ValueError, match="NaN or inf"):
        hand.link_transforms(np.full(8, np.nan))
    with pytest.raises(ValueError, match="one configuration"):
        hand.point_jacobian(np.zeros((2, 8)), 0, np.zeros((1, 3)))
    with pytest.raises(ValueError, match=r"\(M, 3\)"):
        hand.point_jacobian(np.zeros(8), 0, np.zeros(3))


def test_unknown_link_messages(hand):
    with pytest.raises(ValueError, match=r"unknown link 'thumb'.*panda_leftfinger"):
        hand.link_index("thumb")
    with pytest.raises(ValueError, match="out of range"):
        hand.link_index(9)
    with pytest.raises(ValueError, match=r"\(M,\) = \(2,\) integer array"):
        hand.point_jacobian(np.zeros(8), np.array([0.0, 1.0]), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="unknown coordinate"):
        hand.coordinate_index("wrist")


def test_structure_errors():
    a, b, c = Link("a"), Link("b"), Link("c")
    with pytest.raises(ValueError, match="two parent joints"):
        KinematicTree((a, b), (Joint("j1", "fixed", 0, 1), Joint("j2", "fixed", 0, 1)))
    with pytest.raises(ValueError, match=r"not connected to the root.*cycle"):
        KinematicTree((a, b, c), (Joint("j1", "fixed", 1, 2), Joint("j2", "fixed", 2, 1)))
    with pytest.raises(ValueError, match="root link 'a' as its child"):
        KinematicTree((a, b), (Joint("j1", "fixed", 1, 0),))
    with pytest.raises(ValueError, match="has 2 links"):
        KinematicTree((a, b), (Joint("j1", "fixed", 0, 5),))
    with pytest.raises(ValueError, match="names must be unique"):
        KinematicTree((a, Link("a")), (Joint("j1", "fixed", 0, 1),))
    with pytest.raises(ValueError, match="at least one link"):
        KinematicTree((), ())


def test_joint_errors():
    with pytest.raises(ValueError, match="unit vector"):
        Joint("j", "revolute", 0, 1, np.eye(4), [0, 0, 2])
    with pytest.raises(ValueError, match="lower <= upper"):
        Joint("j", "prismatic", 0, 1, np.eye(4), [0, 0, 1], 1.0, 0.0)
    with pytest.raises(ValueError, match="kind must be one of"):
        Joint("j", "ball", 0, 1)
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(ValueError, match="rigid transform"):
        Joint("j", "fixed", 0, 1, bad)
    with pytest.raises(ValueError, match=r"trimesh\.Trimesh or None"):
        Link("l", mesh="box.obj")
