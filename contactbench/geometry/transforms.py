"""Pose conventions: quaternions, SE(3) and SE(2) poses.

This is the one module that decides how contactbench writes rotations and
poses; other modules convert through it rather than re-deriving formulas.

Conventions
-----------
* SI units: metres and radians. All outputs are new ``float64`` arrays; inputs
  (any real numeric dtype) are never modified.
* Quaternions are ``(..., 4) float64`` in ``[qx, qy, qz, qw]`` order (scalar
  last), as in ``scipy.spatial.transform.Rotation.as_quat`` and pybullet.
  They are Hamilton quaternions: ``quat_multiply(a, b)`` rotates by ``b``
  first, then by ``a``, so ``quat_to_matrix(quat_multiply(a, b))`` equals
  ``quat_to_matrix(a) @ quat_to_matrix(b)``.
* Rotations act on column vectors: ``p_world = R @ p_body + t``.
* An SE(3) pose is ``(7,) float64`` ``[x, y, z, qx, qy, qz, qw]``: the body
  frame's origin and orientation in the parent (world) frame, i.e. the map from
  body to world coordinates. Batches are ``(T, 7)``; functions documented with
  ``(..., 7)`` accept any leading batch dims and broadcast them like numpy.
* An SE(2) pose is ``(3,) float64`` ``[x, y, theta]``: a pose in the world x-y
  plane with ``theta`` a rotation about +z. Batches are ``(T, 3)``.
* Euler angles are ``[roll, pitch, yaw]`` with the extrinsic x-y-z convention
  of pybullet's ``getQuaternionFromEuler``: ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.
* Input quaternions need not be unit length: they are normalised. A quaternion
  with norm below 1e-12 has no direction and raises ``ValueError``.
* Returned quaternions (alone or inside poses) are unit and canonical,
  ``qw >= 0``; at ``qw == 0`` the first non-zero of ``qx, qy, qz`` is made
  positive, so one rotation always gives one array. ``quat_normalize`` and
  ``quat_conjugate`` are the exceptions: they keep the input's sign, which
  matters for sign-continuous trajectories. Near ``qw = 0`` (rotations by about
  pi) the sign is still ill-conditioned, so compare rotations with
  :func:`quat_angle` or :func:`pose_distance`, not element-wise.
* Every public function checks shapes and finiteness and raises ``ValueError``
  saying what it expected and what it got. NaN and inf are rejected. The
  unchecked fast variants below are the exception.

Unchecked fast variants
-----------------------
For hot loops (env steps, feature extraction) this module also exports the
kernels of :mod:`contactbench.geometry._pose_kernels`. They skip all checks,
do not normalise or canonicalise quaternions, and keep a fixed arithmetic so
rollouts replay bit for bit:

* on ``(..., 7)`` / ``(7,)`` poses: :func:`pose_matrix` (to 4x4),
  :func:`compose`, :func:`invert`, :func:`pose` (position and rotation
  vector), :func:`integrate` (Euler step by a world twist) and
  :func:`twist_between` (its inverse);
* on ``(..., 4, 4)`` transforms: :func:`inverse`, :func:`relative`
  (``a^-1 b``), :func:`vectorize` (rotation vector and translation),
  :func:`matrix_pose` (one ``(4, 4)`` to a ``(7,)`` pose) and
  :func:`matrix_transform_points` (``(N, 3)`` points, every point under every
  transform); :func:`rotvec` on ``(..., 3, 3)`` rotation matrices;
  :func:`quat_matrix` on one quaternion, with Bullet's arithmetic (the
  simulator's poses go through it).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from contactbench.geometry._pose_kernels import (
    compose,
    integrate,
    inverse,
    invert,
    matrix_pose,
    pose,
    pose_matrix,
    quat_matrix,
    relative,
    rotvec,
    twist_between,
    vectorize,
)
from contactbench.geometry._pose_kernels import transform_points as matrix_transform_points

__all__ = [
    "DISTURBANCE_ORDER",
    "check_poses",
    "compose",
    "euler_to_quat",
    "identity_pose",
    "integrate",
    "inverse",
    "invert",
    "make_pose",
    "matrix_pose",
    "matrix_to_pose",
    "matrix_to_quat",
    "matrix_to_rotvec",
    "matrix_to_se2",
    "matrix_transform_points",
    "perturb_pose",
    "pose",
    "pose_compose",
    "pose_difference",
    "pose_distance",
    "pose_disturbances",
    "pose_inverse",
    "pose_matrix",
    "pose_to_matrix",
    "quat_angle",
    "quat_canonicalize",
    "quat_conjugate",
    "quat_inverse",
    "quat_matrix",
    "quat_multiply",
    "quat_normalize",
    "quat_rotate",
    "quat_to_euler",
    "quat_to_matrix",
    "quat_to_rotvec",
    "relative",
    "rotvec",
    "rotvec_to_matrix",
    "rotvec_to_quat",
    "se2_compose",
    "se2_inverse",
    "se2_to_matrix",
    "se2_to_se3",
    "se2_transform_points",
    "se3_to_se2",
    "split_pose",
    "transform_points",
    "twist_between",
    "vectorize",
    "wrap_angle",
    "xz_to_se3",
]

FloatArray = NDArray[np.float64]

#: Order of the 12 disturbances returned by :func:`pose_disturbances`.
DISTURBANCE_ORDER: tuple[str, ...] = (
    "+x", "-x", "+y", "-y", "+z", "-z",
    "+roll", "-roll", "+pitch", "-pitch", "+yaw", "-yaw",
)

_QUAT = "[qx, qy, qz, qw]"
_POSE = "[x, y, z, qx, qy, qz, qw]"
_SE2 = "[x, y, theta]"
_RPY = "[roll, pitch, yaw] (rad)"
_ROTVEC = "[rx, ry, rz] (axis * angle, rad)"
_DELTA = "[dx, dy, dz, rx, ry, rz] (m, rad)"

_QUAT_NORM_MIN = 1e-12
# Below this angle the rotvec <-> quaternion ratios are 0/0; their Taylor series
# are exact to double precision there.
_SMALL_ANGLE = 1e-3
# cos(pitch) below this is treated as gimbal lock: balances the 1/cos(pitch)
# error growth of roll/yaw against the O(cos(pitch)) error of fixing roll = 0.
_GIMBAL_COS = 1e-8


# --------------------------------------------------------------------------- validation


def _as_float(x: ArrayLike, name: str, expected: str) -> FloatArray:
    try:
        arr = np.asarray(x)
    except (TypeError, ValueError) as exc:  # ragged nested sequences
        raise ValueError(f"{name} must be a numeric array of shape {expected}; "
                         f"got {type(x).__name__} that is not a rectangular array") from exc
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be a real numeric array of shape {expected}; "
                         f"got dtype {arr.dtype}")
    return arr.astype(np.float64, copy=False)


def _check_finite(arr: FloatArray, name: str) -> None:
    finite = np.isfinite(arr)
    if not finite.all():
        bad = np.flatnonzero(~finite)
        idx = tuple(int(i) for i in np.unravel_index(bad[0], arr.shape))
        where = f", first at index {idx}" if idx else ""
        raise ValueError(f"{name} must be finite; got {bad.size} NaN/inf value(s){where}")


def _batch(x: ArrayLike, name: str, n: int, layout: str) -> FloatArray:
    """Validate a ``(..., n)`` array."""
    expected = f"(..., {n}) {layout}"
    arr = _as_float(x, name, expected)
    if arr.ndim == 0 or arr.shape[-1] != n:
        raise ValueError(f"{name} must have shape {expected}; got {arr.shape}")
    _check_finite(arr, name)
    return arr


def _one_or_many(x: ArrayLike, name: str, n: int, layout: str, batch: str = "T") -> FloatArray:
    """Validate an ``(n,)`` or ``(batch, n)`` array."""
    expected = f"({n},) or ({batch}, {n}) {layout}"
    arr = _as_float(x, name, expected)
    if arr.ndim not in (1, 2) or arr.shape[-1] != n:
        raise ValueError(f"{name} must have shape {expected}; got {arr.shape}")
    _check_finite(arr, name)
    return arr


def _matrices(x: ArrayLike, name: str, n: int) -> FloatArray:
    expected = f"(..., {n}, {n})"
    arr = _as_float(x, name, expected)
    if arr.ndim < 2 or arr.shape[-2:] != (n, n):
        raise ValueError(f"{name} must have shape {expected}; got {arr.shape}")
    _check_finite(arr, name)
    return arr


def _scalar(x: object, name: str, meaning: str, *, positive: bool = False) -> float:
    ok = (isinstance(x, (int, float, np.integer, np.floating))
          and not isinstance(x, (bool, np.bool_)) and np.isfinite(x))
    if not ok or (positive and not x > 0):
        kind = "positive finite float" if positive else "finite float"
        raise ValueError(f"{name} must be a {kind} ({meaning}); got {x!r}")
    return float(x)


def _atol(x: object) -> float:
    return _scalar(x, "atol", "absolute tolerance", positive=True)


def _broadcast(a: FloatArray, b: FloatArray, na: str, nb: str) -> tuple[int, ...]:
    try:
        return np.broadcast_shapes(a.shape[:-1], b.shape[:-1])
    except ValueError:
        raise ValueError(f"batch shapes of {na} {a.shape[:-1]} and {nb} {b.shape[:-1]} do not "
                         f"broadcast; got {na} {a.shape} and {nb} {b.shape}") from None


def _at(idx: tuple[int, ...]) -> str:
    return f" at batch index {idx}" if idx else ""


def _unit(q: FloatArray, name: str) -> FloatArray:
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    small = norm[..., 0] < _QUAT_NORM_MIN
    if small.any():
        idx = tuple(int(i) for i in np.argwhere(small)[0])
        where = f"{name}[{', '.join(map(str, idx))}]" if idx else name
        raise ValueError(f"{where} must hold a non-zero quaternion {_QUAT} (non-unit ones are "
                         f"normalised, a zero one has no rotation); got norm {norm[idx][0]:.3g}")
    return q / norm


def _canonical(q: FloatArray) -> FloatArray:
    w = q[..., 3]
    flip = w < 0
    tie = w == 0
    if tie.any():
        xyz = q[..., :3]
        first = np.argmax(xyz != 0, axis=-1)[..., None]
        lead = np.take_along_axis(xyz, first, axis=-1)[..., 0]
        flip = flip | (tie & (lead < 0))
    # + 0.0 turns -0.0 into 0.0 so equal rotations compare equal bit for bit.
    return np.where(flip[..., None], -q, q) + 0.0


def _quat_input(q: ArrayLike, name: str = "quaternions") -> FloatArray:
    return _unit(_batch(q, name, 4, _QUAT), name)


def _pose_input(p: ArrayLike, name: str = "poses", *, one_or_many: bool = False) -> FloatArray:
    arr = _one_or_many(p, name, 7, _POSE) if one_or_many else _batch(p, name, 7, _POSE)
    return np.concatenate([arr[..., :3], _unit(arr[..., 3:], name)], axis=-1)


# --------------------------------------------------------------------------- kernels
# Kernels take validated, unit quaternions and skip all checks.


def _mul(a: FloatArray, b: FloatArray) -> FloatArray:
    va, wa = a[..., :3], a[..., 3:]
    vb, wb = b[..., :3], b[..., 3:]
    v = wa * vb + wb * va + np.cross(va, vb)
    w = wa * wb - np.sum(va * vb, axis=-1, keepdims=True)
    return np.concatenate([v, w], axis=-1)


def _rotate(q: FloatArray, v: FloatArray) -> FloatArray:
    u, w = q[..., :3], q[..., 3:]
    uv = np.cross(u, v)
    return v + 2.0 * (w * uv + np.cross(u, uv))


def _conj(q: FloatArray) -> FloatArray:
    return q * np.array([-1.0, -1.0, -1.0, 1.0])


def _to_matrix(q: FloatArray) -> FloatArray:
    x, y, z, w = np.moveaxis(q, -1, 0)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    m = np.stack([
        1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy),
        2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx),
        2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy),
    ], axis=-1)
    return m.reshape((*q.shape[:-1], 3, 3))


def _from_matrix(m: FloatArray) -> FloatArray:
    # Shepperd's method: build from the largest of (trace, R00, R11, R22) so the
    # pivot is >= 1/4 and no candidate divides by a small number.
    r00, r01, r02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    r10, r11, r12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    r20, r21, r22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    trace = r00 + r11 + r22
    cands = np.stack([
        np.stack([1 + r00 - r11 - r22, r01 + r10, r02 + r20, r21 - r12], axis=-1),
        np.stack([r01 + r10, 1 - r00 + r11 - r22, r12 + r21, r02 - r20], axis=-1),
        np.stack([r02 + r20, r12 + r21, 1 - r00 - r11 + r22, r10 - r01], axis=-1),
        np.stack([r21 - r12, r02 - r20, r10 - r01, 1 + trace], axis=-1),
    ], axis=-2)
    pivot = np.argmax(np.stack([r00, r11, r22, trace], axis=-1), axis=-1)
    q = np.take_along_axis(cands, pivot[..., None, None], axis=-2)[..., 0, :]
    return _canonical(q / np.linalg.norm(q, axis=-1, keepdims=True))


def _norm3(v: FloatArray) -> FloatArray:
    # hypot does not underflow for tiny vectors the way sqrt(sum(v**2)) does
    return np.hypot(np.hypot(v[..., 0], v[..., 1]), v[..., 2])


def _angle(q: FloatArray) -> FloatArray:
    # atan2 keeps full precision near 0 and pi, where arccos(|w|) does not.
    return 2.0 * np.arctan2(_norm3(q[..., :3]), np.abs(q[..., 3]))


def _to_rotvec(q: FloatArray) -> FloatArray:
    q = _canonical(q)
    s = _norm3(q[..., :3])
    angle = 2.0 * np.arctan2(s, q[..., 3])
    small = angle < _SMALL_ANGLE
    a2 = angle * angle
    # angle / sin(angle / 2), with its series where both go to zero
    scale = np.where(small, 2.0 + a2 / 12.0 + 7.0 * a2 * a2 / 2880.0,
                     angle / np.where(small, 1.0, s))
    return q[..., :3] * scale[..., None]


def _from_rotvec(r: FloatArray) -> FloatArray:
    angle = np.linalg.norm(r, axis=-1)
    small = angle < _SMALL_ANGLE
    a2 = angle * angle
    # sin(angle / 2) / angle, with its series near zero
    scale = np.where(small, 0.5 - a2 / 48.0 + a2 * a2 / 3840.0,
                     np.sin(0.5 * angle) / np.where(small, 1.0, angle))
    q = np.concatenate([r * scale[..., None], np.cos(0.5 * angle)[..., None]], axis=-1)
    return _canonical(q)


def _check_rotation(m: FloatArray, name: str, atol: float) -> None:
    eye = np.eye(m.shape[-1])
    dev = np.max(np.abs(m @ np.swapaxes(m, -1, -2) - eye), axis=(-2, -1))
    det = np.linalg.det(m)
    bad = (dev > atol) | (det <= 0)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name} must be rotation matrices (R @ R.T = I within atol={atol:g}, "
                         f"det(R) = +1); got max |R @ R.T - I| = {dev[idx]:.3g} and "
                         f"det = {det[idx]:.3g}{_at(idx)}")


# --------------------------------------------------------------------------- quaternions


def quat_normalize(quaternions: ArrayLike) -> FloatArray:
    """Scale quaternions to unit norm, keeping their sign.

    Parameters
    ----------
    quaternions : (..., 4) float64
        ``[qx, qy, qz, qw]``, any non-zero norm.

    Returns
    -------
    (..., 4) float64
        Unit quaternions, same sign as the input (not canonicalised).

    Raises
    ------
    ValueError
        Wrong shape, non-finite values, or a quaternion with norm < 1e-12.
    """
    return _quat_input(quaternions)


def quat_canonicalize(quaternions: ArrayLike) -> FloatArray:
    """Normalise quaternions and flip them to the canonical sign ``qw >= 0``.

    ``q`` and ``-q`` are the same rotation; the canonical one has ``qw > 0``, or
    at ``qw == 0`` a positive first non-zero among ``qx, qy, qz``.

    Parameters
    ----------
    quaternions : (..., 4) float64
        ``[qx, qy, qz, qw]``, any non-zero norm.

    Returns
    -------
    (..., 4) float64
        Unit canonical quaternions.
    """
    return _canonical(_quat_input(quaternions))


def quat_conjugate(quaternions: ArrayLike) -> FloatArray:
    """Conjugate ``[-qx, -qy, -qz, qw]`` of the normalised quaternions.

    Unlike :func:`quat_inverse` the result is not canonicalised: it keeps the
    input's sign of ``qw``, so a sign-continuous sequence stays continuous.

    Parameters
    ----------
    quaternions : (..., 4) float64
        ``[qx, qy, qz, qw]``, any non-zero norm.

    Returns
    -------
    (..., 4) float64
        Unit quaternions of the inverse rotations.
    """
    return _conj(_quat_input(quaternions))


def quat_inverse(quaternions: ArrayLike) -> FloatArray:
    """Inverse rotations as unit canonical quaternions (``qw >= 0``).

    Parameters
    ----------
    quaternions : (..., 4) float64
        ``[qx, qy, qz, qw]``, any non-zero norm.

    Returns
    -------
    (..., 4) float64
        ``q^-1`` such that ``quat_multiply(q, q^-1)`` is the identity.
    """
    return _canonical(_conj(_quat_input(quaternions)))


def quat_multiply(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Hamilton product ``a ⊗ b``: rotate by ``b`` first, then by ``a``.

    Parameters
    ----------
    a, b : (..., 4) float64
        ``[qx, qy, qz, qw]``; leading dims broadcast. Normalised first.

    Returns
    -------
    (..., 4) float64
        Unit canonical quaternions with
        ``quat_to_matrix(result) == quat_to_matrix(a) @ quat_to_matrix(b)``.
    """
    qa, qb = _quat_input(a, "a"), _quat_input(b, "b")
    _broadcast(qa, qb, "a", "b")
    q = _mul(qa, qb)
    return _canonical(q / np.linalg.norm(q, axis=-1, keepdims=True))


def quat_rotate(quaternions: ArrayLike, vectors: ArrayLike) -> FloatArray:
    """Rotate vectors by quaternions, ``R(q) @ v``.

    Parameters
    ----------
    quaternions : (..., 4) float64
        ``[qx, qy, qz, qw]``, normalised first.
    vectors : (..., 3) float64
        Vectors; leading dims broadcast against those of ``quaternions``.

    Returns
    -------
    (..., 3) float64
        Rotated vectors.
    """
    q = _quat_input(quaternions)
    v = _batch(vectors, "vectors", 3, "[x, y, z]")
    _broadcast(q, v, "quaternions", "vectors")
    return _rotate(q, v)


def quat_angle(quaternions: ArrayLike) -> FloatArray:
    """Rotation angle of each quaternion.

    Parameters
    ----------
    quaternions : (..., 4) float64
        ``[qx, qy, qz, qw]``, normalised first.

    Returns
    -------
    (...,) float64
        Angle in radians, in ``[0, pi]``; accurate near both ends.
    """
    return _angle(_quat_input(quaternions))


def quat_to_matrix(quaternions: ArrayLike) -> FloatArray:
    """Rotation matrices of quaternions.

    Parameters
    ----------
    quaternions : (..., 4) float64
        ``[qx, qy, qz, qw]``, normalised first.

    Returns
    -------
    (..., 3, 3) float64
        Rotation matrices acting on column vectors.
    """
    return _to_matrix(_quat_input(quaternions))


def matrix_to_quat(matrices: ArrayLike, *, atol: float = 1e-6) -> FloatArray:
    """Quaternions of rotation matrices.

    Parameters
    ----------
    matrices : (..., 3, 3) float64
        Rotation matrices.
    atol : float
        Largest accepted ``|R @ R.T - I|`` entry; the result is renormalised,
        so matrices that are orthonormal to within ``atol`` are fine.

    Returns
    -------
    (..., 4) float64
        Unit canonical quaternions (``qw >= 0``).

    Raises
    ------
    ValueError
        Wrong shape, non-finite values, or a matrix that is not a rotation
        (not orthonormal, or a reflection with ``det < 0``).
    """
    m = _matrices(matrices, "matrices", 3)
    _check_rotation(m, "matrices", _atol(atol))
    return _from_matrix(m)


def quat_to_rotvec(quaternions: ArrayLike) -> FloatArray:
    """Rotation vectors (axis times angle) of quaternions.

    Parameters
    ----------
    quaternions : (..., 4) float64
        ``[qx, qy, qz, qw]``, normalised first.

    Returns
    -------
    (..., 3) float64
        ``axis * angle`` with ``angle`` in ``[0, pi]``. At exactly pi the sign
        of the axis follows the canonical quaternion.
    """
    return _to_rotvec(_quat_input(quaternions))


def rotvec_to_quat(rotvecs: ArrayLike) -> FloatArray:
    """Quaternions of rotation vectors.

    Parameters
    ----------
    rotvecs : (..., 3) float64
        ``axis * angle`` in radians; any norm (angles above pi wrap around).

    Returns
    -------
    (..., 4) float64
        Unit canonical quaternions (``qw >= 0``).
    """
    return _from_rotvec(_batch(rotvecs, "rotvecs", 3, _ROTVEC))


def matrix_to_rotvec(matrices: ArrayLike, *, atol: float = 1e-6) -> FloatArray:
    """Rotation vectors of rotation matrices.

    Parameters
    ----------
    matrices : (..., 3, 3) float64
        Rotation matrices (see :func:`matrix_to_quat` for ``atol``).
    atol : float
        Orthonormality tolerance.

    Returns
    -------
    (..., 3) float64
        ``axis * angle`` with ``angle`` in ``[0, pi]``.
    """
    return _to_rotvec(matrix_to_quat(matrices, atol=atol))


def rotvec_to_matrix(rotvecs: ArrayLike) -> FloatArray:
    """Rotation matrices of rotation vectors.

    Parameters
    ----------
    rotvecs : (..., 3) float64
        ``axis * angle`` in radians.

    Returns
    -------
    (..., 3, 3) float64
        Rotation matrices.
    """
    return _to_matrix(_from_rotvec(_batch(rotvecs, "rotvecs", 3, _ROTVEC)))


def euler_to_quat(rpy: ArrayLike) -> FloatArray:
    """Quaternions of extrinsic x-y-z Euler angles (pybullet's ``getQuaternionFromEuler``).

    Parameters
    ----------
    rpy : (..., 3) float64
        ``[roll, pitch, yaw]`` in radians: rotate about world x by roll, then
        world y by pitch, then world z by yaw, ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.

    Returns
    -------
    (..., 4) float64
        Unit canonical quaternions (``qw >= 0``).
    """
    e = _batch(rpy, "rpy", 3, _RPY)
    cr, cp, cy = np.moveaxis(np.cos(0.5 * e), -1, 0)
    sr, sp, sy = np.moveaxis(np.sin(0.5 * e), -1, 0)
    q = np.stack([
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ], axis=-1)
    return _canonical(q)


def quat_to_euler(quaternions: ArrayLike) -> FloatArray:
    """Extrinsic x-y-z Euler angles of quaternions (inverse of :func:`euler_to_quat`).

    Parameters
    ----------
    quaternions : (..., 4) float64
        ``[qx, qy, qz, qw]``, normalised first.

    Returns
    -------
    (..., 3) float64
        ``[roll, pitch, yaw]`` with roll and yaw in ``[-pi, pi]`` and pitch in
        ``[-pi/2, pi/2]``. At gimbal lock (``cos(pitch) < 1e-8``) roll is set to
        0 and yaw carries the whole rotation about the vertical.
    """
    q = _quat_input(quaternions)
    x, y, z, w = np.moveaxis(q, -1, 0)
    r00 = 1.0 - 2.0 * (y * y + z * z)
    r10 = 2.0 * (x * y + w * z)
    r20 = 2.0 * (x * z - w * y)
    r21 = 2.0 * (y * z + w * x)
    r22 = 1.0 - 2.0 * (x * x + y * y)
    r01 = 2.0 * (x * y - w * z)
    r11 = 1.0 - 2.0 * (x * x + z * z)
    cos_pitch = np.hypot(r00, r10)
    # atan2 rather than arcsin(-r20): arcsin loses half the digits near +-pi/2.
    pitch = np.arctan2(-r20, cos_pitch)
    lock = cos_pitch < _GIMBAL_COS
    roll = np.where(lock, 0.0, np.arctan2(r21, r22))
    yaw = np.where(lock, np.arctan2(-r01, r11), np.arctan2(r10, r00))
    return np.stack([roll, pitch, yaw], axis=-1)


# --------------------------------------------------------------------------- SE(3)


def identity_pose(shape: int | tuple[int, ...] = ()) -> FloatArray:
    """Identity poses ``[0, 0, 0, 0, 0, 0, 1]``.

    Parameters
    ----------
    shape : int or tuple of int
        Batch shape; ``()`` gives a single ``(7,)`` pose, ``T`` gives ``(T, 7)``.

    Returns
    -------
    (*shape, 7) float64
        Identity poses.
    """
    dims = shape if isinstance(shape, tuple) else (shape,)
    if not all(isinstance(d, (int, np.integer)) and not isinstance(d, bool) and d >= 0
               for d in dims):
        raise ValueError(f"shape must be a non-negative int or a tuple of them; got {shape!r}")
    out = np.zeros((*(int(d) for d in dims), 7))
    out[..., 6] = 1.0
    return out


def make_pose(position: ArrayLike, quaternion: ArrayLike) -> FloatArray:
    """Pack positions and quaternions into poses.

    Parameters
    ----------
    position : (..., 3) float64
        Origins in metres.
    quaternion : (..., 4) float64
        Orientations ``[qx, qy, qz, qw]``, normalised first; leading dims
        broadcast against those of ``position``.

    Returns
    -------
    (..., 7) float64
        Poses ``[x, y, z, qx, qy, qz, qw]`` with canonical quaternions.
    """
    t = _batch(position, "position", 3, "[x, y, z] (m)")
    q = _quat_input(quaternion, "quaternion")
    shape = _broadcast(t, q, "position", "quaternion")
    return np.concatenate([np.broadcast_to(t, (*shape, 3)),
                           np.broadcast_to(_canonical(q), (*shape, 4))], axis=-1)


def split_pose(poses: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Split poses into positions and unit canonical quaternions.

    Parameters
    ----------
    poses : (..., 7) float64
        ``[x, y, z, qx, qy, qz, qw]``.

    Returns
    -------
    position : (..., 3) float64
        Origins in metres.
    quaternion : (..., 4) float64
        Unit canonical quaternions ``[qx, qy, qz, qw]``.
    """
    p = _pose_input(poses)
    return p[..., :3].copy(), _canonical(p[..., 3:])


def pose_compose(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Compose poses, ``a ∘ b``: apply ``b`` first, then ``a``.

    If ``b`` is the pose of frame C in frame B and ``a`` that of B in A, the
    result is the pose of C in A: ``T(result) = T(a) @ T(b)``.

    Parameters
    ----------
    a, b : (..., 7) float64
        ``[x, y, z, qx, qy, qz, qw]``; leading dims broadcast, e.g. ``(7,)``
        with ``(T, 7)`` gives ``(T, 7)``.

    Returns
    -------
    (..., 7) float64
        Composed poses with canonical quaternions.
    """
    pa, pb = _pose_input(a, "a"), _pose_input(b, "b")
    _broadcast(pa, pb, "a", "b")
    qa = pa[..., 3:]
    t = pa[..., :3] + _rotate(qa, pb[..., :3])
    q = _mul(qa, pb[..., 3:])
    q = _canonical(q / np.linalg.norm(q, axis=-1, keepdims=True))
    return np.concatenate([t, q], axis=-1)


def pose_inverse(poses: ArrayLike) -> FloatArray:
    """Inverse poses: ``pose_compose(p, pose_inverse(p))`` is the identity.

    Parameters
    ----------
    poses : (..., 7) float64
        ``[x, y, z, qx, qy, qz, qw]``.

    Returns
    -------
    (..., 7) float64
        ``[-R.T @ t, q^-1]`` with canonical quaternions.
    """
    p = _pose_input(poses)
    q_inv = _conj(p[..., 3:])
    return np.concatenate([-_rotate(q_inv, p[..., :3]), _canonical(q_inv)], axis=-1)


def pose_to_matrix(poses: ArrayLike) -> FloatArray:
    """Homogeneous transforms of poses.

    Parameters
    ----------
    poses : (..., 7) float64
        ``[x, y, z, qx, qy, qz, qw]``.

    Returns
    -------
    (..., 4, 4) float64
        ``[[R, t], [0, 1]]``.
    """
    p = _pose_input(poses)
    out = np.zeros((*p.shape[:-1], 4, 4))
    out[..., :3, :3] = _to_matrix(p[..., 3:])
    out[..., :3, 3] = p[..., :3]
    out[..., 3, 3] = 1.0
    return out


def matrix_to_pose(matrices: ArrayLike, *, atol: float = 1e-6) -> FloatArray:
    """Poses of homogeneous transforms.

    Parameters
    ----------
    matrices : (..., 4, 4) float64
        ``[[R, t], [0, 1]]`` with ``R`` a rotation.
    atol : float
        Tolerance on the orthonormality of ``R`` and on the bottom row.

    Returns
    -------
    (..., 7) float64
        ``[x, y, z, qx, qy, qz, qw]`` with canonical quaternions.

    Raises
    ------
    ValueError
        Wrong shape, non-finite values, a bottom row other than
        ``[0, 0, 0, 1]``, or an ``R`` that is not a rotation.
    """
    m = _matrices(matrices, "matrices", 4)
    tol = _atol(atol)
    bottom = np.max(np.abs(m[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])), axis=-1)
    if (bottom > tol).any():
        idx = tuple(int(i) for i in np.argwhere(bottom > tol)[0])
        raise ValueError(f"matrices must be homogeneous transforms with bottom row "
                         f"[0, 0, 0, 1]; got {m[idx][3].tolist()}{_at(idx)}")
    r = m[..., :3, :3]
    _check_rotation(r, "matrices[..., :3, :3]", tol)
    return np.concatenate([m[..., :3, 3], _from_matrix(r)], axis=-1)


def transform_points(poses: ArrayLike, points: ArrayLike) -> FloatArray:
    """Map points from the body frame of each pose into its parent frame.

    Parameters
    ----------
    poses : (7,) or (T, 7) float64
        ``[x, y, z, qx, qy, qz, qw]``, body in world.
    points : (N, 3) or (3,) float64
        Points in the body frame, metres.

    Returns
    -------
    float64
        ``R @ p + t`` in the world frame, shaped ``(N, 3)`` for one pose and
        ``(T, N, 3)`` for ``T`` poses (every point under every pose); a single
        ``(3,)`` point gives ``(3,)`` or ``(T, 3)``.
    """
    p = _pose_input(poses, one_or_many=True)
    pts = _one_or_many(points, "points", 3, "[x, y, z] (m), body frame", batch="N")
    r = _to_matrix(p[..., 3:])
    pts2 = np.atleast_2d(pts)
    # (N, 3) @ (..., 3, 3) broadcasts over the poses; matmul beats einsum for large N.
    out = pts2 @ np.swapaxes(r, -1, -2) + p[..., None, :3]
    return out[..., 0, :] if pts.ndim == 1 else out


def pose_difference(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """World-frame displacement that takes pose ``a`` to pose ``b``.

    The inverse of :func:`perturb_pose`: ``perturb_pose(a, pose_difference(a, b))``
    equals ``b`` and ``pose_difference(a, perturb_pose(a, d))`` equals ``d``
    whenever the rotation part of ``d`` is shorter than pi.

    Parameters
    ----------
    a, b : (..., 7) float64
        ``[x, y, z, qx, qy, qz, qw]``; leading dims broadcast.

    Returns
    -------
    (..., 6) float64
        ``[dx, dy, dz, rx, ry, rz]``: ``t_b - t_a`` in metres and the rotation
        vector (world axes, radians, norm in ``[0, pi]``) of ``q_b ⊗ q_a^-1``.
    """
    pa, pb = _pose_input(a, "a"), _pose_input(b, "b")
    _broadcast(pa, pb, "a", "b")
    dq = _mul(pb[..., 3:], _conj(pa[..., 3:]))
    dq = dq / np.linalg.norm(dq, axis=-1, keepdims=True)
    return np.concatenate([pb[..., :3] - pa[..., :3], _to_rotvec(dq)], axis=-1)


def pose_distance(a: ArrayLike, b: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Translation distance and rotation angle between poses.

    Parameters
    ----------
    a, b : (..., 7) float64
        ``[x, y, z, qx, qy, qz, qw]``; leading dims broadcast.

    Returns
    -------
    translation : (...,) float64
        ``||t_b - t_a||`` in metres.
    angle : (...,) float64
        Angle of the relative rotation ``q_a^-1 ⊗ q_b`` in radians, in
        ``[0, pi]``; ``q`` and ``-q`` are at distance 0.
    """
    pa, pb = _pose_input(a, "a"), _pose_input(b, "b")
    _broadcast(pa, pb, "a", "b")
    dq = _mul(_conj(pa[..., 3:]), pb[..., 3:])
    return np.linalg.norm(pb[..., :3] - pa[..., :3], axis=-1), _angle(dq)


def perturb_pose(poses: ArrayLike, deltas: ArrayLike) -> FloatArray:
    """Displace poses by world-frame twists.

    Parameters
    ----------
    poses : (..., 7) float64
        ``[x, y, z, qx, qy, qz, qw]``.
    deltas : (..., 6) float64
        ``[dx, dy, dz, rx, ry, rz]``; leading dims broadcast against ``poses``.
        The translation is added in the world frame; the rotation vector is
        about world axes and composed on the left of the orientation,
        ``q' = rotvec_to_quat(r) ⊗ q``, so the body turns about axes through
        its own origin that are parallel to the world axes.

    Returns
    -------
    (..., 7) float64
        ``[t + d, exp(r) ⊗ q]`` with canonical quaternions.
    """
    p = _pose_input(poses)
    d = _batch(deltas, "deltas", 6, _DELTA)
    _broadcast(p, d, "poses", "deltas")
    q = _mul(_from_rotvec(d[..., 3:]), p[..., 3:])
    q = _canonical(q / np.linalg.norm(q, axis=-1, keepdims=True))
    t = p[..., :3] + d[..., :3]
    return np.concatenate([t, q], axis=-1)


def pose_disturbances(poses: ArrayLike, step: float,
                      rot_step: float | None = None) -> FloatArray:
    """The 12 axis-aligned disturbances of each pose (STOCS spatial-disturbance oracle).

    Each pose is moved by ``+step`` and ``-step`` along each of its 6
    coordinates, in :data:`DISTURBANCE_ORDER`:
    ``[+x, -x, +y, -y, +z, -z, +roll, -roll, +pitch, -pitch, +yaw, -yaw]``.
    Translations are along the world axes. Roll, pitch and yaw here are
    rotations by the step about the world x, y and z axes, composed on the left
    of the orientation (``q' = exp(±step * e_k) ⊗ q``, see :func:`perturb_pose`);
    they are not increments of the Euler angles.

    Parameters
    ----------
    poses : (7,) or (T, 7) float64
        ``[x, y, z, qx, qy, qz, qw]``.
    step : float
        Positive disturbance size: metres for translations, and radians for
        rotations unless ``rot_step`` is given.
    rot_step : float, optional
        Positive rotation step in radians; defaults to ``step``.

    Returns
    -------
    float64
        ``(12, 7)`` for one pose and ``(T, 12, 7)`` for ``T`` poses;
        ``out[..., k, :]`` is disturbance ``DISTURBANCE_ORDER[k]``.
    """
    p = _pose_input(poses, one_or_many=True)
    s = _scalar(step, "step", "metres; also radians unless rot_step is given", positive=True)
    r = s if rot_step is None else _scalar(rot_step, "rot_step", "radians", positive=True)
    k = np.arange(6)
    deltas = np.zeros((12, 6))
    sizes = np.array([s, s, s, r, r, r])
    deltas[2 * k, k] = sizes
    deltas[2 * k + 1, k] = -sizes
    return perturb_pose(p[..., None, :], deltas)


# --------------------------------------------------------------------------- SE(2)


def wrap_angle(theta: ArrayLike) -> FloatArray:
    """Wrap angles into ``(-pi, pi]``.

    Parameters
    ----------
    theta : (...) float64
        Angles in radians, any shape.

    Returns
    -------
    (...) float64
        Equivalent angles in ``(-pi, pi]``; angles already inside are returned
        bit-for-bit unchanged.
    """
    t = _as_float(theta, "theta", "(...)")
    _check_finite(t, "theta")
    return _wrap(t)


def _se2_input(p: ArrayLike, name: str = "poses") -> FloatArray:
    return _batch(p, name, 3, _SE2)


def _wrap(t: FloatArray) -> FloatArray:
    # Only wrap what is outside: the modulo would round tiny angles to 0.
    inside = (t > -np.pi) & (t <= np.pi)
    return np.where(inside, t, np.pi - np.mod(np.pi - t, 2.0 * np.pi))


def se2_compose(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Compose planar poses, ``a ∘ b``: apply ``b`` first, then ``a``.

    Parameters
    ----------
    a, b : (..., 3) float64
        ``[x, y, theta]``; leading dims broadcast.

    Returns
    -------
    (..., 3) float64
        ``T(result) = T(a) @ T(b)``, theta wrapped to ``(-pi, pi]``.
    """
    pa, pb = _se2_input(a, "a"), _se2_input(b, "b")
    _broadcast(pa, pb, "a", "b")
    c, s = np.cos(pa[..., 2]), np.sin(pa[..., 2])
    x = pa[..., 0] + c * pb[..., 0] - s * pb[..., 1]
    y = pa[..., 1] + s * pb[..., 0] + c * pb[..., 1]
    return np.stack([x, y, _wrap(pa[..., 2] + pb[..., 2])], axis=-1)


def se2_inverse(poses: ArrayLike) -> FloatArray:
    """Inverse planar poses.

    Parameters
    ----------
    poses : (..., 3) float64
        ``[x, y, theta]``.

    Returns
    -------
    (..., 3) float64
        ``[-R(theta).T @ t, -theta]``, theta wrapped to ``(-pi, pi]``.
    """
    p = _se2_input(poses)
    c, s = np.cos(p[..., 2]), np.sin(p[..., 2])
    x, y = p[..., 0], p[..., 1]
    return np.stack([-c * x - s * y, s * x - c * y, _wrap(-p[..., 2])], axis=-1)


def se2_to_matrix(poses: ArrayLike) -> FloatArray:
    """Homogeneous 3x3 transforms of planar poses.

    Parameters
    ----------
    poses : (..., 3) float64
        ``[x, y, theta]``.

    Returns
    -------
    (..., 3, 3) float64
        ``[[cos, -sin, x], [sin, cos, y], [0, 0, 1]]``.
    """
    p = _se2_input(poses)
    c, s = np.cos(p[..., 2]), np.sin(p[..., 2])
    out = np.zeros((*p.shape[:-1], 3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = c, -s, p[..., 0]
    out[..., 1, 0], out[..., 1, 1], out[..., 1, 2] = s, c, p[..., 1]
    out[..., 2, 2] = 1.0
    return out


def matrix_to_se2(matrices: ArrayLike, *, atol: float = 1e-6) -> FloatArray:
    """Planar poses of homogeneous 3x3 transforms.

    Parameters
    ----------
    matrices : (..., 3, 3) float64
        ``[[R, t], [0, 1]]`` with ``R`` a 2x2 rotation.
    atol : float
        Tolerance on the orthonormality of ``R`` and on the bottom row.

    Returns
    -------
    (..., 3) float64
        ``[x, y, theta]`` with theta in ``[-pi, pi]``.
    """
    m = _matrices(matrices, "matrices", 3)
    tol = _atol(atol)
    bottom = np.max(np.abs(m[..., 2, :] - np.array([0.0, 0.0, 1.0])), axis=-1)
    if (bottom > tol).any():
        idx = tuple(int(i) for i in np.argwhere(bottom > tol)[0])
        raise ValueError(f"matrices must be planar homogeneous transforms with bottom row "
                         f"[0, 0, 1]; got {m[idx][2].tolist()}{_at(idx)}")
    _check_rotation(m[..., :2, :2], "matrices[..., :2, :2]", tol)
    theta = np.arctan2(m[..., 1, 0], m[..., 0, 0])
    return np.stack([m[..., 0, 2], m[..., 1, 2], theta], axis=-1)


def se2_transform_points(poses: ArrayLike, points: ArrayLike) -> FloatArray:
    """Map planar points from the body frame of each pose into the world frame.

    Parameters
    ----------
    poses : (3,) or (T, 3) float64
        ``[x, y, theta]``, body in world.
    points : (N, 2) or (2,) float64
        Points in the body frame, metres.

    Returns
    -------
    float64
        ``R(theta) @ p + t``, shaped ``(N, 2)`` for one pose and ``(T, N, 2)``
        for ``T`` poses; a single ``(2,)`` point gives ``(2,)`` or ``(T, 2)``.
    """
    p = _one_or_many(poses, "poses", 3, _SE2)
    pts = _one_or_many(points, "points", 2, "[x, y] (m), body frame", batch="N")
    c, s = np.cos(p[..., 2]), np.sin(p[..., 2])
    r = np.stack([np.stack([c, -s], axis=-1), np.stack([s, c], axis=-1)], axis=-2)
    out = np.atleast_2d(pts) @ np.swapaxes(r, -1, -2) + p[..., None, :2]
    return out[..., 0, :] if pts.ndim == 1 else out


def se2_to_se3(poses: ArrayLike, z: float = 0.0) -> FloatArray:
    """Embed planar poses in SE(3): the x-y plane at height ``z``, theta about +z.

    Parameters
    ----------
    poses : (..., 3) float64
        ``[x, y, theta]``.
    z : float
        Height of the plane in metres.

    Returns
    -------
    (..., 7) float64
        ``[x, y, z, 0, 0, sin(theta/2), cos(theta/2)]`` (canonical, theta
        wrapped to ``(-pi, pi]`` first).
    """
    p = _se2_input(poses)
    h = _scalar(z, "z", "plane height in metres")
    half = 0.5 * _wrap(p[..., 2])
    zeros = np.zeros_like(half)
    q = _canonical(np.stack([zeros, zeros, np.sin(half), np.cos(half)], axis=-1))
    return np.concatenate([p[..., :2], np.full((*p.shape[:-1], 1), h), q], axis=-1)


def se3_to_se2(poses: ArrayLike, *, atol: float = 1e-6) -> FloatArray:
    """Project SE(3) poses that rotate only about +z onto planar poses.

    The height ``z`` is dropped. The orientation must be a rotation about +z:
    the body's z axis may tilt from world +z by at most ``atol`` radians.

    Parameters
    ----------
    poses : (..., 7) float64
        ``[x, y, z, qx, qy, qz, qw]``.
    atol : float
        Largest accepted tilt in radians.

    Returns
    -------
    (..., 3) float64
        ``[x, y, theta]`` with theta in ``(-pi, pi]``.

    Raises
    ------
    ValueError
        Bad shape or values, or a pose tilted by more than ``atol``.
    """
    p = _pose_input(poses)
    tol = _atol(atol)
    q = _canonical(p[..., 3:])
    # |(qx, qy)| = sin(tilt / 2), tilt = angle between body z and world z
    tilt = 2.0 * np.arcsin(np.minimum(np.hypot(q[..., 0], q[..., 1]), 1.0))
    if (tilt > tol).any():
        idx = tuple(int(i) for i in np.argwhere(tilt > tol)[0])
        raise ValueError(f"poses must rotate only about +z to project onto SE(2) (tilt <= "
                         f"atol={tol:g} rad); got tilt {tilt[idx]:.3g} rad{_at(idx)}")
    theta = _wrap(2.0 * np.arctan2(q[..., 2], q[..., 3]))
    return np.stack([p[..., 0], p[..., 1], theta], axis=-1)


def check_poses(poses: ArrayLike, name: str = "poses") -> FloatArray:
    """Validate a (..., 7) pose batch; return float64 with unit quaternions.

    The entry point for modules that take poses and pass them to compiled
    kernels, so every caller gets the same error messages.
    """
    return _pose_input(poses, name)


def xz_to_se3(poses: ArrayLike) -> FloatArray:
    """Poses in the vertical x-z plane, ``(..., 3) [x, z, theta]``, as SE(3) ``(..., 7)``.

    For planar problems under gravity (2-D STOCS): y is the normal of the
    plane and ``theta`` turns counter-clockwise seen with x to the right and
    z up, i.e. a rotation by ``theta`` about **-y**.
    """
    p = _batch(poses, "poses", 3, "[x, z, theta]")
    half = 0.5 * p[..., 2]
    quat = np.stack([np.zeros_like(half), -np.sin(half), np.zeros_like(half), np.cos(half)],
                    axis=-1)
    pos = np.stack([p[..., 0], np.zeros_like(half), p[..., 1]], axis=-1)
    return np.concatenate([pos, _canonical(quat)], axis=-1)
