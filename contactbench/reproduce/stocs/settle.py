"""Start and goal poses brought onto the support: dropped along z, or dropped and rocked to rest."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from contactbench.geometry import closest_points
from contactbench.geometry.sdf import SDFGrid
from contactbench.geometry.transforms import (
    quat_multiply,
    quat_to_matrix,
    rotvec_to_quat,
    xz_to_se3,
)

__all__ = ["rest_pose", "rest_pose_planar", "settle_pose"]


def settle_pose(points: np.ndarray, sdf: SDFGrid, pose: np.ndarray, planar: bool = False,
                *, tol: float = 1e-6, max_iter: int = 50) -> np.ndarray:
    """Shift a pose along z until the cloud's closest point touches the environment.

    Parameters
    ----------
    points : (N, 3) float64, object frame
    sdf
        Environment SDF (world frame).
    pose : (7,) [x, y, z, qx, qy, qz, qw] or, planar, (3,) [x, z, theta]
    planar
        Pose layout.

    Returns
    -------
    (7,) or (3,) float64
        The pose with its height changed so that the minimum signed distance
        is 0 (within ``tol``): z <- z - phi_min, repeated, which converges for
        a support below the object (a floor, a seat, terrain).
    """
    p = np.array(pose, dtype=float)
    zi = 1 if planar else 2
    for _ in range(max_iter):
        se3 = xz_to_se3(p) if planar else p
        d = float(closest_points(points, sdf, se3).distance)
        if abs(d) <= tol:
            break
        p[zi] -= d
    return p


def rest_pose_planar(points: np.ndarray, sdf: SDFGrid, pose: np.ndarray, com: np.ndarray,
                     *, span: float = 0.35, step: float = 2e-3) -> np.ndarray:
    """The resting planar pose nearest ``pose``: dropped (as :func:`settle_pose`) and rocked.

    :func:`settle_pose` only lowers the object until one point touches; on
    uneven ground that single support can lie beside the COM, and no
    push-only contact holds such a pose at rest (v_0 = 0 in eq. 4.6), so
    P_k is infeasible at t = 0. Here theta also changes: starting from the
    given theta, it walks downhill in the settled COM height (minimum
    potential energy, the pose the object rocks into) on a ``step`` grid
    within +/- ``span`` rad, x kept.

    Parameters
    ----------
    points : (N, 3) float64, object frame, y = 0
    pose : (3,) [x, z, theta]
    com : (3,) object frame

    Returns
    -------
    (3,) float64
    """
    p0 = np.asarray(pose, dtype=float)
    n = round(span / step)

    def settled(i: int) -> tuple[float, np.ndarray]:
        p = settle_pose(points, sdf, np.array([p0[0], p0[1], p0[2] + i * step]), planar=True)
        se3 = xz_to_se3(p)
        return float((quat_to_matrix(se3[3:]) @ com + se3[:3])[2]), p

    best_h, best = settled(0)
    for direction in (-1, 1):
        h, p, i = best_h, best, 0
        while abs(i + direction) <= n:
            h_next, p_next = settled(i + direction)
            if h_next >= h:
                break
            h, p, i = h_next, p_next, i + direction
        if h < best_h:
            best_h, best = h, p
    return best


def rest_pose(points: np.ndarray, sdf: SDFGrid, pose: np.ndarray, com: np.ndarray,
              *, steps: Sequence[float] = (0.04, 0.01, 2e-3), span: float = 0.8,
              ) -> np.ndarray:
    """The 3-D counterpart of :func:`rest_pose_planar`: dropped and rocked to rest.

    Tilts about the world x and y axes through the COM (the COM's x, y are
    kept), each candidate dropped with :func:`settle_pose`, and a pattern
    search walks downhill in the settled COM height with the step sizes
    ``steps`` (rad), in all at most ``span`` rad from ``pose`` per axis.

    Parameters
    ----------
    points : (N, 3) float64, object frame
    pose : (7,) [x, y, z, qx, qy, qz, qw]
    com : (3,) object frame

    Returns
    -------
    (7,) float64
    """
    p0 = np.asarray(pose, dtype=float)
    rot0 = quat_to_matrix(p0[3:])
    com_w = rot0 @ com + p0[:3]

    def settled(a: np.ndarray) -> tuple[float, np.ndarray]:
        dq = rotvec_to_quat(np.array([a[0], a[1], 0.0]))
        q = quat_multiply(dq, p0[3:])
        rot = quat_to_matrix(q)
        p = settle_pose(points, sdf, np.concatenate([com_w - rot @ com, q]))
        return float((rot @ com + p[:3])[2]), p

    a = np.zeros(2)
    best_h, best = settled(a)
    for h_step in steps:
        moved = True
        while moved:
            moved = False
            for axis in (0, 1):
                for sign in (-1.0, 1.0):
                    trial = a.copy()
                    trial[axis] += sign * h_step
                    if abs(trial[axis]) > span:
                        continue
                    h, p = settled(trial)
                    if h < best_h - 1e-9:
                        a, best_h, best, moved = trial, h, p, True
    return best
