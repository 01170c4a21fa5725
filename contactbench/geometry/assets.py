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
    from_manifold,
    load_mesh,
    to_manifold,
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


# --------------------------------------------------------------------------
# STOCS stand-ins (thesis Tables 4.1 and 4.2)
# --------------------------------------------------------------------------
# Procedural replacements for the STOCS meshes that are not public (koala,
# pillow, sofa, basket, shelf, plate) or not shipped with the package (the
# scans read at run time as ``stocs3d:<name>``), and the 2-D scenes of Table
# 4.1 as extrusions along y: their profile lies in the x-z plane at y = 0,
# where planar STOCS slices them. Frames: manipulands as above (origin at the
# bottom face centre, +z up; the pillow at its centre); 2-D environments with
# the profile's nominal surface at z = 0, centred in x.

def _ellipsoid(centre: Sequence[float], semi: Sequence[float], segments: int = 48):
    """manifold3d ellipsoid with semi-axes ``semi`` (m) at ``centre``."""
    import manifold3d

    return (manifold3d.Manifold.sphere(1.0, segments)
            .scale(tuple(float(s) for s in semi)).translate(tuple(float(c) for c in centre)))


def _box_manifold(lo: Sequence[float], hi: Sequence[float]):
    import manifold3d

    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return manifold3d.Manifold.cube(tuple(hi - lo)).translate(tuple(lo))


def _signed_area(poly: np.ndarray) -> float:
    x, z = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(z, -1) - np.roll(x, -1) * z))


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


def _terrain_profile(x: np.ndarray, z: np.ndarray, thickness: float) -> np.ndarray:
    """Polygon under the curve z(x): the curve, then a flat bottom ``thickness`` below it."""
    bottom = float(np.min(z)) - thickness
    return np.vstack([np.column_stack([x, z]), [[x[-1], bottom], [x[0], bottom]]])


def _terrain_2d(kind: str) -> trimesh.Trimesh:
    # 0.6 m of profile at 1 mm steps, 3 cm thick, 0.2 m long in y.
    x = np.linspace(-0.3, 0.3, 601)
    if kind == "uneven":
        # Slopes stay below 21 deg, inside the thesis' 2-D friction angle (mu_env 0.5).
        z = 0.004 * np.sin(2 * np.pi * x / 0.15) + 0.002 * np.sin(2 * np.pi * x / 0.06 + 1.0)
    elif kind == "curve1":
        z = 0.4 * x**2
    elif kind == "curve2":
        z = 0.015 * np.sin(2 * np.pi * x / 0.25)
    else:  # pragma: no cover - private helper
        raise ValueError(kind)
    return make_extrusion(_terrain_profile(x, z, 0.03), 0.2)


def tilted_slot_profile(width: float = 0.2, height: float = 0.08, slot: float = 0.030,
                        depth: float = 0.05, tilt_deg: float = 30.0) -> np.ndarray:
    """x-z profile of a block (top at z = 0) with a slot tilted ``tilt_deg`` from vertical.

    Parameters
    ----------
    width, height
        Block size along x and z, m.
    slot, depth
        Slot width (normal to its axis) and depth along the axis from the
        entrance centre (0, 0) to the flat floor, m.
    tilt_deg
        Going down, the slot axis runs along (sin t, -cos t): it descends towards +x.

    Returns
    -------
    (N, 2) float64
        Polygon vertices (x, z), counter-clockwise.
    """
    _check_positive("width, height, slot, depth", width, height, slot, depth)
    t = math.radians(tilt_deg)
    axis = np.array([math.sin(t), -math.cos(t)])  # down the slot
    side = np.array([math.cos(t), math.sin(t)])  # across it, towards +x
    if depth * math.cos(t) + 0.5 * slot * math.sin(t) >= height:
        raise ValueError("the slot would break through the bottom; pass a larger height")
    half = 0.5 * slot
    x_top = half / math.cos(t)  # where each wall meets z = 0
    if x_top + depth * math.sin(t) + half >= 0.5 * width:
        raise ValueError("the slot would break through a side; pass a larger width")
    w = 0.5 * width
    return np.array([[-w, -height], [w, -height], [w, 0.0], [x_top, 0.0],
                     half * side + depth * axis, -half * side + depth * axis,
                     [-x_top, 0.0], [-w, 0.0]])


def _dented_profile(size: float = 0.06, dent_width: float = 0.03,
                    dent_depth: float = 0.012) -> np.ndarray:
    h = size / 2
    return np.array([[-h, 0.0], [-dent_width / 2, 0.0], [0.0, dent_depth],
                     [dent_width / 2, 0.0], [h, 0.0], [h, size], [-h, size]])


def _bean_profile(length: float = 0.08, height: float = 0.044, dent: float = 0.010,
                  n: int = 256) -> np.ndarray:
    t = 2 * np.pi * np.arange(n) / n
    a, b = length / 2, height / 2
    x = a * np.cos(t)
    # A dimple in the top makes it kidney-shaped (concave on top, convex below).
    z = b * (1 + np.sin(t)) - dent * np.exp(-(x / (0.4 * a)) ** 2) * np.maximum(np.sin(t), 0) ** 2
    return np.column_stack([x, z])


def make_shoe(length: float = 0.28, width: float = 0.098, height: float = 0.109
              ) -> trimesh.Trimesh:
    """Sneaker-like shoe (stand-in for the Google Scanned Objects shoe of STOCS).

    A flat sole, a low toe and a high heel (two ellipsoids), and an ankle
    opening cut into the top of the heel. Toe towards -y, heel towards +y.

    Parameters
    ----------
    length, width, height
        Overall size along y, x and z, m (defaults: the scanned shoe's).

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre of the sole's bottom face.
    """
    import manifold3d

    _check_positive("length, width, height", length, width, height)
    L, W, H = length, width, height
    sole = _prism(_superellipse(W / 2, L / 2, 2.2, 96), 0.0, 0.18 * H)
    toe = _ellipsoid((0, -0.22 * L, 0.18 * H), (0.46 * W, 0.28 * L, 0.32 * H))
    heel = _ellipsoid((0, 0.2 * L, 0.35 * H), (0.47 * W, 0.3 * L, 0.62 * H))
    body = manifold3d.Manifold.batch_boolean(
        [to_manifold(sole), toe, heel], manifold3d.OpType.Add)
    body = body.trim_by_plane((0.0, 0.0, 1.0), 0.0).trim_by_plane((0.0, -1.0, 0.0), -L / 2)
    opening = _ellipsoid((0, 0.24 * L, H + 0.01), (0.3 * W, 0.16 * L, 0.5 * H))
    return _finish(from_manifold(body - opening), "shoe")


def make_hand_tool() -> trimesh.Trimesh:
    """Clamp-like hand tool (stand-in for the scanned "tool" of STOCS, 0.19 x 0.05 x 0.064 m).

    Two parallel round bars along +x with a 3 mm gap, a flat head block at -x
    and a mushroom knob (elliptic cap on a post) on the head.

    Returns
    -------
    trimesh.Trimesh
        Lying on its bars and head; origin under the middle, z = 0 at the bottom.
    """
    import manifold3d

    parts = []
    for y in (-0.0135, 0.0135):
        bar = (manifold3d.Manifold.cylinder(0.118, 0.012, 0.012, 48)
               .rotate((0.0, 90.0, 0.0)).translate((-0.035, y, 0.015)))
        parts += [bar, _ellipsoid((0.083, y, 0.015), (0.012, 0.012, 0.012), 32)]
    parts.append(_box_manifold((-0.095, -0.025, 0.0), (-0.03, 0.024, 0.022)))
    parts.append(manifold3d.Manifold.cylinder(0.028, 0.008, 0.008, 32)
                 .translate((-0.063, 0.008, 0.02)))
    parts.append(manifold3d.Manifold.cylinder(0.0185, 1.0, 1.0, 64).scale((0.03, 0.013, 1.0))
                 .translate((-0.063, 0.008, 0.045)))
    man = manifold3d.Manifold.batch_boolean(parts, manifold3d.OpType.Add)
    return _finish(from_manifold(man), "hand_tool")


def make_pill_bottle(radius: float = 0.0308, height: float = 0.1132, *,
                     segments: int = 64) -> trimesh.Trimesh:
    """Pill bottle (stand-in for the scanned drug bottle): body, shoulder, neck and cap.

    Parameters
    ----------
    radius, height
        Body radius and overall height, m.
    segments
        Vertices per ring.

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre of the base, +z up.
    """
    _check_positive("radius, height", radius, height)
    r, h = radius, height
    prof = [(0.0, 0.925 * r), (0.02 * h, 0.985 * r), (0.045 * h, r), (0.78 * h, r),
            (0.82 * h, 0.91 * r), (0.835 * h, 0.73 * r), (0.85 * h, 0.73 * r),
            (0.85 * h, 0.86 * r), (0.99 * h, 0.86 * r), (h, 0.82 * r)]
    t = 2 * np.pi * np.arange(segments) / segments
    ring = np.column_stack([np.cos(t), np.sin(t)])
    loops = [np.column_stack([rr * ring, np.full(segments, z)]) for z, rr in prof]
    return _finish(_loft(loops), "pill_bottle")


def make_koala(height: float = 0.19) -> trimesh.Trimesh:
    """Sitting plush koala (stand-in for the STOCS koala, whose mesh is not public).

    Ellipsoids for body, head, ears, nose, arms hugging forward and feet,
    fused and cut flat at z = 0 where it sits. Face towards -y.

    Parameters
    ----------
    height
        Overall height, m (the STOCS contacts on its head are at z = 0.186).

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre of the flat bottom, +z up.
    """
    import manifold3d

    _check_positive("height", height)
    s = height / 0.19
    spec = [((0, 0.005, 0.065), (0.058, 0.05, 0.07)),  # body
            ((0, 0.0, 0.147), (0.05, 0.043, 0.043)),  # head
            ((0.05, 0.006, 0.172), (0.024, 0.012, 0.022)), ((-0.05, 0.006, 0.172),
                                                            (0.024, 0.012, 0.022)),  # ears
            ((0, -0.041, 0.14), (0.012, 0.01, 0.016)),  # nose
            ((0.045, -0.035, 0.085), (0.018, 0.022, 0.04)),  # arms
            ((-0.045, -0.035, 0.085), (0.018, 0.022, 0.04)),
            ((0.032, -0.04, 0.012), (0.02, 0.03, 0.018)),  # feet
            ((-0.032, -0.04, 0.012), (0.02, 0.03, 0.018))]
    parts = [_ellipsoid(np.multiply(c, s), np.multiply(a, s), 40) for c, a in spec]
    man = manifold3d.Manifold.batch_boolean(parts, manifold3d.OpType.Add)
    return _finish(from_manifold(man.trim_by_plane((0.0, 0.0, 1.0), 0.0)), "koala")


def make_pillow(size: Sequence[float] = (0.20, 0.20), thickness: float = 0.08, *,
                dimple: float = 0.35, n: int = 41) -> trimesh.Trimesh:
    """Puffy square cushion with a tufted dimple (stand-in for the STOCS pillow).

    Top and bottom are z = +/- h(u, v), h = t/2 (1 - u^4)(1 - v^4)(1 - d e^(-r^2/0.15^2))
    over the normalised square (u, v), meeting in a sharp seam at the edge.

    Parameters
    ----------
    size
        (2,) extent along x and y, m.
    thickness
        Largest thickness (away from the dimple), m.
    dimple
        Relative depth of the tuft at the centre, in [0, 1).
    n
        Grid nodes per side.

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre (the seam lies in z = 0).
    """
    sx, sy = (float(v) for v in size)
    _check_positive("size, thickness", sx, sy, thickness)
    if not 0 <= dimple < 1 or n < 4:
        raise ValueError("pass 0 <= dimple < 1 and n >= 4")
    u = np.linspace(-1.0, 1.0, n)
    gu, gv = np.meshgrid(u, u)  # [j, i]: u along x (i), v along y (j)
    h = (0.5 * thickness * (1 - gu**4) * (1 - gv**4)
         * (1 - dimple * np.exp(-(gu**2 + gv**2) / 0.15**2)))
    edge = (np.abs(gu) == 1) | (np.abs(gv) == 1)
    top = np.arange(n * n).reshape(n, n)
    bot = top.copy()
    inner = ~edge
    bot[inner] = n * n + np.arange(int(inner.sum()))
    xy = np.column_stack([0.5 * sx * gu.ravel(), 0.5 * sy * gv.ravel()])
    verts = np.vstack([np.column_stack([xy, h.ravel()]),
                       np.column_stack([xy[inner.ravel()], -h[inner]])])
    faces = []
    for j in range(n - 1):
        for i in range(n - 1):
            a, b, c, d = (j, i), (j, i + 1), (j + 1, i + 1), (j + 1, i)
            tris = [(a, b, c), (a, c, d)]
            # A triangle with three seam vertices would be its own mirror image.
            if any(all(edge[v] for v in tri) for tri in tris):
                tris = [(a, b, d), (b, c, d)]
            for tri in tris:
                faces.append([top[v] for v in tri])
                faces.append([bot[v] for v in tri[::-1]])
    return _finish(trimesh.Trimesh(verts, np.array(faces), process=True), "pillow")


def make_sofa(width: float = 1.2, depth: float = 0.6, seat: float = 0.2, *,
              back_height: float = 0.6, back: float = 0.15, arm: float = 0.1,
              arm_height: float = 0.4, groove: float = 0.01) -> trimesh.Trimesh:
    """Two-seat sofa: base, two seat cushions with a groove, backrest (-y) and arms.

    Parameters
    ----------
    width, depth
        Along x and y, m.
    seat
        Height of the cushion tops, m.
    back_height, back
        Backrest height and thickness (it spans y in [-depth/2, -depth/2 + back]), m.
    arm, arm_height
        Arm width and height, m.
    groove
        Gap between the two cushions, m (2 cm deep).

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre of the bottom face; the seat faces +y.
    """
    _check_positive("width, depth, seat, back_height, back, arm, arm_height", width, depth,
                    seat, back_height, back, arm, arm_height)
    import manifold3d

    w, d = width / 2, depth / 2
    y0 = -d + back - 1e-3
    parts = [_box_manifold((-w, -d, 0.0), (w, d, seat - 0.02)),
             _box_manifold((-w + arm - 1e-3, y0, seat - 0.03), (-groove / 2, d, seat)),
             _box_manifold((groove / 2, y0, seat - 0.03), (w - arm + 1e-3, d, seat)),
             _box_manifold((-w, -d, 0.0), (w, -d + back, back_height)),
             _box_manifold((-w, -d, 0.0), (-w + arm, d, arm_height)),
             _box_manifold((w - arm, -d, 0.0), (w, d, arm_height))]
    man = manifold3d.Manifold.batch_boolean(parts, manifold3d.OpType.Add)
    return _finish(from_manifold(man), "sofa")


def make_basket(extents: Sequence[float] = (0.36, 0.25, 0.215), *, wall: float = 0.005,
                base: float = 0.006, window: float = 0.035) -> trimesh.Trimesh:
    """Open basket with rows of windows in its walls and a handle slot in each end.

    Parameters
    ----------
    extents
        (3,) outer size, m.
    wall, base
        Wall and floor thickness, m.
    window
        Width of the windows, m (two rows, 5 cm high).

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre of the bottom face.
    """
    ex, ey, ez = (float(v) for v in extents)
    _check_positive("extents, wall, base, window", ex, ey, ez, wall, base, window)
    if 2 * wall >= min(ex, ey) or ez < 0.2:
        raise ValueError("basket walls do not fit; pass 2 * wall < width and a height >= 0.2 m")
    import manifold3d

    shell = (_box_manifold((-ex / 2, -ey / 2, 0.0), (ex / 2, ey / 2, ez))
             - _box_manifold((-ex / 2 + wall, -ey / 2 + wall, base),
                             (ex / 2 - wall, ey / 2 - wall, ez + 0.01)))
    cuts = []
    rows = ((0.04, 0.09), (0.11, 0.16))
    for z0, z1 in rows:
        for xc in np.linspace(-0.36 * ex, 0.36 * ex, 6):  # long walls (normal y)
            cuts.append(_box_manifold((xc - window / 2, -ey, z0), (xc + window / 2, ey, z1)))
        for yc in np.linspace(-0.3 * ey, 0.3 * ey, 4):  # short walls (normal x)
            cuts.append(_box_manifold((-ex, yc - window / 2, z0), (ex, yc + window / 2, z1)))
    cuts.append(_box_manifold((-ex, -0.05, 0.17), (ex, 0.05, 0.19)))  # handle slots
    man = shell - manifold3d.Manifold.batch_boolean(cuts, manifold3d.OpType.Add)
    return _finish(from_manifold(man), "basket")


def make_dish(radius: float = 0.10, height: float = 0.022, *,
              segments: int = 128) -> trimesh.Trimesh:
    """Dinner plate: a foot ring, a shallow well and a sloped rim, 3 mm thick (revolved).

    Parameters
    ----------
    radius, height
        Outer radius and overall height, m.
    segments
        Facets around.

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre of the bottom (the foot ring stands on z = 0);
        the well's top is at z = 0.32 ``height``.
    """
    import manifold3d

    _check_positive("radius, height", radius, height)
    r, h = radius, height
    prof = np.array([(0.0, 0.004), (0.44 * r, 0.004), (0.45 * r, 0.0), (0.52 * r, 0.0),
                     (0.54 * r, 0.004), (r, 0.86 * h), (r, h), (0.97 * r, h),
                     (0.55 * r, 0.32 * h), (0.0, 0.32 * h)])
    if prof[-1, 1] - prof[0, 1] < 1e-3:
        raise ValueError("dish too flat for a 4 mm foot; pass a larger height")
    man = manifold3d.Manifold.revolve(manifold3d.CrossSection([prof]), segments)
    return _finish(from_manifold(man), "dish")


def _curve_terrain() -> trimesh.Trimesh:
    return make_heightfield(fractal_heights((101, 101), seed=3, hurst=0.9, amplitude=0.05),
                            (1.0, 1.0), thickness=0.05)


ASSETS.update({s.name: s for s in [
    AssetSpec("shoe", "manipuland", "sneaker 0.098 x 0.28 x 0.11 m (STOCS shoe stand-in): "
              "sole, low toe (-y), high heel (+y) with an ankle opening; origin at the sole's "
              "bottom centre", make_shoe),
    AssetSpec("hand_tool", "manipuland", "clamp-like tool 0.19 x 0.05 x 0.064 m (STOCS tool "
              "stand-in): two round bars along +x, a head block and a mushroom knob at -x; "
              "z = 0 at the bottom", make_hand_tool),
    AssetSpec("pill_bottle", "manipuland", "pill bottle, radius 30.8 mm, 113 mm high, with a "
              "neck and cap (STOCS drug stand-in); origin at the base centre", make_pill_bottle),
    AssetSpec("koala", "manipuland", "sitting plush koala 0.19 m high, face to -y (STOCS "
              "koala stand-in); origin at the flat bottom's centre", make_koala),
    AssetSpec("pillow", "manipuland", "puffy cushion 0.20 x 0.20 x 0.08 m with a tufted "
              "centre (STOCS pillow stand-in); origin at its centre", make_pillow),
    AssetSpec("basket", "manipuland", "open basket 0.36 x 0.25 x 0.215 m, 5 mm walls with two "
              "rows of windows and end handle slots (STOCS basket stand-in); origin at the "
              "bottom face centre", make_basket),
    AssetSpec("dish", "manipuland", "dinner plate, diameter 0.20 m, 22 mm high, 3 mm thick "
              "with a foot ring and a well (STOCS plate stand-in, also its environment); "
              "origin at the bottom centre", make_dish),
    AssetSpec("sofa", "environment", "sofa 1.2 x 0.6 m, seat at 0.2 m with two cushions, "
              "backrest 0.6 m high at -y, arms 0.4 m high (STOCS sofa stand-in); origin at "
              "the bottom face centre", make_sofa),
    AssetSpec("shelf_wide", "environment", "shelf 0.9 x 0.35 x 0.6 m, one board at 0.3 m, "
              "open to -y (STOCS shelf stand-in for the basket push); origin at the bottom "
              "face centre", _P(make_shelf, 0.9, 0.35, 0.6)),
    AssetSpec("curve_terrain", "environment", "rough curved terrain 1 x 1 m (fractal, seed "
              "3, Hurst 0.9, 1 cm grid), heights within +/- 5 cm of z = 0 (stand-in for "
              "STOCS-3D fractal.stl x 0.05)", _curve_terrain),
    AssetSpec("uneven_2d", "environment", "2-D uneven terrain: profile z = 4 sin(2 pi x / "
              "0.15) + 2 sin(2 pi x / 0.06 + 1) mm over x in [-0.3, 0.3] m, 3 cm thick, "
              "extruded 0.2 m along y", _P(_terrain_2d, "uneven")),
    AssetSpec("curve1_2d", "environment", "2-D curve 1: valley z = 0.4 x^2 over x in [-0.3, "
              "0.3] m, 3 cm thick, extruded 0.2 m along y", _P(_terrain_2d, "curve1")),
    AssetSpec("curve2_2d", "environment", "2-D curve 2: wave z = 15 sin(2 pi x / 0.25) mm "
              "over x in [-0.3, 0.3] m, 3 cm thick, extruded 0.2 m along y",
              _P(_terrain_2d, "curve2")),
    AssetSpec("tilted_hole_2d", "environment", "2-D tilted hole: block 0.2 x 0.08 m (top at "
              "z = 0) with a 30 mm slot 50 mm deep tilted 30 deg (descending to +x), "
              "extruded 0.2 m along y", lambda: make_extrusion(tilted_slot_profile(), 0.2)),
    AssetSpec("dented_2d", "manipuland", "2-D dented block: 60 x 60 mm square with a V dent "
              "30 mm wide, 12 mm deep in its bottom, extruded 20 mm along y; origin at the "
              "bottom centre", lambda: make_extrusion(_dented_profile(), 0.02)),
    AssetSpec("peg_2d", "manipuland", "2-D peg: 28 x 80 mm rectangle (1 mm clearance per "
              "side in tilted_hole_2d), extruded 20 mm along y; origin at the bottom centre",
              lambda: make_extrusion(np.array([[-0.014, 0.0], [0.014, 0.0], [0.014, 0.08],
                                               [-0.014, 0.08]]), 0.02)),
    AssetSpec("bean_2d", "manipuland", "2-D bean: 80 x 44 mm ellipse with a 10 mm dimple in "
              "its top, extruded 20 mm along y; origin at its lowest point",
              lambda: make_extrusion(_bean_profile(), 0.02)),
]})

__all__ += [  # extended here, next to the stand-ins
    "make_basket", "make_dish", "make_extrusion", "make_hand_tool", "make_koala",
    "make_pill_bottle", "make_pillow", "make_shoe", "make_sofa", "tilted_slot_profile",
]
