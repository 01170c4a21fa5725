"""Signed distance from world points to a robot at a configuration, via per-link SDF grids.

The IPCC grasp planner represents each robot link by a signed distance
field at 0.8 mm resolution, for O(1) depth and gradient look-ups (thesis
ch. 3, L571), while the object is a 1 mm point cloud. :class:`LinkSDFs`
holds one :class:`~contactbench.geometry.sdf.SDFGrid` per link that has a
mesh, in the link's frame, built (and cached on disk) by
:func:`~contactbench.geometry.sdf.build_sdf`; a query moves the points into
every link frame, looks them up, and keeps the nearest link.

Signs follow :mod:`contactbench.geometry.sdf`: negative inside a link,
positive outside, metres. Outside a link's grid box the value is the grid's
lower bound on the distance (never an invented penetration).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from contactbench.geometry.robots.kinematics import KinematicTree
from contactbench.geometry.sdf import SDFGrid, build_sdf, check_points

#: Link SDF resolution of the thesis' grasp planner (ch. 3, L571), metres.
DEFAULT_RESOLUTION_M = 0.8e-3


@dataclass(frozen=True, eq=False)
class RobotDistance:
    """Nearest-link signed distances of world points.

    Attributes
    ----------
    distance : (N,) float64
        Signed distance to the robot (the minimum over its links), m.
    link : (N,) int64
        Index in :attr:`KinematicTree.links` of the link that gives it (the
        first such link on ties).
    normal : (N, 3) float64
        Unit outward normal of that link at the point, world frame: the
        link SDF's gradient rotated to world (zero where it vanishes).
    """

    distance: np.ndarray
    link: np.ndarray
    normal: np.ndarray


class LinkSDFs:
    """One SDF grid per meshed link of a :class:`KinematicTree`.

    Parameters
    ----------
    tree
        The robot; links without a mesh (tool frames) get no grid.
    resolution
        Grid spacing, m (default :data:`DEFAULT_RESOLUTION_M`, the thesis' 0.8 mm).
    cache
        Passed to :func:`~contactbench.geometry.sdf.build_sdf`: ``True`` for
        the default on-disk cache (a second build loads the grids), a folder,
        or ``False``.
    padding
        Margin around each link's mesh, m (``build_sdf``'s default: 1 cm,
        or 4 cells if more).

    Attributes
    ----------
    tree : KinematicTree
    links : tuple of int
        Tree link indices that have a grid, in query order.
    grids : tuple of SDFGrid
        One per entry of ``links``, in that link's frame.
    resolution : float
    """

    def __init__(self, tree: KinematicTree, resolution: float = DEFAULT_RESOLUTION_M, *,
                 cache: bool | str | Path = True, padding: float | None = None) -> None:
        if not isinstance(tree, KinematicTree):
            raise ValueError(f"tree must be a KinematicTree; got {type(tree).__name__}")
        links = tuple(i for i, lk in enumerate(tree.links) if lk.mesh is not None)
        if not links:
            raise ValueError(f"no link of {tree.name!r} has a mesh; give the links collision "
                             "meshes (Link.mesh) to build their SDFs")
        # Closed solids only: a robot link always has an inside.
        self.grids: tuple[SDFGrid, ...] = tuple(
            build_sdf(tree.links[i].mesh, resolution, surface="closed", padding=padding,
                      cache=cache) for i in links)
        self.tree = tree
        self.links = links
        self.resolution = float(resolution)

    def __repr__(self) -> str:
        corners = sum(int(np.prod(g.shape)) for g in self.grids)
        return (f"LinkSDFs({self.tree.name!r}, {len(self.links)} links, "
                f"{self.resolution * 1e3:.3g} mm, {corners:,} corners)")

    def grid(self, link: int | str) -> SDFGrid:
        """The SDF grid of one link (its frame)."""
        i = self.tree.link_index(link)
        if i not in self.links:
            raise ValueError(f"link {self.tree.links[i].name!r} has no mesh, so no SDF; pass "
                             f"one of {[self.tree.links[k].name for k in self.links]}")
        return self.grids[self.links.index(i)]

    def _frames(self, q: np.ndarray) -> np.ndarray:
        arr = np.asarray(q, dtype=np.float64)
        if arr.ndim != 1:
            raise ValueError(f"q must be one configuration of shape ({self.tree.dof},); got "
                             f"shape {np.shape(q)} (loop over a batch)")
        return self.tree.link_transforms(arr)[list(self.links)]

    def link_distances(self, q: np.ndarray, points_world: np.ndarray) -> np.ndarray:
        """Signed distance of every point to every meshed link.

        Parameters
        ----------
        q : (dof,) float64
        points_world : (N, 3) float64

        Returns
        -------
        (L, N) float64
            Row ``k`` is link ``links[k]``.
        """
        frames = self._frames(q)
        pts = check_points(points_world, "points_world")
        out = np.empty((len(self.links), len(pts)))
        for k, (grid, t) in enumerate(zip(self.grids, frames, strict=True)):
            # Row vectors: R^T (p - t) is (p - t) @ R.
            out[k] = grid.value((pts - t[:3, 3]) @ t[:3, :3])
        return out

    def _local(self, frame: np.ndarray, pts: np.ndarray) -> np.ndarray:
        # Row vectors: R^T (p - t) is (p - t) @ R.
        return (pts - frame[:3, 3]) @ frame[:3, :3]

    def nearest_per_link(self, q: np.ndarray, points_world: np.ndarray,
                         kdtree: cKDTree | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Per link, the point of smallest signed distance: ``link_distances`` argmin, faster.

        Parameters
        ----------
        q : (dof,) float64
        points_world : (N, 3) float64
        kdtree
            A ``cKDTree`` of ``points_world`` (built here if None; pass one
            to reuse it across calls).

        Returns
        -------
        ids : (L,) int64
            Row ``k`` is link ``links[k]``: the same index as
            ``link_distances(q, points_world)[k].argmin()``, ties included.
        values : (L,) float64
            Their signed distances.

        Notes
        -----
        Exact, not approximate: with ``v`` the value at the point nearest the
        grid box's centre ``c`` and ``h`` the box's half-diagonal, a point
        farther than ``h + max(v, 0)`` from ``c`` lies farther than
        ``max(v, 0)`` from the box, and outside its box a grid's value is at
        least that distance (:meth:`SDFGrid.value`), so only the points
        inside that ball are looked up.
        """
        frames = self._frames(q)
        pts = check_points(points_world, "points_world")
        tree = cKDTree(pts) if kdtree is None else kdtree
        ids = np.zeros(len(self.links), dtype=np.int64)
        vals = np.zeros(len(self.links))
        for k, (grid, t) in enumerate(zip(self.grids, frames, strict=True)):
            centre, half = _grid_ball(grid)
            c_w = t[:3, :3] @ centre + t[:3, 3]
            if grid.encloses_solid:
                _, i_nn = tree.query(c_w)
                v_nn = float(grid.value(self._local(t, pts[i_nn][None]))[0])
                # The slack covers rounding between the world and the link frame.
                cand = np.asarray(sorted(tree.query_ball_point(
                    c_w, half + max(v_nn, 0.0) + 1e-9)), dtype=np.int64)
            else:  # a cropped grid has no lower bound outside it: look everything up
                cand = np.arange(len(pts))
            v = grid.value(self._local(t, pts[cand]))
            j = int(np.argmin(v))
            ids[k], vals[k] = cand[j], v[j]
        return ids, vals

    def points_near(self, q: np.ndarray, points_world: np.ndarray, margin: float,
                    kdtree: cKDTree | None = None) -> np.ndarray:
        """Indices (sorted, int64) of the points within ``margin`` of some link mesh's box.

        Every point that can be inside a link, or within ``margin`` of one,
        is among them: a superset of the penetrating points for
        ``margin >= 0``, found through ``kdtree`` (a ``cKDTree`` of
        ``points_world``, built here if None) instead of a box test of every
        point against every link.
        """
        frames = self.tree.link_transforms(np.asarray(q, dtype=np.float64))
        pts = check_points(points_world, "points_world")
        tree = cKDTree(pts) if kdtree is None else kdtree
        keep: list[np.ndarray] = []
        for i in self.links:
            lo, hi = self.tree.links[i].mesh.bounds
            lo, hi = lo - margin, hi + margin
            t = frames[i]
            c_w = t[:3, :3] @ (0.5 * (lo + hi)) + t[:3, 3]
            cand = np.asarray(tree.query_ball_point(c_w, 0.5 * float(np.linalg.norm(hi - lo))
                                                    + 1e-9), dtype=np.int64)
            if len(cand):
                local = self._local(t, pts[cand])
                keep.append(cand[np.all((local >= lo) & (local <= hi), axis=1)])
        return np.unique(np.concatenate(keep)) if keep else np.zeros(0, dtype=np.int64)

    def distance(self, q: np.ndarray, points_world: np.ndarray) -> RobotDistance:
        """Signed distance of world points to the robot at ``q``, with the nearest link's normal.

        Parameters
        ----------
        q : (dof,) float64
        points_world : (N, 3) float64

        Returns
        -------
        RobotDistance
            ``distance`` (N,), ``link`` (N,) tree link indices, ``normal`` (N, 3).

        Notes
        -----
        Values first (one trilinear look-up per point and link), then the
        gradient only on each point's nearest link.
        """
        frames = self._frames(q)
        pts = check_points(points_world, "points_world")
        n = len(pts)
        best = np.full(n, np.inf)
        arg = np.zeros(n, dtype=np.int64)
        for k, (grid, t) in enumerate(zip(self.grids, frames, strict=True)):
            v = grid.value((pts - t[:3, 3]) @ t[:3, :3])
            closer = v < best
            best[closer] = v[closer]
            arg[closer] = k
        normal = np.zeros((n, 3))
        for k, (grid, t) in enumerate(zip(self.grids, frames, strict=True)):
            sel = np.flatnonzero(arg == k)
            if len(sel) == 0:
                continue
            g = grid.query((pts[sel] - t[:3, 3]) @ t[:3, :3])[1]
            normal[sel] = g @ t[:3, :3].T
        norm = np.linalg.norm(normal, axis=1, keepdims=True)
        normal = np.divide(normal, norm, out=np.zeros_like(normal), where=norm > 1e-12)
        return RobotDistance(best, np.asarray(self.links, dtype=np.int64)[arg], normal)


def _grid_ball(grid: SDFGrid) -> tuple[np.ndarray, float]:
    """(centre (3,), half-diagonal) of a grid's box, in its frame."""
    ext = (np.asarray(grid.values.shape, dtype=np.float64) - 1.0) * grid.resolution
    return grid.origin + 0.5 * ext, 0.5 * float(np.linalg.norm(ext))


__all__ = ["DEFAULT_RESOLUTION_M", "LinkSDFs", "RobotDistance"]
