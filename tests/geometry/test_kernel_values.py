"""The numba kernels of contactbench.geometry._kernels against values worked out by hand.

Packed grids of known fields. mutmut 3 does not mutate decorated functions, so the mutation
run (benchmarks/mutation_report.py, NUMBA_MODULES) strips the kernels' @njit in its snapshot
and runs these with NUMBA_DISABLE_JIT=1: keep them fast as plain Python.
"""

from __future__ import annotations

import numpy as np
import pytest

from contactbench.geometry import _kernels as K
from tests.geometry.test_queries import _fps_reference


def _packed(shape, field, grad=None) -> np.ndarray:
    """(nx, ny, nz, 4) float32 [value, gx, gy, gz] of field(i, j, k) and grad(i, j, k)."""
    i, j, k = np.meshgrid(*(np.arange(n, dtype=np.float64) for n in shape), indexing="ij")
    out = np.zeros((*shape, 4), dtype=np.float32)
    out[..., 0] = field(i, j, k)
    if grad is not None:
        out[..., 1:] = grad(i, j, k)
    return out


def _poly(i, j, k):
    return i + 2 * j + 4 * k + 8 * i * j * k


def _ijk(i, j, k):
    return np.stack([i, j, k], axis=-1)


def _grads(i, j, k):
    """Three different trilinear fields, so every corner of every channel matters."""
    return np.stack([1 + 3 * i + 5 * j + 7 * k + 11 * i * j + 13 * j * k + 17 * i * k
                     + 19 * i * j * k,
                     2 - i + 4 * j - 3 * k + 6 * i * j - 5 * j * k + 9 * i * k - 8 * i * j * k,
                     -1 + 2 * i - 6 * j + 10 * k - 4 * i * j + 12 * j * k - 13 * i * k
                     + 16 * i * j * k], axis=-1)


def _grads_at(u, v, w):
    return _grads(np.float64(u), np.float64(v), np.float64(w))


ORIGIN = np.array([1.0, -2.0, 0.5])
H = 0.5


def _world(cells) -> np.ndarray:
    return ORIGIN + H * np.atleast_2d(np.asarray(cells, dtype=np.float64))


def test_trilinear_inside_a_cell():
    grid = _packed((2, 3, 2), _poly, _ijk)
    # Cell coordinates (0.25, 1.5, 0.75): 0.25 + 3 + 3 + 8 * 0.25 * 1.5 * 0.75 = 8.5, and the
    # stored gradient (i, j, k) interpolates to (0.25, 1.5, 0.75).
    v, g = K.trilinear(grid, ORIGIN, H, True, _world([0.25, 1.5, 0.75]), True)
    assert v[0] == pytest.approx(8.5, abs=1e-12)
    np.testing.assert_allclose(g[0], [0.25, 1.5, 0.75], atol=1e-12)
    v, g = K.trilinear(grid, ORIGIN, H, True, _world([0.25, 1.5, 0.75]), False)
    assert v[0] == pytest.approx(8.5, abs=1e-12) and g.shape == (0, 3)


@pytest.mark.parametrize("cell", [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0),
                                  (1, 0, 1), (0, 1, 1), (1, 1, 1)])
def test_trilinear_gradient_channels_weight_every_corner(cell):
    # The gradient channels hold three distinct trilinear polynomials, so interpolating
    # them reproduces each polynomial at any point: here near each corner of cell (0, 1, 0),
    # at 0.2 / 0.8 fractions, e.g. (0.2, 1.2, 0.2) for corner (0, 0, 0). Three corners per
    # axis, so that a wrong neighbour index (i - 1 = -1 wraps to 2) is a different corner.
    grid = _packed((3, 3, 3), _poly, _grads)
    u, v, w = (0.2 + 0.6 * c for c in cell)
    v += 1.0
    val, g = K.trilinear(grid, ORIGIN, H, True, _world([u, v, w]), True)
    np.testing.assert_allclose(g[0], _grads_at(u, v, w), rtol=0, atol=1e-9)
    assert val[0] == pytest.approx(_poly(u, v, w), abs=1e-9)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_trilinear_in_the_last_cell_of_an_axis_interpolates_that_cell(axis):
    # Values c^2 along one axis of a 3 x 4 x 5 grid (c the corner index on it). Half-way
    # through that axis' last cell, between c = n - 2 and n - 1: ((n-2)^2 + (n-1)^2) / 2,
    # i.e. 2.5, 6.5 and 12.5 for n = 3, 4, 5; the cell before would extrapolate to a
    # different number.
    shape = (3, 4, 5)
    grid = _packed(shape, lambda i, j, k: (i, j, k)[axis] ** 2)
    cells = [0.5, 0.5, 0.5]
    cells[axis] = shape[axis] - 1.5
    v, _ = K.trilinear(grid, ORIGIN, H, True, _world(cells), False)
    assert v[0] == pytest.approx({0: 2.5, 1: 6.5, 2: 12.5}[axis], abs=1e-12)


def test_trilinear_on_the_last_corner_uses_the_last_cell():
    grid = _packed((2, 3, 2), _poly, _ijk)
    # The top corner (1, 2, 1): 1 + 4 + 4 + 16 = 25; the one below it in y, (1, 1, 1): 15.
    v, g = K.trilinear(grid, ORIGIN, H, True, _world([[1, 2, 1], [1, 1, 1], [0, 0, 0]]), True)
    np.testing.assert_allclose(v, [25.0, 15.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(g[0], [1.0, 2.0, 1.0], atol=1e-12)


def test_outside_an_enclosing_box_the_value_is_a_lower_bound_and_the_gradient_outward():
    grid = _packed((2, 2, 2), lambda i, j, k: 0.2 + 0 * i, lambda i, j, k: _ijk(0 * i, i, 0 * i))
    # Past a corner on all three axes of a 2 x 3 x 5 grid: 0.2, 0.4 and 0.4 cells past
    # (1, 2, 4), i.e. (0.1, 0.2, 0.2) m, d = 0.3 m: max(0.3, 0.2 - 0.3) = 0.3, direction
    # (1, 2, 2) / 3.
    big = _packed((2, 3, 5), lambda i, j, k: 0.2 + 0 * i)
    v, g = K.trilinear(big, ORIGIN, H, True, _world([1.2, 2.4, 4.4]), True)
    assert v[0] == pytest.approx(0.3, abs=1e-7)
    np.testing.assert_allclose(g[0], np.array([1.0, 2.0, 2.0]) / 3, atol=1e-7)
    # Below the origin on all three axes: (-0.2, -0.4, -0.4) cells, same distance.
    v, g = K.trilinear(big, ORIGIN, H, True, _world([-0.2, -0.4, -0.4]), True)
    assert v[0] == pytest.approx(0.3, abs=1e-7)
    np.testing.assert_allclose(g[0], -np.array([1.0, 2.0, 2.0]) / 3, atol=1e-7)
    # 0.3 cells past x = 1 and 0.4 past y = 1 (H = 0.5): 0.15 and 0.2 m, d = 0.25 m;
    # max(0.25, 0.2 - 0.25) = 0.25, direction (0.15, 0.2, 0) / 0.25 = (0.6, 0.8, 0).
    p = _world([1.3, 1.4, 0.5])
    v, g = K.trilinear(grid, ORIGIN, H, True, p, True)
    assert v[0] == pytest.approx(0.25, abs=1e-7)
    np.testing.assert_allclose(g[0], [0.6, 0.8, 0.0], atol=1e-7)
    # Just outside, v(p_c) - d wins: 1e-3 cells = 5e-4 m, max(5e-4, 0.2 - 5e-4) = 0.1995.
    v, _ = K.trilinear(grid, ORIGIN, H, True, _world([0.5, 0.5, -1e-3]), True)
    assert v[0] == pytest.approx(0.1995, abs=1e-7)


def test_outside_a_cropped_box_the_value_is_reduced_by_the_distance():
    grid = _packed((2, 2, 2), lambda i, j, k: 0.2 + 0 * i, lambda i, j, k: _ijk(0 * i, i, 0 * i))
    v, g = K.trilinear(grid, ORIGIN, H, False, _world([1.3, 1.4, 0.5]), True)
    # 0.2 - 0.25 = -0.05; the gradient is the stored one at the clamped point (1, 1, 0.5):
    # (0, i, 0) = (0, 1, 0).
    assert v[0] == pytest.approx(-0.05, abs=1e-7)
    np.testing.assert_allclose(g[0], [0.0, 1.0, 0.0], atol=1e-7)
    v, _ = K.trilinear(grid, ORIGIN, H, False, _world([-2.0, 0.5, 0.5]), False)
    assert v[0] == pytest.approx(0.2 - 1.0, abs=1e-7)  # 2 cells = 1 m below x = 0


PLANE_ORIGIN = np.array([-1.0, -1.5, -1.25])


def _plane_grid() -> np.ndarray:
    """v = 0.5 x - 0.25 y + z in metres from PLANE_ORIGIN at H = 3 (2 x 2 x 2 corners).

    At corner (i, j, k): 0.5 (-1 + 3 i) - 0.25 (-1.5 + 3 j) + (-1.25 + 3 k)
    = -1.375 + 1.5 i - 0.75 j + 3 k.
    """
    return _packed((2, 2, 2), lambda i, j, k: -1.375 + 1.5 * i - 0.75 * j + 3 * k,
                   lambda i, j, k: _ijk(0.5 + 0 * i, -0.25 + 0 * i, 1 + 0 * i))


def _rotation(axis, angle) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def test_min_over_poses_with_a_general_rotation_origin_and_spacing():
    pts = np.array([[0.1, 0.2, 0.3], [0.2, -0.1, 0.25], [-0.3, 0.3, -0.2], [0.05, 0.0, 0.1]])
    rot = np.array([_rotation([1, 2, 3], 0.7), _rotation([-2, 1, 0.5], 2.1)])
    trans = np.array([[0.1, -0.2, 0.05], [-0.1, 0.15, 0.0]])
    world = np.einsum("tij,nj->tni", rot, pts) + trans[:, None]
    vals = world @ np.array([0.5, -0.25, 1.0])  # the plane field, exact under trilinear
    d, idx, w, g = K.min_over_poses(_plane_grid(), PLANE_ORIGIN, 3.0, True, pts, rot, trans,
                                    0.0)
    np.testing.assert_array_equal(idx, vals.argmin(axis=1))
    np.testing.assert_allclose(d, vals.min(axis=1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(w, world[[0, 1], idx], rtol=0, atol=1e-12)
    np.testing.assert_allclose(g, [[0.5, -0.25, 1.0]] * 2, rtol=0, atol=1e-12)


def test_min_over_poses_takes_the_first_of_several_ties_and_counts_the_tolerance_edge():
    # Heights 0.375, 0.25 + 1/64, 0.25 + 1/32 and 0.25 (exact in binary): minimum point 3.
    z = np.array([0.375, 0.25 + 1 / 64, 0.25 + 1 / 32, 0.25])
    pts = np.column_stack([np.full(4, 0.5), np.full(4, 0.5), z])
    args = (_height_grid(), np.zeros(3), 1.0, True, pts, np.eye(3)[None], np.zeros((1, 3)))
    # Tie 1/32: points 1 and 2 are within it (2 exactly on the edge): the first, 1.
    assert K.min_over_poses(*args, 1 / 32)[1][0] == 1
    # Tie 1/8: 0.375 - 0.25 = 1/8 exactly, so point 0 counts too.
    assert K.min_over_poses(*args, 1 / 8)[1][0] == 0
    # Tie 1/64 - 2^-20: only point 3 itself.
    assert K.min_over_poses(*args, 1 / 64 - 2.0**-20)[1][0] == 3


def _height_grid() -> np.ndarray:
    """v = z in metres on [0, 1]^3 at H = 1 (two corners per axis), gradient +z."""
    return _packed((2, 2, 2), lambda i, j, k: k, lambda i, j, k: _ijk(0 * i, 0 * i, 1 + 0 * i))


def test_min_over_poses_transforms_the_points_and_takes_the_lowest():
    pts = np.array([[0.1, 0.2, 0.3], [0.2, 0.1, 0.5], [0.3, 0.3, 0.4]])
    # Pose 0: identity shifted by (0.1, 0.1, 0.2): heights 0.5, 0.7, 0.6 -> point 0.
    # Pose 1: 90 degrees about x (y -> z, z -> -y), shifted by (0.5, 0.8, 0.0):
    # z' = y: 0.2, 0.1, 0.3 -> point 1 at (0.7, 0.8 - 0.5, 0.1) = (0.7, 0.3, 0.1).
    rot = np.array([np.eye(3), [[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]])
    trans = np.array([[0.1, 0.1, 0.2], [0.5, 0.8, 0.0]])
    d, idx, world, grad = K.min_over_poses(_height_grid(), np.zeros(3), 1.0, True, pts, rot,
                                           trans, 0.0)
    np.testing.assert_allclose(d, [0.5, 0.1], atol=1e-12)
    np.testing.assert_array_equal(idx, [0, 1])
    np.testing.assert_allclose(world, [[0.2, 0.3, 0.5], [0.7, 0.3, 0.1]], atol=1e-12)
    np.testing.assert_allclose(grad, [[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]], atol=1e-12)


def test_min_over_poses_resolves_ties_to_the_lowest_index_within_the_tolerance():
    # Heights 0.3, 0.1 + 5e-7 and 0.1: the minimum is point 2; point 1 is 5e-7 above it.
    pts = np.array([[0.5, 0.5, 0.3], [0.5, 0.5, 0.1 + 5e-7], [0.5, 0.5, 0.1]])
    args = (_height_grid(), np.zeros(3), 1.0, True, pts, np.eye(3)[None], np.zeros((1, 3)))
    d, idx, world, _ = K.min_over_poses(*args, 6e-7)
    assert idx[0] == 1 and d[0] == pytest.approx(0.1, abs=1e-12)  # within 6e-7
    assert world[0, 2] == pytest.approx(0.1 + 5e-7, abs=1e-12)
    d, idx, _, _ = K.min_over_poses(*args, 4e-7)
    assert idx[0] == 2 and d[0] == pytest.approx(0.1, abs=1e-12)  # not within 4e-7


def test_farthest_point_sampling_on_a_line():
    pts = np.array([[0.0, 0, 0], [1.0, 0, 0], [3.0, 0, 0], [7.0, 0, 0]])
    # From 0: farthest is 7 (index 3); then min distances 0, 1, 3, 0 -> index 2; then 1.
    np.testing.assert_array_equal(K.farthest_point_sampling(pts, 4, 0), [0, 3, 2, 1])
    # From 7: 0 (index 0), then 3 (min(3, 4) = 3 beats min(1, 6) = 1).
    np.testing.assert_array_equal(K.farthest_point_sampling(pts, 3, 3), [3, 0, 2])


def test_farthest_point_sampling_in_3d_matches_a_numpy_reference():
    pts = np.random.default_rng(1).normal(size=(200, 3)) * [1.0, 0.5, 2.0]
    np.testing.assert_array_equal(K.farthest_point_sampling(pts, 20, 7), _fps_reference(pts, 20, 7))
    # By hand, squared: from the origin, (0, 0, 3) beats (0, 2, 0) and (1, 1, 1) (9, 4, 3); then
    # (0, 2, 0): min(4, 13) = 4 beats (1, 1, 1): min(3, 6) = 3.
    small = np.array([[0.0, 0, 0], [0, 2, 0], [1, 1, 1], [0, 0, 3]])
    np.testing.assert_array_equal(K.farthest_point_sampling(small, 4, 0), [0, 3, 1, 2])
    # From (0, 0, 3): squared distances 9, 13 and 6, so (0, 2, 0).
    np.testing.assert_array_equal(K.farthest_point_sampling(small, 2, 3), [3, 1])


def test_farthest_point_sampling_takes_the_lowest_index_of_equal_distances():
    pts = np.array([[0.0, 0, 0], [0.0, 2, 0], [2.0, 0, 0], [0.0, 0, 2]])
    np.testing.assert_array_equal(K.farthest_point_sampling(pts, 2, 0), [0, 1])
