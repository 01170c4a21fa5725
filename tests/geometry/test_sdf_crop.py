"""SDFGrid.crop keeps every corner of the cells its region touches, the last ones included.

The grid is synthetic: corner (i, j, k) holds 100 i + 10 j + k, so which corners a
crop kept can be read off its values, and the expected slices are worked out by hand
from the region (origin (0.5, -0.25, 0), 0.125 m spacing, exact in binary).
"""

from __future__ import annotations

import numpy as np
import pytest

from contactbench.geometry.sdf import SDFGrid

ORIGIN = np.array([0.5, -0.25, 0.0])
H = 0.125
SHAPE = (8, 6, 5)


def _index_grid(nonlinear: bool = False) -> SDFGrid:
    i, j, k = np.meshgrid(*(np.arange(n) for n in SHAPE), indexing="ij")
    values = 100.0 * i + 10.0 * j + k
    if nonlinear:
        values = values + 7.0 * (i * j) + 3.0 * k * k - 2.0 * i * k
    grads = np.stack([i, j, k], axis=-1).astype(np.float32)
    return SDFGrid(values=values, gradients=grads, origin=ORIGIN, resolution=H)


def _at(cells) -> np.ndarray:
    """World point at fractional corner coordinates (3,)."""
    return ORIGIN + H * np.asarray(cells, dtype=np.float64)


def test_crop_keeps_the_corners_of_every_cell_the_region_touches():
    g = _index_grid()
    # x 2.4..4.8 cells -> corners 2..5; y 1.2..3.5 -> 1..4; z 0.5..2.0 (on a corner) -> 0..2.
    c = g.crop(np.stack([_at([2.4, 1.2, 0.5]), _at([4.8, 3.5, 2.0])]))
    assert c.shape == (4, 4, 3)
    np.testing.assert_array_equal(c.origin, _at([2, 1, 0]))
    assert c.values[0, 0, 0] == 210.0 and c.values[-1, -1, -1] == 542.0
    np.testing.assert_array_equal(c.values, g.values[2:6, 1:5, 0:3])
    np.testing.assert_array_equal(c.gradients, g.gradients[2:6, 1:5, 0:3])
    np.testing.assert_array_equal(c.bounds, np.stack([_at([2, 1, 0]), _at([5, 4, 2])]))
    assert c.resolution == H and not c.encloses_solid


def test_crop_past_the_box_keeps_the_last_row_column_and_layer():
    g = _index_grid()
    c = g.crop(np.stack([_at([5.5, 3.2, 2.7]), _at([20.0, 20.0, 20.0])]))
    # Clipped to the grid: corners 5..7, 3..5, 2..4, up to the very last one (7, 5, 4).
    assert c.shape == (3, 3, 3)
    assert c.values[-1, -1, -1] == 754.0 == g.values[-1, -1, -1]
    np.testing.assert_array_equal(c.values, g.values[5:8, 3:6, 2:5])
    np.testing.assert_array_equal(c.bounds[1], g.bounds[1])


def test_crop_of_the_whole_box_is_the_whole_grid():
    g = _index_grid()
    c = g.crop(g.bounds)
    assert c.shape == SHAPE
    np.testing.assert_array_equal(c.values, g.values)
    np.testing.assert_array_equal(c.origin, ORIGIN)


def test_crop_of_a_point_in_the_last_cell_is_that_cell():
    g = _index_grid()
    for point, lo in (([7.0, 5.0, 4.0], [6, 4, 3]),     # the top corner itself
                      ([6.5, 4.5, 3.5], [6, 4, 3]),     # the middle of the last cell
                      ([0.0, 0.0, 0.0], [0, 0, 0])):    # the bottom corner
        c = g.crop(np.stack([_at(point), _at(point)]))
        assert c.shape == (2, 2, 2), point
        sl = tuple(slice(a, a + 2) for a in lo)
        np.testing.assert_array_equal(c.values, g.values[sl])


def test_crop_values_match_the_full_grid_up_to_the_region_edge():
    g = _index_grid(nonlinear=True)
    region = np.stack([_at([1.3, 0.6, 0.2]), _at([5.7, 4.4, 3.1])])
    c = g.crop(region)
    rng = np.random.default_rng(3)
    inside = region[0] + rng.random((200, 3)) * (region[1] - region[0])
    # The region's top corner, and the middle of its top face on each axis.
    (x0, y0, z0), (x1, y1, z1) = (region[0] + region[1]) / 2, region[1]
    edge = np.array([[x1, y1, z1], [x1, y0, z0], [x0, y1, z0], [x0, y0, z1]])
    pts = np.concatenate([inside, edge])
    np.testing.assert_allclose(c.value(pts), g.value(pts), rtol=0, atol=1e-4)
    np.testing.assert_allclose(c.query(pts)[1], g.query(pts)[1], rtol=0, atol=1e-4)
    # On the linear grid the value is 100 i + 10 j + k at fractional corner coordinates.
    lin = _index_grid().crop(region)
    cells = (edge - ORIGIN) / H
    np.testing.assert_allclose(lin.value(edge), cells @ np.array([100.0, 10.0, 1.0]), atol=1e-4)


@pytest.mark.parametrize("bad", [np.zeros((3, 3)), np.array([[1.0, 1, 1], [0, 0, 0]]),
                                 np.array([[0.0, 0, np.nan], [1, 1, 1]])])
def test_a_bad_region_is_refused(bad):
    with pytest.raises(ValueError, match="region must be a"):
        _index_grid().crop(bad)
