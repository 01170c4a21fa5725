"""Mesh loading, validation, repair and booleans.

Every mesh that enters contactbench goes through :func:`as_watertight`: SDFs
and inside/outside tests are only defined for closed, consistently oriented
surfaces. Real scans (YCB, Google Scanned Objects) have open seams and
duplicate vertices, so repair is attempted before giving up with a clear error.

A mesh that is not closed goes through the repair stages below, in order; the
first that gives a closed mesh enclosing a volume wins, and what was done is
recorded in ``mesh.metadata["repair"]``:

``"none"``     already closed (only its orientation is fixed);
``"merge"``    closed by merging duplicate vertices (texture seams), dropping
               degenerate / duplicate faces and filling triangle / quad holes:
               the STOCS-3D drug, shoe and tool scans;
``"fins"``     a stray non-manifold triangle (a fin on an edge already shared
               by two faces) removed first: the STOCS-3D mustard scan;
``"caps"``     near-planar open ends closed by a fan: the pybullet mug's handle,
               whose two ends are open where they sink into the cup wall;
``"remesh"``   last resort: the signed distance with a fast-winding-number sign
               (libigl) sampled on a grid of pitch ``max(extents) / 200`` and
               contoured by marching cubes (libigl); geometry is kept to about
               half a pitch (about 1 mm for a 0.2 m scan, ~10 s). None of the
               bundled scans needs it (on the mustard scan it gives the same
               volume to 0.02%);
``"+union"``   suffix: a mesh of several closed bodies goes through a manifold3d
               union, so overlapping bodies become one solid (the pybullet tray
               is five overlapping slabs, the mug is a cup plus a handle) and
               disjoint ones stay separate; an inward body nested inside another
               is a cavity and is cut out, not filled.

Each body is oriented outward (an inward body is kept only as a cavity). No
stage substitutes a convex hull: that would silently change the geometry that
contacts are computed on. A mesh no stage can close raises :class:`MeshError`.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import trimesh

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")

# Remesh grid: cells along the longest extent (tests lower it for speed).
_REMESH_CELLS = 200


class MeshError(ValueError):
    """A mesh that cannot be used as a solid (not closed, empty, degenerate)."""


def load_mesh(path: str | Path, *, repair: bool = True, scale: float = 1.0) -> trimesh.Trimesh:
    """Load a triangle mesh file (OBJ, STL, PLY, OFF, GLB) as one watertight solid.

    Parameters
    ----------
    path
        Mesh file. Multi-body files (scenes) are concatenated into one mesh.
    repair
        Run the repair stages of :func:`as_watertight` on a mesh that is not
        closed, and fuse several bodies. With ``False`` such a mesh raises.
    scale
        Uniform scale applied after loading (e.g. 0.001 for millimetre files).

    Returns
    -------
    trimesh.Trimesh
        Watertight, outward-oriented mesh, in metres if ``scale`` was right,
        with ``metadata["repair"]`` set.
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

    Parameters
    ----------
    mesh
        Triangle mesh; not modified.
    repair
        Run the repair stages (see the module docstring) on a mesh that is not
        closed, and fuse several bodies into one solid. With ``False`` (for
        meshes closed by construction) an open mesh raises and bodies are
        only oriented.
    name
        Used in error messages.

    Returns
    -------
    trimesh.Trimesh
        Closed, every body outward (cavities inward), ``volume > 0``, with
        ``metadata["repair"]`` naming the stage that closed it.
    """
    if not isinstance(mesh, trimesh.Trimesh):
        raise ValueError(f"{name}: expected a trimesh.Trimesh, got {type(mesh).__name__}; "
                         "pass a trimesh.Trimesh (or use load_mesh for a file)")
    if len(mesh.faces) == 0 or not np.all(np.isfinite(mesh.vertices)):
        raise MeshError(f"{name}: the mesh is empty or has non-finite vertices; pass a mesh "
                        "with triangles and finite vertex coordinates")
    m = mesh.copy()
    if m.is_watertight and m.is_winding_consistent:
        out, method = _orient_outward(m, name), "none"
    elif not repair:
        raise MeshError(f"{name}: the mesh is not watertight ({_open_edges(m)} open edges); "
                        "pass repair=True or a closed mesh")
    else:
        out, method = _repair(m, name)
    if repair and out.body_count > 1:
        # Overlapping bodies double-count volume and break inside tests.
        try:
            out = _close(_fuse(out.split(only_watertight=False)), name)
        except MeshError as e:
            raise MeshError(f"{name}: its closed bodies could not be fused into one solid "
                            f"({e}); pass a single closed body") from e
        method += "+union"
    out.metadata["repair"] = method
    return out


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


def mesh_hash(mesh: trimesh.Trimesh) -> str:
    """Stable content hash of vertices and faces (for on-disk caches)."""
    h = hashlib.sha1()
    h.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return h.hexdigest()[:16]


# --------------------------------------------------------------------------
# repair stages
# --------------------------------------------------------------------------

def _repair(m: trimesh.Trimesh, name: str) -> tuple[trimesh.Trimesh, str]:
    """Try the stages in order; return the first closed result and its stage."""
    pts = m.vertices[np.unique(m.faces)]
    sv = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
    if sv[-1] <= 1e-9 * sv[0]:
        # No stage can make a solid of a sheet, a line or a point.
        raise MeshError(f"{name}: the mesh is not watertight and could not be repaired (all "
                        "its vertices lie in one plane, so it bounds no volume); pass a "
                        "closed mesh around a solid")
    m.merge_vertices(merge_tex=True, merge_norm=True)
    errors = []
    for stage in ("merge", "fins", "caps", "remesh"):
        try:
            if stage == "merge":
                return _close(m, name), stage
            if stage == "fins":
                return _close(_drop_fins(m), name), stage
            if stage == "caps":
                capped = _cap_planar_holes(_drop_fins(m))
                if capped is None:
                    raise MeshError("open ends are not near-planar loops, not capped")
                return _close(capped, name), stage
            return _close(_remesh(m, _REMESH_CELLS), name), stage
        except MeshError as e:
            errors.append(f"{stage}: {e}")
    raise MeshError(f"{name}: the mesh is not watertight and could not be repaired "
                    f"({'; '.join(errors)}); pass a closed mesh (e.g. remesh it in MeshLab "
                    "or Blender)")


def _close(m: trimesh.Trimesh, name: str) -> trimesh.Trimesh:
    """Clean up, fill small holes, fix winding; raise unless closed, then orient."""
    m = m.copy()
    m.update_faces(m.nondegenerate_faces())
    m.update_faces(m.unique_faces())
    m.remove_unreferenced_vertices()
    if len(m.faces) == 0:
        raise MeshError("no faces of nonzero area")
    trimesh.repair.fill_holes(m)
    trimesh.repair.fix_winding(m)
    if not (m.is_watertight and m.is_winding_consistent):
        raise MeshError(f"{_open_edges(m)} open or non-manifold edges remain")
    return _orient_outward(m, name)


def _orient_outward(m: trimesh.Trimesh, name: str) -> trimesh.Trimesh:
    """Turn every closed body outward, except inward ones that are cavities."""
    if m.body_count > 1:
        bodies = m.split(only_watertight=False)
        inward = [i for i, b in enumerate(bodies) if b.volume < 0]
        for i in inward:
            if not _is_cavity(bodies, i):
                bodies[i].invert()
        if inward:
            m = trimesh.util.concatenate(bodies)
    elif m.volume < 0:
        m.invert()
    if not m.volume > 0:
        raise MeshError(f"{name}: the mesh encloses no volume ({m.volume:.3g}); pass a "
                        "closed surface around a solid, not a sheet or a flat shape")
    return m


def _outward(b: trimesh.Trimesh) -> trimesh.Trimesh:
    if b.volume >= 0:
        return b
    b = b.copy()
    b.invert()
    return b


def _is_cavity(bodies: Sequence[trimesh.Trimesh], i: int) -> bool:
    """True if body ``i`` lies wholly inside an odd number of the other bodies."""
    import igl

    others = trimesh.util.concatenate([_outward(b) for j, b in enumerate(bodies) if j != i])
    w = igl.fast_winding_number(np.asarray(others.vertices, np.float64),
                                np.asarray(others.faces, np.int64),
                                np.asarray(bodies[i].vertices, np.float64))
    return bool(np.all(np.round(w) % 2 == 1))


def _fuse(bodies: Sequence[trimesh.Trimesh]) -> trimesh.Trimesh:
    """One solid from closed bodies: outward ones added, cavities (inward) cut out."""
    vols = [b.volume for b in bodies]
    if min(vols) > 0:
        return boolean_union(bodies)
    # Largest first: a cavity is cut from its shell before what sits inside it is added.
    order = np.argsort(-np.abs(vols))
    acc = to_manifold(bodies[order[0]])
    for i in order[1:]:
        part = to_manifold(_outward(bodies[i]))
        acc = acc + part if vols[i] > 0 else acc - part
    return from_manifold(acc)


def _drop_fins(m: trimesh.Trimesh) -> trimesh.Trimesh:
    """Remove faces on a non-manifold edge (> 2 faces) that also have a boundary edge."""
    out = m.copy()
    # Duplicates first: a doubled fin would otherwise hide its boundary edges.
    out.update_faces(out.nondegenerate_faces())
    out.update_faces(out.unique_faces())
    _, inverse, counts = np.unique(out.edges_sorted, axis=0, return_inverse=True,
                                   return_counts=True)
    per_face = counts[inverse.reshape(-1)].reshape(-1, 3)
    out.update_faces(~(np.any(per_face > 2, axis=1) & np.any(per_face == 1, axis=1)))
    out.remove_unreferenced_vertices()
    return out


def _cap_planar_holes(m: trimesh.Trimesh, flatness: float = 0.05) -> trimesh.Trimesh | None:
    """Close each boundary loop by a fan to its centroid, if all loops are nearly planar.

    Returns None when a loop is pinched or deviates from its best-fit plane by
    more than ``flatness`` times its size (a fan would then invent geometry).
    """
    _, inverse, counts = np.unique(m.edges_sorted, axis=0, return_inverse=True,
                                   return_counts=True)
    if np.any(counts > 2):
        return None
    directed = m.edges[counts[inverse.reshape(-1)] == 1]
    if len(directed) == 0:
        return None
    nxt = dict(zip(directed[:, 0].tolist(), directed[:, 1].tolist(), strict=True))
    if len(nxt) != len(directed):
        return None  # a vertex with two outgoing boundary edges: pinched
    verts, faces = [m.vertices], [m.faces]
    seen: set[int] = set()
    count = len(m.vertices)
    for start in sorted(nxt):
        if start in seen:
            continue
        loop = [start]
        while (v := nxt.get(loop[-1])) is not None and v != start:
            loop.append(v)
            if len(loop) > len(nxt):
                return None
        if v is None:
            return None
        seen.update(loop)
        p = m.vertices[loop]
        c = p.mean(axis=0)
        normal = np.linalg.svd(p - c)[2][-1]
        if len(loop) < 3 or np.abs((p - c) @ normal).max() > flatness * np.ptp(p, axis=0).max():
            return None
        # The fan must not fold over itself: the loop is star-shaped about c.
        turn = np.cross(p - c, np.roll(p, -1, axis=0) - c) @ normal
        if not (np.all(turn > 0) or np.all(turn < 0)):
            return None
        a = np.asarray(loop)
        # The cap must run each boundary edge (a, b) backwards: face (b, a, centre).
        faces.append(np.column_stack([np.roll(a, -1), a, np.full(len(a), count)]))
        verts.append(c[None])
        count += 1
    return trimesh.Trimesh(np.vstack(verts), np.vstack(faces), process=False)


def _remesh(m: trimesh.Trimesh, cells: int) -> trimesh.Trimesh:
    """Contour the fast-winding-number signed distance of ``m`` by marching cubes.

    The grid pitch is ``max(extents) / cells``, coarsened so the grid has at
    most ~2e6 points (about 10 s on 2 cores); the surface is kept to about
    half a pitch, and holes are bridged where the winding number crosses 1/2.
    """
    import igl

    pitch = max(float(m.extents.max()) / cells, float(np.prod(m.extents) / 2e6) ** (1 / 3))
    lo = m.bounds[0] - 2 * pitch
    n = np.ceil((m.bounds[1] + 2 * pitch - lo) / pitch).astype(int) + 1
    axes = [lo[i] + pitch * np.arange(n[i]) for i in range(3)]
    # igl wants x fastest: index x + y nx + z nx ny.
    gz, gy, gx = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
    grid = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])
    s, *_ = igl.signed_distance(grid, np.asarray(m.vertices, float),
                                np.asarray(m.faces, np.int64),
                                sign_type=igl.SIGNED_DISTANCE_TYPE_FAST_WINDING_NUMBER)
    if s.min() > -pitch:
        # Nothing a pitch deep inside: a sheet or shell, not a solid to contour.
        raise MeshError(f"no interior thicker than the remesh pitch ({pitch:.2g} m)")
    v, f, _ = igl.marching_cubes(s, grid, int(n[0]), int(n[1]), int(n[2]), 0.0)
    return trimesh.Trimesh(v, f, process=True)


def _open_edges(m: trimesh.Trimesh) -> int:
    _, counts = np.unique(m.edges_sorted, axis=0, return_counts=True)
    return int(np.sum(counts != 2))


# --------------------------------------------------------------------------
# manifold3d
# --------------------------------------------------------------------------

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
    """The trimesh (float64, merged vertices) of a ``manifold3d.Manifold``."""
    out = man.to_mesh64()
    return trimesh.Trimesh(np.asarray(out.vert_properties)[:, :3],
                           np.asarray(out.tri_verts, dtype=np.int64), process=True)
