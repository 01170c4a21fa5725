"""Exact signed distances of primitive solids (negative inside), vectorised.

The IndustReal pegs are a box and a cylinder; their SDFs in closed form give
the Insert task's SDF reward (thesis eq. 7.5) exactly, where a grid at any
affordable resolution would blur the 0.06-0.26 mm clearances.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from contactbench.geometry.sdf import check_points


@njit(cache=True)
def _box(p, hx, hy, hz):
    out = np.empty(len(p))
    for i in range(len(p)):
        qx, qy, qz = abs(p[i, 0]) - hx, abs(p[i, 1]) - hy, abs(p[i, 2]) - hz
        ox, oy, oz = max(qx, 0.0), max(qy, 0.0), max(qz, 0.0)
        out[i] = np.sqrt(ox * ox + oy * oy + oz * oz) + min(max(qx, max(qy, qz)), 0.0)
    return out


@njit(cache=True)
def _cylinder(p, r, hh):
    out = np.empty(len(p))
    for i in range(len(p)):
        a = np.sqrt(p[i, 0] * p[i, 0] + p[i, 1] * p[i, 1]) - r
        b = abs(p[i, 2]) - hh
        oa, ob = max(a, 0.0), max(b, 0.0)
        out[i] = np.sqrt(oa * oa + ob * ob) + min(max(a, b), 0.0)
    return out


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
    return _box(p, half[0], half[1], half[2])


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
    return _cylinder(p, float(radius), 0.5 * float(height))


__all__ = ["box_sdf", "cylinder_sdf"]
