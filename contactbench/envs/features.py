"""PCIP trajectory features (thesis section 7.3.2, eq. 7.2, Table 7.1).

Pure numpy functions on 4x4 homogeneous transforms, written for the env's
hot loop (no validation beyond shapes the caller guarantees).
"""

from __future__ import annotations

import numpy as np


def pose_matrix(poses: np.ndarray) -> np.ndarray:
    """Homogeneous transforms of poses.

    Parameters
    ----------
    poses : (..., 7) float64, [x, y, z, qx, qy, qz, qw]

    Returns
    -------
    (..., 4, 4) float64
    """
    p = np.asarray(poses, dtype=np.float64)
    x, y, z, w = p[..., 3], p[..., 4], p[..., 5], p[..., 6]
    out = np.zeros((*p.shape[:-1], 4, 4))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - z * w)
    out[..., 0, 2] = 2 * (x * z + y * w)
    out[..., 1, 0] = 2 * (x * y + z * w)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - x * w)
    out[..., 2, 0] = 2 * (x * z - y * w)
    out[..., 2, 1] = 2 * (y * z + x * w)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    out[..., :3, 3] = p[..., :3]
    out[..., 3, 3] = 1.0
    return out


def inverse(t: np.ndarray) -> np.ndarray:
    """(..., 4, 4) inverse of rigid transforms."""
    out = np.zeros_like(t)
    rt = np.swapaxes(t[..., :3, :3], -1, -2)
    out[..., :3, :3] = rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, t[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a^-1 b for (..., 4, 4) transforms (broadcasting)."""
    return inverse(a) @ b


def rotvec(r: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) of rotation matrices (..., 3, 3)."""
    r = np.asarray(r, dtype=np.float64)
    shape = r.shape[:-2]
    m = r.reshape(-1, 3, 3)
    w = np.stack((m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]),
                 axis=-1)
    c = np.clip((np.trace(m, axis1=-2, axis2=-1) - 1.0) * 0.5, -1.0, 1.0)
    s = 0.5 * np.linalg.norm(w, axis=-1)
    angle = np.arctan2(s, c)
    small = s < 1e-6
    scale = np.where(small, 0.5, angle / (2.0 * np.where(small, 1.0, s)))
    out = w * scale[:, None]
    # Near pi the skew part vanishes: take the axis from the symmetric part.
    for i in np.flatnonzero(small & (c < 0)):
        k = int(np.argmax(np.diag(m[i])))
        axis = (m[i][:, k] + np.eye(3)[k]) / np.sqrt(2.0 * (1.0 + m[i][k, k]))
        out[i] = angle[i] * axis
    return out.reshape(*shape, 3)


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


def progress_point(object_pose: np.ndarray, nominal_clouds: np.ndarray,
                   keypoints: np.ndarray) -> int:
    """Eq. 7.2: k* = argmin_k d(T_m[t] P_m, T^_m[k] P_m).

    Parameters
    ----------
    object_pose : (4, 4) current manipuland pose T_m[t]
    nominal_clouds : (K, N, 3) keypoints P_m placed at every nominal pose
    keypoints : (N, 3) P_m, object frame

    Returns
    -------
    int
        The knot whose cloud has the smallest mean point-to-point distance
        (correspondences known); ties go to the earliest knot.
    """
    current = keypoints @ object_pose[:3, :3].T + object_pose[:3, 3]
    d = np.linalg.norm(nominal_clouds - current[None], axis=-1).mean(axis=1)
    return int(np.argmin(d))


def window(k_star: int, length: int, n_past: int = 0, n_future: int = 1) -> np.ndarray:
    """Knot indices [k* - n_p, k* + n_f], clamped to [0, length - 1] (thesis: n_p 0, n_f 1)."""
    idx = np.arange(k_star - n_past, k_star + n_future + 1)
    return np.clip(idx, 0, length - 1)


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
    "inverse",
    "pad_points",
    "pose_matrix",
    "progress_point",
    "relative",
    "rotvec",
    "transform_points",
    "vectorize",
    "window",
]
