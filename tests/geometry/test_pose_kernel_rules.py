"""The unchecked pose kernels of contactbench.geometry._pose_kernels: edge rules.

Beside test_transforms.py: Bullet's quaternion matrix, the small-angle and near-pi
branches of the rotation-vector kernel, float64 arithmetic whatever the input dtype,
quaternion renormalisation in ``integrate``. References are scipy or worked by hand. Fast
as plain Python too (the mutation run strips the @njit and sets NUMBA_DISABLE_JIT=1).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from contactbench.geometry import _pose_kernels as P


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _skew(v) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def test_quat_matrix_rotates_by_the_normalised_quaternion():
    # q = (0, 0, 1, 1): |q|^2 = 2, so s = 1 and the matrix is 90 degrees about z, exactly.
    np.testing.assert_array_equal(P.quat_matrix([0.0, 0.0, 1.0, 1.0]),
                                  [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    # Any scale: R = I + s (w [v]x + [v]x^2) with s = 2 / |q|^2 (Rodrigues, by quaternion).
    rng = np.random.default_rng(11)
    for scale in (0.5, 1.0, 1.3, 2.0):
        q = _unit(rng.normal(size=4)) * scale
        k = _skew(q[:3])
        ref = np.eye(3) + 2.0 / (q @ q) * (q[3] * k + k @ k)
        got = P.quat_matrix(q)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-14)
        np.testing.assert_allclose(got, Rotation.from_quat(q).as_matrix(), rtol=0, atol=1e-14)


@pytest.mark.parametrize("r", [[2e-8, -3e-8, 6e-8], [0.0, 5e-9, 0.0], [0.0, 0.0, -4e-7]])
def test_rotvec_kernel_below_1e_6_takes_half_the_skew_part(r):
    # sin(angle) < 1e-6 and cos > 0: (m - m^T) / 2 holds sin(angle) * axis, i.e. the rotation
    # vector to within angle^3 / 6. The kernel's output is np.empty, and numpy hands a just
    # freed block of the same size back (scipy's copy of r, here), so a NaN block is freed
    # first: a component the kernel failed to write shows as NaN instead of r by luck.
    m = Rotation.from_rotvec(r).as_matrix()
    np.full(3, np.nan)
    np.testing.assert_allclose(P.rotvec(m), r, rtol=0, atol=1e-15)


_PI_AXES = [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -1, 0], [1, 0, -1], [0, 1, -1],
            [0.6, -0.56, -0.57], [-0.2, 0.9, 0.3]]


@pytest.mark.parametrize("axis", _PI_AXES)
def test_rotvec_kernel_at_pi_gives_a_vector_of_length_pi_on_the_axis(axis):
    # At pi the skew part vanishes and the axis comes from a column of m + I; r and -r are
    # the same rotation, so check the rotation, the length and that it lies on the axis.
    a = _unit(axis)
    m = Rotation.from_rotvec(np.pi * a).as_matrix()
    got = P.rotvec(m)
    assert np.linalg.norm(got) == pytest.approx(np.pi, abs=1e-12)
    assert abs(got @ a) == pytest.approx(np.pi, abs=1e-12)
    np.testing.assert_allclose(Rotation.from_rotvec(got).as_matrix(), m, rtol=0, atol=1e-12)


@pytest.mark.parametrize("axis", [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, -1, 0], [1, 0, -1],
                                  [0, 1, -1], [0.6, -0.56, -0.57], [-0.2, 0.9, 0.3]])
def test_rotvec_kernel_just_below_pi_points_along_the_axis(axis):
    # Within 1e-6 of pi the kernel takes the column of the largest diagonal entry (the first
    # of equal ones); each axis here has that component positive, so the vector is
    # (pi - 1e-7) * axis (ties: (1, -1, 0) has m00 = m11, (1, 0, -1) m00 = m22).
    a = _unit(axis)
    r = (np.pi - 1e-7) * a
    np.testing.assert_allclose(P.rotvec(Rotation.from_rotvec(r).as_matrix()), r, rtol=0,
                               atol=1e-6)


# Dominant axis y, x or y (a tie), z; the last two need the sign flipped, and the last has
# no y component (so its skew part's y is exactly 0).
@pytest.mark.parametrize("axis", [[0, -1, 0], [1, -1, 0.5], [0.3, 0.2, -1], [-1, 0, -0.5]])
def test_rotvec_kernel_just_below_pi_is_the_input_rotation(axis):
    # Taking the axis from the non-symmetric column was 2e-7 and 1.1e-7 rad off here.
    r = (np.pi - 1e-7) * _unit(axis)
    m = Rotation.from_rotvec(r).as_matrix()
    err = (Rotation.from_matrix(m).inv() * Rotation.from_rotvec(P.rotvec(m))).magnitude()
    assert err < 1e-9


def test_pose_matrix_and_rotvec_compute_in_float64_whatever_the_input():
    p32 = np.array([[0.1, -0.2, 0.3, 0.2, -0.4, 0.1, 0.88]], dtype=np.float32)
    p32[0, 3:] /= np.linalg.norm(p32[0, 3:])
    got = P.pose_matrix(p32)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, P.pose_matrix(p32.astype(np.float64)))
    np.testing.assert_array_equal(P.pose_matrix([0, 0, 0, 0, 0, 0, 1]), np.eye(4))
    m32 = Rotation.from_rotvec([[0.3, -0.2, 0.9]]).as_matrix().astype(np.float32)
    got = P.rotvec(m32)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, P.rotvec(m32.astype(np.float64)))


def test_vectorize_of_one_transform_and_of_a_grid_of_them():
    t = np.eye(4)
    t[:3, :3] = Rotation.from_rotvec([0.1, 0.2, -0.3]).as_matrix()
    t[:3, 3] = [1.0, 2.0, 3.0]
    v = P.vectorize(t)
    assert v.shape == (6,)
    np.testing.assert_allclose(v, [0.1, 0.2, -0.3, 1.0, 2.0, 3.0], rtol=0, atol=1e-12)
    assert P.vectorize(np.broadcast_to(t, (2, 3, 4, 4))).shape == (2, 3, 6)


def test_integrate_renormalises_a_drifted_quaternion():
    # A quaternion drifted to norm 1 + 1e-6 comes back unit, and equal to the step of the
    # unit one: the product scales by the same factor that the division takes out.
    q = _unit([0.1, -0.3, 0.2, 0.9])
    twist = np.array([0.2, -0.1, 0.3, 1.5, -0.7, 0.4])
    unit = P.integrate(np.r_[0.5, 0.0, -0.5, q], twist, 0.01)
    drift = P.integrate(np.r_[0.5, 0.0, -0.5, q * (1 + 1e-6)], twist, 0.01)
    assert np.linalg.norm(drift[3:]) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(drift, unit, rtol=0, atol=1e-15)
    expected = Rotation.from_rotvec(twist[3:] * 0.01) * Rotation.from_quat(q)
    np.testing.assert_allclose(Rotation.from_quat(drift[3:]).as_matrix(),
                               expected.as_matrix(), rtol=0, atol=1e-14)


def test_integrate_takes_integer_poses_and_steps_in_float64():
    # An integer identity pose and a float32 twist: p = v dt in float64 arithmetic, exactly.
    twist = np.array([0.1, 0.2, 0.3, 0.0, 0.0, 0.0], dtype=np.float32)
    out = P.integrate([0, 0, 0, 0, 0, 0, 1], twist, 0.004)
    assert out.dtype == np.float64
    np.testing.assert_array_equal(out[:3], twist[:3].astype(np.float64) * 0.004)
    np.testing.assert_array_equal(out[3:], [0.0, 0.0, 0.0, 1.0])
