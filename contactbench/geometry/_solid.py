"""Shared by mesh loading and repair: the mesh error, and manifold3d booleans.

A module of its own so that :mod:`.repair` and :mod:`.mesh` both build on it
without importing each other.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import trimesh


class MeshError(ValueError):
    """A mesh that cannot be used as a solid (not closed, empty, degenerate)."""


def boolean_union(parts: Sequence) -> trimesh.Trimesh:
    """Boolean union of closed solids (:class:`trimesh.Trimesh` or ``manifold3d.Manifold``).

    Computed by manifold3d in float64; the result is not repaired or checked.
    """
    import manifold3d

    mans = [to_manifold(p) for p in parts]
    return from_manifold(manifold3d.Manifold.batch_boolean(mans, manifold3d.OpType.Add))


def boolean_difference(a, *cut) -> trimesh.Trimesh:
    """``a`` minus the union of ``cut`` (:class:`trimesh.Trimesh` or ``manifold3d.Manifold``).

    Computed by manifold3d in float64; the result is not repaired or checked.
    """
    import manifold3d

    mans = [to_manifold(p) for p in (a, *cut)]
    return from_manifold(manifold3d.Manifold.batch_boolean(mans, manifold3d.OpType.Subtract))


def to_manifold(mesh):
    """A ``manifold3d.Manifold`` of a closed trimesh (float64), or the Manifold itself."""
    import manifold3d

    if isinstance(mesh, manifold3d.Manifold):
        return mesh
    # Mesh64 keeps float64 vertices (trimesh's manifold engine rounds to float32).
    man = manifold3d.Manifold(manifold3d.Mesh64(
        vert_properties=np.ascontiguousarray(mesh.vertices, dtype=np.float64),
        tri_verts=np.ascontiguousarray(mesh.faces, dtype=np.uint64)))
    if man.status() != manifold3d.Error.NoError:
        raise MeshError(f"manifold3d rejected the mesh ({man.status()}); pass closed, "
                        "consistently oriented solids")
    return man


def from_manifold(man) -> trimesh.Trimesh:
    """The trimesh (float64, manifold3d's vertices and triangles) of a ``manifold3d.Manifold``."""
    out = man.to_mesh64()
    # Its topology as is: merging vertices by position would join solids that
    # touch at an edge or a point (convex hulls of a decomposition) into
    # non-manifold edges.
    # Copies: manifold3d's arrays are read-only, and trimesh would keep them.
    return trimesh.Trimesh(np.array(np.asarray(out.vert_properties)[:, :3], dtype=np.float64),
                           np.array(out.tri_verts, dtype=np.int64), process=False)
