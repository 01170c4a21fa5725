"""Named meshes: procedural assets, pybullet_data meshes and the STOCS-3D scans.

Every mesh returned here is a :class:`trimesh.Trimesh` in metres, watertight,
with outward normals (``mesh.volume > 0``), and has passed through
:func:`contactbench.geometry.mesh.as_watertight`.

Names understood by :func:`get_mesh`, tried in this order:

``<asset>``
    A procedural asset from :data:`ASSETS` (``list_assets()`` lists them).
    Built on first use, cached in memory, returned as a copy.
``pybullet:<name>``
    A mesh shipped in ``pybullet_data`` (see :data:`PYBULLET_MESHES`), scaled
    as its URDF scales it and kept in pybullet's frame.
``stocs3d:<name>``
    A mesh of the STOCS-3D experiments (``zmccmzty/STOCS-3D``), read at run
    time from ``assets_dir`` or ``$CONTACTBENCH_ASSETS_DIR`` and placed with
    the scale / map of the STOCS-3D task configurations (see
    :data:`STOCS3D_MESHES`). Nothing of it is stored in this package.
anything else
    A path to a mesh file, delegated to :func:`~contactbench.geometry.mesh.load_mesh`.

Imported meshes (``pybullet:``, ``stocs3d:``, files) go through the full
repair pipeline of :func:`contactbench.geometry.mesh.as_watertight` (its module
docstring lists the stages), which records what it did in
``mesh.metadata["repair"]``; procedural assets are closed by construction and
are only checked (``repair=False``), so a builder bug raises.

Frames
------
Manipulands, pegs, sockets and free-standing fixtures (shelf, plate rack):
origin at the centre of the bottom face, +z up. Support surfaces (plane,
curved_surface, uneven_terrain, tilted_hole): top surface at z = 0 (about z = 0
for the terrain), centred in x and y.
"""

from __future__ import annotations

import difflib
import functools
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import numpy as np
import trimesh

from contactbench.geometry.mesh import (
    MESH_SUFFIXES,
    MeshError,
    as_watertight,
    boolean_difference,
    boolean_union,
    load_mesh,
)

__all__ = [
    "ASSETS",
    "ASSETS_DIR_ENV",
    "FACET_TOLERANCE_M",
    "INDUSTREAL",
    "KINDS",
    "PEG_KINDS",
    "PEG_SIZES_MM",
    "PYBULLET_MESHES",
    "SOCKET_WALL_M",
    "STOCS3D_MESHES",
    "AssetSpec",
    "MeshSource",
    "PegHoleDims",
    "asset_spec",
    "fractal_heights",
    "get_mesh",
    "list_assets",
    "make_bin",
    "make_bottle",
    "make_box",
    "make_carton",
    "make_cup",
    "make_cylinder",
    "make_heightfield",
    "make_holed_block",
    "make_peg",
    "make_plate_rack",
    "make_shelf",
    "make_socket",
    "peg_dims",
]

KINDS = ("manipuland", "peg", "socket", "environment")
ASSETS_DIR_ENV = "CONTACTBENCH_ASSETS_DIR"

# Largest radial gap between a faceted circle and the true one. With the
# vertices on the circle the polygon lies within [r - tol, r]; 0.5 um is
# < 0.5% of the smallest IndustReal clearance (114 um diametral).
FACET_TOLERANCE_M = 0.5e-6


# --------------------------------------------------------------------------
# IndustReal dimension table (REFERENCE.md)
# --------------------------------------------------------------------------

PEG_KINDS = ("round", "rect")
PEG_SIZES_MM = (8, 12, 16)
SOCKET_WALL_M = 0.010


@dataclass(frozen=True)
class PegHoleDims:
    """Dimensions of one IndustReal peg and its socket (Tang, Lin et al. 2023).

    Attributes
    ----------
    kind
        ``"round"`` (circular cross-section) or ``"rect"`` (square cross-section).
    size_mm
        Nominal size: 8, 12 or 16.
    peg_size_m
        Peg diameter (round) or width (rect), m.
    hole_size_m
        Hole diameter or width, m.
    peg_length_m, hole_height_m, hole_depth_m
        Peg length (50 mm), socket height (28 mm), hole depth from the socket
        top (23 mm), m.
    clearance_m
        Diametral clearance ``hole_size_m - peg_size_m``, m (computed). The
        REFERENCE.md table rounds the rectangular ones to 0.01 mm (0.18 listed
        for 0.1804).
    """

    kind: str
    size_mm: int
    peg_size_m: float
    hole_size_m: float
    peg_length_m: float = 0.050
    hole_height_m: float = 0.028
    hole_depth_m: float = 0.023
    clearance_m: float = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "clearance_m", self.hole_size_m - self.peg_size_m)

    @property
    def name(self) -> str:
        """Table key, e.g. ``"round_8"``."""
        return f"{self.kind}_{self.size_mm}"

    @property
    def hole_bottom_z_m(self) -> float:
        """Height of the hole floor above the socket's bottom face, m (5 mm)."""
        return self.hole_height_m - self.hole_depth_m


INDUSTREAL: Mapping[str, PegHoleDims] = MappingProxyType({
    d.name: d for d in (
        PegHoleDims("round", 8, 7.986e-3, 8.1e-3),
        PegHoleDims("round", 12, 11.983e-3, 12.2e-3),
        PegHoleDims("round", 16, 15.983e-3, 16.5e-3),
        PegHoleDims("rect", 8, 7.964e-3, 8.1444e-3),
        PegHoleDims("rect", 12, 11.957e-3, 12.1778e-3),
        PegHoleDims("rect", 16, 15.957e-3, 16.2182e-3),
    )
})


def peg_dims(kind: str, size_mm: int) -> PegHoleDims:
    """Look up the IndustReal dimensions of one peg type.

    Parameters
    ----------
    kind
        ``"round"`` or ``"rect"``.
    size_mm
        8, 12 or 16.
    """
    key = f"{kind}_{size_mm}"
    if key not in INDUSTREAL:
        raise ValueError(f"no IndustReal peg {kind!r} of {size_mm!r} mm; pass kind in "
                         f"{PEG_KINDS} and size_mm in {PEG_SIZES_MM}")
    return INDUSTREAL[key]


# --------------------------------------------------------------------------
# Low-level construction helpers
# --------------------------------------------------------------------------

def _round_segments(radius: float, tol: float = FACET_TOLERANCE_M) -> int:
    """Facets for a circle of ``radius`` so that r (1 - cos(pi / n)) <= tol, n % 8 == 0."""
    n = math.ceil(math.pi / math.acos(1.0 - tol / radius))
    return max(8, 8 * math.ceil(n / 8))


def _polygon(kind: str, size: float, segments: int | None = None) -> np.ndarray:
    """CCW cross-section (N, 2): circle of diameter ``size`` or square of width ``size``."""
    if kind == "round":
        n = segments or _round_segments(size / 2)
        t = 2 * np.pi * np.arange(n) / n
        return 0.5 * size * np.column_stack([np.cos(t), np.sin(t)])
    if kind == "rect":
        h = 0.5 * size
        return np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
    raise ValueError(f"unknown cross-section kind {kind!r}; pass one of {PEG_KINDS}")


def _prism(poly: np.ndarray, z0: float, z1: float) -> trimesh.Trimesh:
    """Closed prism over a convex CCW polygon (N, 2) from z0 to z1 (caps fanned from the centre)."""
    n = len(poly)
    c = poly.mean(axis=0)
    verts = np.vstack([np.column_stack([poly, np.full(n, z0)]),
                       np.column_stack([poly, np.full(n, z1)]),
                       [[c[0], c[1], z0], [c[0], c[1], z1]]])
    i = np.arange(n)
    j = (i + 1) % n
    cb, ct = 2 * n, 2 * n + 1
    faces = np.vstack([
        np.column_stack([i, j, n + j]), np.column_stack([i, n + j, n + i]),  # sides
        np.column_stack([np.full(n, cb), j, i]),  # bottom, facing -z
        np.column_stack([np.full(n, ct), n + i, n + j]),  # top, facing +z
    ])
    return trimesh.Trimesh(verts, faces, process=False)


def _loft(rings: Sequence[np.ndarray]) -> trimesh.Trimesh:
    """Closed surface through stacked rings (each (M, 3), CCW from +z, bottom to top).

    The first and last rings are closed by fans to their centroids. Rings
    may share a z (a flat step); the profile must not fold back on itself.
    """
    r = np.asarray(rings, dtype=float)
    k, m = r.shape[:2]
    verts = np.vstack([r.reshape(-1, 3), r[0].mean(axis=0), r[-1].mean(axis=0)])
    cb, ct = k * m, k * m + 1
    i = np.arange(m)
    j = (i + 1) % m
    faces = []
    for s in range(k - 1):
        a, b = s * m, (s + 1) * m
        faces.append(np.column_stack([a + i, a + j, b + j]))
        faces.append(np.column_stack([a + i, b + j, b + i]))
    top = (k - 1) * m
    faces.append(np.column_stack([np.full(m, cb), j, i]))
    faces.append(np.column_stack([np.full(m, ct), top + i, top + j]))
    return trimesh.Trimesh(verts, np.vstack(faces), process=False)


def _finish(mesh: trimesh.Trimesh, name: str) -> trimesh.Trimesh:
    # Procedural meshes must be closed by construction: no repair, so a
    # builder bug raises instead of being patched over.
    return as_watertight(mesh, repair=False, name=name)


def _check_positive(name: str, *values: float) -> None:
    if not all(np.isfinite(v) and v > 0 for v in values):
        raise ValueError(f"{name} must be positive finite lengths in metres, got {values!r}")


_FRAMES = ("bottom", "center", "top")


def _shift_to_frame(mesh: trimesh.Trimesh, frame: str) -> trimesh.Trimesh:
    """Translate so the origin is at the centre of the bottom face, bounds centre or top face."""
    if frame not in _FRAMES:
        raise ValueError(f"unknown frame {frame!r}; pass one of {_FRAMES}")
    lo, hi = mesh.bounds
    c = 0.5 * (lo + hi)
    z = {"bottom": lo[2], "center": c[2], "top": hi[2]}[frame]
    mesh.apply_translation([-c[0], -c[1], -z])
    return mesh


# --------------------------------------------------------------------------
# Public builders (one per shape family)
# --------------------------------------------------------------------------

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


def make_peg(kind: str, size_mm: int) -> trimesh.Trimesh:
    """IndustReal peg with the exact REFERENCE.md dimensions.

    Parameters
    ----------
    kind
        ``"round"`` (cylinder) or ``"rect"`` (square cross-section).
    size_mm
        8, 12 or 16.

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre of the bottom face, +z along the peg axis;
        z in [0, 0.05] m. A round peg's facets lie within
        :data:`FACET_TOLERANCE_M` inside its nominal radius.
    """
    d = peg_dims(kind, size_mm)
    return _finish(_prism(_polygon(kind, d.peg_size_m), 0.0, d.peg_length_m), f"peg_{d.name}")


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


def make_socket(kind: str, size_mm: int, *, wall_m: float = SOCKET_WALL_M) -> trimesh.Trimesh:
    """IndustReal socket: a square block 28 mm high with a hole 23 mm deep.

    Parameters
    ----------
    kind
        ``"round"`` or ``"rect"``.
    size_mm
        8, 12 or 16.
    wall_m
        Wall thickness around the hole; the footprint is square, of side
        ``hole_size + 2 * wall_m`` (our choice: IndustReal's outer shape is
        not in the table).

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre of the bottom face, hole open at the top along
        +z, its floor at z = 5 mm.
    """
    d = peg_dims(kind, size_mm)
    _check_positive("wall_m", wall_m)
    side = d.hole_size_m + 2 * wall_m
    mesh = make_holed_block((side, side), d.hole_height_m, kind, d.hole_size_m, d.hole_depth_m)
    return _finish(mesh, f"socket_{d.name}")


def _superellipse(a: float, b: float, n: float, m: int) -> np.ndarray:
    t = 2 * np.pi * np.arange(m) / m
    c, s = np.cos(t), np.sin(t)
    return np.column_stack([a * np.sign(c) * np.abs(c) ** (2 / n),
                            b * np.sign(s) * np.abs(s) ** (2 / n)])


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


def _slab(lo: Sequence[float], hi: Sequence[float]) -> trimesh.Trimesh:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    b = trimesh.creation.box(extents=hi - lo)
    b.apply_translation(0.5 * (lo + hi))
    return b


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


# --------------------------------------------------------------------------
# Registry
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class AssetSpec:
    """One named procedural asset.

    Attributes
    ----------
    name
        Registry key.
    kind
        One of :data:`KINDS`.
    description
        Size, frame and purpose, in words.
    builder
        Zero-argument callable returning a fresh watertight mesh (m).
    """

    name: str
    kind: str
    description: str
    builder: Callable[[], trimesh.Trimesh]


def _pegs_and_sockets() -> list[AssetSpec]:
    out = []
    for d in INDUSTREAL.values():
        shape = "diameter" if d.kind == "round" else "width"
        out.append(AssetSpec(
            f"peg_{d.name}", "peg",
            f"IndustReal {d.kind} {d.size_mm} mm peg: {shape} {d.peg_size_m * 1e3:g} mm, "
            "50 mm long; origin at the bottom face centre, +z along the axis",
            functools.partial(make_peg, d.kind, d.size_mm)))
        out.append(AssetSpec(
            f"socket_{d.name}", "socket",
            f"IndustReal {d.kind} {d.size_mm} mm socket: hole {shape} "
            f"{d.hole_size_m * 1e3:g} mm, 23 mm deep in a block 28 mm high with 10 mm "
            "walls; origin at the bottom face centre, hole along +z",
            functools.partial(make_socket, d.kind, d.size_mm)))
    return out


def _curved_surface() -> trimesh.Trimesh:
    x = np.linspace(-1.0, 1.0, 121)
    return make_heightfield(np.tile(0.08 * x**2, (31, 1)), (0.6, 0.6))


def _uneven_terrain() -> trimesh.Trimesh:
    return make_heightfield(fractal_heights((101, 101), seed=0, amplitude=0.015), (1.0, 1.0))


def _sphere() -> trimesh.Trimesh:
    s = trimesh.creation.icosphere(subdivisions=4, radius=0.05)
    return _finish(_shift_to_frame(s, "bottom"), "sphere")


_P = functools.partial
# The registry. Entries may be added (before their first get_mesh); built
# meshes are cached by name.
ASSETS: dict[str, AssetSpec] = {s.name: s for s in [
    *_pegs_and_sockets(),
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
]}


def list_assets(kind: str | None = None) -> list[str]:
    """Sorted names of the procedural assets, optionally of one ``kind`` (see :data:`KINDS`)."""
    if kind is not None and kind not in KINDS:
        raise ValueError(f"unknown asset kind {kind!r}; pass one of {KINDS} or None")
    return sorted(n for n, s in ASSETS.items() if kind is None or s.kind == kind)


def asset_spec(name: str) -> AssetSpec:
    """The :class:`AssetSpec` of a procedural asset."""
    try:
        return ASSETS[name]
    except KeyError:
        raise ValueError(_unknown_message(name)) from None


# --------------------------------------------------------------------------
# Imported meshes (pybullet_data, STOCS-3D), repaired by mesh.as_watertight
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class MeshSource:
    """Where an imported mesh lives and how it is placed.

    Attributes
    ----------
    kind
        One of :data:`KINDS`.
    path
        File path relative to the data directory.
    scale
        (3,) per-axis scale applied first (file units to m).
    translation
        (3,) translation applied after scaling, m.
    """

    kind: str
    path: str
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)


# Scales as the URDFs in pybullet_data apply them (traybox.urdf, jenga.urdf).
PYBULLET_MESHES: Mapping[str, MeshSource] = MappingProxyType({
    "mug": MeshSource("manipuland", "objects/mug.obj"),
    "tray": MeshSource("environment", "tray/tray_textured.obj", (0.5, 0.5, 0.5)),
    "jenga": MeshSource("manipuland", "jenga/jenga.obj", (0.15, 0.05, 0.03)),
})

# Scale and placement from the STOCS-3D task configurations (tasks_facts.json);
# the plane is a unit cube mapped to a 1 x 1 x 0.25 m slab with its top at z = 0.
STOCS3D_MESHES: Mapping[str, MeshSource] = MappingProxyType({
    "cube": MeshSource("manipuland", "manipulands/cube/cube.off", (0.05, 0.05, 0.05)),
    "sphere": MeshSource("manipuland", "manipulands/sphere/sphere.off", (0.05, 0.05, 0.05)),
    "drug": MeshSource("manipuland", "manipulands/drug/meshes/model.obj"),
    "shoe": MeshSource("manipuland", "manipulands/shoe/meshes/model.obj"),
    "tool": MeshSource("manipuland", "manipulands/tool/meshes/model.obj"),
    "mustard": MeshSource("manipuland", "manipulands/mustard/textured.obj"),
    "plane": MeshSource("environment", "environments/plane/cube.off", (1.0, 1.0, 0.25),
                       (0.0, 0.0, -0.25)),
    "fractal": MeshSource("environment", "environments/fractal/fractal.stl",
                         (0.05, 0.05, 0.05)),
    "step": MeshSource("environment", "environments/step/step.stl"),
    "corner": MeshSource("environment", "environments/corner/corner.stl"),
})


def _load_external(root: Path, entry: MeshSource, name: str) -> trimesh.Trimesh:
    path = root / entry.path
    if not path.is_file():
        raise ValueError(f"{name}: {str(path)!r} does not exist; pass assets_dir= (or set "
                         f"{ASSETS_DIR_ENV}) to a folder holding {entry.path}")
    raw = trimesh.load(path, force="mesh", process=True)
    if not isinstance(raw, trimesh.Trimesh) or len(raw.faces) == 0:
        raise MeshError(f"{name}: {str(path)!r} holds no triangles")
    tf = np.diag([*entry.scale, 1.0])
    tf[:3, 3] = entry.translation
    raw.apply_transform(tf)
    return as_watertight(raw, name=name)


@functools.cache  # unbounded lru_cache
def _procedural_cached(name: str) -> trimesh.Trimesh:
    return ASSETS[name].builder()


@functools.cache  # unbounded lru_cache
def _pybullet_cached(sub: str) -> trimesh.Trimesh:
    try:
        import pybullet_data
    except ImportError as e:  # pragma: no cover - pybullet is a core dependency
        raise ValueError("pybullet: meshes need the pybullet package; pip install pybullet") from e
    return _load_external(Path(pybullet_data.getDataPath()), PYBULLET_MESHES[sub],
                          f"pybullet:{sub}")


@functools.cache  # unbounded lru_cache
def _stocs3d_cached(sub: str, root: str) -> trimesh.Trimesh:
    return _load_external(Path(root), STOCS3D_MESHES[sub], f"stocs3d:{sub}")


def _stocs3d_root(assets_dir: str | Path | None) -> Path:
    raw = assets_dir if assets_dir is not None else os.environ.get(ASSETS_DIR_ENV)
    if not raw:
        raise ValueError(f"stocs3d: meshes are not shipped with contactbench; pass "
                         f"assets_dir= (the STOCS-3D folder with manipulands/ and "
                         f"environments/, or its parent) or set {ASSETS_DIR_ENV}")
    root = Path(raw).expanduser()
    if not root.is_dir():
        raise ValueError(f"assets_dir {str(root)!r} is not a directory; pass assets_dir= or "
                         f"set {ASSETS_DIR_ENV} to the folder holding the STOCS-3D meshes")
    # Accept the stocs3d folder itself or a parent holding several asset sets.
    return (root / "stocs3d" if (root / "stocs3d").is_dir() else root).resolve()


def _unknown_message(name: str) -> str:
    close = difflib.get_close_matches(str(name), list(ASSETS), n=3)
    hint = f" (did you mean {', '.join(map(repr, close))}?)" if close else ""
    return (f"unknown asset {name!r}{hint}; pass one of the procedural assets "
            f"{', '.join(list_assets())}; or 'pybullet:<name>' with name in "
            f"{', '.join(PYBULLET_MESHES)}; or 'stocs3d:<name>' with name in "
            f"{', '.join(STOCS3D_MESHES)} (needs assets_dir= or {ASSETS_DIR_ENV}); or the "
            f"path of a mesh file ({', '.join(MESH_SUFFIXES)})")


def get_mesh(name: str | Path, *, assets_dir: str | Path | None = None) -> trimesh.Trimesh:
    """Resolve a mesh by name (see the module docstring for the name forms).

    Parameters
    ----------
    name
        A procedural asset name, ``"pybullet:<name>"``, ``"stocs3d:<name>"``
        or a mesh file path.
    assets_dir
        Folder of the STOCS-3D meshes (or its parent); defaults to
        ``$CONTACTBENCH_ASSETS_DIR``. Only ``stocs3d:`` names use it.

    Returns
    -------
    trimesh.Trimesh
        A fresh copy (callers may mutate it): watertight, outward normals,
        metres. Imported meshes carry ``metadata["repair"]``.

    Raises
    ------
    ValueError
        Unknown name (the message lists the valid ones), or a ``stocs3d:``
        name without an assets directory.
    MeshError
        An imported mesh that no repair stage could close.
    """
    key = os.fspath(name)
    if key in ASSETS:
        return _procedural_cached(key).copy()
    prefix, sep, sub = key.partition(":")
    if sep and prefix == "pybullet":
        if sub not in PYBULLET_MESHES:
            raise ValueError(f"unknown pybullet mesh {sub!r}; pass 'pybullet:<name>' with name "
                             f"in {', '.join(PYBULLET_MESHES)}")
        return _pybullet_cached(sub).copy()
    if sep and prefix == "stocs3d":
        if sub not in STOCS3D_MESHES:
            raise ValueError(f"unknown STOCS-3D mesh {sub!r}; pass 'stocs3d:<name>' with name "
                             f"in {', '.join(STOCS3D_MESHES)}")
        return _stocs3d_cached(sub, str(_stocs3d_root(assets_dir))).copy()
    if Path(key).suffix.lower() in MESH_SUFFIXES or Path(key).is_file():
        return load_mesh(key)
    raise ValueError(_unknown_message(key))
