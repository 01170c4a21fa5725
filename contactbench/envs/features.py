"""PCIP trajectory features (thesis section 7.3.2, eq. 7.2, Table 7.1).

Pure numpy functions on 4x4 homogeneous transforms, written for the env's
hot loop (no validation beyond shapes the caller guarantees).
"""

from __future__ import annotations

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
            # Near pi the skew part vanishes: take the axis from the symmetric part.
            k = 0
            if m[i, 1, 1] > m[i, k, k]:
                k = 1
            if m[i, 2, 2] > m[i, k, k]:
                k = 2
            norm = np.sqrt(2.0 * (1.0 + m[i, k, k]))
            for a in range(3):
                out[i, a] = angle * (m[i, a, k] + (1.0 if a == k else 0.0)) / norm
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


@njit(cache=True)
def _progress_kernel(clouds, rot, trans, keypoints):
    k_n, n = clouds.shape[0], clouds.shape[1]
    cur = np.empty((n, 3))
    for i in range(n):
        for a in range(3):
            cur[i, a] = (rot[a, 0] * keypoints[i, 0] + rot[a, 1] * keypoints[i, 1]
                         + rot[a, 2] * keypoints[i, 2] + trans[a])
    best, best_k = np.inf, 0
    for k in range(k_n):
        total = 0.0
        for i in range(n):
            dx = clouds[k, i, 0] - cur[i, 0]
            dy = clouds[k, i, 1] - cur[i, 1]
            dz = clouds[k, i, 2] - cur[i, 2]
            total += np.sqrt(dx * dx + dy * dy + dz * dz)
        if total < best:  # strict: ties keep the earliest knot
            best, best_k = total, k
    return best_k


def progress_point(object_pose: np.ndarray, nominal_clouds: np.ndarray,
                   keypoints: np.ndarray) -> int:
    """Eq. 7.2: k* = argmin_k d(T_m[t] P_m, T^_m[k] P_m).

    Parameters
    ----------
    object_pose : (4, 4) current manipuland pose T_m[t]
    nominal_clouds : (K, N, 3) float64, C-contiguous: keypoints P_m placed at
        every nominal pose
    keypoints : (N, 3) float64, P_m, object frame

    Returns
    -------
    int
        The knot whose cloud has the smallest mean point-to-point distance
        (correspondences known); ties go to the earliest knot.
    """
    return int(_progress_kernel(nominal_clouds, np.ascontiguousarray(object_pose[:3, :3]),
                                np.ascontiguousarray(object_pose[:3, 3]), keypoints))


def window(k_star: int, length: int, n_past: int = 0, n_future: int = 1) -> np.ndarray:
    """Knot indices [k* - n_p, k* + n_f], clamped to [0, length - 1] (thesis: n_p 0, n_f 1)."""
    last = length - 1
    return np.array([min(max(k, 0), last)
                     for k in range(k_star - n_past, k_star + n_future + 1)], dtype=np.int64)


def pad_points(points: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Fixed-size copy of a variable cloud and its mask.

    Parameters
    ----------
    points : (M, 3)
    size
        Output rows. Clouds larger than ``size`` keep an evenly strided
        subset (deterministic).

    Returns
    -------
    padded : (size, 3) float32, zeros past the points
    mask : (size,) float32, 1 where a row holds a point
    """
    m = len(points)
    out = np.zeros((size, 3), dtype=np.float32)
    mask = np.zeros(size, dtype=np.float32)
    if m > size:
        points = points[np.linspace(0, m - 1, size).round().astype(np.int64)]
        m = size
    out[:m] = points
    mask[:m] = 1.0
    return out, mask


__all__ = [
    "compose",
    "inverse",
    "invert",
    "pad_points",
    "pose",
    "pose_matrix",
    "progress_point",
    "relative",
    "rotvec",
    "transform_points",
    "vectorize",
    "window",
]
