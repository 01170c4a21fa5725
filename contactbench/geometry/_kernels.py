"""Compiled inner loops for SDF queries and point-cloud sampling (numba, one core).

Private: the public, validated entry points are in :mod:`sdf`, :mod:`queries`
and :mod:`pointcloud`. Every kernel here assumes its inputs were checked
(finite, contiguous, right dtypes and shapes).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _locate(u: float, n: int) -> tuple[int, float]:
    # Clamp to the last full cell so the upper corner index stays in range.
    i = int(np.floor(u))
    if i < 0:
        i = 0
    elif i > n - 2:
        i = n - 2
    f = u - i
    return i, f


@njit(cache=True)
def _sample_one(values, grads, ox, oy, oz, h, encloses, x, y, z, want_grad, g_out):
    """Trilinear value (and interpolated stored gradient) at one world point.

    Outside the grid the point is clamped to the box (p_c, d = |p - p_c|) and
    the value is a lower bound on the true distance, since the SDF is
    1-Lipschitz: v(p_c) - d, raised to d when the solid lies inside the box
    (``encloses``). The gradient is then the outward box direction if the box
    encloses the solid, else the gradient at p_c.
    """
    nx, ny, nz = values.shape
    inv = 1.0 / h
    hx = (nx - 1) * h
    hy = (ny - 1) * h
    hz = (nz - 1) * h
    cx = min(max(x - ox, 0.0), hx)
    cy = min(max(y - oy, 0.0), hy)
    cz = min(max(z - oz, 0.0), hz)
    ex = (x - ox) - cx
    ey = (y - oy) - cy
    ez = (z - oz) - cz
    d2 = ex * ex + ey * ey + ez * ez
    i, fx = _locate(cx * inv, nx)
    j, fy = _locate(cy * inv, ny)
    k, fz = _locate(cz * inv, nz)
    gx0 = 1.0 - fx
    gy0 = 1.0 - fy
    gz0 = 1.0 - fz
    w000 = gx0 * gy0 * gz0
    w100 = fx * gy0 * gz0
    w010 = gx0 * fy * gz0
    w110 = fx * fy * gz0
    w001 = gx0 * gy0 * fz
    w101 = fx * gy0 * fz
    w011 = gx0 * fy * fz
    w111 = fx * fy * fz
    v = (w000 * values[i, j, k] + w100 * values[i + 1, j, k]
         + w010 * values[i, j + 1, k] + w110 * values[i + 1, j + 1, k]
         + w001 * values[i, j, k + 1] + w101 * values[i + 1, j, k + 1]
         + w011 * values[i, j + 1, k + 1] + w111 * values[i + 1, j + 1, k + 1])
    outside = d2 > 0.0
    if outside:
        d = np.sqrt(d2)
        v = max(d, v - d) if encloses else v - d
        if encloses:
            if want_grad:
                g_out[0] = ex / d
                g_out[1] = ey / d
                g_out[2] = ez / d
            return v
    if want_grad:
        for c in range(3):
            g_out[c] = (w000 * grads[i, j, k, c] + w100 * grads[i + 1, j, k, c]
                        + w010 * grads[i, j + 1, k, c] + w110 * grads[i + 1, j + 1, k, c]
                        + w001 * grads[i, j, k + 1, c] + w101 * grads[i + 1, j, k + 1, c]
                        + w011 * grads[i, j + 1, k + 1, c]
                        + w111 * grads[i + 1, j + 1, k + 1, c])
    return v


@njit(cache=True)
def trilinear(values, grads, origin, h, encloses, points, want_grad):
    """Values (N,) and gradients (N, 3) (zeros if not wanted) at world points (N, 3)."""
    n = points.shape[0]
    out_v = np.empty(n)
    out_g = np.zeros((n, 3)) if want_grad else np.zeros((0, 3))
    g = np.zeros(3)
    ox, oy, oz = origin[0], origin[1], origin[2]
    for p in range(n):
        out_v[p] = _sample_one(values, grads, ox, oy, oz, h, encloses,
                               points[p, 0], points[p, 1], points[p, 2], want_grad, g)
        if want_grad:
            out_g[p, 0] = g[0]
            out_g[p, 1] = g[1]
            out_g[p, 2] = g[2]
    return out_v, out_g


@njit(cache=True)
def min_over_poses(values, grads, origin, h, encloses, points, rotations, translations):
    """Per pose, the minimum SDF value over transformed points and its arg-min.

    points: (N, 3) object frame; rotations: (T, 3, 3); translations: (T, 3),
    both mapping object frame to SDF frame. Returns distance (T,), index (T,),
    world point (T, 3) and unnormalised gradient (T, 3) at the arg-min.
    """
    t_count = rotations.shape[0]
    n = points.shape[0]
    dist = np.empty(t_count)
    idx = np.empty(t_count, dtype=np.int64)
    world = np.empty((t_count, 3))
    grad = np.empty((t_count, 3))
    g = np.zeros(3)
    ox, oy, oz = origin[0], origin[1], origin[2]
    for t in range(t_count):
        r = rotations[t]
        tx, ty, tz = translations[t, 0], translations[t, 1], translations[t, 2]
        best = np.inf
        best_i = 0
        for p in range(n):
            px, py, pz = points[p, 0], points[p, 1], points[p, 2]
            x = r[0, 0] * px + r[0, 1] * py + r[0, 2] * pz + tx
            y = r[1, 0] * px + r[1, 1] * py + r[1, 2] * pz + ty
            z = r[2, 0] * px + r[2, 1] * py + r[2, 2] * pz + tz
            v = _sample_one(values, grads, ox, oy, oz, h, encloses, x, y, z, False, g)
            if v < best:
                best = v
                best_i = p
        px, py, pz = points[best_i, 0], points[best_i, 1], points[best_i, 2]
        x = r[0, 0] * px + r[0, 1] * py + r[0, 2] * pz + tx
        y = r[1, 0] * px + r[1, 1] * py + r[1, 2] * pz + ty
        z = r[2, 0] * px + r[2, 1] * py + r[2, 2] * pz + tz
        dist[t] = _sample_one(values, grads, ox, oy, oz, h, encloses, x, y, z, True, g)
        idx[t] = best_i
        world[t, 0] = x
        world[t, 1] = y
        world[t, 2] = z
        grad[t, 0] = g[0]
        grad[t, 1] = g[1]
        grad[t, 2] = g[2]
    return dist, idx, world, grad


@njit(cache=True)
def farthest_point_sampling(points, k, start):
    """Indices (k,) of a greedy farthest-point subset of points (N, 3)."""
    n = points.shape[0]
    chosen = np.empty(k, dtype=np.int64)
    d2 = np.full(n, np.inf)
    cur = start
    for s in range(k):
        chosen[s] = cur
        cx, cy, cz = points[cur, 0], points[cur, 1], points[cur, 2]
        best = -1.0
        best_i = 0
        for p in range(n):
            dx = points[p, 0] - cx
            dy = points[p, 1] - cy
            dz = points[p, 2] - cz
            dd = dx * dx + dy * dy + dz * dz
            if dd < d2[p]:
                d2[p] = dd
            if d2[p] > best:
                best = d2[p]
                best_i = p
        cur = best_i
    return chosen
