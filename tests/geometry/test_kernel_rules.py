"""The SDF kernels' edge rules, against scipy's trilinear interpolation and values by hand.

Beside test_kernel_values.py: cell choice below the last cell, cell boundaries, the
outside rule inside min_over_poses, exact ties under a negative tolerance, index dtypes.
Small grids and few points, so that they run fast as plain Python too (the mutation run
strips the kernels' @njit and sets NUMBA_DISABLE_JIT=1; CI runs them jitted).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from contactbench.geometry import _kernels as K

ORIGIN = np.array([0.25, -0.5, 1.0])
H = 0.5
SHAPE = (3, 4, 5)


def _random_grid(seed: int) -> np.ndarray:
    """(3, 4, 5, 4) float32 of random values and gradients: not trilinear on any cell."""
    return np.random.default_rng(seed).uniform(-1, 1, size=(*SHAPE, 4)).astype(np.float32)


def _reference(grid, encloses, points):
    """Values (N,) and gradients (N, 3) by scipy and the outside rule of ``_sample``, by hand.

    Clamp to the box in grid coordinates (p_c, e = |p - p_c| in cells, d = e H); inside,
    the interpolated value and stored gradient; outside, v(p_c) - d, or max(d, v(p_c) - d)
    with the outward direction (p - p_c) / |p - p_c| when the box encloses the solid.
    """
    axes = [np.arange(n, dtype=np.float64) for n in grid.shape[:3]]
    interp = [RegularGridInterpolator(axes, grid[..., c].astype(np.float64)) for c in range(4)]
    u = (points - ORIGIN) / H
    c = np.clip(u, 0.0, np.array(grid.shape[:3], float) - 1.0)
    vals = np.column_stack([f(c) for f in interp])
    e = np.linalg.norm(u - c, axis=1)
    d = e * H
    out_v, out_g = vals[:, 0].copy(), vals[:, 1:].copy()
    out = e > 0
    out_v[out] -= d[out]
    if encloses:
        out_v[out] = np.maximum(d[out], vals[out, 0] - d[out])
        out_g[out] = (u - c)[out] / e[out, None]
    return out_v, out_g


def _points(seed: int, n: int) -> np.ndarray:
    """n world points over the box and up to 1.5 cells past each face."""
    lo = ORIGIN - 1.5 * H
    hi = ORIGIN + H * (np.array(SHAPE) - 1 + 1.5)
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, 3))


@pytest.mark.parametrize("encloses", [True, False])
def test_trilinear_matches_scipy_inside_and_outside_the_box(encloses):
    grid = _random_grid(3)
    pts = _points(4, 40)
    u = (pts - ORIGIN) / H
    inside = np.all((u >= 0) & (u <= np.array(SHAPE) - 1), axis=1)
    assert 5 < inside.sum() < 35  # both cases are exercised
    v, g = K.trilinear(grid, ORIGIN, H, encloses, pts, True)
    rv, rg = _reference(grid, encloses, pts)
    np.testing.assert_allclose(v, rv, rtol=0, atol=1e-9)
    np.testing.assert_allclose(g, rg, rtol=0, atol=1e-9)
    v2, g2 = K.trilinear(grid, ORIGIN, H, encloses, pts, False)
    np.testing.assert_allclose(v2, rv, rtol=0, atol=1e-9)
    assert g2.shape == (0, 3)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_trilinear_below_the_last_cell_interpolates_its_own_cell(axis):
    # Values c^2 along one axis (c the corner index): half-way through the second-to-last
    # cell, between c = n - 3 and n - 2, ((n-3)^2 + (n-2)^2) / 2 = 0.5, 2.5 and 6.5 for
    # n = 3, 4, 5; the last cell extrapolated back would give 3c - 2 -> -0.5, 1.5, 4.5.
    grid = np.zeros((*SHAPE, 4), dtype=np.float32)
    c = np.arange(SHAPE[axis], dtype=np.float32) ** 2
    grid[..., 0] = np.expand_dims(c, [a for a in range(3) if a != axis])
    cells = [0.5, 0.5, 0.5]
    cells[axis] = SHAPE[axis] - 2.5
    v, _ = K.trilinear(grid, ORIGIN, H, True, ORIGIN + H * np.array([cells]), False)
    assert v[0] == pytest.approx({0: 0.5, 1: 2.5, 2: 6.5}[axis], abs=1e-12)


def test_trilinear_is_continuous_across_cell_boundaries():
    # On an interior corner (1, 2, 3) of a random grid the value and gradient are the
    # stored ones, and just either side of it (1e-9 cells) they agree to within 1e-7.
    grid = _random_grid(5)
    corner = np.array([1.0, 2.0, 3.0])
    pts = ORIGIN + H * np.array([corner, corner - 1e-9, corner + 1e-9])
    v, g = K.trilinear(grid, ORIGIN, H, True, pts, True)
    np.testing.assert_allclose(v, grid[1, 2, 3, 0], rtol=0, atol=1e-7)
    np.testing.assert_allclose(g, np.broadcast_to(grid[1, 2, 3, 1:], (3, 3)), rtol=0, atol=1e-7)
    assert v[0] == grid[1, 2, 3, 0]


def _rotation(angle) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize("encloses", [True, False])
def test_min_over_poses_matches_a_reference_with_points_outside_the_box(encloses):
    # Object points and poses that put some points outside the box, and at pose 2 the
    # closest one too; per pose the lowest value, its index, world point and gradient.
    grid = _random_grid(6)
    obj = np.random.default_rng(7).uniform(-0.6, 0.6, size=(6, 3))
    rot = np.array([_rotation(a) for a in (0.0, 0.9, -2.0)])
    centre = ORIGIN + H * (np.array(SHAPE) - 1) / 2
    trans = centre + np.array([[0.0, 0.0, 0.0], [0.6, -0.4, 0.9], [-1.9, 0.2, -0.3]])
    world = np.einsum("tij,nj->tni", rot, obj) + trans[:, None]
    ref = [_reference(grid, encloses, w) for w in world]
    vals = np.array([r[0] for r in ref])
    best = vals.argmin(axis=1)
    u = (world[np.arange(3), best] - ORIGIN) / H
    assert np.any((u < 0) | (u > np.array(SHAPE) - 1))  # an arg-min lies outside
    d, idx, w, g = K.min_over_poses(grid, ORIGIN, H, encloses, obj, rot, trans, 0.0)
    np.testing.assert_array_equal(idx, best)
    assert idx.dtype == np.int64
    np.testing.assert_allclose(d, vals.min(axis=1), rtol=0, atol=1e-9)
    np.testing.assert_allclose(w, world[np.arange(3), best], rtol=0, atol=1e-12)
    np.testing.assert_allclose(g, [ref[t][1][best[t]] for t in range(3)], rtol=0, atol=1e-9)


def test_min_over_poses_outside_an_enclosing_box_uses_the_bound_and_the_outward_normal():
    # Constant field 0.2 on a 2 x 2 x 2 grid at H = 1 from the origin, stored gradient
    # (0, 0, 1). Points 0.5 m past x = 1 and 0.3 m past x = 1: d = 0.5 and 0.3. Enclosing,
    # max(d, 0.2 - d) = 0.5 and 0.3, so point 1 with the outward normal (1, 0, 0); cropped,
    # 0.2 - d = -0.3 and -0.1, so point 0 with the stored gradient.
    grid = np.zeros((2, 2, 2, 4), dtype=np.float32)
    grid[..., 0] = 0.2
    grid[..., 3] = 1.0
    pts = np.array([[1.5, 0.5, 0.5], [1.3, 0.5, 0.5]])
    args = (grid, np.zeros(3), 1.0)
    pose = (pts, np.eye(3)[None], np.zeros((1, 3)), 0.0)
    d, idx, _, g = K.min_over_poses(*args, True, *pose)
    assert idx[0] == 1 and d[0] == pytest.approx(0.3, abs=1e-7)
    np.testing.assert_allclose(g[0], [1.0, 0.0, 0.0], atol=1e-7)
    d, idx, _, g = K.min_over_poses(*args, False, *pose)
    assert idx[0] == 0 and d[0] == pytest.approx(-0.3, abs=1e-7)
    np.testing.assert_allclose(g[0], [0.0, 0.0, 1.0], atol=1e-7)


def test_min_over_poses_keeps_the_first_exact_minimum_even_under_a_negative_tolerance():
    # Heights 0.5, 0.25, 0.25 on v = z: points 1 and 2 tie exactly. No point is within a
    # negative tolerance of the minimum, so the first of the exact minima stays: 1.
    grid = np.zeros((2, 2, 2, 4), dtype=np.float32)
    grid[:, :, 1, 0] = 1.0
    pts = np.array([[0.5, 0.5, 0.5], [0.5, 0.5, 0.25], [0.5, 0.5, 0.25]])
    for tie in (0.0, -1e-3):
        d, idx, _, _ = K.min_over_poses(grid, np.zeros(3), 1.0, True, pts, np.eye(3)[None],
                                        np.zeros((1, 3)), tie)
        assert idx[0] == 1 and d[0] == 0.25


def test_farthest_point_sampling_returns_int64_indices_from_the_start():
    pts = np.array([[0.0, 0, 0], [1.0, 0, 0], [3.0, 0, 0], [7.0, 0, 0], [7.5, 0, 0]])
    out = K.farthest_point_sampling(pts, 3, 2)
    # From 3: 7.5 is 4.5 away (index 4), then 0 (min(3, 7.5) = 3 beats 1 -> 2, 7 -> 0.5).
    np.testing.assert_array_equal(out, [2, 4, 0])
    assert out.dtype == np.int64 and out.shape == (3,)
    np.testing.assert_array_equal(K.farthest_point_sampling(pts, 1, 4), [4])
