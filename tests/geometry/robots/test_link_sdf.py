"""Link SDFs: distances of points placed at known distances from box links, normals, cache."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from contactbench.geometry.robots import (
    DEFAULT_RESOLUTION_M,
    Joint,
    KinematicTree,
    Link,
    LinkSDFs,
    base_transform,
    fingertip_points,
    three_finger_gripper,
)

RES = 2e-3
HALF = np.array([0.02, 0.01, 0.03])  # half extents of the box link


def _box_tree() -> KinematicTree:
    """A floating box link, a second box 0.1 m along its x on a fixed joint, and a tool frame."""
    box = trimesh.creation.box(extents=2 * HALF)
    off = np.eye(4)
    off[:3, 3] = [0.1, 0.0, 0.0]
    links = (Link("box", box), Link("other", box.copy()), Link("tool"))
    joints = (Joint("fix", "fixed", 0, 1, off), Joint("tool_fix", "fixed", 0, 2))
    return KinematicTree(links, joints, floating_base=True, name="boxes")


@pytest.fixture(scope="module")
def boxes() -> LinkSDFs:
    return LinkSDFs(_box_tree(), RES, cache=False)


Q = np.array([0.05, -0.02, 0.1, 0.3, -0.7, 1.1])


def test_distances_along_face_normals(boxes):
    world = base_transform(Q)
    rot = world[:3, :3]
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n_local = np.zeros(3)
            n_local[axis] = sign
            # Depths up to half the smallest extent stay nearest to this face.
            d = np.array([-0.004, -0.001, 0.0, 0.002, 0.006])
            local = (HALF[axis] + d)[:, None] * n_local
            pts = local @ rot.T + world[:3, 3]
            r = boxes.distance(Q, pts)
            np.testing.assert_allclose(r.distance, d, atol=1e-6)
            assert np.all(np.sign(r.distance[d != 0]) == np.sign(d[d != 0]))
            np.testing.assert_array_equal(r.link, 0)
            np.testing.assert_allclose(r.normal, np.broadcast_to(rot @ n_local, (5, 3)),
                                       atol=1e-6)


def test_nearest_link_and_tool_frame_skipped(boxes):
    assert boxes.links == (0, 1)
    world = base_transform(Q)
    local = np.array([[0.1, 0.0, HALF[2] + 0.003], [0.0, 0.0, 0.0], [0.05, 0.0, 0.0]])
    pts = local @ world[:3, :3].T + world[:3, 3]
    r = boxes.distance(Q, pts)
    np.testing.assert_array_equal(r.link, [1, 0, 0])  # the midpoint ties: the first link
    # The midpoint is 2 cm outside both grid boxes (1 cm padding): the value there
    # is the lower bound max(d, v(p_c) - d) = 0.02 m on the true 0.03 m.
    np.testing.assert_allclose(r.distance, [0.003, -0.01, 0.02], atol=1e-6)
    per = boxes.link_distances(Q, pts)
    assert per.shape == (2, 3)
    np.testing.assert_array_equal(per.min(axis=0), r.distance)
    with pytest.raises(ValueError, match="has no mesh"):
        boxes.grid("tool")
    assert boxes.grid("other") is boxes.grids[1]


def test_far_points_are_lower_bounds(boxes):
    pts = np.array([[5.0, 0.0, 0.0], [0.0, -3.0, 1.0]])
    r = boxes.distance(np.zeros(6), pts)
    assert np.all(r.distance > 2.0) and np.all(np.isfinite(r.normal))


def test_three_finger_queries():
    tree = three_finger_gripper()
    sdfs = LinkSDFs(tree, 3e-3, cache=False)
    assert len(sdfs.links) == tree.n_links == 13
    q = tree.neutral()
    q[:6] = [0.01, 0.02, 0.03, 0.2, 0.1, -0.3]
    t = tree.link_transforms(q)
    tips = [t[tree.link_index(f"{f}_link_3")] @ np.r_[p, 1.0]
            for f, p in fingertip_points().items()]
    # Three fingertips, and a palm point 13 mm below its top face (off the medial
    # planes, where the trilinear field of a box is exact).
    palm = t[0] @ np.array([0.005, 0.0, 0.012, 1.0])
    pts = np.vstack([np.array(tips)[:, :3], palm[:3]])
    r = sdfs.distance(q, pts)
    np.testing.assert_allclose(r.distance[:3], 0.0, atol=0.3 * 3e-3)
    assert r.distance[3] == pytest.approx(-0.013, abs=1e-6)
    assert [tree.links[i].name for i in r.link] == [
        "finger_1_link_3", "finger_2_link_3", "finger_middle_link_3", "palm"]
    # Fingertip normals point along the distal phalanx, away from the finger.
    for k, f in enumerate(("finger_1", "finger_2", "finger_middle")):
        z = t[tree.link_index(f"{f}_link_3"), :3, 2]
        assert r.normal[k] @ z > 0.95


def test_default_resolution_and_cache(tmp_path):
    cube = Link("cube", trimesh.creation.box(extents=[0.01, 0.01, 0.01]))
    tree = KinematicTree((cube,), (), floating_base=True, name="cube")
    first = LinkSDFs(tree, cache=tmp_path)
    assert first.resolution == DEFAULT_RESOLUTION_M == 0.8e-3
    assert first.grids[0].resolution == 0.8e-3
    files = list(tmp_path.glob("*.npz"))
    assert len(files) == 1
    second = LinkSDFs(tree, cache=tmp_path)  # loaded, not rebuilt
    assert list(tmp_path.glob("*.npz")) == files
    np.testing.assert_array_equal(first.grids[0].values, second.grids[0].values)
    r = second.distance(np.zeros(6), np.array([[0.0, 0.0, 0.008]]))
    assert r.distance[0] == pytest.approx(0.003, abs=1e-6)


def test_bad_input(boxes):
    with pytest.raises(ValueError, match="one configuration"):
        boxes.distance(np.zeros((2, 6)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match=r"shape \(6,\) or \(B, 6\)"):
        boxes.distance(np.zeros(5), np.zeros((1, 3)))
    with pytest.raises(ValueError, match=r"points_world must have shape \(N, 3\)"):
        boxes.distance(np.zeros(6), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="no link of 'bare' has a mesh"):
        LinkSDFs(KinematicTree((Link("a"),), (), name="bare"), RES, cache=False)
    with pytest.raises(ValueError, match="KinematicTree"):
        LinkSDFs("panda", RES, cache=False)


@pytest.fixture(scope="module")
def gripper_and_cloud():
    tree = three_finger_gripper()
    sdfs = LinkSDFs(tree, 3e-3, cache=False)
    q = tree.neutral()
    q[:6] = [0.01, 0.02, 0.03, 0.2, 0.1, -0.3]
    rng = np.random.default_rng(0)
    # Points from inside the palm out to 0.4 m, so some links are near, some far.
    cloud = rng.uniform(-0.2, 0.2, (20000, 3)) + q[:3]
    return sdfs, q, cloud


def test_nearest_per_link_is_the_brute_force_argmin(gripper_and_cloud):
    sdfs, q, cloud = gripper_and_cloud
    full = sdfs.link_distances(q, cloud)
    ids, vals = sdfs.nearest_per_link(q, cloud)
    np.testing.assert_array_equal(ids, full.argmin(axis=1))
    np.testing.assert_array_equal(vals, full.min(axis=1))
    # Far from every link (the ball then holds most of the cloud): still exact.
    far = cloud + np.array([0.6, 0.0, 0.0])
    ids, _ = sdfs.nearest_per_link(q, far)
    np.testing.assert_array_equal(ids, sdfs.link_distances(q, far).argmin(axis=1))


def test_points_near_holds_every_penetrating_point(gripper_and_cloud):
    sdfs, q, cloud = gripper_and_cloud
    near = sdfs.points_near(q, cloud, 1e-3)
    inside = np.flatnonzero(sdfs.distance(q, cloud).distance < 0)
    assert len(inside) > 100 and set(inside) <= set(near.tolist())
    # And exactly the points in some link's box grown by the margin.
    t = sdfs.tree.link_transforms(q)
    box = np.zeros(len(cloud), dtype=bool)
    for i in sdfs.links:
        lo, hi = sdfs.tree.links[i].mesh.bounds
        local = (cloud - t[i, :3, 3]) @ t[i, :3, :3]
        box |= np.all((local >= lo - 1e-3) & (local <= hi + 1e-3), axis=1)
    np.testing.assert_array_equal(near, np.flatnonzero(box))
