"""Surface point clouds with outward normals, and farthest-point sampling."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from contactbench.geometry import _kernels
from contactbench.geometry.mesh import as_watertight
from contactbench.geometry.sdf import check_points


@dataclass(frozen=True, eq=False)
class PointCloud:
    """Surface samples of a solid.

    Attributes
    ----------
    points : (N, 3) float64, object frame, metres
    normals : (N, 3) float64, unit outward normals
    """

    points: np.ndarray
    normals: np.ndarray

    def __post_init__(self) -> None:
        p = check_points(self.points, "points")
        n = check_points(self.normals, "normals")
        if p.shape != n.shape:
            raise ValueError(f"points and normals must have the same shape (N, 3); got "
                             f"{p.shape} and {n.shape}")
        norms = np.linalg.norm(n, axis=1)
        if np.any(norms < 1e-9):
            raise ValueError("normals must be non-zero vectors")
        object.__setattr__(self, "points", p)
        object.__setattr__(self, "normals", n / norms[:, None])

    def __len__(self) -> int:
        return len(self.points)

    def subset(self, index: np.ndarray) -> PointCloud:
        """The points at ``index`` (an (M,) integer array or boolean mask)."""
        return PointCloud(self.points[index], self.normals[index])


def surface_points(mesh: trimesh.Trimesh, resolution: float, *, seed: int = 0,
                   oversample: int = 8) -> PointCloud:
    """Near-uniform surface samples about ``resolution`` apart, with outward normals.

    Area-weighted random samples (``oversample`` per resolution² of area) are
    thinned to one per ``resolution`` voxel, keeping the sample nearest the
    voxel centre, so the spacing is even and the count is about
    area / resolution².

    Parameters
    ----------
    mesh
        Watertight solid (repaired or rejected by ``as_watertight``).
    resolution
        Target spacing in metres, e.g. 1e-3 gives tens of thousands of points
        on a bottle.
    seed
        Seed of the sampling; the same seed gives the same cloud.

    Returns
    -------
    PointCloud
        points (N, 3) float64 on the surface, normals (N, 3) of their faces.
    """
    if not (np.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be a positive number of metres; got {resolution!r}")
    if oversample < 1:
        raise ValueError(f"oversample must be >= 1; got {oversample}")
    mesh = as_watertight(mesh)
    n_samples = int(np.ceil(oversample * mesh.area / resolution**2))
    if n_samples > 50_000_000:
        raise ValueError(f"{n_samples:,} samples needed at {resolution} m on a "
                         f"{mesh.area:.3g} m² surface; pass a coarser resolution")
    rng = np.random.default_rng(seed)
    tri = mesh.triangles
    face = rng.choice(len(tri), size=n_samples, p=mesh.area_faces / mesh.area)
    r1 = np.sqrt(rng.random(n_samples))
    r2 = rng.random(n_samples)
    a, b, c = tri[face, 0], tri[face, 1], tri[face, 2]
    pts = ((1 - r1)[:, None] * a + (r1 * (1 - r2))[:, None] * b + (r1 * r2)[:, None] * c)

    vox = np.maximum(np.floor((pts - mesh.bounds[0]) / resolution).astype(np.int64), 0)
    centre_err = np.linalg.norm(pts - (mesh.bounds[0] + (vox + 0.5) * resolution), axis=1)
    dims = vox.max(axis=0) + 1
    flat = np.ravel_multi_index(vox.T, dims)
    order = np.lexsort((centre_err, flat))
    keep = order[np.r_[True, flat[order][1:] != flat[order][:-1]]]
    keep.sort()
    return PointCloud(pts[keep], mesh.face_normals[face[keep]])


def farthest_point_sampling(points: np.ndarray, k: int, *, start: int = 0) -> np.ndarray:
    """Greedy farthest-point subset.

    Parameters
    ----------
    points : (N, 3) float64
    k
        Number of points to keep, 1 <= k <= N.
    start
        Index of the first point (deterministic; pass a seeded draw for a
        random start).

    Returns
    -------
    (k,) int64
        Indices into ``points``, in selection order.
    """
    p = check_points(points)
    if not (isinstance(k, int | np.integer) and 1 <= k <= len(p)):
        raise ValueError(f"k must be an integer in [1, {len(p)}]; got {k!r}")
    if not (0 <= start < len(p)):
        raise ValueError(f"start must be an index in [0, {len(p)}); got {start}")
    return _kernels.farthest_point_sampling(p, int(k), int(start))


def planar_contour(mesh: trimesh.Trimesh, resolution: float, *,
                   oversample: int = 8) -> PointCloud:
    """Contour of a solid's section by the plane y = 0, as an evenly spaced 2-D cloud.

    Parameters
    ----------
    mesh
        Watertight solid crossing y = 0 (e.g. an extrusion along y).
    resolution
        Spacing, m: the section's segments are sampled densely and thinned
        to one point per ``resolution`` square cell of the x-z plane.
    oversample
        Dense samples per ``resolution`` of segment length.

    Returns
    -------
    PointCloud
        points (N, 3) with y = 0; normals (N, 3) the outward normals of the
        cut faces projected onto the x-z plane.
    """
    if not (np.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be a positive number of metres; got {resolution!r}")
    lines, faces = trimesh.intersections.mesh_plane(
        mesh, plane_normal=[0.0, 1.0, 0.0], plane_origin=[0.0, 0.0, 0.0], return_faces=True)
    if len(lines) == 0:
        raise ValueError("the mesh does not cross the plane y = 0; place the 2-D object's "
                         "section at y = 0")
    normals = np.asarray(mesh.face_normals[faces], dtype=float).copy()
    normals[:, 1] = 0.0
    length = np.linalg.norm(normals, axis=1)
    keep = length > 1e-6  # faces lying in the plane carry no in-plane normal
    lines, normals = lines[keep], normals[keep] / length[keep, None]
    a, b = lines[:, 0], lines[:, 1]
    seg_len = np.linalg.norm(b - a, axis=1)
    k = np.maximum(np.ceil(seg_len * oversample / resolution).astype(np.int64), 1)
    seg = np.repeat(np.arange(len(a)), k)
    within = np.arange(len(seg)) - np.repeat(np.cumsum(k) - k, k)
    frac = (within + 0.5) / k[seg]
    pts = a[seg] + frac[:, None] * (b - a)[seg]
    pts[:, 1] = 0.0
    xz = pts[:, [0, 2]]
    lo = xz.min(axis=0)
    cell = np.floor((xz - lo) / resolution).astype(np.int64)
    err = np.linalg.norm(xz - (lo + (cell + 0.5) * resolution), axis=1)
    flat = cell[:, 0] * (cell[:, 1].max() + 1) + cell[:, 1]
    order = np.lexsort((err, flat))
    first = order[np.r_[True, flat[order][1:] != flat[order][:-1]]]
    first.sort()
    return PointCloud(pts[first], normals[seg[first]])
