"""Geometry-core benchmark: speed against in-run references, and SDF accuracy.

Every speed figure is paired with a reference implementation timed in the
same run (scipy's ``map_coordinates``, trimesh's exact signed distance, a
numpy brute-force oracle) so that the ratio, not the machine, is the result.
SDF accuracy is measured per asset (:func:`asset_table`) and for open
surfaces made by deleting the underside of closed meshes
(:func:`open_surface_accuracy`), against the exact distance to the closed mesh.
"""

from __future__ import annotations

import platform
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass

import numpy as np
import trimesh

from contactbench.geometry import repair
from contactbench.geometry.assets import asset_spec, fractal_heights, get_mesh, list_assets
from contactbench.geometry.assets.shapes import make_heightfield
from contactbench.geometry.mesh import MeshError, boolean_union, from_manifold
from contactbench.geometry.pointcloud import surface_points
from contactbench.geometry.queries import closest_points, closest_points_disturbed
from contactbench.geometry.sdf import SDFGrid, build_sdf
from contactbench.geometry.transforms import quat_to_matrix, rotvec_to_quat


def _best_of(fn: Callable[[], object], repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _reference_query(sdf: SDFGrid, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """scipy trilinear interpolation of value and gradient (the reference)."""
    from scipy.ndimage import map_coordinates

    coords = ((pts - sdf.origin) / sdf.resolution).T
    v = map_coordinates(sdf.values, coords, order=1, mode="nearest")
    g = np.stack([map_coordinates(sdf.gradients[..., c], coords, order=1, mode="nearest")
                  for c in range(3)], axis=1)
    return v, g


def _reference_oracle(points: np.ndarray, sdf: SDFGrid, poses: np.ndarray) -> np.ndarray:
    """numpy brute force: transform every point, interpolate, take the minimum."""
    from scipy.ndimage import map_coordinates

    rot = quat_to_matrix(poses[:, 3:])
    out = np.empty(len(poses))
    for t in range(len(poses)):
        world = points @ rot[t].T + poses[t, :3]
        coords = ((world - sdf.origin) / sdf.resolution).T
        out[t] = map_coordinates(sdf.values, coords, order=1, mode="nearest").min()
    return out


@dataclass(frozen=True)
class SpeedResult:
    sdf_build_s: float
    sdf_build_faces: int
    sdf_build_corners: int
    sdf_build_reference_s: float
    query_points_per_s: float
    query_reference_points_per_s: float
    oracle_70k_11_poses_s: float
    oracle_70k_sd_s: float
    oracle_reference_11_poses_s: float
    oracle_points: int


def speed_benchmark(repeats: int = 3, seed: int = 0) -> SpeedResult:
    """The figures named by the foundation issue (see BENCHMARKS.md)."""
    rng = np.random.default_rng(seed)
    bottle = get_mesh("bottle")
    while len(bottle.faces) < 10_000:
        bottle = bottle.subdivide()
    t0 = time.perf_counter()
    sdf = build_sdf(bottle, 2e-3, cache=False)
    build_s = time.perf_counter() - t0
    # trimesh's exact signed distance on a sample of corners, scaled to the whole grid.
    sample = rng.uniform(sdf.bounds[0], sdf.bounds[1], size=(2000, 3))
    t0 = time.perf_counter()
    trimesh.proximity.signed_distance(bottle, sample)
    ref_build_s = (time.perf_counter() - t0) * sdf.values.size / len(sample)

    pts = rng.uniform(sdf.bounds[0], sdf.bounds[1], size=(1_000_000, 3))
    sdf.query(pts[:10])  # compile outside the timing
    q_s = _best_of(lambda: sdf.query(pts), repeats)
    ref_q_s = _best_of(lambda: _reference_query(sdf, pts), 1)

    env = get_mesh("plane")
    # Only the top of the slab matters to a resting object; crop the grid to it.
    region = np.array([[-0.25, -0.25, -0.03], [0.25, 0.25, 0.25]])
    env_sdf = build_sdf(env, 5e-3, bounds=region, cache=False)
    cloud = surface_points(get_mesh("bottle"), 0.8e-3, seed=seed).points
    if len(cloud) < 70_000:
        raise RuntimeError(f"bottle cloud has {len(cloud)} points; expected >= 70,000")
    cloud = cloud[rng.choice(len(cloud), 70_000, replace=False)]
    angles = np.linspace(0, np.pi / 2, 11)
    poses = np.zeros((11, 7))
    poses[:, 0] = np.linspace(-0.05, 0.05, 11)
    poses[:, 2] = 0.002
    poses[:, 3:] = rotvec_to_quat(np.outer(angles, [0.0, 1.0, 0.0]))
    closest_points(cloud, env_sdf, poses[:1])
    oracle_s = _best_of(lambda: closest_points(cloud, env_sdf, poses), repeats)
    oracle_sd_s = _best_of(lambda: closest_points_disturbed(cloud, env_sdf, poses, [1e-2]),
                           repeats)
    ref_oracle_s = _best_of(lambda: _reference_oracle(cloud, env_sdf, poses), 1)
    return SpeedResult(
        sdf_build_s=build_s, sdf_build_faces=len(bottle.faces),
        sdf_build_corners=int(sdf.values.size), sdf_build_reference_s=ref_build_s,
        query_points_per_s=len(pts) / q_s, query_reference_points_per_s=len(pts) / ref_q_s,
        oracle_70k_11_poses_s=oracle_s, oracle_70k_sd_s=oracle_sd_s,
        oracle_reference_11_poses_s=ref_oracle_s, oracle_points=len(cloud))


@dataclass(frozen=True)
class AssetRow:
    name: str
    kind: str
    faces: int
    extents_mm: tuple[float, float, float]
    volume_cm3: float
    cloud_points: int
    cloud_resolution_mm: float
    sdf_resolution_mm: float
    sdf_corners: int
    sdf_build_s: float
    sdf_median_err_mm: float
    sdf_max_err_mm: float


def asset_table(names: Iterable[str] | None = None, *, seed: int = 0,
                assets_dir: str | None = None,
                progress: Callable[[str], None] | None = None) -> list[AssetRow]:
    """Per asset: size, cloud count and SDF build time and accuracy.

    Accuracy: median and largest |SDF grid - exact| over 2,000 points within
    5 mm of the surface, exact from trimesh (an independent implementation).
    The largest errors sit at edges and concave corners, where the SDF has a
    kink inside a cell.
    """
    rows = []
    for name in names if names is not None else list_assets():
        if progress is not None:
            progress(name)
        mesh = get_mesh(name, assets_dir=assets_dir)
        kind = asset_spec(name).kind if ":" not in name else name.split(":", 1)[0]
        size = float(np.max(mesh.extents))
        # Resolutions as STOCS-3D uses them: 2 mm small objects, 5 mm scenes.
        res = 2e-3 if size < 0.3 else 5e-3
        cloud_res = min(1e-3, size / 40)
        t0 = time.perf_counter()
        sdf = build_sdf(mesh, res, cache=False)
        build_s = time.perf_counter() - t0
        cloud = surface_points(mesh, cloud_res, seed=seed)
        rng = np.random.default_rng(seed)
        pick = rng.choice(len(cloud), min(2000, len(cloud)), replace=False)
        probe = cloud.points[pick] + cloud.normals[pick] * rng.uniform(-5e-3, 5e-3,
                                                                       (len(pick), 1))
        exact = trimesh.proximity.signed_distance(mesh, probe)  # positive inside
        err = np.abs(sdf.value(probe) + exact)
        rows.append(AssetRow(
            name=name, kind=kind, faces=len(mesh.faces),
            extents_mm=tuple(float(x) for x in 1e3 * mesh.extents),
            volume_cm3=float(mesh.volume * 1e6), cloud_points=len(cloud),
            cloud_resolution_mm=cloud_res * 1e3, sdf_resolution_mm=res * 1e3,
            sdf_corners=int(sdf.values.size), sdf_build_s=build_s,
            sdf_median_err_mm=float(np.median(err)) * 1e3, sdf_max_err_mm=float(err.max()) * 1e3))
    return rows


# --------------------------------------------------------------------------
# open surfaces
# --------------------------------------------------------------------------

def _fine(mesh: trimesh.Trimesh, max_edge: float) -> trimesh.Trimesh:
    """``mesh`` with every edge at most ``max_edge`` long, as a scan's triangles are."""
    v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge)
    return trimesh.Trimesh(v, f, process=True)


def without_faces(mesh: trimesh.Trimesh, drop: np.ndarray) -> trimesh.Trimesh:
    """``mesh`` without the faces where ``drop`` (F,) bool is true, as a scan misses them."""
    out = trimesh.Trimesh(mesh.vertices, mesh.faces[~np.asarray(drop, dtype=bool)],
                          process=False)
    out.remove_unreferenced_vertices()
    return out


def without_underside(mesh: trimesh.Trimesh, max_nz: float = -0.5) -> trimesh.Trimesh:
    """``mesh`` without its faces whose unit normal has z below ``max_nz`` (an open scan)."""
    return without_faces(mesh, mesh.face_normals[:, 2] < max_nz)


def open_table_scan(seed: int = 0) -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """A table (closed) and its scan with open undersides and a ragged scan boundary.

    The table: a 0.8 x 0.5 x 0.04 m top at z = 0.71..0.75 on four 50 mm
    legs, edges at most 30 mm. The scan misses every face facing down (the
    top's underside, the feet) and, at random, half the side faces of the
    top's lower half, so its boundary is ragged and pinched, as a scan's
    is: about 1,000 open edges, and no exact repair stage closes it.
    """
    sx, sy, t, h, leg = 0.8, 0.5, 0.04, 0.75, 0.05
    parts = [trimesh.creation.box(extents=(sx, sy, t)).apply_translation((0, 0, h - t / 2))]
    for x in (-1, 1):
        for y in (-1, 1):
            # Legs reach 1 mm into the top so the union fuses them.
            parts.append(trimesh.creation.box(extents=(leg, leg, h - t + 1e-3))
                         .apply_translation((x * (sx / 2 - 2 * leg), y * (sy / 2 - 2 * leg),
                                             (h - t + 1e-3) / 2)))
    table = _fine(boolean_union(parts), 0.03)
    n, c = table.face_normals, table.triangles_center
    rng = np.random.default_rng(seed)
    ragged = ((np.abs(n[:, 2]) < 0.1) & (c[:, 2] > h - t) & (c[:, 2] < h - t / 2)
              & (rng.random(len(c)) < 0.5))
    return table, without_faces(table, (n[:, 2] < -0.5) | ragged)


def open_shelf_scan() -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """The ``shelf`` asset (18 mm boards) and its scan without undersides and back face.

    Thin boards with their undersides missing: no sign can be read from the
    scan (the board and the air under it look the same), so the
    winding-number sign is refused (see ``build_sdf``).
    """
    from contactbench.geometry.assets import make_shelf

    shelf = _fine(make_shelf(), 0.03)
    n, c = shelf.face_normals, shelf.triangles_center
    back = (n[:, 1] > 0.5) & np.isclose(c[:, 1], shelf.bounds[1, 1])
    return shelf, without_faces(shelf, (n[:, 2] < -0.5) | back)


def open_scan_cases() -> dict[str, tuple[trimesh.Trimesh, trimesh.Trimesh, float]]:
    """Closed meshes, their open scans, and the SDF resolution of each.

    ``table_top``: a 0.6 x 0.4 x 0.04 m slab, top face at z = 0, no bottom face.
    ``table``: :func:`open_table_scan`, a furniture scan.
    ``bowl_foot``: a hemispherical bowl (outer radius 0.1 m, 20 mm wall, rim
    at z = 0) missing the faces within 18 degrees of straight down, where
    it stands.
    ``bowl``: the same bowl scanned from above: every face facing down (all
    of the outside) missing, so only the inside and the rim are left.
    ``bumpy``: a 0.4 x 0.4 m block under a fractal height map (+-10 mm), at
    least 30 mm thick, no bottom face.
    ``shelf``: :func:`open_shelf_scan`.
    Edges are at most 20 mm (10 mm for the bowl) long; resolutions follow
    STOCS-3D (2 mm below 0.3 m, 5 mm above).
    """
    import manifold3d

    slab = _fine(trimesh.creation.box(extents=(0.6, 0.4, 0.04))
                 .apply_translation((0.0, 0.0, -0.02)), 0.02)
    ball = manifold3d.Manifold.sphere(0.1, 96)
    bowl = _fine(from_manifold((ball - manifold3d.Manifold.sphere(0.08, 96))
                               .trim_by_plane((0.0, 0.0, -1.0), 0.0)), 0.01)
    bumpy = _fine(make_heightfield(fractal_heights((41, 41), seed=3, amplitude=0.01),
                                   (0.4, 0.4), thickness=0.03), 0.02)
    return {"table_top": (slab, without_underside(slab), 5e-3),
            "table": (*open_table_scan(), 5e-3),
            "bowl_foot": (bowl, without_underside(bowl, -0.95), 2e-3),
            "bowl": (bowl, without_underside(bowl, -1e-6), 2e-3),
            "bumpy": (bumpy, without_underside(bumpy), 5e-3),
            "shelf": (*open_shelf_scan(), 5e-3)}


@dataclass(frozen=True)
class OpenSurfaceRow:
    """Accuracy of one SDF of an open scan, against the exact SDF of the closed mesh.

    ``mode``: ``"closed"`` the closed mesh's own grid (interpolation error
    alone); ``"open"`` the open scan signed by its winding number;
    ``"open+z"`` the open scan signed by support side +z; ``"remesh"`` the
    open scan closed by the remesh repair stage, then a closed grid.
    """

    case: str
    mode: str
    resolution_mm: float
    open_edges: int
    probes: int
    build_s: float
    max_err_mm: float
    rms_err_mm: float
    max_err_above_mm: float
    sign_agreement: float
    refused: str = ""


def open_surface_accuracy(cases: Iterable[str] | None = None, *, probes: int = 3000,
                          band: tuple[float, float] = (-0.01, 0.02), seed: int = 0,
                          remesh: bool = True,
                          progress: Callable[[str], None] | None = None) -> list[OpenSurfaceRow]:
    """SDFs of open scans (closed meshes without their undersides) against the closed SDF.

    Probes are where a planner uses an environment SDF: points on the
    upward-facing kept surface (unit normal z > 0.3) moved along the normal
    by a uniform offset in ``band`` (metres: 10 mm into the solid to 20 mm
    above it). The reference is trimesh's exact signed distance to the
    closed mesh. Sign agreement counts probes at least 1 mm from the
    closed surface; ``max_err_above`` is over probes outside the solid.

    Parameters
    ----------
    cases
        Names from :func:`open_scan_cases` (default all).
    probes
        Probe points per case.
    band
        (2,) lower and upper normal offset of the probes, metres.
    seed
        Seed of the probe sampling.
    remesh
        Also measure the remesh stage's closed mesh (about 10 s per case).
    progress
        Called with ``"case/mode"`` before each build.

    Returns
    -------
    list of OpenSurfaceRow
        One per case and mode.
    """
    from contactbench.geometry.sdf import build_sdf

    all_cases = open_scan_cases()
    names = list(all_cases) if cases is None else list(cases)
    unknown = [n for n in names if n not in all_cases]
    if unknown:
        raise ValueError(f"unknown open-scan cases {unknown}; pass names from {list(all_cases)}")
    rows = []
    for name in names:
        closed, scan, res = all_cases[name]
        rng = np.random.default_rng(seed)
        up = np.flatnonzero(scan.face_normals[:, 2] > 0.3)
        top = trimesh.Trimesh(scan.vertices, scan.faces[up], process=False)
        pts, face = trimesh.sample.sample_surface(top, probes, seed=seed)
        probe = pts + top.face_normals[face] * rng.uniform(*band, (len(pts), 1))
        exact = -trimesh.proximity.signed_distance(closed, probe)  # trimesh: positive inside
        builds: list[tuple[str, Callable[[], SDFGrid]]] = [
            ("closed", lambda c=closed, r=res: build_sdf(c, r, surface="closed", padding=0.03,
                                                         cache=False)),
            ("open", lambda s=scan, r=res: build_sdf(s, r, surface="open", padding=0.03,
                                                     cache=False)),
            ("open+z", lambda s=scan, r=res: build_sdf(s, r, surface="open", support_side="+z",
                                                       padding=0.03, cache=False))]
        if remesh:
            builds.append(("remesh", lambda s=scan, r=res: build_sdf(
                repair.close(repair.remesh(s, repair._REMESH_CELLS)), r, surface="closed",
                padding=0.03, cache=False)))
        for mode, build in builds:
            if progress is not None:
                progress(f"{name}/{mode}")
            t0 = time.perf_counter()
            try:
                sdf = build()
            except MeshError as e:
                nan = float("nan")
                rows.append(OpenSurfaceRow(name, mode, res * 1e3, repair.edge_defects(scan)[0],
                                           len(probe), nan, nan, nan, nan, nan, str(e)))
                continue
            build_s = time.perf_counter() - t0
            err = sdf.value(probe) - exact
            far = np.abs(exact) >= 1e-3
            rows.append(OpenSurfaceRow(
                case=name, mode=mode, resolution_mm=res * 1e3,
                open_edges=repair.edge_defects(scan)[0], probes=len(probe), build_s=build_s,
                max_err_mm=float(np.abs(err).max() * 1e3),
                rms_err_mm=float(np.sqrt(np.mean(err**2)) * 1e3),
                max_err_above_mm=float(np.abs(err[exact >= 0]).max() * 1e3),
                sign_agreement=float(np.mean(np.sign(sdf.value(probe[far]))
                                             == np.sign(exact[far])))))
    return rows


def machine_info() -> dict[str, str]:
    import os

    return {"platform": platform.platform(), "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
            "cpus": str(os.cpu_count())}


def as_json(speed: SpeedResult | None, rows: list[AssetRow],
            open_rows: list[OpenSurfaceRow] | None = None) -> dict:
    out = {"machine": machine_info(), "date": time.strftime("%Y-%m-%d"),
           **(asdict(speed) if speed is not None else {}),
           "assets": [asdict(r) for r in rows]}
    if open_rows is not None:
        out["open_surfaces"] = [asdict(r) for r in open_rows]
    return out
