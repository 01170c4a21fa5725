"""Construction helpers shared by the procedural asset builders (no registry entries)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import trimesh

from contactbench.geometry.mesh import as_watertight

# Largest radial gap between a faceted circle and the true one. With the
# vertices on the circle the polygon lies within [r - tol, r]; 0.5 um is
# < 0.5% of the smallest IndustReal clearance (114 um diametral).
FACET_TOLERANCE_M = 0.5e-6

# The cross-sections _polygon builds; IndustReal pegs come in these two.
_SECTIONS = ("round", "rect")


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
    raise ValueError(f"unknown cross-section kind {kind!r}; pass one of {_SECTIONS}")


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


def _superellipse(a: float, b: float, n: float, m: int) -> np.ndarray:
    t = 2 * np.pi * np.arange(m) / m
    c, s = np.cos(t), np.sin(t)
    return np.column_stack([a * np.sign(c) * np.abs(c) ** (2 / n),
                            b * np.sign(s) * np.abs(s) ** (2 / n)])


def _slab(lo: Sequence[float], hi: Sequence[float]) -> trimesh.Trimesh:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    b = trimesh.creation.box(extents=hi - lo)
    b.apply_translation(0.5 * (lo + hi))
    return b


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
