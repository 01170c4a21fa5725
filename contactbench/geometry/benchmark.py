"""Geometry-core benchmark: speed against in-run references, and SDF accuracy per asset.

Every speed figure is paired with a reference implementation timed in the
same run (scipy's ``map_coordinates``, trimesh's exact signed distance, a
numpy brute-force oracle) so that the ratio, not the machine, is the result.
"""

from __future__ import annotations

import platform
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass

import numpy as np
import trimesh

from contactbench.geometry.assets import asset_spec, get_mesh, list_assets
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


def machine_info() -> dict[str, str]:
    import os

    return {"platform": platform.platform(), "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
            "cpus": str(os.cpu_count())}


def as_json(speed: SpeedResult | None, rows: list[AssetRow]) -> dict:
    return {"machine": machine_info(), "date": time.strftime("%Y-%m-%d"),
            **(asdict(speed) if speed is not None else {}),
            "assets": [asdict(r) for r in rows]}
