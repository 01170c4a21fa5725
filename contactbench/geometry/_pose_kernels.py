"""Unchecked pose kernels for hot loops, re-exported by :mod:`contactbench.geometry.transforms`.

They work on 4x4 homogeneous transforms and (7,) poses [x, y, z, qx, qy, qz,
qw] and skip every check the public functions of ``transforms`` make (shape,
finiteness, unit quaternions): callers guarantee their inputs. Env rollouts
are compared bit for bit against recordings, so their arithmetic and its
order are part of their contract.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.spatial.transform import Rotation


@njit(cache=True)
def _pose_matrix_kernel(p):
    n = p.shape[0]
    out = np.zeros((n, 4, 4))
    for i in range(n):
        x, y, z, w = p[i, 3], p[i, 4], p[i, 5], p[i, 6]
        out[i, 0, 0] = 1 - 2 * (y * y + z * z)
        out[i, 0, 1] = 2 * (x * y - z * w)
        out[i, 0, 2] = 2 * (x * z + y * w)
        out[i, 1, 0] = 2 * (x * y + z * w)
        out[i, 1, 1] = 1 - 2 * (x * x + z * z)
        out[i, 1, 2] = 2 * (y * z - x * w)
        out[i, 2, 0] = 2 * (x * z - y * w)
        out[i, 2, 1] = 2 * (y * z + x * w)
        out[i, 2, 2] = 1 - 2 * (x * x + y * y)
        out[i, 0, 3], out[i, 1, 3], out[i, 2, 3] = p[i, 0], p[i, 1], p[i, 2]
        out[i, 3, 3] = 1.0
    return out


def pose_matrix(poses: np.ndarray) -> np.ndarray:
    """Homogeneous transforms of poses.

    Parameters
    ----------
    poses : (..., 7) float64, [x, y, z, qx, qy, qz, qw], unit quaternions

    Returns
    -------
    (..., 4, 4) float64
    """
    p = np.asarray(poses, dtype=np.float64)
    flat = np.ascontiguousarray(p.reshape(-1, 7))
    return _pose_matrix_kernel(flat).reshape(*p.shape[:-1], 4, 4)


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose (7,) of a * b for poses (7,) [x, y, z, qx, qy, qz, qw]."""
    t = pose_matrix(a) @ pose_matrix(b)
    return np.r_[t[:3, 3], Rotation.from_matrix(t[:3, :3]).as_quat()]


def invert(a: np.ndarray) -> np.ndarray:
    """Pose (7,) of a^-1."""
    t = inverse(pose_matrix(a))
    return np.r_[t[:3, 3], Rotation.from_matrix(t[:3, :3]).as_quat()]


def pose(position, rotvec) -> np.ndarray:
    """Pose (7,) from a position (3,) and a rotation vector (3,)."""
    return np.r_[np.asarray(position, float), Rotation.from_rotvec(rotvec).as_quat()]


def inverse(t: np.ndarray) -> np.ndarray:
    """(..., 4, 4) inverse of rigid transforms."""
    if t.ndim == 2:  # the per-step case: no einsum set-up
        out = np.eye(4)
        rt = t[:3, :3].T
        out[:3, :3] = rt
        out[:3, 3] = -(rt @ t[:3, 3])
        return out
    out = np.zeros_like(t)
    rt = np.swapaxes(t[..., :3, :3], -1, -2)
    out[..., :3, :3] = rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, t[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a^-1 b for (..., 4, 4) transforms (broadcasting)."""
    return inverse(a) @ b


@njit(cache=True)
def _rotvec_kernel(m):
    n = m.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        wx = m[i, 2, 1] - m[i, 1, 2]
        wy = m[i, 0, 2] - m[i, 2, 0]
        wz = m[i, 1, 0] - m[i, 0, 1]
        c = min(1.0, max(-1.0, (m[i, 0, 0] + m[i, 1, 1] + m[i, 2, 2] - 1.0) * 0.5))
        s = 0.5 * np.sqrt(wx * wx + wy * wy + wz * wz)
        angle = np.arctan2(s, c)
        if s >= 1e-6:
            f = angle / (2.0 * s)
            out[i, 0], out[i, 1], out[i, 2] = wx * f, wy * f, wz * f
        elif c > 0:
            out[i, 0], out[i, 1], out[i, 2] = 0.5 * wx, 0.5 * wy, 0.5 * wz
        else:
            # Near pi the skew part vanishes: the axis n is a column of the symmetric
            # part minus c I, which is (1 - c) n n^T; the skew part, 2 sin(angle) n,
            # still gives its sign.
            k = 0
            if m[i, 1, 1] > m[i, k, k]:
                k = 1
            if m[i, 2, 2] > m[i, k, k]:
                k = 2
            v0 = 0.5 * (m[i, 0, k] + m[i, k, 0]) - (c if k == 0 else 0.0)
            v1 = 0.5 * (m[i, 1, k] + m[i, k, 1]) - (c if k == 1 else 0.0)
            v2 = 0.5 * (m[i, 2, k] + m[i, k, 2]) - (c if k == 2 else 0.0)
            f = angle / np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
            if v0 * wx + v1 * wy + v2 * wz < 0.0:
                f = -f
            out[i, 0], out[i, 1], out[i, 2] = v0 * f, v1 * f, v2 * f
    return out


def rotvec(r: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) of rotation matrices (..., 3, 3)."""
    r = np.asarray(r, dtype=np.float64)
    flat = np.ascontiguousarray(r.reshape(-1, 3, 3))
    return _rotvec_kernel(flat).reshape(*r.shape[:-2], 3)


def vectorize(t: np.ndarray) -> np.ndarray:
    """Table 7.1's vectorised transform: [rotation vector (3), translation (3)].

    Parameters
    ----------
    t : (..., 4, 4)

    Returns
    -------
    (..., 6) float64
    """
    return np.concatenate((rotvec(t[..., :3, :3]), t[..., :3, 3]), axis=-1)


def transform_points(t: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply (..., 4, 4) transforms to (N, 3) points -> (..., N, 3)."""
    return np.einsum("...ij,nj->...ni", t[..., :3, :3], points) + t[..., None, :3, 3]


def matrix_pose(t: np.ndarray) -> np.ndarray:
    """Pose (7,) of a (4, 4) rigid transform; the quaternion as scipy's ``as_quat`` gives it."""
    return np.r_[t[:3, 3], Rotation.from_matrix(t[:3, :3]).as_quat()]


def quat_matrix(q) -> np.ndarray:
    """(3, 3) rotation of a quaternion (4,) [x, y, z, w], Bullet's formula, bit for bit.

    Bullet scales by 2 / |q|^2, so a slightly denormalised quaternion still
    gives a rotation; the simulator's own poses go through this.
    """
    x, y, z, w = (float(v) for v in q)
    s = 2.0 / (x * x + y * y + z * z + w * w)
    xs, ys, zs = x * s, y * s, z * s
    wx, wy, wz = w * xs, w * ys, w * zs
    xx, xy, xz = x * xs, x * ys, x * zs
    yy, yz, zz = y * ys, y * zs, z * zs
    return np.array([[1.0 - (yy + zz), xy - wz, xz + wy],
                     [xy + wz, 1.0 - (xx + zz), yz - wx],
                     [xz - wy, yz + wx, 1.0 - (xx + yy)]])


def integrate(pose: np.ndarray, twist: np.ndarray, dt: float) -> np.ndarray:
    """Euler step of a pose (7,) by a world twist (6,): p += v dt, R <- exp(w dt) R."""
    out = np.array(pose, dtype=np.float64)
    out[:3] += np.asarray(twist[:3], dtype=np.float64) * dt
    # Scalar math: this runs every env step, where numpy's per-call cost dominates.
    rx, ry, rz = float(twist[3]) * dt, float(twist[4]) * dt, float(twist[5]) * dt
    angle = math.sqrt(rx * rx + ry * ry + rz * rz)
    if angle > 0:
        k = math.sin(0.5 * angle) / angle
        x1, y1, z1, w1 = rx * k, ry * k, rz * k, math.cos(0.5 * angle)
        x2, y2, z2, w2 = (float(v) for v in pose[3:])
        x = w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2
        y = w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2
        z = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2
        w = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
        n = math.sqrt(x * x + y * y + z * z + w * w)
        out[3], out[4], out[5], out[6] = x / n, y / n, z / n, w / n
    return out


def twist_between(a: np.ndarray, b: np.ndarray, dt: float) -> np.ndarray:
    """World twist (6,) that :func:`integrate` turns ``a`` into ``b`` with (up to rounding)."""
    ta, tb = pose_matrix(a), pose_matrix(b)
    w = rotvec(tb[:3, :3] @ ta[:3, :3].T)
    return np.r_[(b[:3] - a[:3]) / dt, w / dt]


__all__ = [
    "compose",
    "integrate",
    "inverse",
    "invert",
    "matrix_pose",
    "pose",
    "pose_matrix",
    "quat_matrix",
    "relative",
    "rotvec",
    "transform_points",
    "twist_between",
    "vectorize",
]
