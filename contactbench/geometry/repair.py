"""The repair stages behind :func:`~contactbench.geometry.mesh.as_watertight`.

Private to the geometry core: :mod:`contactbench.geometry.mesh` documents the
stages and is the public entry point. Every function here takes a
:class:`trimesh.Trimesh` and returns a new one (or raises
:class:`~contactbench.geometry.mesh.MeshError` with the reason, phrased to be
joined into the caller's message).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import trimesh

from contactbench.geometry._solid import MeshError, boolean_union, from_manifold, to_manifold

# Remesh grid: cells along the longest extent (tests lower it for speed).
_REMESH_CELLS = 200

STAGES = ("merge", "fins", "caps", "remesh")
# Stages that keep the input's geometry (the remesh resamples it).
EXACT_STAGES = ("merge", "fins", "caps")

OPEN_HINT = ("pass allow_open=True to load_mesh / get_mesh (or surface='open' to build_sdf) "
             "for an environment scan, whose SDF can use an open surface; an object (the "
             "manipulated body, its point cloud and mass properties) needs a closed mesh: "
             "close it in a mesh editor (e.g. MeshLab, Blender)")


# --------------------------------------------------------------------------
# diagnosis
# --------------------------------------------------------------------------

def edge_defects(m: trimesh.Trimesh) -> tuple[int, int]:
    """Numbers of open (one face) and non-manifold (three or more faces) edges."""
    _, counts = np.unique(m.edges_sorted, axis=0, return_counts=True)
    return int(np.sum(counts == 1)), int(np.sum(counts > 2))


def describe_defects(m: trimesh.Trimesh) -> str:
    """``"103 open edges"``, ``"3 non-manifold edges"``, both joined by "and", or ``""``."""
    n_open, n_nm = edge_defects(m)
    parts = [f"{n_open} open edge{'s' * (n_open != 1)}"] if n_open else []
    if n_nm:
        parts.append(f"{n_nm} non-manifold edge{'s' * (n_nm != 1)}")
    return " and ".join(parts)


def _is_flat(points: np.ndarray) -> bool:
    """True if the points span less than three dimensions (a plane, a line, a point)."""
    if len(points) < 4:
        return True
    sv = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    return bool(sv[-1] <= 1e-9 * sv[0])


def face_components(m: trimesh.Trimesh) -> list[np.ndarray]:
    """Face indices of each piece of ``m`` whose faces are joined by edges (manifold or not)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(m.faces)
    _, edge = np.unique(m.edges_sorted, axis=0, return_inverse=True)
    order = np.argsort(edge.reshape(-1), kind="stable")
    face = m.edges_face[order]
    # Faces on the same edge sit next to each other in this order: chain them.
    same = edge.reshape(-1)[order][1:] == edge.reshape(-1)[order][:-1]
    graph = coo_matrix((np.ones(int(same.sum())), (face[:-1][same], face[1:][same])),
                       shape=(n, n))
    count, labels = connected_components(graph, directed=False)
    order = np.argsort(labels, kind="stable")
    return np.split(order, np.cumsum(np.bincount(labels, minlength=count))[:-1])


def flat_open_pieces(m: trimesh.Trimesh) -> list[np.ndarray]:
    """Face indices of the pieces that are open and flat, if some other piece is not flat.

    A flat open piece (a stray triangle, a patch in one plane) bounds no
    volume however it is closed, so dropping it leaves the solid unchanged.
    """
    comps = face_components(m)
    if len(comps) < 2:
        return []
    flat = []
    for c in comps:
        sub = m.faces[c]
        _, counts = np.unique(np.sort(sub[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1),
                              axis=0, return_counts=True)
        if np.any(counts == 1) and _is_flat(m.vertices[np.unique(sub)]):
            flat.append(c)
    return flat if len(flat) < len(comps) else []


def stray_note(pieces: Sequence[np.ndarray]) -> str:
    """``"a stray open piece of 1 face that bounds no volume"`` (or N pieces of M faces)."""
    n = sum(len(p) for p in pieces)
    faces = f"{n} face{'s' * (n != 1)}"
    if len(pieces) == 1:
        return f"a stray open piece of {faces} that bounds no volume"
    return f"{len(pieces)} stray open pieces of {faces} in all that bound no volume"


# --------------------------------------------------------------------------
# the pipeline
# --------------------------------------------------------------------------

def close_mesh(mesh: trimesh.Trimesh, *, repair: bool, name: str,
               stages: Sequence[str] = STAGES, drop_strays: bool = True) -> trimesh.Trimesh:
    """Closed, outward copy of ``mesh`` with ``metadata["repair"]`` set, or raise MeshError.

    ``stages`` are tried in order on a mesh that is not closed; flat open
    pieces are dropped first when ``drop_strays`` (suffix ``"+strays"``); a
    mesh of several bodies is fused (suffix ``"+union"``).
    """
    m = mesh.copy()
    dropped = 0
    if m.is_watertight and m.is_winding_consistent:
        out, method = orient_outward(m, name), "none"
    elif not repair:
        m.merge_vertices(merge_tex=True, merge_norm=True)
        strays = flat_open_pieces(m)
        note = f": {stray_note(strays)}, which repair=True drops" if strays else ""
        raise MeshError(f"{name}: the mesh is not watertight ({describe_defects(mesh)}{note}); "
                        "pass repair=True or a closed mesh")
    else:
        m.merge_vertices(merge_tex=True, merge_norm=True)
        strays = flat_open_pieces(m) if drop_strays else []
        if strays:
            drop = np.zeros(len(m.faces), dtype=bool)
            drop[np.concatenate(strays)] = True
            dropped = int(drop.sum())
            m.update_faces(~drop)
            m.remove_unreferenced_vertices()
        out, method = _repair(m, name, stages)
        if strays:
            method += "+strays"
    if repair and out.body_count > 1:
        out = _fuse_checked(out, name)
        method += "+union"
    out.metadata["repair"] = method
    if dropped:
        out.metadata["repair_dropped_faces"] = dropped
    return out


def _repair(m: trimesh.Trimesh, name: str, stages: Sequence[str]) -> tuple[trimesh.Trimesh, str]:
    """Try the stages in order; return the first closed result and its stage."""
    if _is_flat(m.vertices[np.unique(m.faces)]):
        # No stage can make a solid of a sheet, a line or a point.
        raise MeshError(f"{name}: the mesh is not watertight and could not be repaired (all "
                        "its vertices lie in one plane, so it bounds no volume); pass a "
                        "closed mesh around a solid, or for an environment sheet (a floor, a "
                        "terrain scanned from one side) load it with allow_open=True and "
                        "build its SDF with surface='open' and a support_side")
    errors = []
    for stage in stages:
        try:
            if stage == "merge":
                return close(m), stage
            if stage == "fins":
                cleaned = drop_fins(m)
                if len(cleaned.faces) == len(m.faces):
                    raise MeshError("no fin faces to remove")
                return close(cleaned), stage
            if stage == "caps":
                return close(cap_planar_holes(drop_fins(m))), stage
            if stage == "remesh":
                return close(remesh(m, _REMESH_CELLS)), stage
            raise ValueError(f"unknown repair stage {stage!r}; pass stages from {STAGES}")
        except MeshError as e:
            errors.append(f"{stage}: {e}")
    raise MeshError(f"{name}: the mesh is not watertight and could not be repaired "
                    f"({'; '.join(errors)}); {OPEN_HINT}")


def close(m: trimesh.Trimesh) -> trimesh.Trimesh:
    """Clean up, fill small holes, fix winding; raise unless closed, then orient."""
    if m.is_watertight and m.is_winding_consistent:
        # Closed already (a union's output): its slivers are part of the
        # closed surface, and dropping them as degenerate would open it.
        return orient_outward(m.copy(), "the repaired mesh")
    m = m.copy()
    m.update_faces(m.nondegenerate_faces())
    m.update_faces(m.unique_faces())
    m.remove_unreferenced_vertices()
    if len(m.faces) == 0:
        raise MeshError("no faces of nonzero area")
    trimesh.repair.fill_holes(m)
    trimesh.repair.fix_winding(m)
    if not (m.is_watertight and m.is_winding_consistent):
        defects = describe_defects(m) or "inconsistently wound faces"
        raise MeshError(f"{defects} remain")
    return orient_outward(m, "the repaired mesh")


def orient_outward(m: trimesh.Trimesh, name: str) -> trimesh.Trimesh:
    """Turn every closed body outward, except inward ones that are cavities."""
    if m.body_count > 1:
        bodies = m.split(only_watertight=False)
        scale = float(np.max(m.extents)) ** 3
        flat = [b for b in bodies if abs(b.volume) <= 1e-12 * scale]
        if flat:
            n = sum(len(b.faces) for b in flat)
            raise MeshError(f"{name}: {len(flat)} of its bodies ({n} faces) enclose no volume "
                            "(flat, e.g. a stray triangle closed onto itself); remove them or "
                            "pass a closed mesh around a solid")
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


def _fuse_checked(out: trimesh.Trimesh, name: str) -> trimesh.Trimesh:
    """Fuse the bodies of ``out`` and check the union's volume against the bodies'."""
    bodies = out.split(only_watertight=False)
    vols = np.array([b.volume for b in bodies])
    try:
        fused = close(fuse(bodies))
    except MeshError as e:
        raise MeshError(f"{name}: its {len(bodies)} closed bodies could not be fused into one "
                        f"solid (union: {e}); pass a single closed body") from e
    if vols.min() > 0:
        # Overlaps only remove volume: largest body <= union <= sum of bodies.
        lo, hi = vols.max() * (1 - 1e-9), vols.sum() * (1 + 1e-9)
        if not lo <= fused.volume <= hi:
            raise MeshError(f"{name}: the union of its {len(bodies)} closed bodies has volume "
                            f"{fused.volume:.6g}, outside [largest body {vols.max():.6g}, sum "
                            f"{vols.sum():.6g}]; pass a single closed body")
    return fused


def fuse(bodies: Sequence[trimesh.Trimesh]) -> trimesh.Trimesh:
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


# --------------------------------------------------------------------------
# stages
# --------------------------------------------------------------------------

def drop_fins(m: trimesh.Trimesh) -> trimesh.Trimesh:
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


def cap_planar_holes(m: trimesh.Trimesh, flatness: float = 0.05) -> trimesh.Trimesh:
    """Close each boundary loop by a fan to its centroid, if all loops are nearly planar.

    Raises MeshError, saying why, when an open end is pinched, deviates from
    its best-fit plane by more than ``flatness`` times its size, or is not
    star-shaped about its centroid (a fan would then invent geometry).
    """
    _, inverse, counts = np.unique(m.edges_sorted, axis=0, return_inverse=True,
                                   return_counts=True)
    if np.any(counts > 2):
        raise MeshError(f"{int(np.sum(counts > 2))} non-manifold edges, no loops to cap")
    directed = m.edges[counts[inverse.reshape(-1)] == 1]
    if len(directed) == 0:
        raise MeshError("no open ends to cap")
    nxt = dict(zip(directed[:, 0].tolist(), directed[:, 1].tolist(), strict=True))
    if len(nxt) != len(directed):
        raise MeshError("an open end is pinched (a vertex on two boundary loops)")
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
                raise MeshError("an open end does not form a loop")
        if v is None:
            raise MeshError("an open end does not form a loop")
        seen.update(loop)
        p = m.vertices[loop]
        c = p.mean(axis=0)
        normal = np.linalg.svd(p - c)[2][-1]
        size = np.ptp(p, axis=0).max()
        off = np.abs((p - c) @ normal).max()
        if len(loop) < 3 or off > flatness * size:
            raise MeshError(f"holes not planar (an open end of {len(loop)} vertices is "
                            f"{off / max(size, 1e-300):.0%} of its size off its plane, more "
                            f"than {flatness:.0%})")
        # The fan must not fold over itself: the loop is star-shaped about c.
        turn = np.cross(p - c, np.roll(p, -1, axis=0) - c) @ normal
        if not (np.all(turn > 0) or np.all(turn < 0)):
            raise MeshError(f"an open end of {len(loop)} vertices is not star-shaped about "
                            "its centroid, so a fan cap would fold over")
        a = np.asarray(loop)
        # The cap must run each boundary edge (a, b) backwards: face (b, a, centre).
        faces.append(np.column_stack([np.roll(a, -1), a, np.full(len(a), count)]))
        verts.append(c[None])
        count += 1
    capped = trimesh.Trimesh(np.vstack(verts), np.vstack(faces), process=False)
    _check_caps(capped, len(m.faces))
    return capped


def _check_caps(capped: trimesh.Trimesh, n_old: int, probes: int = 200) -> None:
    """Raise if a cap cuts through its piece's surface (a sheet with a bumpy rim, a bowl).

    In a consistently wound closed piece the winding number just behind
    every face is the same integer (1, or 0 if wound inward); a cap through
    the surface leaves regions wound the other way.
    """
    import igl

    eps = 1e-4 * float(np.max(capped.extents))
    normals, centres = capped.face_normals, capped.triangles_center
    rng = np.random.default_rng(0)
    for comp in face_components(capped):
        cap = comp[comp >= n_old]
        if len(cap) == 0:
            continue
        old = comp[comp < n_old]
        pick = np.concatenate([cap, rng.choice(old, min(probes, len(old)), replace=False)])
        w = igl.fast_winding_number(np.asarray(capped.vertices, np.float64),
                                    np.asarray(capped.faces[comp], np.int64),
                                    centres[pick] - eps * normals[pick])
        if len(np.unique(np.round(w))) > 1:
            raise MeshError("a fan cap would cut through the surface (the capped piece "
                            "is not a consistently wound solid)")


# Fraction of a pitch the remesh grid is shifted by, so that faces at round
# coordinates (boards, boxes) do not fall on grid planes: zeros at corners
# would give coincident marching-cubes vertices.
_REMESH_SHIFT = (np.sqrt(5.0) - 1.0) / 2.0


def remesh(m: trimesh.Trimesh, cells: int) -> trimesh.Trimesh:
    """Contour the fast-winding-number signed distance of ``m`` by marching cubes.

    The grid pitch is ``max(extents) / cells``, coarsened so the grid has at
    most ~2e6 points (about 10 s on 2 cores); the surface is kept to about
    half a pitch, and holes are bridged where the winding number crosses 1/2.
    """
    import igl

    pitch = max(float(m.extents.max()) / cells, float(np.prod(m.extents) / 2e6) ** (1 / 3))
    lo = m.bounds[0] - (2 + _REMESH_SHIFT) * pitch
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
    # Marching cubes shares vertices along grid edges; merging by position
    # would join distinct sheets that touch at a corner into non-manifold edges.
    return trimesh.Trimesh(v, f, process=False)


# --------------------------------------------------------------------------
# open surfaces
# --------------------------------------------------------------------------

def clean_open(mesh: trimesh.Trimesh, name: str) -> trimesh.Trimesh:
    """The surface of ``mesh``: duplicate vertices merged, bad faces dropped, consistent winding.

    Geometry is unchanged: only degenerate and duplicate faces go. Each piece
    is wound consistently, keeping the orientation most of its faces had in
    the input: for an open surface the file's winding is the only record of
    which side is outside.
    """
    m = mesh.copy()
    m.merge_vertices(merge_tex=True, merge_norm=True)
    m.update_faces(m.nondegenerate_faces())
    m.update_faces(m.unique_faces())
    m.remove_unreferenced_vertices()
    if len(m.faces) == 0:
        raise MeshError(f"{name}: the mesh has no faces of nonzero area; pass a surface mesh")
    before = m.faces.copy()
    trimesh.repair.fix_winding(m)
    faces = m.faces.copy()
    kept = np.zeros(len(faces), dtype=bool)
    for r in range(3):
        kept |= np.all(np.roll(before, r, axis=1) == faces, axis=1)
    for c in face_components(m):
        if np.count_nonzero(kept[c]) < len(c) / 2:
            faces[c] = faces[c][:, ::-1]
    out = trimesh.Trimesh(m.vertices, faces, process=False)
    out.metadata.update(mesh.metadata)
    out.metadata["repair"] = "open"
    return out


def winding_contradiction(m: trimesh.Trimesh, offset: float, max_faces: int = 20_000) -> float:
    """Area fraction of ``m`` whose outer side the winding number calls inside.

    Probes sit ``offset`` (m) in front of face centroids (at most
    ``max_faces`` faces, drawn by area with a fixed seed). A surface whose
    far side is missing and which is concave towards its outside (a bowl
    scanned from above, dips of a one-sided terrain) is filled by the
    winding number as if it were closed across the hole, so the air in
    front of it reads as solid.
    """
    import igl

    area = m.area_faces
    sampled = len(m.faces) > max_faces
    idx = (np.random.default_rng(0).choice(len(area), max_faces, p=area / area.sum())
           if sampled else np.arange(len(area)))
    probes = m.triangles_center[idx] + offset * m.face_normals[idx]
    w = igl.fast_winding_number(np.asarray(m.vertices, np.float64),
                                np.asarray(m.faces, np.int64), probes)
    flagged = np.abs(w) > 0.5
    # Faces drawn by area already weigh by area.
    return float(flagged.mean() if sampled else area[flagged].sum() / area.sum())
