"""Compiled inner loops for SDF queries and point-cloud sampling (numba, one core).

SDF kernels take the packed grid (nx, ny, nz, 4) float32 of [value, gx, gy,
gz] per corner, so one corner is one 16-byte load (random queries are bound
by memory latency).

Private: the public, validated entry points are in :mod:`sdf`, :mod:`queries`
and :mod:`pointcloud`. Every kernel here assumes its inputs were checked
(finite, contiguous, right dtypes and shapes).
"""

from __future__ import annotations

import numpy as np
from numba import njit

# Fast-math without the no-NaN / no-inf assumptions: the arg-min starts at inf.
_FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}


@njit(cache=True, inline="always", fastmath=_FAST)
def _cell(u, n):
    i = int(u)
    if i > n - 2:
        i = n - 2
    return i, u - i


@njit(cache=True, inline="always", fastmath=_FAST)
def _interp(grid, u, v, w, want_grad):
    """Trilinear [value, gx, gy, gz] at grid coordinates inside [0, n - 1]."""
    i, fx = _cell(u, grid.shape[0])
    j, fy = _cell(v, grid.shape[1])
    k, fz = _cell(w, grid.shape[2])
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
    out0 = (w000 * grid[i, j, k, 0] + w100 * grid[i + 1, j, k, 0]
            + w010 * grid[i, j + 1, k, 0] + w110 * grid[i + 1, j + 1, k, 0]
            + w001 * grid[i, j, k + 1, 0] + w101 * grid[i + 1, j, k + 1, 0]
            + w011 * grid[i, j + 1, k + 1, 0] + w111 * grid[i + 1, j + 1, k + 1, 0])
    if not want_grad:
        return out0, 0.0, 0.0, 0.0
    out1 = (w000 * grid[i, j, k, 1] + w100 * grid[i + 1, j, k, 1]
            + w010 * grid[i, j + 1, k, 1] + w110 * grid[i + 1, j + 1, k, 1]
            + w001 * grid[i, j, k + 1, 1] + w101 * grid[i + 1, j, k + 1, 1]
            + w011 * grid[i, j + 1, k + 1, 1] + w111 * grid[i + 1, j + 1, k + 1, 1])
    out2 = (w000 * grid[i, j, k, 2] + w100 * grid[i + 1, j, k, 2]
            + w010 * grid[i, j + 1, k, 2] + w110 * grid[i + 1, j + 1, k, 2]
            + w001 * grid[i, j, k + 1, 2] + w101 * grid[i + 1, j, k + 1, 2]
            + w011 * grid[i, j + 1, k + 1, 2] + w111 * grid[i + 1, j + 1, k + 1, 2])
    out3 = (w000 * grid[i, j, k, 3] + w100 * grid[i + 1, j, k, 3]
            + w010 * grid[i, j + 1, k, 3] + w110 * grid[i + 1, j + 1, k, 3]
            + w001 * grid[i, j, k + 1, 3] + w101 * grid[i + 1, j, k + 1, 3]
            + w011 * grid[i, j + 1, k + 1, 3] + w111 * grid[i + 1, j + 1, k + 1, 3])
    return out0, out1, out2, out3


@njit(cache=True, inline="always", fastmath=_FAST)
def _sample(grid, ox, oy, oz, h, inv, encloses, x, y, z, want_grad):
    """Trilinear [value, gx, gy, gz] at one point.

    Outside the grid the point is clamped to the box (p_c, d = |p - p_c|) and
    the value is a lower bound on the true distance, since the SDF is
    1-Lipschitz: v(p_c) - d, raised to d when the solid lies inside the box
    (``encloses``). The gradient is then the outward box direction if the box
    encloses the solid, else the gradient at p_c.
    """
    u = (x - ox) * inv
    v = (y - oy) * inv
    w = (z - oz) * inv
    # Branch-free clamping keeps the common inside case fast (measured 2x).
    cu = min(max(u, 0.0), grid.shape[0] - 1.0)
    cv = min(max(v, 0.0), grid.shape[1] - 1.0)
    cw = min(max(w, 0.0), grid.shape[2] - 1.0)
    val, gx, gy, gz = _interp(grid, cu, cv, cw, want_grad)
    eu = u - cu
    ev = v - cv
    ew = w - cw
    e2 = eu * eu + ev * ev + ew * ew
    if e2 > 0.0:
        e = np.sqrt(e2)
        d = e * h
        if encloses:
            return max(d, val - d), eu / e, ev / e, ew / e
        return val - d, gx, gy, gz
    return val, gx, gy, gz


@njit(cache=True, fastmath=_FAST)
def trilinear(grid, origin, h, encloses, points, want_grad):
    """Values (N,) and gradients (N, 3) (zeros if not wanted) at world points (N, 3)."""
    n = points.shape[0]
    out_v = np.empty(n)
    out_g = np.zeros((n, 3)) if want_grad else np.zeros((0, 3))
    ox, oy, oz = origin[0], origin[1], origin[2]
    inv = 1.0 / h
    for p in range(n):
        v, gx, gy, gz = _sample(grid, ox, oy, oz, h, inv, encloses,
                                points[p, 0], points[p, 1], points[p, 2], want_grad)
        out_v[p] = v
        if want_grad:
            out_g[p, 0] = gx
            out_g[p, 1] = gy
            out_g[p, 2] = gz
    return out_v, out_g


@njit(cache=True, fastmath=_FAST)
def min_over_poses(grid, origin, h, encloses, points, rotations, translations, tie):
    """Per pose, the minimum SDF value over transformed points and its arg-min.

    points: (N, 3) object frame; rotations: (T, 3, 3); translations: (T, 3),
    both mapping object frame to SDF frame. The arg-min is the lowest index
    whose value is within ``tie`` of the minimum, so that ties (a flat face
    on flat ground) resolve to the same point at every pose. Returns the
    minimum (T,), index (T,), world point (T, 3) and unnormalised gradient
    (T, 3) at the chosen point.
    """
    t_count = rotations.shape[0]
    n = points.shape[0]
    dist = np.empty(t_count)
    idx = np.empty(t_count, dtype=np.int64)
    world = np.empty((t_count, 3))
    grad = np.empty((t_count, 3))
    vals = np.empty(n)
    ox, oy, oz = origin[0], origin[1], origin[2]
    inv = 1.0 / h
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
            v = _sample(grid, ox, oy, oz, h, inv, encloses, x, y, z, False)[0]
            vals[p] = v
            if v < best:
                best = v
                best_i = p
        for p in range(best_i):
            if vals[p] <= best + tie:
                best_i = p
                break
        px, py, pz = points[best_i, 0], points[best_i, 1], points[best_i, 2]
        x = r[0, 0] * px + r[0, 1] * py + r[0, 2] * pz + tx
        y = r[1, 0] * px + r[1, 1] * py + r[1, 2] * pz + ty
        z = r[2, 0] * px + r[2, 1] * py + r[2, 2] * pz + tz
        v, gx, gy, gz = _sample(grid, ox, oy, oz, h, inv, encloses, x, y, z, True)
        dist[t] = best
        idx[t] = best_i
        world[t, 0] = x
        world[t, 1] = y
        world[t, 2] = z
        grad[t, 0] = gx
        grad[t, 1] = gy
        grad[t, 2] = gz
    return dist, idx, world, grad


@njit(cache=True, fastmath=_FAST)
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
