"""PCIP trajectory features (thesis section 7.3.2, eq. 7.2, Table 7.1).

Pure numpy functions written for the env's hot loop (no validation beyond
shapes the caller guarantees). The pose helpers (``pose_matrix``,
``compose``, ``inverse``, ``vectorize``, ``transform_points`` on 4x4
transforms, ...) are the unchecked kernels of
:mod:`contactbench.geometry.transforms`, re-exported here under their names.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from contactbench.geometry.transforms import (
    compose,
    inverse,
    invert,
    pose,
    pose_matrix,
    relative,
    rotvec,
    vectorize,
)
from contactbench.geometry.transforms import matrix_transform_points as transform_points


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
