"""Exact signed distances of primitive solids (negative inside), vectorised.

The IndustReal pegs are a box and a cylinder; their SDFs in closed form give
the Insert task's SDF reward (thesis eq. 7.5) exactly, where a grid at any
affordable resolution would blur the 0.06-0.26 mm clearances.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from contactbench.geometry.sdf import check_points


@njit(cache=True, inline="always")
def _box_d(x, y, z, hx, hy, hz):
    qx, qy, qz = abs(x) - hx, abs(y) - hy, abs(z) - hz
    ox, oy, oz = max(qx, 0.0), max(qy, 0.0), max(qz, 0.0)
    return np.sqrt(ox * ox + oy * oy + oz * oz) + min(max(qx, max(qy, qz)), 0.0)


@njit(cache=True, inline="always")
def _cylinder_d(x, y, z, r, hh):
    a = np.sqrt(x * x + y * y) - r
    b = abs(z) - hh
    oa, ob = max(a, 0.0), max(b, 0.0)
    return np.sqrt(oa * oa + ob * ob) + min(max(a, b), 0.0)


@njit(cache=True)
def _box(p, hx, hy, hz):
    out = np.empty(len(p))
    for i in range(len(p)):
        out[i] = _box_d(p[i, 0], p[i, 1], p[i, 2], hx, hy, hz)
    return out


@njit(cache=True)
def _cylinder(p, r, hh):
    out = np.empty(len(p))
    for i in range(len(p)):
        out[i] = _cylinder_d(p[i, 0], p[i, 1], p[i, 2], r, hh)
    return out


@njit(cache=True)
def _mean_outside(p, t, cylinder, a, b, c):
    total = 0.0
    for i in range(len(p)):
        x = t[0, 0] * p[i, 0] + t[0, 1] * p[i, 1] + t[0, 2] * p[i, 2] + t[0, 3]
        y = t[1, 0] * p[i, 0] + t[1, 1] * p[i, 1] + t[1, 2] * p[i, 2] + t[1, 3]
        z = t[2, 0] * p[i, 0] + t[2, 1] * p[i, 1] + t[2, 2] * p[i, 2] + t[2, 3]
        d = _cylinder_d(x, y, z, a, b) if cylinder else _box_d(x, y, z, a, b, c)
        total += max(d, 0.0)
    return total / max(len(p), 1)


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


def mean_outside_distance(points: np.ndarray, transform: np.ndarray, kind: str,
                          size) -> float:
    """Mean of max(sdf, 0) over points moved into a primitive's frame, in one pass.

    The hot path of a per-step SDF reward: no (N, 3) temporaries.

    Parameters
    ----------
    points : (N, 3) float64
    transform : (4, 4) float64, maps ``points`` into the primitive's frame
    kind
        ``"box"`` (``size`` = full extents (3,)) or ``"cylinder"``
        (``size`` = (radius, height)), centred at the origin, axis +z.

    Returns
    -------
    float, m (0 for no points)
    """
    p = check_points(points)
    t = np.ascontiguousarray(transform, dtype=np.float64)
    if t.shape != (4, 4):
        raise ValueError(f"transform must be (4, 4); got {t.shape}")
    if kind == "box":
        hx, hy, hz = (0.5 * float(v) for v in size)
        return float(_mean_outside(p, t, False, hx, hy, hz))
    if kind == "cylinder":
        r, h = (float(v) for v in size)
        return float(_mean_outside(p, t, True, r, 0.5 * h, 0.0))
    raise ValueError(f"kind must be 'box' or 'cylinder'; got {kind!r}")


__all__ = ["box_sdf", "cylinder_sdf", "mean_outside_distance"]
