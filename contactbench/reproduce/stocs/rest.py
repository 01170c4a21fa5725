"""Can a STOCS pose be held at rest? The least wrench residual of an LP over friction cones.

Knot 0 of a quasi-dynamic plan has v = 0 (STOCS-3D: dt_0 = 0), so its balance
is static: a task whose start no contact can hold at rest asks the planner for
the impossible, and it can only succeed by leaning on whatever its start
relaxation lets it reach. :func:`rest_residual` measures this before planning.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

from contactbench.geometry.transforms import quat_to_matrix
from contactbench.planners.stocs import GRAVITY, StocsProblem

__all__ = ["cone_edges", "rest_residual"]


def cone_edges(normal: np.ndarray, mu: float, planar: bool, k: int = 16) -> np.ndarray:
    """Edge directions of the friction cone around ``normal`` (made unit).

    Parameters
    ----------
    normal : (3,) float64
    mu : friction coefficient
    planar : the two edges in the x-z plane (the cone of a planar problem)
    k : edges of the 3-D cone

    Returns
    -------
    (2, 3) or (k, 3) float64, each n + mu * t for a unit tangent t
    """
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    if planar:
        t = np.array([n[2], 0.0, -n[0]])
        t /= np.linalg.norm(t)
        return np.stack([n + mu * t, n - mu * t])
    a = np.cross(n, np.eye(3)[int(np.argmin(np.abs(n)))])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    ang = np.linspace(0.0, 2 * np.pi, k, endpoint=False)
    return n[None] + mu * (np.cos(ang)[:, None] * a + np.sin(ang)[:, None] * b)


def rest_residual(problem: StocsProblem, pose7: np.ndarray, ground: int
                  ) -> tuple[float, float]:
    """How far gravity is from being balanced at rest at ``pose7``.

    The contacts are the manipulator patch (its cone, mu_mnp) and the
    ``ground`` cloud points nearest the environment (their SDF normals,
    mu_env), whatever their gap; forces are non-negative combinations of
    the cone edges.

    Parameters
    ----------
    problem : the task
    pose7 : (7,) object pose [x, y, z, qx, qy, qz, qw]
    ground : >= 0 environment points to use

    Returns
    -------
    residual : float
        Least L1 norm of the unbalanced wrench (N, N m); 0 means the pose can
        be held at rest by these contacts.
    gap : float
        Largest SDF value of the ground points used (m); 0 when none.
    """
    if ground < 0:
        raise ValueError(f"ground must be >= 0, got {ground}")
    rot = quat_to_matrix(np.asarray(pose7[3:], dtype=np.float64))
    pos = np.asarray(pose7[:3], dtype=np.float64)
    com = rot @ problem.com + pos
    cols = []
    gap = 0.0
    if ground:
        pw = problem.cloud.points @ rot.T + pos
        phi, grad = problem.env_sdf.query(pw)
        nearest = np.argsort(phi, kind="stable")[:ground]
        gap = float(phi[nearest].max())
        for i in nearest:
            for e in cone_edges(grad[i], problem.mu_env, problem.planar):
                cols.append(np.r_[e, np.cross(pw[i] - com, e)])
    for p, n in zip(problem.contact.points, problem.contact.normals, strict=True):
        pm = rot @ p + pos
        for e in cone_edges(rot @ n, problem.mu_mnp, problem.planar):
            cols.append(np.r_[e, np.cross(pm - com, e)])
    a = np.array(cols).T
    m = a.shape[1]
    b = np.r_[0.0, 0.0, problem.mass * GRAVITY, 0.0, 0.0, 0.0]
    res = linprog(np.r_[np.zeros(m), np.ones(12)], A_eq=np.hstack([a, -np.eye(6), np.eye(6)]),
                  b_eq=b, bounds=[(0, None)] * (m + 12), method="highs")
    return float(res.fun), gap
