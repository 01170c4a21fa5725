"""Imported meshes (pybullet_data, STOCS-3D scans), closed by mesh.as_watertight or as_surface."""

from __future__ import annotations

import functools
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np
import trimesh

from contactbench.geometry.mesh import MeshError, as_surface, as_watertight

__all__ = ["ASSETS_DIR_ENV", "PYBULLET_MESHES", "STOCS3D_MESHES", "MeshSource"]

ASSETS_DIR_ENV = "CONTACTBENCH_ASSETS_DIR"


@dataclass(frozen=True)
class MeshSource:
    """Where an imported mesh lives and how it is placed.

    Attributes
    ----------
    kind
        One of :data:`KINDS`.
    path
        File path relative to the data directory.
    scale
        (3,) per-axis scale applied first (file units to m).
    translation
        (3,) translation applied after scaling, m.
    """

    kind: str
    path: str
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)


# Scales as the URDFs in pybullet_data apply them (traybox.urdf, jenga.urdf).
PYBULLET_MESHES: Mapping[str, MeshSource] = MappingProxyType({
    "mug": MeshSource("manipuland", "objects/mug.obj"),
    "tray": MeshSource("environment", "tray/tray_textured.obj", (0.5, 0.5, 0.5)),
    "jenga": MeshSource("manipuland", "jenga/jenga.obj", (0.15, 0.05, 0.03)),
})

# Scale and placement as the STOCS-3D task configurations set them;
# the plane is a unit cube mapped to a 1 x 1 x 0.25 m slab with its top at z = 0.
STOCS3D_MESHES: Mapping[str, MeshSource] = MappingProxyType({
    "cube": MeshSource("manipuland", "manipulands/cube/cube.off", (0.05, 0.05, 0.05)),
    "sphere": MeshSource("manipuland", "manipulands/sphere/sphere.off", (0.05, 0.05, 0.05)),
    "drug": MeshSource("manipuland", "manipulands/drug/meshes/model.obj"),
    "shoe": MeshSource("manipuland", "manipulands/shoe/meshes/model.obj"),
    "tool": MeshSource("manipuland", "manipulands/tool/meshes/model.obj"),
    "mustard": MeshSource("manipuland", "manipulands/mustard/textured.obj"),
    "plane": MeshSource("environment", "environments/plane/cube.off", (1.0, 1.0, 0.25),
                       (0.0, 0.0, -0.25)),
    "fractal": MeshSource("environment", "environments/fractal/fractal.stl",
                         (0.05, 0.05, 0.05)),
    "step": MeshSource("environment", "environments/step/step.stl"),
    "corner": MeshSource("environment", "environments/corner/corner.stl"),
})


def _load_external(root: Path, entry: MeshSource, name: str,
                   allow_open: bool = False) -> trimesh.Trimesh:
    path = root / entry.path
    if not path.is_file():
        raise ValueError(f"{name}: {str(path)!r} does not exist; pass assets_dir= (or set "
                         f"{ASSETS_DIR_ENV}) to a folder holding {entry.path}")
    raw = trimesh.load(path, force="mesh", process=True)
    if not isinstance(raw, trimesh.Trimesh) or len(raw.faces) == 0:
        raise MeshError(f"{name}: {str(path)!r} holds no triangles")
    tf = np.diag([*entry.scale, 1.0])
    tf[:3, 3] = entry.translation
    raw.apply_transform(tf)
    # An environment scan no exact stage closes stays open (for its SDF only).
    return as_surface(raw, name=name) if allow_open else as_watertight(raw, name=name)


@functools.cache  # unbounded lru_cache
def _pybullet_cached(sub: str, allow_open: bool = False) -> trimesh.Trimesh:
    try:
        import pybullet_data
    except ImportError as e:  # pragma: no cover - pybullet is a core dependency
        raise ValueError("pybullet: meshes need the pybullet package; pip install pybullet") from e
    return _load_external(Path(pybullet_data.getDataPath()), PYBULLET_MESHES[sub],
                          f"pybullet:{sub}", allow_open)


@functools.cache  # unbounded lru_cache
def _stocs3d_cached(sub: str, root: str, allow_open: bool = False) -> trimesh.Trimesh:
    return _load_external(Path(root), STOCS3D_MESHES[sub], f"stocs3d:{sub}", allow_open)


def _stocs3d_root(assets_dir: str | Path | None) -> Path:
    raw = assets_dir if assets_dir is not None else os.environ.get(ASSETS_DIR_ENV)
    if not raw:
        raise ValueError(f"stocs3d: meshes are not shipped with contactbench; pass "
                         f"assets_dir= (the STOCS-3D folder with manipulands/ and "
                         f"environments/, or its parent) or set {ASSETS_DIR_ENV}")
    root = Path(raw).expanduser()
    if not root.is_dir():
        raise ValueError(f"assets_dir {str(root)!r} is not a directory; pass assets_dir= or "
                         f"set {ASSETS_DIR_ENV} to the folder holding the STOCS-3D meshes")
    # Accept the stocs3d folder itself or a parent holding several asset sets.
    return (root / "stocs3d" if (root / "stocs3d").is_dir() else root).resolve()
