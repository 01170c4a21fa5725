"""Geometry core: poses, meshes and assets, point clouds, SDF grids and closest-point queries.

Knows nothing of planners, environments or policies: they build on it, never the reverse.
"""

from contactbench.geometry.assets import asset_spec, get_mesh, list_assets
from contactbench.geometry.mesh import MeshError, as_surface, as_watertight, load_mesh
from contactbench.geometry.pointcloud import PointCloud, farthest_point_sampling, surface_points
from contactbench.geometry.queries import (
    ClosestPoints,
    closest_points,
    closest_points_disturbed,
    penetration,
)
from contactbench.geometry.sdf import SDFGrid, build_sdf

__all__ = [
    "ClosestPoints",
    "MeshError",
    "PointCloud",
    "SDFGrid",
    "as_surface",
    "as_watertight",
    "asset_spec",
    "build_sdf",
    "closest_points",
    "closest_points_disturbed",
    "farthest_point_sampling",
    "get_mesh",
    "list_assets",
    "load_mesh",
    "penetration",
    "surface_points",
]
