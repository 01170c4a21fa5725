"""Environment assets: support slabs, terrains, the tilted hole, a shelf and a plate rack."""

from __future__ import annotations

import functools

import numpy as np
import trimesh

from contactbench.geometry.assets._build import _check_positive, _finish, _polygon, _prism, _slab
from contactbench.geometry.assets._registry import AssetSpec
from contactbench.geometry.assets.shapes import (
    fractal_heights,
    make_box,
    make_heightfield,
    make_holed_block,
)
from contactbench.geometry.mesh import boolean_union

__all__ = ["SPECS", "make_plate_rack", "make_shelf"]


def make_shelf(width: float = 0.60, depth: float = 0.30, height: float = 0.80, *,
               board: float = 0.018, shelves: int = 1) -> trimesh.Trimesh:
    """Shelf unit: two sides, bottom, top and back panels plus ``shelves`` boards.

    Parameters
    ----------
    width, depth, height
        Outer size along x, y, z, m. The open front faces -y.
    board
        Panel thickness, m.
    shelves
        Number of evenly spaced inner boards.

    Returns
    -------
    trimesh.Trimesh
        One solid; origin at the centre of the bottom face.
    """
    _check_positive("width, depth, height, board", width, depth, height, board)
    w, d, h, t = width / 2, depth / 2, height, board
    parts = [_slab((-w, -d, 0), (-w + t, d, h)), _slab((w - t, -d, 0), (w, d, h)),
             _slab((-w, -d, 0), (w, d, t)), _slab((-w, -d, h - t), (w, d, h)),
             _slab((-w, d - t, 0), (w, d, h))]
    for k in range(1, shelves + 1):
        z = k * h / (shelves + 1)
        # Boards overlap sides and back by 1 mm so the union fuses them.
        parts.append(_slab((-w + t - 1e-3, -d, z - t / 2), (w - t + 1e-3, d - t + 1e-3, z + t / 2)))
    return _finish(boolean_union(parts), "shelf")


def make_plate_rack(length: float = 0.30, depth: float = 0.18, *, base: float = 0.015,
                    pins: int = 9, pin_radius: float = 0.004, pin_height: float = 0.10,
                    row_offset: float = 0.06) -> trimesh.Trimesh:
    """Plate rack: a base plate with two rows of upright pins along x.

    Plates stand in the slots between neighbouring pins.

    Parameters
    ----------
    length, depth, base
        Base size along x, y and its thickness, m.
    pins
        Pins per row, evenly spaced over 80% of the length.
    pin_radius, pin_height
        m (the height is above the base).
    row_offset
        The rows sit at y = +/- row_offset, m.

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre of the bottom face.
    """
    _check_positive("length, depth, base, pin", length, depth, base, pin_radius, pin_height)
    if pins < 2 or row_offset + pin_radius >= depth / 2:
        raise ValueError("pass pins >= 2 and row_offset + pin_radius < depth / 2")
    parts = [_slab((-length / 2, -depth / 2, 0), (length / 2, depth / 2, base))]
    pin = _polygon("round", 2 * pin_radius, 24)
    for y in (-row_offset, row_offset):
        for x in np.linspace(-0.4 * length, 0.4 * length, pins):
            parts.append(_prism(pin + np.array([x, y]), base - 1e-3, base + pin_height))
    return _finish(boolean_union(parts), "plate_rack")


def _curved_surface() -> trimesh.Trimesh:
    x = np.linspace(-1.0, 1.0, 121)
    return make_heightfield(np.tile(0.08 * x**2, (31, 1)), (0.6, 0.6))


def _uneven_terrain() -> trimesh.Trimesh:
    return make_heightfield(fractal_heights((101, 101), seed=0, amplitude=0.015), (1.0, 1.0))


_P = functools.partial
SPECS: tuple[AssetSpec, ...] = (
    AssetSpec("plane", "environment", "slab 1 x 1 x 0.05 m, top face at z = 0",
              _P(make_box, (1.0, 1.0, 0.05), frame="top")),
    AssetSpec("block_pivot", "environment", "static block 0.05 x 0.30 x 0.05 m to pivot "
              "objects against; origin at the bottom face centre",
              _P(make_box, (0.05, 0.30, 0.05))),
    AssetSpec("curved_surface", "environment", "half-pipe 0.6 x 0.6 m, z = 0.08 (2x/0.6)^2 "
              "(lowest line z = 0 along y), 5 cm below its lowest point", _curved_surface),
    AssetSpec("uneven_terrain", "environment", "fractal terrain 1 x 1 m (seed 0, Hurst "
              "0.8, 1 cm grid), heights within +/- 15 mm of z = 0", _uneven_terrain),
    AssetSpec("tilted_hole", "environment", "block 0.2 x 0.2 x 0.08 m, top at z = 0, with a "
              "30 mm square hole 50 mm deep, its axis tilted 30 deg (descending towards +x)",
              _P(make_holed_block, (0.2, 0.2), 0.08, "rect", 0.03, 0.05, tilt_deg=30.0,
                 frame="top")),
    AssetSpec("shelf", "environment", "shelf 0.6 x 0.3 x 0.8 m, one board at 0.4 m, open "
              "to -y; origin at the bottom face centre", make_shelf),
    AssetSpec("plate_rack", "environment", "plate rack: base 0.30 x 0.18 m, two rows of 9 "
              "pins 0.10 m high; origin at the bottom face centre", make_plate_rack),
)
