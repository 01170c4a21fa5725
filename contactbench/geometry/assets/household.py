"""Household manipulands: bottle, cup, carton and bin."""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np
import trimesh

from contactbench.geometry.assets._build import (
    _check_positive,
    _finish,
    _loft,
    _polygon,
    _prism,
    _superellipse,
)
from contactbench.geometry.assets._registry import AssetSpec
from contactbench.geometry.assets.shapes import make_cylinder
from contactbench.geometry.mesh import boolean_difference, boolean_union

__all__ = ["SPECS", "make_bin", "make_bottle", "make_carton", "make_cup"]


def make_bottle(width: float = 0.095, depth: float = 0.060, height: float = 0.190, *,
                segments: int = 64) -> trimesh.Trimesh:
    """Mustard-bottle-like squeeze bottle (YCB 006 stand-in).

    A rounded-rectangle (superellipse) body with a filleted base, rounded
    shoulders into a round neck, and a conical flip-top cap.

    Parameters
    ----------
    width, depth, height
        Overall size along x, y, z, m (defaults 0.095 x 0.060 x 0.190).
    segments
        Vertices per cross-section ring (64 gives ~3,800 faces).

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre of the base, +z up.
    """
    _check_positive("width, depth, height", width, depth, height)
    a0, b0 = width / 2, depth / 2
    fillet = 0.15 * b0
    z_sh, z_neck, z_cap0, z_cap1 = (f * height for f in (0.68, 0.84, 0.87, 0.92))
    r_neck, r_cap, r_tip = 0.2 * b0 * 2, 0.26 * b0 * 2, 0.09 * b0 * 2
    rings = []
    # (z, semi-axis a, semi-axis b, superellipse exponent)
    for u in np.linspace(0, 1, 6):  # filleted base edge
        inset = fillet * (1 - math.sqrt(max(0.0, 1 - (1 - u) ** 2)))
        rings.append((u * fillet, a0 - inset, b0 - inset, 2.6))
    rings.append((0.5 * z_sh, a0, b0, 2.6))
    for u in np.linspace(0, 1, 13)[:-1]:  # shoulder: quarter-ellipse to the neck
        w = 1 - math.sqrt(max(0.0, 1 - u * u))
        rings.append((z_sh + u * (z_neck - z_sh), a0 + (r_neck - a0) * w,
                      b0 + (r_neck - b0) * w, 2.6 - 0.6 * u))
    rings += [(z_neck, r_neck, r_neck, 2.0), (z_cap0, r_neck, r_neck, 2.0),
              (z_cap0, r_cap, r_cap, 2.0), (z_cap1, r_cap, r_cap, 2.0)]
    for u in np.linspace(0, 1, 7)[1:]:  # conical nozzle, slightly rounded
        r = r_cap + (r_tip - r_cap) * u ** 1.3
        rings.append((z_cap1 + u * (height - z_cap1), r, r, 2.0))
    loops = [np.column_stack([_superellipse(a, b, n, segments), np.full(segments, z)])
             for z, a, b, n in rings]
    return _finish(_loft(loops), "bottle")


def make_cup(radius: float = 0.040, height: float = 0.095, *, wall: float = 0.0035,
             base: float = 0.006, handle_radius: float = 0.028, handle_tube: float = 0.0055,
             segments: int = 96) -> trimesh.Trimesh:
    """Cup: a hollow cylinder with a bottom and a half-torus handle on +x.

    Parameters
    ----------
    radius, height
        Outer radius and height, m.
    wall, base
        Side-wall and bottom thickness, m.
    handle_radius, handle_tube
        Major radius of the handle's torus segment and radius of its tube, m.
        The handle lies in the xz-plane, centred at mid-height.
    segments
        Facets around the cup.

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre of the bottom face, opening towards +z.
    """
    import manifold3d

    _check_positive("radius, height, wall, base, handle", radius, height, wall, base,
                    handle_radius, handle_tube)
    if wall >= radius or base >= height or 2 * (handle_radius + handle_tube) >= height:
        raise ValueError("cup walls / handle do not fit; pass wall < radius, base < height "
                         "and a handle smaller than the height")
    outer = _prism(_polygon("round", 2 * radius, segments), 0.0, height)
    cavity = _prism(_polygon("round", 2 * (radius - wall), segments), base, height + 1e-3)
    handle = (manifold3d.CrossSection.circle(handle_tube, 24)
              .translate((handle_radius, 0.0)).revolve(48, 180.0)
              .rotate((0.0, 0.0, -90.0)).rotate((90.0, 0.0, 0.0))
              .translate((radius - 0.5 * wall, 0.0, 0.5 * height)))
    # Union first, then hollow: trims the handle ends that reach the cavity.
    return _finish(boolean_difference(boolean_union([outer, handle]), cavity), "cup")


def make_carton(width: float = 0.065, depth: float = 0.065, body_height: float = 0.160, *,
                gable: float = 0.025, fin: float = 0.010) -> trimesh.Trimesh:
    """Gable-top juice carton: a box, a roof-shaped top (ridge along y) and a seal fin.

    Parameters
    ----------
    width, depth, body_height
        Box part along x, y, z, m.
    gable
        Height of the roof above the box, m.
    fin
        Height of the sealed fin on the ridge (4 mm thick), m; 0 for none.

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre of the bottom face; total height
        ``body_height + gable + fin``.
    """
    _check_positive("width, depth, body_height, gable", width, depth, body_height, gable)
    box = trimesh.creation.box(extents=(width, depth, body_height))
    box.apply_translation((0, 0, body_height / 2))
    # Roof: triangle in the xz-plane extruded along y (overlaps the box by 1 mm).
    tri = np.array([[-width / 2, -1e-3], [width / 2, -1e-3], [0.0, gable]])
    roof = _prism(tri, -depth / 2, depth / 2)
    roof.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (1, 0, 0)))
    roof.apply_translation((0, 0, body_height))
    parts = [box, roof]
    if fin > 0:
        seal = trimesh.creation.box(extents=(0.004, depth, fin + 0.004))
        seal.apply_translation((0, 0, body_height + gable + fin / 2 - 0.002))
        parts.append(seal)
    return _finish(boolean_union(parts), "carton")


def make_bin(extents: Sequence[float] = (0.30, 0.20, 0.10), *, wall: float = 0.006,
             base: float = 0.006) -> trimesh.Trimesh:
    """Open-top bin: a box with its inside removed above a floor.

    Parameters
    ----------
    extents
        (3,) outer size, m.
    wall, base
        Wall and floor thickness, m.

    Returns
    -------
    trimesh.Trimesh
        Solid walls and floor; origin at the centre of the bottom face.
    """
    ex, ey, ez = (float(v) for v in extents)
    _check_positive("extents, wall, base", ex, ey, ez, wall, base)
    if 2 * wall >= min(ex, ey) or base >= ez:
        raise ValueError("bin walls do not fit; pass 2 * wall < width and base < height")
    outer = trimesh.creation.box(extents=(ex, ey, ez))
    outer.apply_translation((0, 0, ez / 2))
    inner = trimesh.creation.box(extents=(ex - 2 * wall, ey - 2 * wall, ez))
    inner.apply_translation((0, 0, base + ez / 2))
    return _finish(boolean_difference(outer, inner), "bin")


_P = functools.partial
SPECS: tuple[AssetSpec, ...] = (
    AssetSpec("bottle", "manipuland", "mustard-like bottle 0.095 x 0.060 x 0.190 m, oval "
              "body, shoulders and cap; origin at the base centre", make_bottle),
    AssetSpec("cup", "manipuland", "cup, radius 4 cm, 9.5 cm high, handle on +x; origin at "
              "the bottom face centre", make_cup),
    AssetSpec("carton", "manipuland", "gable-top juice carton 0.065 x 0.065 x 0.195 m; "
              "origin at the bottom face centre", make_carton),
    AssetSpec("plate", "manipuland", "flat plate, diameter 0.20 m, 12 mm thick; origin at "
              "the bottom face centre", _P(make_cylinder, 0.10, 0.012, segments=96)),
    AssetSpec("bin", "manipuland", "open-top bin 0.30 x 0.20 x 0.10 m, 6 mm walls (STOCS "
              "basket stand-in); origin at the bottom face centre", make_bin),
)
