"""Closest-point queries against brute force, and point clouds against their meshes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from contactbench.geometry.pointcloud import PointCloud, farthest_point_sampling, surface_points
from contactbench.geometry.queries import closest_points, closest_points_disturbed, penetration
from contactbench.geometry.sdf import build_sdf
from contactbench.geometry.transforms import pose_disturbances, rotvec_to_quat, transform_points


@pytest.fixture(scope="module")
def slab():
    """A 0.3 x 0.3 x 0.05 m slab with its top at z = 0, and its SDF."""
    mesh = trimesh.creation.box(extents=[0.3, 0.3, 0.05])
    mesh.apply_translation([0, 0, -0.025])
    # Padding covers every query below, so no value comes from the outside-box bound.
    return mesh, build_sdf(mesh, 4e-3, padding=0.08, cache=False)


@pytest.fixture(scope="module")
def cube_cloud() -> PointCloud:
    return surface_points(trimesh.creation.box(extents=[0.04, 0.04, 0.04]), 2e-3, seed=0)


def _random_poses(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    poses = np.zeros((n, 7))
    poses[:, :2] = rng.uniform(-0.05, 0.05, (n, 2))
    # Penetration stays under 15 mm, far from the slab's medial plane at -25 mm.
    poses[:, 2] = rng.uniform(0.02, 0.05, n)
    poses[:, 3:] = rotvec_to_quat(rng.normal(scale=0.8, size=(n, 3)))
    return poses


def test_closest_points_match_brute_force(slab, cube_cloud):
    _, sdf = slab
    poses = _random_poses(11, 0)
    res = closest_points(cube_cloud.points, sdf, poses)
    assert res.distance.shape == (11,) and res.point.shape == (11, 3)
    for t, pose in enumerate(poses):
        world = transform_points(pose, cube_cloud.points)
        vals = sdf.value(world)
        assert res.distance[t] == pytest.approx(vals.min(), abs=1e-12)
        # The chosen point is the lowest index within the tie tolerance.
        assert res.index[t] == np.flatnonzero(vals <= vals.min() + 1e-6)[0]
        assert np.allclose(res.point[t], cube_cloud.points[res.index[t]])
        assert np.allclose(res.point_world[t], world[res.index[t]])
        # The slab's top is the nearest face for these poses: the normal is +z,
        # and the minimum is the lowest point's height above z = 0.
        assert np.allclose(res.normal[t], [0, 0, 1], atol=1e-6)
        assert res.distance[t] == pytest.approx(world[:, 2].min(), abs=1e-5)


def test_ties_resolve_to_the_same_point_at_every_pose(slab, cube_cloud):
    _, sdf = slab
    poses = np.zeros((5, 7))
    poses[:, 1] = np.linspace(0, 0.04, 5)  # sliding flat on the floor
    poses[:, 6] = 1.0
    res = closest_points(cube_cloud.points, sdf, poses)
    assert len(set(res.index.tolist())) == 1
    assert cube_cloud.points[res.index[0], 2] == pytest.approx(-0.02)


def test_single_pose_gives_scalar_batch(slab, cube_cloud):
    _, sdf = slab
    res = closest_points(cube_cloud.points, sdf, np.array([0, 0, 0.05, 0, 0, 0, 1.0]))
    assert res.distance.shape == () and res.point.shape == (3,)
    assert float(res.distance) == pytest.approx(0.03, abs=1e-5)


def test_disturbed_query_columns(slab, cube_cloud):
    _, sdf = slab
    poses = _random_poses(4, 1)
    res = closest_points_disturbed(cube_cloud.points, sdf, poses, [1e-2, 5e-3])
    assert res.distance.shape == (4, 25)
    plain = closest_points(cube_cloud.points, sdf, poses)
    assert np.array_equal(res.distance[:, 0], plain.distance)
    expect = closest_points(cube_cloud.points, sdf, pose_disturbances(poses, 5e-3))
    assert np.array_equal(res.distance[:, 13:], expect.distance)
    # +z and -z translations move the minimum by exactly the step (flat floor).
    assert np.allclose(res.distance[:, 1 + 4] - res.distance[:, 0], 1e-2, atol=1e-6)
    assert np.allclose(res.distance[:, 1 + 5] - res.distance[:, 0], -1e-2, atol=1e-6)


def test_penetration_between_two_spheres():
    a = trimesh.creation.icosphere(subdivisions=4, radius=0.03)
    b = trimesh.creation.icosphere(subdivisions=4, radius=0.02)
    sdf_a = build_sdf(a, 1e-3, padding=0.02, cache=False)
    cloud_b = surface_points(b, 1e-3, seed=0)
    pose_a = np.array([0.1, 0.2, 0.3, *rotvec_to_quat(np.array([0.3, 0.1, 0.0]))])
    gaps = np.array([-0.004, 0.0, 0.006])
    pose_b = np.zeros((3, 7))
    pose_b[:, 0] = 0.1 + 0.05 + gaps
    pose_b[:, 1:3] = [0.2, 0.3]
    pose_b[:, 6] = 1.0
    res = penetration(sdf_a, pose_a, cloud_b.points, pose_b)
    assert np.allclose(res.distance, gaps, atol=5e-4)
    assert np.allclose(res.normal, [1, 0, 0], atol=0.05)
    # B's deepest point is its leftmost one, at A's surface shifted by the gap.
    assert np.allclose(res.point_world[:, 0], 0.1 + 0.03 + gaps, atol=2e-3)


def test_query_bad_inputs(slab, cube_cloud):
    _, sdf = slab
    with pytest.raises(ValueError, match="7"):
        closest_points(cube_cloud.points, sdf, np.zeros((3, 6)))
    with pytest.raises(ValueError, match="NaN"):
        closest_points(cube_cloud.points, sdf, np.array([0, 0, np.nan, 0, 0, 0, 1.0]))
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        closest_points(np.zeros((5, 4)), sdf, np.array([0, 0, 0, 0, 0, 0, 1.0]))
    with pytest.raises(ValueError, match="steps"):
        closest_points_disturbed(cube_cloud.points, sdf, np.array([0, 0, 0, 0, 0, 0, 1.0]), [])


# -- point clouds -------------------------------------------------------------------------

def test_surface_points_lie_on_surface_with_outward_normals():
    mesh = trimesh.creation.capsule(height=0.06, radius=0.02, count=[48, 48])
    cloud = surface_points(mesh, 1e-3, seed=0)
    _, dist, _ = trimesh.proximity.closest_point(mesh, cloud.points[:2000])
    assert dist.max() < 1e-9
    probe_out = cloud.points[:2000] + 5e-4 * cloud.normals[:2000]
    probe_in = cloud.points[:2000] - 5e-4 * cloud.normals[:2000]
    assert not mesh.contains(probe_out).any()
    assert mesh.contains(probe_in).all()
    # About one point per resolution² of area, evenly spread.
    assert 0.6 < len(cloud) / (mesh.area / 1e-6) < 1.6
    from scipy.spatial import cKDTree

    nn = cKDTree(cloud.points).query(cloud.points, k=2)[0][:, 1]
    assert 0.3e-3 < np.median(nn) < 1.2e-3
    assert nn.max() < 2.5e-3


def test_surface_points_deterministic_per_seed():
    mesh = trimesh.creation.box(extents=[0.05, 0.03, 0.02])
    a = surface_points(mesh, 2e-3, seed=7)
    b = surface_points(mesh, 2e-3, seed=7)
    c = surface_points(mesh, 2e-3, seed=8)
    assert np.array_equal(a.points, b.points) and np.array_equal(a.normals, b.normals)
    assert not np.array_equal(a.points, c.points[: len(a)]) or len(a) != len(c)


def _fps_reference(points: np.ndarray, k: int, start: int) -> np.ndarray:
    chosen = [start]
    d = np.linalg.norm(points - points[start], axis=1)
    for _ in range(k - 1):
        nxt = int(np.argmax(d))
        chosen.append(nxt)
        d = np.minimum(d, np.linalg.norm(points - points[nxt], axis=1))
    return np.array(chosen)


def test_farthest_point_sampling_matches_reference():
    pts = np.random.default_rng(0).normal(size=(3000, 3))
    idx = farthest_point_sampling(pts, 64, start=5)
    assert np.array_equal(idx, _fps_reference(pts, 64, 5))
    assert len(np.unique(idx)) == 64
    with pytest.raises(ValueError, match="k must be"):
        farthest_point_sampling(pts, 0)
    with pytest.raises(ValueError, match="k must be"):
        farthest_point_sampling(pts, 5000)


def test_point_cloud_validation():
    with pytest.raises(ValueError, match="same shape"):
        PointCloud(np.zeros((3, 3)), np.ones((2, 3)))
    with pytest.raises(ValueError, match="non-zero"):
        PointCloud(np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="resolution"):
        surface_points(trimesh.creation.box(), 0.0)
