"""The registry of procedural assets and :func:`get_mesh`, which resolves every name form."""

from __future__ import annotations

import difflib
import functools
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import trimesh

from contactbench.geometry.assets.external import (
    ASSETS_DIR_ENV,
    PYBULLET_MESHES,
    STOCS3D_MESHES,
    _pybullet_cached,
    _stocs3d_cached,
    _stocs3d_root,
)
from contactbench.geometry.mesh import MESH_SUFFIXES, load_mesh

__all__ = ["ASSETS", "KINDS", "AssetSpec", "asset_spec", "get_mesh", "list_assets"]

KINDS = ("manipuland", "peg", "socket", "environment")


@dataclass(frozen=True)
class AssetSpec:
    """One named procedural asset.

    Attributes
    ----------
    name
        Registry key.
    kind
        One of :data:`KINDS`.
    description
        Size, frame and purpose, in words.
    builder
        Zero-argument callable returning a fresh watertight mesh (m).
    """

    name: str
    kind: str
    description: str
    builder: Callable[[], trimesh.Trimesh]


# The registry, filled by the family modules in the package's __init__.
# Entries may be added (before their first get_mesh); built meshes are
# cached by name.
ASSETS: dict[str, AssetSpec] = {}


def list_assets(kind: str | None = None) -> list[str]:
    """Sorted names of the procedural assets, optionally of one ``kind`` (see :data:`KINDS`)."""
    if kind is not None and kind not in KINDS:
        raise ValueError(f"unknown asset kind {kind!r}; pass one of {KINDS} or None")
    return sorted(n for n, s in ASSETS.items() if kind is None or s.kind == kind)


def asset_spec(name: str) -> AssetSpec:
    """The :class:`AssetSpec` of a procedural asset."""
    try:
        return ASSETS[name]
    except KeyError:
        raise ValueError(_unknown_message(name)) from None


@functools.cache  # unbounded lru_cache
def _procedural_cached(name: str) -> trimesh.Trimesh:
    return ASSETS[name].builder()


def _unknown_message(name: str) -> str:
    close = difflib.get_close_matches(str(name), list(ASSETS), n=3)
    hint = f" (did you mean {', '.join(map(repr, close))}?)" if close else ""
    return (f"unknown asset {name!r}{hint}; pass one of the procedural assets "
            f"{', '.join(list_assets())}; or 'pybullet:<name>' with name in "
            f"{', '.join(PYBULLET_MESHES)}; or 'stocs3d:<name>' with name in "
            f"{', '.join(STOCS3D_MESHES)} (needs assets_dir= or {ASSETS_DIR_ENV}); or the "
            f"path of a mesh file ({', '.join(MESH_SUFFIXES)})")


def get_mesh(name: str | Path, *, assets_dir: str | Path | None = None,
             allow_open: bool = False) -> trimesh.Trimesh:
    """Resolve a mesh by name (see the module docstring for the name forms).

    Parameters
    ----------
    name
        A procedural asset name, ``"pybullet:<name>"``, ``"stocs3d:<name>"``
        or a mesh file path.
    assets_dir
        Folder of the STOCS-3D meshes (or its parent); defaults to
        ``$CONTACTBENCH_ASSETS_DIR``. Only ``stocs3d:`` names use it.
    allow_open
        For environment scans: an imported mesh that no exact repair stage
        closes is returned as an open surface (``metadata["repair"] ==
        "open"``, see :func:`~contactbench.geometry.mesh.as_surface`) for
        its SDF, instead of raising. Procedural assets are closed anyway.

    Returns
    -------
    trimesh.Trimesh
        A fresh copy (callers may mutate it): watertight, outward normals,
        metres (or, with ``allow_open``, possibly an open surface). Imported
        meshes carry ``metadata["repair"]``.

    Raises
    ------
    ValueError
        Unknown name (the message lists the valid ones), or a ``stocs3d:``
        name without an assets directory.
    MeshError
        An imported mesh that no repair stage could close (without ``allow_open``).
    """
    key = os.fspath(name)
    if key in ASSETS:
        return _procedural_cached(key).copy()
    prefix, sep, sub = key.partition(":")
    if sep and prefix == "pybullet":
        if sub not in PYBULLET_MESHES:
            raise ValueError(f"unknown pybullet mesh {sub!r}; pass 'pybullet:<name>' with name "
                             f"in {', '.join(PYBULLET_MESHES)}")
        return _pybullet_cached(sub, allow_open).copy()
    if sep and prefix == "stocs3d":
        if sub not in STOCS3D_MESHES:
            raise ValueError(f"unknown STOCS-3D mesh {sub!r}; pass 'stocs3d:<name>' with name "
                             f"in {', '.join(STOCS3D_MESHES)}")
        return _stocs3d_cached(sub, str(_stocs3d_root(assets_dir)), allow_open).copy()
    if Path(key).suffix.lower() in MESH_SUFFIXES or Path(key).is_file():
        return load_mesh(key, allow_open=allow_open)
    raise ValueError(_unknown_message(key))
