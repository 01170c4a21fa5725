"""URDF reading and writing, and agreement of link frames with pybullet.

pybullet's ``getLinkState`` items 4 and 5 (the link frame) come back rounded
to float32; items 0 and 1 (the centre-of-mass frame) composed with the
inverse of items 2 and 3 (the local inertial frame) keep double precision,
so the comparisons below use those.
"""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from contactbench.geometry.robots import (
    ThreeFingerParams,
    base_coordinates,
    panda_hand,
    panda_urdf_path,
    parse_urdf,
    three_finger_gripper,
    to_urdf,
    tree_from_urdf,
    write_urdf,
)
from contactbench.geometry.transforms import matrix_to_quat, quat_to_matrix

PB_TOL = 1e-9


@pytest.fixture()
def client():
    cid = pb.connect(pb.DIRECT)
    yield cid
    pb.disconnect(cid)


def _matrix(pos, orn) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = quat_to_matrix(orn)
    t[:3, 3] = pos
    return t


def _pb_link_frames(body: int, cid: int) -> dict[str, np.ndarray]:
    """Every non-base link's world frame, in double precision (module docstring)."""
    out = {}
    for i in range(pb.getNumJoints(body, physicsClientId=cid)):
        name = pb.getJointInfo(body, i, physicsClientId=cid)[12].decode()
        s = pb.getLinkState(body, i, computeForwardKinematics=True, physicsClientId=cid)
        out[name] = _matrix(s[0], s[1]) @ np.linalg.inv(_matrix(s[2], s[3]))
    return out


def _joint_ids(body: int, cid: int) -> dict[str, int]:
    return {pb.getJointInfo(body, i, physicsClientId=cid)[1].decode(): i
            for i in range(pb.getNumJoints(body, physicsClientId=cid))}


def test_panda_hand_parsed():
    hand = panda_hand()
    assert hand.dof == 8
    assert hand.link_names == ["panda_hand", "panda_leftfinger", "panda_rightfinger",
                               "panda_grasptarget"]
    assert hand.joint_names == ["panda_finger_joint1", "panda_finger_joint2"]
    assert [lk.mesh is not None for lk in hand.links] == [True, True, True, False]
    # The collision OBJs repeat vertices per face; merging them closes the surfaces.
    assert all(lk.mesh.metadata["repair"] == "merge" and lk.mesh.is_watertight
               for lk in hand.links[:3])
    # The right finger's mesh is the left one turned by pi about z (its URDF origin).
    left, right = hand.links[1].mesh, hand.links[2].mesh
    np.testing.assert_allclose(right.bounds[:, 1], -left.bounds[::-1, 1], atol=1e-7)
    robot = parse_urdf(panda_urdf_path())
    mimic = {j.name: j.mimic for j in robot.joints}
    assert mimic["panda_finger_joint2"] == ("panda_finger_joint1", 1.0, 0.0)


def test_panda_hand_matches_pybullet(client):
    hand = panda_hand()
    body = pb.loadURDF(str(panda_urdf_path()), useFixedBase=True, physicsClientId=client)
    ids = _joint_ids(body, client)
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(5):
        for i in range(7):  # the arm puts the hand somewhere arbitrary
            lo, hi = pb.getJointInfo(body, i, physicsClientId=client)[8:10]
            pb.resetJointState(body, i, rng.uniform(lo, hi), physicsClientId=client)
        fingers = rng.uniform(0.0, 0.04, size=2)
        for name, v in zip(hand.joint_names, fingers, strict=True):
            pb.resetJointState(body, ids[name], v, physicsClientId=client)
        frames = _pb_link_frames(body, client)
        q = np.r_[base_coordinates(frames["panda_hand"]), fingers]
        ours = hand.link_transforms(q)
        for k, name in enumerate(hand.link_names):
            worst = max(worst, np.abs(ours[k] - frames[name]).max())
    assert worst < PB_TOL


@pytest.mark.parametrize("middle", [True, False])
def test_three_finger_urdf_matches_pybullet(client, tmp_path, middle):
    params = ThreeFingerParams(middle_palm_joint=middle)
    tree = three_finger_gripper(params)
    assert tree.dof == (18 if middle else 17)
    path = to_urdf(tmp_path / "three_finger.urdf", params)
    assert len(list(tmp_path.glob("*.obj"))) == tree.n_links
    body = pb.loadURDF(str(path), physicsClientId=client)
    # The palm's centre of mass is its frame's origin, so the base pose is the palm frame.
    assert np.abs(pb.getDynamicsInfo(body, -1, physicsClientId=client)[3]).max() < 1e-15
    ids = _joint_ids(body, client)
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(5):
        q = np.r_[rng.normal(scale=0.1, size=3), rng.normal(size=3),
                  rng.uniform(tree.q_lower[6:], tree.q_upper[6:])]
        ours = tree.link_transforms(q)
        pb.resetBasePositionAndOrientation(body, ours[0, :3, 3], matrix_to_quat(ours[0, :3, :3]),
                                           physicsClientId=client)
        for name, v in zip(tree.joint_names, q[6:], strict=True):
            pb.resetJointState(body, ids[name], v, physicsClientId=client)
        frames = _pb_link_frames(body, client)
        pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=client)
        frames["palm"] = _matrix(pos, orn)
        for k, name in enumerate(tree.link_names):
            worst = max(worst, np.abs(ours[k] - frames[name]).max())
    assert worst < PB_TOL


def test_write_then_read_round_trip(tmp_path):
    tree = three_finger_gripper()
    back = tree_from_urdf(write_urdf(tree, tmp_path / "g.urdf"))
    assert back.link_names == tree.link_names and back.joint_names == tree.joint_names
    np.testing.assert_array_equal(back.q_lower, tree.q_lower)
    q = tree.neutral()
    q[:6] = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    np.testing.assert_allclose(back.link_transforms(q), tree.link_transforms(q), atol=1e-15)
    for a, b in zip(tree.links, back.links, strict=True):
        assert b.mesh.volume == pytest.approx(a.mesh.volume, rel=1e-9)


PRIMITIVES = """<robot name="prims">
  <link name="a">
    <collision><origin xyz="0 0 1" rpy="0 0 0"/><geometry><box size="0.1 0.2 0.3"/></geometry>
    </collision>
  </link>
  <link name="b"><collision><geometry><cylinder radius="0.05" length="0.2"/></geometry>
    </collision></link>
  <link name="c"><collision><geometry><sphere radius="0.05"/></geometry></collision></link>
  <link name="d"><collision><geometry><capsule radius="0.02" length="0.1"/></geometry>
    </collision></link>
  <joint name="ab" type="continuous"><parent link="a"/><child link="b"/>
    <origin xyz="0 0 0.5" rpy="0 1.5707963267948966 0"/><axis xyz="0 0 2"/></joint>
  <joint name="ac" type="prismatic"><parent link="a"/><child link="c"/>
    <limit lower="0" upper="-1"/></joint>
  <joint name="bd" type="fixed"><parent link="b"/><child link="d"/></joint>
</robot>"""


def test_primitives_and_joint_types():
    tree = tree_from_urdf(PRIMITIVES, floating_base=False)
    a, b, c, d = (tree.links[tree.link_index(n)].mesh for n in "abcd")
    np.testing.assert_allclose(a.bounds, [[-0.05, -0.1, 0.85], [0.05, 0.1, 1.15]])
    assert b.volume == pytest.approx(np.pi * 0.05**2 * 0.2, rel=2e-3)
    assert c.volume == pytest.approx(4 / 3 * np.pi * 0.05**3, rel=2e-3)
    assert d.volume == pytest.approx(np.pi * 0.02**2 * 0.1 + 4 / 3 * np.pi * 0.02**3, rel=2e-3)
    # continuous: unbounded; lower > upper: unbounded (pybullet's convention); axis normalised.
    assert np.all(np.isinf(tree.q_lower)) and np.all(np.isinf(tree.q_upper))
    np.testing.assert_array_equal(tree.joints[0].axis, [0, 0, 1])
    t = tree.link_transforms(np.array([0.0, 0.0]))
    np.testing.assert_allclose(t[tree.link_index("b")][:3, 2], [1, 0, 0], atol=1e-15)


def test_subtree_root():
    tree = tree_from_urdf(PRIMITIVES, root="b")
    assert tree.link_names == ["b", "d"] and tree.dof == 6


@pytest.mark.parametrize("text, match", [
    ("<robot name='r'><link name='a'/><link name='b'/><joint name='j' type='floating'>"
     "<parent link='a'/><child link='b'/></joint></robot>", "not supported"),
    ("<robot name='r'><link name='a'><collision><geometry><mesh filename='nope.obj'/>"
     "</geometry></collision></link></robot>", "mesh 'nope.obj' not found"),
    ("<robot name='r'><link name='a'/><link name='b'/></robot>", "2 root links"),
    ("<robot name='r'><link name='a'><collision><geometry><box size='1 2'/></geometry>"
     "</collision></link></robot>", "expected 3 finite numbers"),
    ("<robt/>", "top element must be <robot>"),
    ("<robot", "not valid XML"),
])
def test_bad_urdf_messages(text, match):
    with pytest.raises(ValueError, match=match):
        tree_from_urdf(text)


def test_bad_paths_and_names(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        parse_urdf(tmp_path / "missing.urdf")
    with pytest.raises(ValueError, match="has no link 'z'"):
        tree_from_urdf(PRIMITIVES, root="z")
    with pytest.raises(ValueError, match=r"must end in \.urdf"):
        write_urdf(three_finger_gripper(), tmp_path / "g.xml")
