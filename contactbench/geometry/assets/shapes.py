"""Generic solids: boxes, cylinders, holed blocks, height fields and extrusions."""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np
import trimesh

from contactbench.geometry.assets._build import (
    _check_positive,
    _finish,
    _polygon,
    _prism,
    _shift_to_frame,
    _signed_area,
)
from contactbench.geometry.assets._registry import AssetSpec
from contactbench.geometry.mesh import boolean_difference, from_manifold

__all__ = ["SPECS", "fractal_heights", "make_box", "make_cylinder", "make_extrusion",
           "make_heightfield", "make_holed_block"]


def make_box(extents: Sequence[float], *, frame: str = "bottom") -> trimesh.Trimesh:
    """Axis-aligned box.

    Parameters
    ----------
    extents
        (3,) side lengths along x, y, z, m.
    frame
        Origin at the centre of the ``"bottom"`` face (default), the box
        ``"center"``, or the centre of the ``"top"`` face (support slabs).
    """
    e = np.asarray(extents, dtype=float)
    if e.shape != (3,):
        raise ValueError(f"extents must be 3 lengths (x, y, z) in metres, got {extents!r}")
    _check_positive("extents", *e)
    return _finish(_shift_to_frame(trimesh.creation.box(extents=e), frame), "box")


def make_cylinder(radius: float, height: float, *, segments: int | None = None,
                  frame: str = "bottom") -> trimesh.Trimesh:
    """Cylinder about +z (vertices on the circle, ``segments`` facets).

    Parameters
    ----------
    radius, height
        m.
    segments
        Facet count; default meets :data:`FACET_TOLERANCE_M`.
    frame
        ``"bottom"``, ``"center"`` or ``"top"`` (see :func:`make_box`).
    """
    _check_positive("radius, height", radius, height)
    mesh = _prism(_polygon("round", 2 * radius, segments), 0.0, height)
    return _finish(_shift_to_frame(mesh, frame), "cylinder")


def make_holed_block(footprint: Sequence[float], height: float, hole_kind: str,
                     hole_size: float, hole_depth: float, *, tilt_deg: float = 0.0,
                     segments: int | None = None, frame: str = "bottom") -> trimesh.Trimesh:
    """Block with a blind hole entering the centre of its top face.

    Parameters
    ----------
    footprint
        (2,) block size in x and y, m.
    height
        Block height, m.
    hole_kind
        ``"round"`` (diameter ``hole_size``) or ``"rect"`` (square of width ``hole_size``).
    hole_size, hole_depth
        m. The depth is measured along the hole axis from the top face centre
        to the (flat, axis-normal) floor.
    tilt_deg
        Tilt of the hole axis from vertical, deg: going down, the hole runs
        along (sin t, 0, -cos t), i.e. it descends towards +x.
    segments
        Facets of a round hole; default meets :data:`FACET_TOLERANCE_M`.
    frame
        ``"bottom"`` (origin at the bottom face centre) or ``"top"`` (top at
        z = 0, for support surfaces); ``"center"`` also accepted.
    """
    fx, fy = (float(v) for v in footprint)
    _check_positive("footprint, height, hole_size, hole_depth", fx, fy, height, hole_size,
                    hole_depth)
    t = math.radians(tilt_deg)
    if not 0 <= t < math.radians(80):
        raise ValueError(f"tilt_deg must be in [0, 80), got {tilt_deg!r}")
    half = 0.5 * hole_size  # both cross-sections are axis-aligned in x and y
    if hole_depth * math.cos(t) + half * math.sin(t) >= height:
        raise ValueError("the hole would break through the bottom; pass a larger height or "
                         "a smaller hole_depth")
    if max(hole_depth * math.sin(t) + half * math.cos(t), half / math.cos(t)) >= 0.5 * min(fx, fy):
        raise ValueError("the hole would break through a side wall; pass a larger footprint")
    block = trimesh.creation.box(extents=(fx, fy, height))
    block.apply_translation((0, 0, 0.5 * height))
    # The cutter pokes above the top (also on its low side when tilted) so
    # the boolean leaves no sliver.
    poke = hole_size * (1 + math.tan(t)) + 1e-3
    cutter = _prism(_polygon(hole_kind, hole_size, segments), -hole_depth, poke)
    if t:
        # Rotate -t about y so the hole descends along (sin t, 0, -cos t).
        cutter.apply_transform(trimesh.transformations.rotation_matrix(-t, (0, 1, 0)))
    cutter.apply_translation((0, 0, height))
    return _finish(_shift_to_frame(boolean_difference(block, cutter), frame), "holed_block")


def make_heightfield(heights: np.ndarray, size_xy: Sequence[float], *,
                     thickness: float = 0.05) -> trimesh.Trimesh:
    """Solid under a height map: gridded top surface, vertical sides, flat bottom.

    Parameters
    ----------
    heights
        (ny, nx) float, top-surface z (m) at x = linspace(-sx/2, sx/2, nx),
        y = linspace(-sy/2, sy/2, ny); ``heights[j, i]`` is at (x_i, y_j).
    size_xy
        (2,) extent (sx, sy) in x and y, m; centred on the origin.
    thickness
        Depth of the flat bottom below the lowest height, m.

    Returns
    -------
    trimesh.Trimesh
        Watertight solid in the world frame of the heights.
    """
    h = np.asarray(heights, dtype=float)
    if h.ndim != 2 or min(h.shape) < 2 or not np.all(np.isfinite(h)):
        raise ValueError(f"heights must be a finite (ny, nx) array with nx, ny >= 2, got "
                         f"shape {h.shape}")
    sx, sy = (float(v) for v in size_xy)
    _check_positive("size_xy, thickness", sx, sy, thickness)
    ny, nx = h.shape
    gx, gy = np.meshgrid(np.linspace(-sx / 2, sx / 2, nx), np.linspace(-sy / 2, sy / 2, ny))
    top = np.column_stack([gx.ravel(), gy.ravel(), h.ravel()])
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = [np.column_stack([a, b, c]), np.column_stack([a, c, d])]
    # Boundary of the grid, counter-clockwise seen from +z.
    ring = np.concatenate([idx[0, :-1], idx[:-1, -1], idx[-1, :0:-1], idx[:0:-1, 0]])
    z_bot = h.min() - thickness
    n_top, n_ring = len(top), len(ring)
    bottom = np.column_stack([top[ring, :2], np.full(n_ring, z_bot)])
    verts = np.vstack([top, bottom, [[0.0, 0.0, z_bot]]])
    p = ring
    q = np.roll(ring, -1)
    pb = n_top + np.arange(n_ring)
    qb = np.roll(pb, -1)
    centre = n_top + n_ring
    faces += [np.column_stack([p, pb, qb]), np.column_stack([p, qb, q]),
              np.column_stack([np.full(n_ring, centre), qb, pb])]
    return _finish(trimesh.Trimesh(verts, np.vstack(faces), process=False), "heightfield")


def fractal_heights(shape: tuple[int, int], *, seed: int = 0, hurst: float = 0.8,
                    amplitude: float = 0.01) -> np.ndarray:
    """Deterministic fractal (1/f) height map by spectral synthesis.

    Parameters
    ----------
    shape
        (ny, nx) samples.
    seed
        Seed of the ``numpy.random.Generator`` that draws the white noise.
    hurst
        Hurst exponent in (0, 1]; larger is smoother.
    amplitude
        Largest |height|, m; the map has zero mean.

    Returns
    -------
    numpy.ndarray
        (ny, nx) float64 heights, m.
    """
    ny, nx = (int(v) for v in shape)
    if ny < 2 or nx < 2 or not 0 < hurst <= 1:
        raise ValueError("pass shape with both sizes >= 2 and 0 < hurst <= 1")
    noise = np.random.default_rng(seed).standard_normal((ny, nx))
    k = np.hypot(np.fft.fftfreq(ny)[:, None], np.fft.rfftfreq(nx)[None, :])
    k[0, 0] = np.inf  # drop the mean
    spec = np.fft.rfft2(noise) * k ** -(hurst + 1.0)
    h = np.fft.irfft2(spec, s=(ny, nx))
    h -= h.mean()
    return amplitude * h / np.abs(h).max()


def make_extrusion(profile: np.ndarray, length: float = 0.2) -> trimesh.Trimesh:
    """Prism along y over a simple polygon of the x-z plane, centred on y = 0.

    Planar (2-D) scenes are these prisms: at y = 0 their signed distance is
    the 2-D distance to the profile as long as ``length / 2`` exceeds every
    distance of interest.

    Parameters
    ----------
    profile
        (N, 2) float, vertices (x, z) of a simple polygon, m; either winding.
    length
        Extent along y, m.

    Returns
    -------
    trimesh.Trimesh
        y in [-length / 2, length / 2]; the section at y = 0 is ``profile``.
    """
    import manifold3d

    poly = np.asarray(profile, dtype=float)
    if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3 or not np.all(np.isfinite(poly)):
        raise ValueError(f"profile must be a finite (N, 2) array of (x, z) vertices, N >= 3; "
                         f"got shape {poly.shape}")
    _check_positive("length", length)
    area = _signed_area(poly)
    if abs(area) < 1e-12:
        raise ValueError("profile encloses no area; pass a simple polygon")
    if area < 0:
        poly = poly[::-1]
    cs = manifold3d.CrossSection([np.ascontiguousarray(poly)])
    # Extrude along +w, centre it, then turn w into -y (+90 deg about x keeps
    # the winding, so the normals stay outward).
    man = (manifold3d.Manifold.extrude(cs, float(length)).translate((0.0, 0.0, -length / 2))
           .rotate((90.0, 0.0, 0.0)))
    mesh = from_manifold(man)
    if not math.isclose(mesh.volume, abs(area) * length, rel_tol=1e-6):
        raise ValueError("profile intersects itself; pass a simple polygon")
    return _finish(mesh, "extrusion")


def _sphere() -> trimesh.Trimesh:
    s = trimesh.creation.icosphere(subdivisions=4, radius=0.05)
    return _finish(_shift_to_frame(s, "bottom"), "sphere")


_P = functools.partial
SPECS: tuple[AssetSpec, ...] = (
    AssetSpec("box", "manipuland", "box 0.10 x 0.08 x 0.05 m; origin at the bottom face "
              "centre", _P(make_box, (0.10, 0.08, 0.05))),
    AssetSpec("box_large", "manipuland", "large box 0.10 x 0.10 x 0.20 m for pivoting; "
              "origin at the bottom face centre", _P(make_box, (0.10, 0.10, 0.20))),
    AssetSpec("cube", "manipuland", "5 cm cube (STOCS box push); origin at the bottom face "
              "centre", _P(make_box, (0.05, 0.05, 0.05))),
    AssetSpec("block", "manipuland", "jenga-like block 0.075 x 0.025 x 0.015 m; origin at "
              "the bottom face centre", _P(make_box, (0.075, 0.025, 0.015))),
    AssetSpec("sphere", "manipuland", "sphere of radius 5 cm (icosphere, 5120 faces; STOCS "
              "sphere roll); origin at its lowest point", _sphere),
)
