"""Tests for contactbench.geometry.transforms.

scipy's Rotation (and pybullet, where installed) serve as independent
references; explicit per-pose loops serve as references for the batched code.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from contactbench.geometry import transforms as T
from contactbench.geometry.transforms import (
    DISTURBANCE_ORDER,
    euler_to_quat,
    identity_pose,
    make_pose,
    matrix_to_pose,
    matrix_to_quat,
    matrix_to_rotvec,
    matrix_to_se2,
    perturb_pose,
    pose_compose,
    pose_difference,
    pose_distance,
    pose_disturbances,
    pose_inverse,
    pose_to_matrix,
    quat_angle,
    quat_canonicalize,
    quat_conjugate,
    quat_inverse,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_to_euler,
    quat_to_matrix,
    quat_to_rotvec,
    rotvec_to_matrix,
    rotvec_to_quat,
    se2_compose,
    se2_inverse,
    se2_to_matrix,
    se2_to_se3,
    se2_transform_points,
    se3_to_se2,
    split_pose,
    transform_points,
    wrap_angle,
)

ATOL = 1e-12


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240611)


def random_quats(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def random_poses(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.concatenate([rng.uniform(-2.0, 2.0, size=(n, 3)), random_quats(rng, n)], axis=1)


def assert_same_rotation(q1, q2, atol=1e-10) -> None:
    """q and -q are one rotation."""
    q1, q2 = np.asarray(q1), np.asarray(q2)
    err = np.minimum(np.abs(q1 - q2).max(axis=-1), np.abs(q1 + q2).max(axis=-1))
    assert np.all(err < atol), f"max quaternion mismatch {err.max():.3g}"


def assert_canonical(q) -> None:
    q = np.asarray(q)
    assert np.all(q[..., 3] >= 0.0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-14)


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# --------------------------------------------------------------------------- quaternions


def test_quat_to_matrix_matches_scipy(rng):
    q = random_quats(rng, 500)
    expected = Rotation.from_quat(q).as_matrix()
    np.testing.assert_allclose(quat_to_matrix(q), expected, atol=ATOL)
    # non-unit input is normalised, not rejected
    scaled = q * rng.uniform(0.01, 100.0, size=(500, 1))
    np.testing.assert_allclose(quat_to_matrix(scaled), expected, atol=ATOL)


def test_quat_to_matrix_known_values():
    s = np.sqrt(0.5)
    np.testing.assert_allclose(quat_to_matrix([0, 0, s, s]), rot_z(np.pi / 2), atol=ATOL)
    np.testing.assert_allclose(quat_to_matrix([1, 0, 0, 0]), rot_x(np.pi), atol=ATOL)
    np.testing.assert_array_equal(quat_to_matrix([0, 0, 0, 1]), np.eye(3))


def test_quat_to_matrix_batch_shapes(rng):
    q = random_quats(rng, 24).reshape(2, 3, 4, 4)
    m = quat_to_matrix(q)
    assert m.shape == (2, 3, 4, 3, 3)
    assert m.dtype == np.float64
    np.testing.assert_allclose(m[1, 2, 3], quat_to_matrix(q[1, 2, 3]), atol=0)
    assert quat_to_matrix(np.zeros((0, 4))).shape == (0, 3, 3)


def test_matrix_to_quat_matches_scipy_canonical(rng):
    m = Rotation.from_quat(random_quats(rng, 500)).as_matrix()
    q = matrix_to_quat(m)
    assert q.shape == (500, 4)
    assert_canonical(q)
    np.testing.assert_allclose(q, Rotation.from_matrix(m).as_quat(canonical=True), atol=1e-12)


def test_quat_matrix_round_trip(rng):
    q = random_quats(rng, 500)
    back = matrix_to_quat(quat_to_matrix(q))
    np.testing.assert_allclose(back, np.where(q[:, 3:] < 0, -q, q), atol=1e-12)
    m = quat_to_matrix(q)
    np.testing.assert_allclose(quat_to_matrix(matrix_to_quat(m)), m, atol=1e-12)


def test_matrix_to_quat_accepts_slightly_non_orthonormal(rng):
    m = Rotation.from_quat(random_quats(rng, 20)).as_matrix()
    noisy = m + rng.uniform(-1e-8, 1e-8, size=m.shape)
    assert_same_rotation(matrix_to_quat(noisy), matrix_to_quat(m), atol=1e-7)


def test_quat_multiply_matches_scipy_and_matrix_product(rng):
    a, b = random_quats(rng, 300), random_quats(rng, 300)
    ab = quat_multiply(a, b)
    assert_canonical(ab)
    expected = (Rotation.from_quat(a) * Rotation.from_quat(b)).as_quat(canonical=True)
    np.testing.assert_allclose(ab, expected, atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix(ab), quat_to_matrix(a) @ quat_to_matrix(b),
                               atol=1e-12)


def test_quat_multiply_broadcasts(rng):
    a = random_quats(rng, 5).reshape(5, 1, 4)
    b = random_quats(rng, 3)
    ab = quat_multiply(a, b)
    assert ab.shape == (5, 3, 4)
    np.testing.assert_allclose(ab[4, 2], quat_multiply(a[4, 0], b[2]), atol=0)
    assert quat_multiply(a[0, 0], b).shape == (3, 4)


def test_quat_rotate_matches_matrix(rng):
    q = random_quats(rng, 50)
    v = rng.normal(size=(50, 3))
    expected = np.einsum("nij,nj->ni", Rotation.from_quat(q).as_matrix(), v)
    np.testing.assert_allclose(quat_rotate(q, v), expected, atol=1e-12)
    assert quat_rotate(q[:, None, :], v[None, :7, :]).shape == (50, 7, 3)


def test_conjugate_and_inverse(rng):
    q = random_quats(rng, 100)
    q[:50] *= np.sign(q[:50, 3:])  # half canonical, half not
    q[50:] *= -np.sign(q[50:, 3:])
    conj = quat_conjugate(q)
    np.testing.assert_array_equal(np.sign(conj[:, 3]), np.sign(q[:, 3]))  # sign of qw kept
    np.testing.assert_allclose(conj, q * [-1, -1, -1, 1], atol=1e-15)
    inv = quat_inverse(q)
    assert_canonical(inv)
    assert_same_rotation(inv, conj)
    np.testing.assert_allclose(quat_multiply(q, inv), np.tile([0, 0, 0, 1.0], (100, 1)),
                               atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix(inv), np.swapaxes(quat_to_matrix(q), 1, 2),
                               atol=1e-12)


def test_normalize_keeps_sign_and_canonicalize_flips():
    q = np.array([[0.0, 0.0, 0.0, -2.0], [3.0, 0.0, 0.0, 4.0]])
    np.testing.assert_allclose(quat_normalize(q), [[0, 0, 0, -1], [0.6, 0, 0, 0.8]], atol=0)
    np.testing.assert_allclose(quat_canonicalize(q), [[0, 0, 0, 1], [0.6, 0, 0, 0.8]], atol=0)


def test_canonicalize_ties_at_qw_zero():
    # qw == 0: the first non-zero of qx, qy, qz decides, so the output is unique
    q = np.array([[-1.0, 0.0, 0.0, 0.0], [0.0, -0.6, 0.8, -0.0], [0.0, 0.0, -1.0, 0.0]])
    c = quat_canonicalize(q)
    np.testing.assert_array_equal(c, [[1, 0, 0, 0], [0, 0.6, -0.8, 0], [0, 0, 1, 0]])
    assert not np.signbit(c[c == 0]).any()  # no stray -0.0
    np.testing.assert_array_equal(quat_canonicalize(c), c)
    np.testing.assert_array_equal(quat_canonicalize(-c), c)


def test_inputs_are_not_modified(rng):
    q = random_quats(rng, 10) * 3.0
    p = random_poses(rng, 10)
    p[:, 3:] *= -2.0
    q0, p0 = q.copy(), p.copy()
    quat_normalize(q)
    quat_to_matrix(q)
    pose_compose(p, p)
    pose_inverse(p)
    transform_points(p, np.ones((4, 3)))
    np.testing.assert_array_equal(q, q0)
    np.testing.assert_array_equal(p, p0)


# --------------------------------------------------------------------------- rotvec


def test_rotvec_matches_scipy(rng):
    axes = rng.normal(size=(500, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    r = axes * rng.uniform(0.0, 3 * np.pi, size=(500, 1))  # includes angles above pi
    q = rotvec_to_quat(r)
    assert_canonical(q)
    np.testing.assert_allclose(q, Rotation.from_rotvec(r).as_quat(canonical=True), atol=1e-12)
    np.testing.assert_allclose(quat_to_rotvec(q), Rotation.from_quat(q).as_rotvec(), atol=1e-10)
    np.testing.assert_allclose(rotvec_to_matrix(r), Rotation.from_rotvec(r).as_matrix(),
                               atol=1e-12)
    m = Rotation.from_rotvec(r).as_matrix()
    np.testing.assert_allclose(matrix_to_rotvec(m), Rotation.from_matrix(m).as_rotvec(),
                               atol=1e-10)


def test_rotvec_round_trip_below_pi(rng):
    axes = rng.normal(size=(500, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    r = axes * rng.uniform(0.0, np.pi - 1e-6, size=(500, 1))
    np.testing.assert_allclose(quat_to_rotvec(rotvec_to_quat(r)), r, atol=1e-12)
    np.testing.assert_allclose(matrix_to_rotvec(rotvec_to_matrix(r)), r, atol=1e-9)


def test_rotvec_wraps_above_pi():
    r = np.array([0.0, 0.0, 1.5 * np.pi])
    np.testing.assert_allclose(quat_to_rotvec(rotvec_to_quat(r)), [0, 0, -0.5 * np.pi],
                               atol=1e-12)


@pytest.mark.filterwarnings("error")  # 0/0 near zero angle must not warn
@pytest.mark.parametrize("angle", [0.0, 1e-300, 1e-12, 1e-8, 1e-4, 0.999e-3, 1.001e-3])
def test_rotvec_small_angles(angle):
    axis = np.array([2.0, -3.0, 6.0]) / 7.0
    r = angle * axis
    q = rotvec_to_quat(r)
    np.testing.assert_allclose(q[:3], axis * np.sin(angle / 2), rtol=1e-14, atol=0)
    np.testing.assert_allclose(q[3], np.cos(angle / 2), rtol=1e-15)
    np.testing.assert_allclose(quat_to_rotvec(q), r, rtol=1e-13, atol=0)
    assert quat_angle(q) == pytest.approx(angle, rel=1e-13, abs=0)


@pytest.mark.parametrize("eps", [0.0, 1e-12, 1e-9, 1e-6])
def test_rotations_near_pi(eps, rng):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    for angle in (np.pi - eps, np.pi + eps):
        r = angle * axis
        m = Rotation.from_rotvec(r).as_matrix()
        q = matrix_to_quat(m)
        assert_canonical(q)
        assert_same_rotation(q, Rotation.from_rotvec(r).as_quat(), atol=1e-9)
        np.testing.assert_allclose(quat_to_matrix(q), m, atol=1e-12)
        assert quat_angle(q) == pytest.approx(np.pi - eps, abs=1e-9)
        rv = matrix_to_rotvec(m)
        assert np.linalg.norm(rv) <= np.pi
        # at exactly pi, r and -r are the same rotation
        np.testing.assert_allclose(rotvec_to_matrix(rv), m, atol=1e-9)


def test_quat_angle_range(rng):
    q = random_quats(rng, 1000)
    a = quat_angle(q)
    assert np.all((a >= 0) & (a <= np.pi))
    np.testing.assert_allclose(a, Rotation.from_quat(q).magnitude(), atol=1e-12)
    np.testing.assert_allclose(quat_angle(-q), a, atol=0)


# --------------------------------------------------------------------------- euler


def test_euler_to_quat_matches_scipy_extrinsic_xyz(rng):
    rpy = rng.uniform(-np.pi, np.pi, size=(500, 3))
    q = euler_to_quat(rpy)
    assert_canonical(q)
    np.testing.assert_allclose(q, Rotation.from_euler("xyz", rpy).as_quat(canonical=True),
                               atol=1e-12)


def test_euler_is_rz_ry_rx():
    roll, pitch, yaw = 0.3, -0.7, 2.1
    expected = rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)
    np.testing.assert_allclose(quat_to_matrix(euler_to_quat([roll, pitch, yaw])), expected,
                               atol=1e-12)


def test_quat_to_euler_matches_scipy(rng):
    q = random_quats(rng, 500)
    np.testing.assert_allclose(quat_to_euler(q), Rotation.from_quat(q).as_euler("xyz"),
                               atol=1e-9)


def test_euler_round_trip(rng):
    n = 500
    rpy = np.column_stack([rng.uniform(-np.pi, np.pi, n),
                           rng.uniform(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3, n),
                           rng.uniform(-np.pi, np.pi, n)])
    np.testing.assert_allclose(quat_to_euler(euler_to_quat(rpy)), rpy, atol=1e-10)
    q = random_quats(rng, n)
    assert_same_rotation(euler_to_quat(quat_to_euler(q)), q, atol=1e-10)


@pytest.mark.parametrize("pitch", [np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-9, -np.pi / 2 + 1e-7,
                                   np.pi / 2 - 1e-5])
def test_euler_gimbal_lock(pitch):
    q = euler_to_quat([0.4, pitch, -1.1])
    rpy = quat_to_euler(q)
    assert rpy[1] == pytest.approx(pitch, abs=1e-7)
    angle_err = quat_angle(quat_multiply(quat_inverse(q), euler_to_quat(rpy)))
    assert angle_err < 1e-7
    if abs(abs(pitch) - np.pi / 2) < 1e-12:
        assert rpy[0] == 0.0


def test_euler_matches_pybullet(rng):
    pybullet = pytest.importorskip("pybullet")
    for rpy in rng.uniform(-np.pi, np.pi, size=(20, 3)):
        assert_same_rotation(euler_to_quat(rpy), pybullet.getQuaternionFromEuler(rpy.tolist()),
                             atol=1e-6)
    for q in random_quats(rng, 20):
        np.testing.assert_allclose(quat_to_euler(q), pybullet.getEulerFromQuaternion(q.tolist()),
                                   atol=1e-6)


# --------------------------------------------------------------------------- SE(3)


def test_identity_pose():
    np.testing.assert_array_equal(identity_pose(), [0, 0, 0, 0, 0, 0, 1])
    assert identity_pose(4).shape == (4, 7)
    assert identity_pose((2, 3)).shape == (2, 3, 7)
    np.testing.assert_array_equal(pose_to_matrix(identity_pose(3)), np.tile(np.eye(4), (3, 1, 1)))


def test_make_and_split_pose(rng):
    t = rng.normal(size=(6, 3))
    q = -np.abs(random_quats(rng, 6)) * 2.0
    p = make_pose(t, q)
    assert p.shape == (6, 7)
    assert_canonical(p[:, 3:])
    t2, q2 = split_pose(p)
    np.testing.assert_array_equal(t2, t)
    assert_same_rotation(q2, q / 2.0)
    assert make_pose(t, q[0]).shape == (6, 7)


def test_pose_to_matrix_matches_scipy(rng):
    p = random_poses(rng, 100)
    m = pose_to_matrix(p)
    assert m.shape == (100, 4, 4)
    np.testing.assert_allclose(m[:, :3, :3], Rotation.from_quat(p[:, 3:]).as_matrix(), atol=ATOL)
    np.testing.assert_array_equal(m[:, :3, 3], p[:, :3])
    np.testing.assert_array_equal(m[:, 3], np.tile([0, 0, 0, 1.0], (100, 1)))


def test_pose_matrix_round_trip(rng):
    p = random_poses(rng, 100)
    back = matrix_to_pose(pose_to_matrix(p))
    np.testing.assert_allclose(back[:, :3], p[:, :3], atol=ATOL)
    assert_canonical(back[:, 3:])
    assert_same_rotation(back[:, 3:], p[:, 3:], atol=1e-12)
    m = pose_to_matrix(p).reshape(10, 10, 4, 4)
    assert matrix_to_pose(m).shape == (10, 10, 7)


def test_pose_compose_is_matrix_product(rng):
    a, b = random_poses(rng, 200), random_poses(rng, 200)
    ab = pose_compose(a, b)
    assert_canonical(ab[:, 3:])
    np.testing.assert_allclose(pose_to_matrix(ab), pose_to_matrix(a) @ pose_to_matrix(b),
                               atol=1e-12)
    # independent reference: scipy for the rotation part
    ra, rb = Rotation.from_quat(a[:, 3:]), Rotation.from_quat(b[:, 3:])
    np.testing.assert_allclose(ab[:, :3], a[:, :3] + ra.apply(b[:, :3]), atol=1e-12)
    np.testing.assert_allclose(ab[:, 3:], (ra * rb).as_quat(canonical=True), atol=1e-12)


def test_pose_compose_associative_and_identity(rng):
    a, b, c = (random_poses(rng, 50) for _ in range(3))
    np.testing.assert_allclose(pose_compose(pose_compose(a, b), c),
                               pose_compose(a, pose_compose(b, c)), atol=1e-12)
    np.testing.assert_allclose(pose_compose(identity_pose(), a), make_pose(a[:, :3], a[:, 3:]),
                               atol=1e-15)


def test_pose_compose_broadcasting(rng):
    a = random_poses(rng, 4)
    b = random_poses(rng, 3)
    assert pose_compose(a[0], b).shape == (3, 7)
    assert pose_compose(a, b[0]).shape == (4, 7)
    grid = pose_compose(a[:, None, :], b[None, :, :])
    assert grid.shape == (4, 3, 7)
    np.testing.assert_allclose(grid[2, 1], pose_compose(a[2], b[1]), atol=0)


def test_pose_inverse(rng):
    p = random_poses(rng, 200)
    inv = pose_inverse(p)
    assert_canonical(inv[:, 3:])
    np.testing.assert_allclose(pose_to_matrix(inv), np.linalg.inv(pose_to_matrix(p)), atol=1e-12)
    ident = np.tile(identity_pose(), (200, 1))
    np.testing.assert_allclose(pose_compose(p, inv), ident, atol=1e-12)
    np.testing.assert_allclose(pose_compose(inv, p), ident, atol=1e-12)
    np.testing.assert_allclose(pose_inverse(inv), make_pose(p[:, :3], p[:, 3:]), atol=1e-12)


def test_transform_points_single_pose(rng):
    p = random_poses(rng, 1)[0]
    pts = rng.normal(size=(40, 3))
    out = transform_points(p, pts)
    assert out.shape == (40, 3)
    r = Rotation.from_quat(p[3:]).as_matrix()
    expected = np.array([r @ x + p[:3] for x in pts])
    np.testing.assert_allclose(out, expected, atol=1e-12)
    assert transform_points(p, pts[0]).shape == (3,)
    np.testing.assert_allclose(transform_points(p, pts[0]), expected[0], atol=1e-12)


def test_transform_points_batch_of_poses(rng):
    poses = random_poses(rng, 6)
    pts = rng.normal(size=(25, 3))
    out = transform_points(poses, pts)
    assert out.shape == (6, 25, 3)
    for t in range(6):
        r = Rotation.from_quat(poses[t, 3:]).as_matrix()
        np.testing.assert_allclose(out[t], pts @ r.T + poses[t, :3], atol=1e-12)
        np.testing.assert_allclose(out[t], transform_points(poses[t], pts), atol=0)
    assert transform_points(poses, pts[0]).shape == (6, 3)
    assert transform_points(poses, np.zeros((0, 3))).shape == (6, 0, 3)


def test_transform_points_agrees_with_compose(rng):
    a, b = random_poses(rng, 1)[0], random_poses(rng, 1)[0]
    pts = rng.normal(size=(10, 3))
    np.testing.assert_allclose(transform_points(pose_compose(a, b), pts),
                               transform_points(a, transform_points(b, pts)), atol=1e-12)
    np.testing.assert_allclose(transform_points(pose_inverse(a), transform_points(a, pts)), pts,
                               atol=1e-12)


def test_pose_distance_known_values():
    a = identity_pose()
    b = make_pose([3.0, 4.0, 0.0], rotvec_to_quat([0.0, 0.0, 0.25]))
    trans, ang = pose_distance(a, b)
    assert trans == pytest.approx(5.0)
    assert ang == pytest.approx(0.25, abs=1e-15)
    # q and -q are the same orientation
    p = make_pose([1.0, 2.0, 3.0], [0.1, 0.2, 0.3, 0.9])
    neg = np.concatenate([p[:3], -p[3:]])
    trans, ang = pose_distance(p, neg)
    assert trans == 0.0
    assert ang == 0.0


@pytest.mark.parametrize("angle", [1e-12, 1e-8, 0.5, np.pi - 1e-6, np.pi - 1e-12, np.pi])
def test_pose_distance_angle_edges(angle, rng):
    a = random_poses(rng, 1)[0]
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    b = perturb_pose(a, np.concatenate([np.zeros(3), angle * axis]))
    trans, ang = pose_distance(a, b)
    assert trans == 0.0
    assert ang == pytest.approx(angle, rel=1e-9, abs=1e-12)
    assert pose_distance(b, a)[1] == pytest.approx(angle, rel=1e-9, abs=1e-12)


def test_pose_distance_above_pi_wraps(rng):
    a = identity_pose()
    b = make_pose([0, 0, 0], rotvec_to_quat([0.0, 1.5 * np.pi, 0.0]))
    assert pose_distance(a, b)[1] == pytest.approx(0.5 * np.pi)


def test_pose_distance_matches_scipy_batch(rng):
    a, b = random_poses(rng, 300), random_poses(rng, 300)
    trans, ang = pose_distance(a, b)
    assert trans.shape == ang.shape == (300,)
    np.testing.assert_allclose(trans, np.linalg.norm(b[:, :3] - a[:, :3], axis=1), atol=1e-15)
    rel = Rotation.from_quat(a[:, 3:]).inv() * Rotation.from_quat(b[:, 3:])
    np.testing.assert_allclose(ang, rel.magnitude(), atol=1e-12)
    assert pose_distance(a[0], b)[1].shape == (300,)


def test_pose_difference_inverts_perturb(rng):
    a = random_poses(rng, 100)
    axes = rng.normal(size=(100, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    d = np.concatenate([rng.normal(size=(100, 3)),
                        axes * rng.uniform(0, np.pi - 1e-3, size=(100, 1))], axis=1)
    b = perturb_pose(a, d)
    np.testing.assert_allclose(pose_difference(a, b), d, atol=1e-12)
    np.testing.assert_allclose(perturb_pose(a, pose_difference(a, b)), b, atol=1e-12)
    # the rotation is about world axes and applied on the left
    expected_r = Rotation.from_rotvec(d[:, 3:]) * Rotation.from_quat(a[:, 3:])
    np.testing.assert_allclose(b[:, 3:], expected_r.as_quat(canonical=True), atol=1e-12)


# --------------------------------------------------------------------------- disturbances


def test_disturbance_order_constant():
    assert DISTURBANCE_ORDER == ("+x", "-x", "+y", "-y", "+z", "-z",
                                 "+roll", "-roll", "+pitch", "-pitch", "+yaw", "-yaw")


def test_pose_disturbances_shapes(rng):
    assert pose_disturbances(identity_pose(), 0.01).shape == (12, 7)
    assert pose_disturbances(random_poses(rng, 5), 0.01).shape == (5, 12, 7)
    assert pose_disturbances(random_poses(rng, 1), 0.01).shape == (1, 12, 7)
    assert pose_disturbances(np.zeros((0, 7)), 0.01).shape == (0, 12, 7)


def test_pose_disturbances_identity_values():
    step = 0.1
    out = pose_disturbances(identity_pose(), step)
    s, c = np.sin(step / 2), np.cos(step / 2)
    expected = np.array([
        [step, 0, 0, 0, 0, 0, 1], [-step, 0, 0, 0, 0, 0, 1],
        [0, step, 0, 0, 0, 0, 1], [0, -step, 0, 0, 0, 0, 1],
        [0, 0, step, 0, 0, 0, 1], [0, 0, -step, 0, 0, 0, 1],
        [0, 0, 0, s, 0, 0, c], [0, 0, 0, -s, 0, 0, c],
        [0, 0, 0, 0, s, 0, c], [0, 0, 0, 0, -s, 0, c],
        [0, 0, 0, 0, 0, s, c], [0, 0, 0, 0, 0, -s, c],
    ])
    np.testing.assert_allclose(out, expected, atol=1e-15)


def test_pose_disturbances_order_and_magnitudes(rng):
    poses = random_poses(rng, 7)
    step, rot_step = 0.02, 0.05
    out = pose_disturbances(poses, step, rot_step=rot_step)
    diff = pose_difference(poses[:, None, :], out)  # (7, 12, 6)
    expected = np.zeros((12, 6))
    for k in range(6):
        size = step if k < 3 else rot_step
        expected[2 * k, k] = size
        expected[2 * k + 1, k] = -size
    np.testing.assert_allclose(diff, np.broadcast_to(expected, (7, 12, 6)), atol=1e-12)
    trans, ang = pose_distance(poses[:, None, :], out)
    np.testing.assert_allclose(trans[:, :6], step, rtol=1e-12)
    np.testing.assert_allclose(trans[:, 6:], 0.0, atol=0)
    np.testing.assert_allclose(ang[:, :6], 0.0, atol=1e-15)
    np.testing.assert_allclose(ang[:, 6:], rot_step, rtol=1e-9)


def test_pose_disturbances_rotate_about_world_axes(rng):
    pose = random_poses(rng, 1)[0]
    step = 0.3
    out = pose_disturbances(pose, step)
    r0 = Rotation.from_quat(pose[3:]).as_matrix()
    for k, axis_rot in enumerate((rot_x, rot_y, rot_z)):
        for sign, row in ((1, 6 + 2 * k), (-1, 7 + 2 * k)):
            world = axis_rot(sign * step) @ r0  # left: about the world axis
            body = r0 @ axis_rot(sign * step)
            got = quat_to_matrix(out[row, 3:])
            np.testing.assert_allclose(got, world, atol=1e-12)
            assert np.abs(got - body).max() > 1e-3  # the test can tell the conventions apart
            np.testing.assert_array_equal(out[row, :3], pose[:3])


def test_pose_disturbances_batch_matches_single(rng):
    poses = random_poses(rng, 4)
    out = pose_disturbances(poses, 0.01)
    for t in range(4):
        np.testing.assert_allclose(out[t], pose_disturbances(poses[t], 0.01), atol=0)


@pytest.mark.parametrize("step", [0, 0.0, -0.1, np.nan, np.inf, "0.1", None, True,
                                  np.array([0.1, 0.2])])
def test_pose_disturbances_bad_step(step):
    with pytest.raises(ValueError, match=r"step must be a positive finite float"):
        pose_disturbances(identity_pose(), step)


def test_pose_disturbances_bad_rot_step():
    with pytest.raises(ValueError, match=r"rot_step must be a positive finite float"):
        pose_disturbances(identity_pose(), 0.1, rot_step=-1.0)


def test_pose_disturbances_bad_pose_shape():
    with pytest.raises(ValueError, match=r"poses must have shape \(7,\) or \(T, 7\) "
                                         r"\[x, y, z, qx, qy, qz, qw\]; got \(2, 3, 7\)"):
        pose_disturbances(identity_pose((2, 3)), 0.1)


# --------------------------------------------------------------------------- SE(2)


def random_se2(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.column_stack([rng.uniform(-2, 2, size=(n, 2)), rng.uniform(-np.pi, np.pi, n)])


def test_wrap_angle():
    np.testing.assert_allclose(wrap_angle([3 * np.pi, -np.pi, np.pi, 7.0, -7.0, 0.5]),
                               [np.pi, np.pi, np.pi, 7.0 - 2 * np.pi, 2 * np.pi - 7.0, 0.5],
                               atol=1e-12)
    assert wrap_angle(1e-20) == 1e-20  # tiny angles are not rounded to zero
    assert wrap_angle(-1e-20) == -1e-20
    assert wrap_angle(np.zeros((2, 3))).shape == (2, 3)


def test_se2_to_matrix_and_back(rng):
    p = random_se2(rng, 100)
    m = se2_to_matrix(p)
    assert m.shape == (100, 3, 3)
    for i in range(3):
        c, s = np.cos(p[i, 2]), np.sin(p[i, 2])
        np.testing.assert_allclose(m[i], [[c, -s, p[i, 0]], [s, c, p[i, 1]], [0, 0, 1]], atol=0)
    np.testing.assert_allclose(matrix_to_se2(m), p, atol=1e-12)


def test_se2_compose_and_inverse(rng):
    a, b = random_se2(rng, 200), random_se2(rng, 200)
    ab = se2_compose(a, b)
    np.testing.assert_allclose(se2_to_matrix(ab), se2_to_matrix(a) @ se2_to_matrix(b),
                               atol=1e-12)
    assert np.all((ab[:, 2] > -np.pi) & (ab[:, 2] <= np.pi))
    inv = se2_inverse(a)
    np.testing.assert_allclose(se2_to_matrix(inv), np.linalg.inv(se2_to_matrix(a)), atol=1e-12)
    np.testing.assert_allclose(se2_compose(a, inv), np.zeros((200, 3)), atol=1e-12)
    assert se2_compose(a[0], b).shape == (200, 3)
    assert se2_compose(a[:5, None, :], b[None, :4, :]).shape == (5, 4, 3)


def test_se2_transform_points(rng):
    poses = random_se2(rng, 5)
    pts = rng.normal(size=(30, 2))
    out = se2_transform_points(poses, pts)
    assert out.shape == (5, 30, 2)
    for t in range(5):
        c, s = np.cos(poses[t, 2]), np.sin(poses[t, 2])
        r = np.array([[c, -s], [s, c]])
        np.testing.assert_allclose(out[t], pts @ r.T + poses[t, :2], atol=1e-12)
    assert se2_transform_points(poses[0], pts).shape == (30, 2)
    assert se2_transform_points(poses[0], pts[0]).shape == (2,)
    assert se2_transform_points(poses, pts[0]).shape == (5, 2)


def test_se2_consistent_with_se3_embedding(rng):
    a, b = random_se2(rng, 100), random_se2(rng, 100)
    ea, eb = se2_to_se3(a), se2_to_se3(b)
    assert ea.shape == (100, 7)
    assert_canonical(ea[:, 3:])
    # the plane is x-y, the rotation is about +z
    np.testing.assert_array_equal(ea[:, 2], 0.0)
    np.testing.assert_allclose(quat_to_matrix(ea[:, 3:]),
                               Rotation.from_euler("z", a[:, 2:]).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(se2_to_se3(se2_compose(a, b)), pose_compose(ea, eb), atol=1e-12)
    np.testing.assert_allclose(se2_to_se3(se2_inverse(a)), pose_inverse(ea), atol=1e-12)
    m2, m3 = se2_to_matrix(a), pose_to_matrix(ea)
    np.testing.assert_allclose(m3[:, :2, :2], m2[:, :2, :2], atol=1e-12)
    np.testing.assert_allclose(m3[:, :2, 3], m2[:, :2, 2], atol=0)
    pts = rng.normal(size=(20, 2))
    pts3 = np.column_stack([pts, np.zeros(20)])
    np.testing.assert_allclose(se2_transform_points(a, pts), transform_points(ea, pts3)[..., :2],
                               atol=1e-12)
    np.testing.assert_allclose(se3_to_se2(ea), a, atol=1e-12)


def test_se2_to_se3_height_and_wrap():
    e = se2_to_se3([1.0, 2.0, 2 * np.pi + 0.5], z=0.3)
    np.testing.assert_allclose(e, [1, 2, 0.3, 0, 0, np.sin(0.25), np.cos(0.25)], atol=1e-12)
    e = se2_to_se3([0.0, 0.0, np.pi])
    assert_canonical(e[3:])
    assert se3_to_se2(e)[2] == pytest.approx(np.pi)


def test_se3_to_se2_rejects_tilted_pose():
    tilted = make_pose([0, 0, 0], euler_to_quat([0.01, 0.0, 0.3]))
    with pytest.raises(ValueError, match=r"rotate only about \+z.*got tilt 0\.01 rad"):
        se3_to_se2(tilted)
    assert se3_to_se2(tilted, atol=0.02)[2] == pytest.approx(0.3, abs=1e-4)


# --------------------------------------------------------------------------- bad input

POSE = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
PTS = np.zeros((4, 3))

BAD_SHAPES = [
    (lambda: transform_points(np.zeros(5), PTS),
     r"poses must have shape \(7,\) or \(T, 7\) \[x, y, z, qx, qy, qz, qw\]; got \(5,\)"),
    (lambda: transform_points(np.zeros((2, 3, 7)), PTS),
     r"poses must have shape \(7,\) or \(T, 7\) .*; got \(2, 3, 7\)"),
    (lambda: transform_points(POSE, np.zeros((4, 2))),
     r"points must have shape \(3,\) or \(N, 3\) .*; got \(4, 2\)"),
    (lambda: transform_points(POSE, np.zeros((2, 4, 3))),
     r"points must have shape \(3,\) or \(N, 3\) .*; got \(2, 4, 3\)"),
    (lambda: quat_to_matrix(np.zeros(3)),
     r"quaternions must have shape \(\.\.\., 4\) \[qx, qy, qz, qw\]; got \(3,\)"),
    (lambda: quat_to_matrix(1.0), r"quaternions must have shape \(\.\.\., 4\) .*; got \(\)"),
    (lambda: quat_multiply(np.zeros(5), [0, 0, 0, 1]), r"a must have shape \(\.\.\., 4\)"),
    (lambda: quat_rotate([0, 0, 0, 1], np.zeros(4)), r"vectors must have shape \(\.\.\., 3\)"),
    (lambda: matrix_to_quat(np.eye(4)), r"matrices must have shape \(\.\.\., 3, 3\); got \(4, 4\)"),
    (lambda: matrix_to_pose(np.eye(3)), r"matrices must have shape \(\.\.\., 4, 4\); got \(3, 3\)"),
    (lambda: rotvec_to_quat(np.zeros((2, 4))),
     r"rotvecs must have shape \(\.\.\., 3\) \[rx, ry, rz\].*; got \(2, 4\)"),
    (lambda: euler_to_quat([0.0, 0.0]),
     r"rpy must have shape \(\.\.\., 3\) \[roll, pitch, yaw\].*; got \(2,\)"),
    (lambda: pose_compose(np.zeros(6), POSE),
     r"a must have shape \(\.\.\., 7\) \[x, y, z, qx, qy, qz, qw\]; got \(6,\)"),
    (lambda: pose_inverse(np.zeros((3, 8))),
     r"poses must have shape \(\.\.\., 7\) .*; got \(3, 8\)"),
    (lambda: pose_to_matrix([1, 2, 3]), r"poses must have shape \(\.\.\., 7\) .*; got \(3,\)"),
    (lambda: pose_distance(POSE, np.zeros(3)), r"b must have shape \(\.\.\., 7\)"),
    (lambda: perturb_pose(POSE, np.zeros(3)),
     r"deltas must have shape \(\.\.\., 6\) \[dx, dy, dz, rx, ry, rz\]"),
    (lambda: se2_compose(np.zeros(2), np.zeros(3)),
     r"a must have shape \(\.\.\., 3\) \[x, y, theta\]; got \(2,\)"),
    (lambda: se2_transform_points(np.zeros((2, 2, 3)), np.zeros((4, 2))),
     r"poses must have shape \(3,\) or \(T, 3\) \[x, y, theta\]; got \(2, 2, 3\)"),
    (lambda: se2_transform_points(np.zeros(3), np.zeros((4, 3))),
     r"points must have shape \(2,\) or \(N, 2\) .*; got \(4, 3\)"),
    (lambda: se2_to_se3(POSE), r"poses must have shape \(\.\.\., 3\) \[x, y, theta\]; got \(7,\)"),
    (lambda: matrix_to_se2(np.eye(4)), r"matrices must have shape \(\.\.\., 3, 3\)"),
    (lambda: pose_compose(np.tile(POSE, (3, 1)), np.tile(POSE, (4, 1))),
     r"batch shapes of a \(3,\) and b \(4,\) do not broadcast"),
    (lambda: quat_to_matrix("abcd"), r"quaternions must be a real numeric array .*got dtype"),
    (lambda: quat_to_matrix([[1, 2, 3, 4], [1, 2]]),
     r"quaternions must be a numeric array of shape \(\.\.\., 4\).*not a rectangular array"),
    (lambda: quat_to_matrix(np.array([1, 0, 0, 1j])), r"got dtype complex128"),
    (lambda: identity_pose(-1), r"shape must be a non-negative int"),
    (lambda: matrix_to_quat(np.eye(3), atol=-1.0), r"atol must be a positive finite float"),
]


@pytest.mark.parametrize(("call", "match"), BAD_SHAPES)
def test_bad_shapes_raise_helpful_value_error(call, match):
    with pytest.raises(ValueError, match=match):
        call()


NAN_CALLS = [
    lambda bad: quat_normalize(bad[3:]),
    lambda bad: quat_to_matrix(bad[3:]),
    lambda bad: quat_to_rotvec(bad[3:]),
    lambda bad: quat_to_euler(bad[3:]),
    lambda bad: quat_multiply(bad[3:], [0, 0, 0, 1]),
    lambda bad: rotvec_to_quat(bad[:3]),
    lambda bad: euler_to_quat(bad[:3]),
    lambda bad: pose_compose(POSE, bad),
    lambda bad: pose_inverse(bad),
    lambda bad: pose_to_matrix(bad),
    lambda bad: transform_points(bad, PTS),
    lambda bad: transform_points(POSE, np.tile(bad[:3], (4, 1))),
    lambda bad: pose_distance(bad, POSE),
    lambda bad: pose_difference(POSE, bad),
    lambda bad: pose_disturbances(bad, 0.1),
    lambda bad: se2_compose(bad[:3], [0, 0, 0]),
    lambda bad: se2_to_se3(bad[:3]),
    lambda bad: se2_transform_points(bad[:3], np.zeros((2, 2))),
    lambda bad: wrap_angle(bad),
]


@pytest.mark.parametrize("call", NAN_CALLS)
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_input_raises(call, value):
    # one bad entry in every slot the call reads
    bad = np.array([value, value, value, value, 0.0, 0.0, value])
    with pytest.raises(ValueError, match=r"must be finite; got \d+ NaN/inf value"):
        call(bad)


def test_non_finite_matrix_raises():
    m = np.eye(3)
    m[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"matrices must be finite; got 1 NaN/inf value\(s\), "
                                         r"first at index \(1, 2\)"):
        matrix_to_quat(m)
    with pytest.raises(ValueError, match=r"matrices must be finite"):
        matrix_to_pose(np.full((4, 4), np.nan))


@pytest.mark.parametrize("call", [quat_normalize, quat_canonicalize, quat_to_matrix,
                                  quat_to_rotvec, quat_to_euler, quat_angle, quat_inverse,
                                  quat_conjugate])
def test_zero_quaternion_raises(call):
    with pytest.raises(ValueError, match=r"quaternions must hold a non-zero quaternion "
                                         r"\[qx, qy, qz, qw\].*got norm 0"):
        call([0.0, 0.0, 0.0, 0.0])


def test_zero_quaternion_in_batch_names_its_index():
    poses = np.tile(POSE, (4, 1))
    poses[2, 3:] = 0.0
    with pytest.raises(ValueError, match=r"poses\[2\] must hold a non-zero quaternion"):
        transform_points(poses, PTS)
    with pytest.raises(ValueError, match=r"b\[2\] must hold a non-zero quaternion"):
        pose_compose(POSE, poses)
    with pytest.raises(ValueError, match=r"quaternion must hold a non-zero quaternion"):
        make_pose([0, 0, 0], [0, 0, 0, 1e-13])


@pytest.mark.parametrize("bad", [
    np.diag([1.0, 1.0, -1.0]),  # reflection
    2.0 * np.eye(3),  # scaled
    np.ones((3, 3)),
])
def test_non_rotation_matrix_raises(bad):
    with pytest.raises(ValueError, match=r"matrices must be rotation matrices"):
        matrix_to_quat(bad)
    with pytest.raises(ValueError, match=r"must be rotation matrices"):
        matrix_to_rotvec(bad)
    m = np.eye(4)
    m[:3, :3] = bad
    with pytest.raises(ValueError, match=r"matrices\[\.\.\., :3, :3\] must be rotation"):
        matrix_to_pose(m)


def test_bad_bottom_rows_raise():
    m = np.eye(4)
    m[3, 0] = 0.5
    with pytest.raises(ValueError,
                       match=r"bottom row \[0, 0, 0, 1\]; got \[0\.5, 0\.0, 0\.0, 1\.0\]"):
        matrix_to_pose(m)
    m2 = np.tile(np.eye(3), (3, 1, 1))
    m2[1, 2, 2] = 2.0
    with pytest.raises(ValueError, match=r"bottom row \[0, 0, 1\].*at batch index \(1,\)"):
        matrix_to_se2(m2)


# --------------------------------------------------------------------------- unchecked kernels


def test_unchecked_kernels_agree_with_checked_functions(rng):
    a, b = random_poses(rng, 16), random_poses(rng, 16)
    ta, tb = T.pose_matrix(a), T.pose_matrix(b)
    np.testing.assert_allclose(ta, pose_to_matrix(a), atol=ATOL)
    np.testing.assert_allclose(T.inverse(ta), pose_to_matrix(pose_inverse(a)), atol=ATOL)
    np.testing.assert_array_equal(T.inverse(ta[3]), T.inverse(ta)[3])
    np.testing.assert_allclose(T.relative(ta, tb), np.linalg.inv(ta) @ tb, atol=1e-10)
    pts = rng.normal(size=(5, 3))
    np.testing.assert_allclose(T.matrix_transform_points(ta, pts), transform_points(a, pts),
                               atol=ATOL)
    v = T.vectorize(ta)
    np.testing.assert_allclose(v[:, 3:], a[:, :3], atol=0)
    np.testing.assert_allclose(rotvec_to_matrix(v[:, :3]), ta[:, :3, :3], atol=1e-10)
    for i in range(4):
        assert_same_rotation(T.compose(a[i], b[i])[3:], pose_compose(a[i], b[i])[3:])
        np.testing.assert_allclose(T.compose(a[i], b[i])[:3], pose_compose(a[i], b[i])[:3],
                                   atol=ATOL)
        np.testing.assert_allclose(T.pose_matrix(T.invert(a[i])),
                                   pose_to_matrix(pose_inverse(a[i])), atol=ATOL)
        np.testing.assert_array_equal(T.matrix_pose(ta[i])[:3], a[i, :3])
        assert_same_rotation(T.matrix_pose(ta[i])[3:], a[i, 3:])
    r = rng.normal(size=3)
    np.testing.assert_allclose(T.pose([1.0, 2.0, 3.0], r),
                               make_pose([1.0, 2.0, 3.0], rotvec_to_quat(r)), atol=ATOL)


def test_rotvec_kernel_near_zero_and_pi():
    for r in ([1e-9, 0.0, 0.0], [0.0, np.pi - 1e-9, 0.0], [0.3, -0.4, 1.2]):
        m = Rotation.from_rotvec(r).as_matrix()
        got = T.rotvec(m)
        np.testing.assert_allclose(rotvec_to_matrix(got), m, atol=1e-8)
        np.testing.assert_allclose(np.linalg.norm(got), np.linalg.norm(r), atol=1e-8)


def test_integrate_and_twist_between_invert_each_other(rng):
    dt = 0.004
    for p in random_poses(rng, 8):
        twist = rng.normal(size=6)
        q = T.integrate(p, twist, dt)
        np.testing.assert_allclose(q[:3], p[:3] + twist[:3] * dt, atol=ATOL)
        assert np.linalg.norm(q[3:]) == pytest.approx(1.0, abs=1e-15)
        # R <- exp(w dt) R: the rotation advances in the world frame.
        expected = rotvec_to_matrix(twist[3:] * dt) @ quat_to_matrix(p[3:])
        np.testing.assert_allclose(quat_to_matrix(q[3:]), expected, atol=1e-12)
        np.testing.assert_allclose(T.twist_between(p, q, dt), twist, atol=1e-8)
    p = random_poses(rng, 1)[0]
    np.testing.assert_array_equal(T.integrate(p, np.zeros(6), dt), p)
