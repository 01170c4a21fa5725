"""Mesh loading, validation, repair and booleans.

Every mesh that enters contactbench goes through :func:`as_watertight` or
:func:`as_surface`. Objects (the manipulated body, its point cloud and mass
properties) need a closed, consistently oriented surface; real scans (YCB,
Google Scanned Objects) have open seams and duplicate vertices, so repair is
attempted before giving up with a clear error. An environment's SDF can also
use an open surface (a furniture scan with no underside): :func:`as_surface`
returns it open when no exact stage closes it, and
:func:`~contactbench.geometry.sdf.build_sdf` signs it by the winding number.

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
``"remesh"``   last resort, :func:`as_watertight` only: the signed distance with
               a fast-winding-number sign (libigl) sampled on a grid of pitch
               ``max(extents) / 200`` and contoured by marching cubes (libigl);
               geometry is kept to about half a pitch (about 1 mm for a 0.2 m
               scan, ~10 s). None of the bundled scans needs it (on the mustard
               scan it gives the same volume to 0.02%);
``"open"``     :func:`as_surface` only: no exact stage closed it; the surface is
               returned as it is (duplicates merged, degenerate faces dropped,
               consistently wound), for an environment SDF;
``"+strays"``  suffix: flat open pieces not joined to the rest (a stray
               triangle) bound no volume and were dropped first
               (``metadata["repair_dropped_faces"]`` counts their faces);
``"+union"``   suffix: a mesh of several closed bodies goes through a manifold3d
               union, so overlapping bodies become one solid (the pybullet tray
               is five overlapping slabs, the mug is a cup plus a handle, the
               teddy is 15 convex hulls) and disjoint ones stay separate; an
               inward body nested inside another is a cavity and is cut out,
               not filled. The union keeps manifold3d's topology and its volume
               is checked: at least the largest body's, at most their sum.

Each body is oriented outward (an inward body is kept only as a cavity). No
stage substitutes a convex hull: that would silently change the geometry that
contacts are computed on. A mesh no stage can close raises :class:`MeshError`
naming what each stage found. The stages live in
:mod:`contactbench.geometry.repair`.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import trimesh

from contactbench.geometry import repair as stages
from contactbench.geometry._solid import (  # noqa: F401  (re-exported)
    MeshError,
    boolean_difference,
    boolean_union,
    from_manifold,
    to_manifold,
)

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")


def load_mesh(path: str | Path, *, repair: bool = True, scale: float = 1.0,
              allow_open: bool = False) -> trimesh.Trimesh:
    """Load a triangle mesh file (OBJ, STL, PLY, OFF, GLB) as one watertight solid (or open).

    Parameters
    ----------
    path
        Mesh file. Multi-body files (scenes) are concatenated into one mesh.
    repair
        Run the repair stages of :func:`as_watertight` on a mesh that is not
        closed, and fuse several bodies. With ``False`` such a mesh raises
        (or, with ``allow_open``, is returned open).
    scale
        Uniform scale applied after loading (e.g. 0.001 for millimetre files).
    allow_open
        For environment scans: a mesh no exact stage closes is returned as
        an open surface (see :func:`as_surface`) instead of raising.

    Returns
    -------
    trimesh.Trimesh
        Watertight, outward-oriented mesh, in metres if ``scale`` was right,
        with ``metadata["repair"]`` set; with ``allow_open`` possibly an open
        surface with ``metadata["repair"] == "open"``.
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
    if allow_open:
        return as_surface(loaded, repair=repair, name=str(p))
    return as_watertight(loaded, repair=repair, name=str(p))


def _check_mesh(mesh: trimesh.Trimesh, name: str) -> None:
    if not isinstance(mesh, trimesh.Trimesh):
        raise ValueError(f"{name}: expected a trimesh.Trimesh, got {type(mesh).__name__}; "
                         "pass a trimesh.Trimesh (or use load_mesh for a file)")
    if len(mesh.faces) == 0 or not np.all(np.isfinite(mesh.vertices)):
        raise MeshError(f"{name}: the mesh is empty or has non-finite vertices; pass a mesh "
                        "with triangles and finite vertex coordinates")


def is_open_surface(mesh: trimesh.Trimesh) -> bool:
    """True for a mesh :func:`as_surface` returned open (and nobody closed since)."""
    return mesh.metadata.get("repair") == "open" and not mesh.is_watertight


def as_watertight(mesh: trimesh.Trimesh, *, repair: bool = True,
                  name: str = "mesh") -> trimesh.Trimesh:
    """Return a watertight, outward-oriented copy of ``mesh``, or raise :class:`MeshError`.

    Parameters
    ----------
    mesh
        Triangle mesh; not modified. An open surface from :func:`as_surface`
        (``metadata["repair"] == "open"``) is refused: it was already found
        not closable.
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

    _check_mesh(mesh, name)
    if is_open_surface(mesh):
        raise MeshError(f"{name}: this is an open surface (loaded with allow_open=True, "
                        f"{stages.describe_defects(mesh)}); objects (the manipulated body, "
                        "its point cloud and mass properties) need a closed solid: load the "
                        "file without allow_open=True (the remesh stage may close it) or close "
                        "it in a mesh editor (e.g. MeshLab, Blender); only an environment SDF "
                        "(build_sdf) can use an open surface")
    return stages.close_mesh(mesh, repair=repair, name=name)


def as_surface(mesh: trimesh.Trimesh, *, repair: bool = True,
               name: str = "mesh") -> trimesh.Trimesh:
    """A closed solid if ``mesh`` is closed or an exact stage closes it, else its open surface.

    For environments, whose SDF (:func:`~contactbench.geometry.sdf.build_sdf`)
    can take its sign from the winding number of an open surface. The
    remesh stage is not tried: it resamples the geometry to half a remesh
    pitch (2.5 mm for a 1 m scan), while the open surface keeps it as
    scanned and the SDF's sign comes from the same winding number. Flat
    open pieces are kept (an environment's floor may be one).

    Parameters
    ----------
    mesh
        Triangle mesh; not modified.
    repair
        Try the exact stages (merge, fins, caps) and fuse closed bodies;
        with ``False`` a mesh that is not closed is returned open directly.
    name
        Used in error messages.

    Returns
    -------
    trimesh.Trimesh
        As :func:`as_watertight` returns it, or the open surface (duplicate
        vertices merged, degenerate and duplicate faces dropped, each piece
        wound consistently and outward) with ``metadata["repair"] ==
        "open"`` and ``metadata["repair_failed"]`` saying why no stage
        closed it.
    """

    _check_mesh(mesh, name)
    if is_open_surface(mesh):
        return stages.clean_open(mesh, name)
    if mesh.is_watertight and mesh.is_winding_consistent:
        try:
            return stages.close_mesh(mesh, repair=repair, name=name)
        except MeshError as e:
            reason = str(e)
    elif not repair:
        reason = f"{name}: not watertight ({stages.describe_defects(mesh)}) and repair=False"
    else:
        try:
            return stages.close_mesh(mesh, repair=True, name=name, stages=stages.EXACT_STAGES,
                                     drop_strays=False)
        except MeshError as e:
            reason = str(e)
    out = stages.clean_open(mesh, name)
    # Without the closing advice: open is what the caller asked for.
    out.metadata["repair_failed"] = reason.replace(f"; {stages.OPEN_HINT}", "")
    return out


def mesh_hash(mesh: trimesh.Trimesh) -> str:
    """Stable content hash of vertices and faces (for on-disk caches)."""
    h = hashlib.sha1()
    h.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return h.hexdigest()[:16]


# --------------------------------------------------------------------------
# manifold3d
# --------------------------------------------------------------------------

