"""Exact signed distances of primitive solids (negative inside), vectorised.

The IndustReal pegs are a box and a cylinder; their SDFs in closed form give
the Insert task's SDF reward (thesis eq. 7.5) exactly, where a grid at any
affordable resolution would blur the 0.06-0.26 mm clearances.
"""

from __future__ import annotations

import numpy as np

from contactbench.geometry.sdf import check_points


def box_sdf(points: np.ndarray, extents) -> np.ndarray:
    """Signed distance to an axis-aligned box centred at the origin.

    Parameters
    ----------
    points : (N, 3) float64, box frame
    extents : (3,) full side lengths, m

    Returns
    -------
    (N,) float64, m
    """
    p = check_points(points)
    half = 0.5 * np.asarray(extents, dtype=np.float64)
    if half.shape != (3,) or np.any(half <= 0):
        raise ValueError(f"extents must be 3 positive lengths; got {extents!r}")
    q = np.abs(p) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(q.max(axis=1), 0.0)
    return outside + inside


def cylinder_sdf(points: np.ndarray, radius: float, height: float) -> np.ndarray:
    """Signed distance to a z-axis cylinder centred at the origin.

    Parameters
    ----------
    points : (N, 3) float64, cylinder frame
    radius, height
        m; the cylinder spans z in [-height / 2, height / 2].

    Returns
    -------
    (N,) float64, m
    """
    p = check_points(points)
    if not (radius > 0 and height > 0):
        raise ValueError(f"radius and height must be > 0; got {radius!r}, {height!r}")
    d = np.stack((np.hypot(p[:, 0], p[:, 1]) - radius, np.abs(p[:, 2]) - 0.5 * height), axis=1)
    return np.linalg.norm(np.maximum(d, 0.0), axis=1) + np.minimum(d.max(axis=1), 0.0)


__all__ = ["box_sdf", "cylinder_sdf"]
