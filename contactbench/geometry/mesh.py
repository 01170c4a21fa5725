"""Mesh loading, validation and repair.

Every mesh that enters contactbench goes through :func:`as_watertight`: SDFs
and inside/outside tests are only defined for closed, consistently oriented
surfaces. Real scans (YCB, Google Scanned Objects) have open seams and
duplicate vertices, so repair is attempted before giving up with a clear error.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import trimesh

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")


class MeshError(ValueError):
    """A mesh that cannot be used as a solid (not closed, empty, degenerate)."""


def load_mesh(path: str | Path, *, repair: bool = True, scale: float = 1.0) -> trimesh.Trimesh:
    """Load a triangle mesh file (OBJ, STL, PLY, OFF, GLB) as one watertight solid.

    Parameters
    ----------
    path
        Mesh file. Multi-body files (scenes) are concatenated into one mesh.
    repair
        Try to close and orient a mesh that is not watertight (see
        :func:`as_watertight`). With ``False`` such a mesh raises.
    scale
        Uniform scale applied after loading (e.g. 0.001 for millimetre files).

    Returns
    -------
    trimesh.Trimesh
        Watertight, outward-oriented mesh, in metres if ``scale`` was right.
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"mesh file {str(p)!r} does not exist; pass the path of an existing "
                         f"mesh file ({', '.join(MESH_SUFFIXES)})")
    if p.suffix.lower() not in MESH_SUFFIXES:
        raise ValueError(f"unsupported mesh format {p.suffix!r} for {str(p)!r}; pass one of "
                         f"{', '.join(MESH_SUFFIXES)}")
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"scale must be a positive finite number, got {scale!r}")
    loaded = trimesh.load(p, force="mesh", process=True)
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise MeshError(f"{str(p)!r} holds no triangles; pass a surface mesh file")
    if scale != 1.0:
        loaded.apply_scale(scale)
    return as_watertight(loaded, repair=repair, name=str(p))


def as_watertight(mesh: trimesh.Trimesh, *, repair: bool = True,
                  name: str = "mesh") -> trimesh.Trimesh:
    """Return a watertight, outward-oriented copy of ``mesh``, or raise :class:`MeshError`.

    Repair merges duplicate vertices, drops degenerate and duplicate faces,
    fills holes, fixes winding and normals, and finally falls back to the
    convex hull only for meshes whose hull differs from them by under 2% in
    volume (nearly convex scans, e.g. bottles with an open seam). Anything else
    raises, because silently filling it with a hull would change the geometry
    that contacts are computed on.
    """
    if not isinstance(mesh, trimesh.Trimesh):
        raise ValueError(f"{name}: expected a trimesh.Trimesh, got {type(mesh).__name__}")
    if len(mesh.faces) == 0 or not np.all(np.isfinite(mesh.vertices)):
        raise MeshError(f"{name}: the mesh is empty or has non-finite vertices")
    m = mesh.copy()
    if m.is_watertight and m.is_winding_consistent:
        return _orient_outward(m)
    if not repair:
        raise MeshError(f"{name}: the mesh is not watertight ({_open_edges(m)} open edges); "
                        "pass repair=True or a closed mesh")
    m.merge_vertices(merge_tex=True, merge_norm=True)
    m.update_faces(m.nondegenerate_faces())
    m.update_faces(m.unique_faces())
    m.remove_unreferenced_vertices()
    trimesh.repair.fill_holes(m)
    trimesh.repair.fix_winding(m)
    if m.is_watertight and m.is_winding_consistent:
        return _orient_outward(m)
    hull = m.convex_hull
    hull_gap = (hull.volume - abs(m.volume)) / hull.volume if hull.volume > 0 else 1.0
    if 0 <= hull_gap < 0.02:
        return _orient_outward(hull)
    raise MeshError(f"{name}: the mesh is not watertight after repair ({_open_edges(m)} open "
                    f"edges, convex hull {100 * hull_gap:.0f}% larger, so not substituted); "
                    "pass a closed mesh (e.g. remesh it in MeshLab or Blender)")


def _orient_outward(m: trimesh.Trimesh) -> trimesh.Trimesh:
    if m.volume < 0:
        m.invert()
    if not m.volume > 0:
        raise MeshError("the mesh encloses no volume; pass a solid mesh")
    return m


def _open_edges(m: trimesh.Trimesh) -> int:
    edges = m.edges_sorted
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return int(np.sum(counts != 2))


def mesh_hash(mesh: trimesh.Trimesh) -> str:
    """Stable content hash of vertices and faces (for on-disk caches)."""
    h = hashlib.sha1()
    h.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return h.hexdigest()[:16]
