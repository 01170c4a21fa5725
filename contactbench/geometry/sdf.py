"""Signed distance field grids: build, query, save, cache, and a CasADi form.

Convention: negative inside the solid, positive outside, in metres. Values sit
on voxel *corners* ``origin + resolution * (i, j, k)``; between corners the
field is trilinear. Gradients are stored per corner (central differences of
the values, as STOCS-3D stores them) and interpolated trilinearly too, so the
returned gradient is continuous across cells, which the NLP solvers need.

Surfaces (``build_sdf(surface=...)``, recorded in :attr:`SDFGrid.surface`):

``"closed"``  a watertight solid (repaired by
              :func:`~contactbench.geometry.mesh.as_watertight`); exact
              distance, sign from libigl's angle-weighted pseudonormals.
``"open"``    an open surface as given, e.g. an environment scan with no
              underside (STOCS-3D plans on such scans): exact unsigned
              distance to the surface, sign from the generalised winding
              number ``w`` (libigl's fast winding number; inside where
              ``|w| > 1/2``), which fills holes as a closed solid would. With
              ``support_side`` (e.g. ``"+z"``: objects rest on the +z side)
              the sign instead says whether the surface lies on that side of
              the point (an odd number of crossings of the ray towards it):
              for a one-sided sheet such as a terrain or a floor.
``"auto"``    closed if the mesh is closed or an exact repair stage closes it
              (:func:`~contactbench.geometry.mesh.as_surface`), else open.

An open-surface SDF is exact where the nearest surface point was scanned
(above and around a table top, inside a bowl); its sign flips where ``w``
crosses 1/2, about halfway across a missing face, so depths of more than
about half a part's thickness below a surface with a missing far side are
not meaningful (``geometry.benchmark.open_surface_accuracy`` measures it).
Where the winding number contradicts the surface's own outer side (the air
in front of more than 1% of its area reads as inside: a bowl scanned from
above, boards scanned without their undersides) the winding-number sign is
refused with a :class:`~contactbench.geometry.mesh.MeshError` saying what
to pass instead.
"""

from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import trimesh

from contactbench.geometry import _kernels
from contactbench.geometry.mesh import (
    MeshError,
    _check_mesh,
    as_surface,
    as_watertight,
    mesh_hash,
)
from contactbench.geometry.repair import clean_open, winding_contradiction
from contactbench.paths import home

# 2 records the surface; version-1 files are closed-surface grids.
SDF_FORMAT_VERSION = 2
SURFACES = ("auto", "closed", "open")
SUPPORT_SIDES = ("+x", "-x", "+y", "-y", "+z", "-z")


def default_cache_dir() -> Path:
    """``<contactbench.paths.home()>/sdf``."""
    return home() / "sdf"


def check_points(points: np.ndarray, name: str = "points") -> np.ndarray:
    """Validate query points and return them as C-contiguous float64 (N, 3)."""
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim == 1 and arr.shape == (3,):
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3) (or (3,) for one point); "
                         f"got {np.shape(points)}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.sum(~np.isfinite(arr).all(axis=1)))
        raise ValueError(f"{name} contains {bad} rows with NaN or inf; pass finite coordinates")
    return np.ascontiguousarray(arr)


@dataclass(frozen=True, eq=False)
class SDFGrid:
    """A sampled signed distance field.

    Attributes
    ----------
    values : (nx, ny, nz) float32
        Signed distance at the grid corners, metres, negative inside.
    gradients : (nx, ny, nz, 3) float32
        Spatial gradient of ``values`` at the corners.
    packed : (nx, ny, nz, 4) float32
        Set on construction: [value, gx, gy, gz] per corner; ``values`` and
        ``gradients`` are views into it.
    origin : (3,) float64
        World (or object-frame) position of corner (0, 0, 0).
    resolution : float
        Corner spacing, metres.
    encloses_solid : bool
        Whether the whole solid lies inside the grid box (true for padded
        mesh bounds, false for a cropped workspace or a support-side open
        surface, whose inside extends past the box). It decides the lower
        bound used outside the box, see :meth:`value`.
    surface : str
        ``"closed"`` (a watertight solid) or ``"open"`` (an open surface
        signed by its winding number or its ``support_side``); see the
        module docstring.
    support_side : str or None
        For an open surface signed by side, the side objects rest on
        (one of :data:`SUPPORT_SIDES`); None otherwise.
    """

    values: np.ndarray
    gradients: np.ndarray
    origin: np.ndarray
    resolution: float
    encloses_solid: bool = True
    surface: str = "closed"
    support_side: str | None = None

    def __post_init__(self) -> None:
        v = np.ascontiguousarray(self.values, dtype=np.float32)
        g = np.ascontiguousarray(self.gradients, dtype=np.float32)
        o = np.asarray(self.origin, dtype=np.float64).reshape(-1)
        if v.ndim != 3 or min(v.shape) < 2:
            raise ValueError(f"values must be a 3-D grid with at least 2 corners per axis; "
                             f"got shape {v.shape}")
        if g.shape != (*v.shape, 3):
            raise ValueError(f"gradients must have shape {(*v.shape, 3)}; got {g.shape}")
        if o.shape != (3,) or not np.all(np.isfinite(o)):
            raise ValueError(f"origin must be 3 finite numbers; got {self.origin!r}")
        if not (np.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f"resolution must be a positive number of metres; "
                             f"got {self.resolution!r}")
        if not (np.all(np.isfinite(v)) and np.all(np.isfinite(g))):
            raise ValueError("values and gradients must be finite")
        if self.surface not in ("closed", "open"):
            raise ValueError(f"surface must be 'closed' or 'open'; got {self.surface!r}")
        if self.support_side is not None and (self.support_side not in SUPPORT_SIDES
                                              or self.surface != "open"):
            raise ValueError(f"support_side must be None or, for surface='open', one of "
                             f"{SUPPORT_SIDES}; got {self.support_side!r} with surface "
                             f"{self.surface!r}")
        packed = np.empty((*v.shape, 4), dtype=np.float32)
        packed[..., 0] = v
        packed[..., 1:] = g
        # values and gradients are views into the packed array the kernels read.
        object.__setattr__(self, "packed", packed)
        object.__setattr__(self, "values", packed[..., 0])
        object.__setattr__(self, "gradients", packed[..., 1:])
        object.__setattr__(self, "origin", o)
        object.__setattr__(self, "resolution", float(self.resolution))
        object.__setattr__(self, "encloses_solid", bool(self.encloses_solid))

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(self.values.shape)  # type: ignore[return-value]

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) float64: lower and upper corner of the grid box."""
        hi = self.origin + self.resolution * (np.array(self.shape) - 1)
        return np.stack([self.origin, hi])

    def axes(self) -> list[np.ndarray]:
        """Corner coordinates along x, y and z."""
        return [self.origin[i] + self.resolution * np.arange(n) for i, n in enumerate(self.shape)]

    # -- queries --------------------------------------------------------------
    def query(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Value and gradient at points.

        Parameters
        ----------
        points : (N, 3) float64, SDF frame

        Returns
        -------
        values : (N,) float64
        gradients : (N, 3) float64
            Not normalised. Outside the grid box, see :meth:`value`.
        """
        p = check_points(points)
        return _kernels.trilinear(self.packed, self.origin, self.resolution,
                                  self.encloses_solid, p, True)

    def value(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (N,) at points (N, 3).

        Outside the grid box, with ``p_c`` the point clamped to the box and
        ``d = |p - p_c|``, the value is a lower bound on the true distance
        (the SDF is 1-Lipschitz): ``max(d, v(p_c) - d)`` when the solid lies
        inside the box (so never an invented penetration), ``v(p_c) - d``
        for a cropped grid. Never NaN.
        """
        p = check_points(points)
        return _kernels.trilinear(self.packed, self.origin, self.resolution,
                                  self.encloses_solid, p, False)[0]

    def gradient(self, points: np.ndarray) -> np.ndarray:
        """Gradient (N, 3) at points (N, 3); outside the box the outward box direction."""
        return self.query(points)[1]

    def normal(self, points: np.ndarray) -> np.ndarray:
        """Unit contact normals (N, 3): the normalised gradient (zero where it vanishes)."""
        g = self.query(points)[1]
        n = np.linalg.norm(g, axis=1, keepdims=True)
        return np.divide(g, n, out=np.zeros_like(g), where=n > 1e-12)

    # -- persistence ------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write a compressed ``.npz`` (atomically: a temporary file then a rename)."""
        path = Path(path)
        if path.suffix != ".npz":
            raise ValueError(f"SDF files use the .npz suffix; got {str(path)!r}")
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.npz")
        np.savez_compressed(tmp, values=self.values, gradients=self.gradients,
                            origin=self.origin, resolution=np.float64(self.resolution),
                            encloses_solid=np.bool_(self.encloses_solid),
                            surface=np.str_(self.surface),
                            support_side=np.str_(self.support_side or ""),
                            format_version=np.int64(SDF_FORMAT_VERSION))
        os.replace(tmp, path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> SDFGrid:
        """Read a grid written by :meth:`save`."""
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"SDF file {str(path)!r} does not exist; pass a path written by "
                             "SDFGrid.save")
        with np.load(path) as data:
            missing = ({"values", "gradients", "origin", "resolution", "encloses_solid"}
                       - set(data.files))
            if missing:
                raise ValueError(f"{str(path)!r} is not an SDF grid file (missing "
                                 f"{sorted(missing)}); pass a file written by SDFGrid.save")
            version = int(data["format_version"]) if "format_version" in data.files else 0
            if version not in (1, SDF_FORMAT_VERSION):
                raise ValueError(f"{str(path)!r} has SDF format {version}, expected "
                                 f"{SDF_FORMAT_VERSION}; rebuild it with build_sdf")
            surface, side = "closed", None
            if version >= 2:
                surface, side = str(data["surface"]), str(data["support_side"]) or None
            return cls(values=data["values"], gradients=data["gradients"],
                       origin=data["origin"], resolution=float(data["resolution"]),
                       encloses_solid=bool(data["encloses_solid"]), surface=surface,
                       support_side=side)

    # -- CasADi -----------------------------------------------------------------
    def to_casadi(self, method: str = "linear", region: np.ndarray | None = None,
                  name: str = "sdf"):
        """A CasADi function ``x (3,) -> (phi, grad (3,))`` for NLP constraints.

        Parameters
        ----------
        method
            ``"linear"``: trilinear interpolation of the stored values and
            gradients (the same numbers as :meth:`query` inside the box; cheap to
            build on any grid). ``"bspline"``: a cubic B-spline of the values with
            the gradient by automatic differentiation (C2, so IPOPT gets exact
            Hessians), but its set-up costs about a minute per 300k corners, so
            pass a small ``region``.
        region
            (2, 3) lower/upper corner; the grid is cropped to the corners
            covering it, which keeps the interpolant small.

        Notes
        -----
        Valid inside the (cropped) box only: outside, CasADi extrapolates.
        Keep the NLP's points inside with bounds.
        """
        import casadi as ca

        if method not in ("linear", "bspline"):
            raise ValueError(f"method must be 'linear' or 'bspline'; got {method!r}")
        grid = self if region is None else self.crop(region)
        axes = [a.tolist() for a in grid.axes()]
        x = ca.MX.sym("x", 3)
        if method == "linear":
            # Output index varies fastest, then x, y, z (CasADi's column-major layout).
            stacked = np.concatenate([grid.values[..., None], grid.gradients], axis=-1)
            data = np.transpose(stacked.astype(np.float64), (3, 0, 1, 2)).ravel(order="F")
            interp = ca.interpolant(f"{name}_grid", "linear", axes, data)
            out = interp(x)
            return ca.Function(name, [x], [out[0], out[1:4]], ["x"], ["phi", "grad"])
        interp = ca.interpolant(f"{name}_grid", "bspline", axes,
                                grid.values.astype(np.float64).ravel(order="F"))
        phi = interp(x)
        return ca.Function(name, [x], [phi, ca.gradient(phi, x)], ["x"], ["phi", "grad"])

    def crop(self, region: np.ndarray) -> SDFGrid:
        """Sub-grid covering ``region`` ((2, 3) lower/upper corner), clipped to the box."""
        reg = np.asarray(region, dtype=np.float64)
        if reg.shape != (2, 3) or not np.all(np.isfinite(reg)) or np.any(reg[1] < reg[0]):
            raise ValueError("region must be a (2, 3) array [[xmin, ymin, zmin], "
                             f"[xmax, ymax, zmax]] with max >= min; got {region!r}")
        lo = np.floor((reg[0] - self.origin) / self.resolution).astype(int)
        hi = np.ceil((reg[1] - self.origin) / self.resolution).astype(int)
        n = np.array(self.shape)
        lo = np.clip(lo, 0, n - 2)
        hi = np.clip(hi, lo + 1, n - 1)
        sl = tuple(slice(a, b + 1) for a, b in zip(lo, hi, strict=True))
        return SDFGrid(values=self.values[sl], gradients=self.gradients[sl],
                       origin=self.origin + lo * self.resolution, resolution=self.resolution,
                       encloses_solid=False, surface=self.surface,
                       support_side=self.support_side)


def build_sdf(mesh: trimesh.Trimesh, resolution: float, *,
              surface: Literal["auto", "closed", "open"] = "auto",
              support_side: str | None = None, padding: float | None = None,
              bounds: np.ndarray | None = None, cache: bool | str | Path = True) -> SDFGrid:
    """Sample the signed distance of a mesh on a regular grid.

    Parameters
    ----------
    mesh
        The solid or surface in its own frame.
    resolution
        Corner spacing in metres (STOCS-3D uses 2 mm for small objects, 5 mm
        for larger scenes).
    surface
        ``"closed"``: a watertight solid, repaired or rejected by
        :func:`~contactbench.geometry.mesh.as_watertight`. ``"open"``: the
        surface as given (duplicates merged), signed by its winding number, or
        by ``support_side``. ``"auto"``: closed if the mesh is closed or an
        exact repair stage closes it, else open (an environment scan with open
        undersides needs no argument). See the module docstring.
    support_side
        With ``surface="open"`` only: the side objects rest on, one of
        :data:`SUPPORT_SIDES` (``"+z"`` for a floor or terrain: points with
        the surface above them are inside). For one-sided sheets, whose
        winding number encloses nothing.
    padding
        Margin around the mesh bounds, metres. Default ``max(4 * resolution,
        1 cm)``: the STOCS oracle looks at points within 1 cm of contact.
    bounds
        (2, 3) box to sample instead of the padded mesh bounds, e.g. to keep
        only the workspace part of a large environment.
    cache
        ``True`` uses :func:`default_cache_dir`, a path uses that folder,
        ``False`` disables caching. Entries are keyed by mesh hash, resolution,
        padding, bounds and the surface mode.

    Returns
    -------
    SDFGrid
        Exact distances (libigl's AABB tree) at the corners, signed as
        ``surface`` says; :attr:`SDFGrid.surface` records the mode used.

    Raises
    ------
    MeshError
        ``"closed"`` and a mesh no stage closes; an open surface signed by
        its winding number where that number encloses no corner of the grid
        (a one-sided sheet: pass ``support_side``) or calls the air in front
        of more than 1% of the surface inside (see the module docstring).
    """
    if not (np.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be a positive number of metres; got {resolution!r}")
    if surface not in SURFACES:
        raise ValueError(f"surface must be one of {SURFACES}; got {surface!r}")
    if support_side is not None:
        if support_side not in SUPPORT_SIDES:
            raise ValueError(f"support_side must be one of {SUPPORT_SIDES} (the side objects "
                             f"rest on) or None; got {support_side!r}")
        if surface != "open":
            raise ValueError(f"support_side={support_side!r} signs an open surface; pass "
                             f"surface='open' with it (got surface={surface!r}), or drop it")
    mesh = _resolve_surface(mesh, surface)
    kind = "closed" if mesh.metadata.get("repair") != "open" else "open"
    mode = kind if support_side is None else f"open{support_side}"
    pad = max(4 * resolution, 0.01) if padding is None else float(padding)
    if not (np.isfinite(pad) and pad >= 0):
        raise ValueError(f"padding must be a non-negative number of metres; got {padding!r}")
    if bounds is None:
        box = np.stack([mesh.bounds[0] - pad, mesh.bounds[1] + pad])
    else:
        box = np.asarray(bounds, dtype=np.float64)
        if box.shape != (2, 3) or not np.all(np.isfinite(box)) or np.any(box[1] <= box[0]):
            raise ValueError("bounds must be a (2, 3) array [[xmin, ymin, zmin], "
                             f"[xmax, ymax, zmax]] with max > min; got {bounds!r}")
    counts = np.maximum(np.ceil((box[1] - box[0]) / resolution).astype(int) + 1, 2)
    n_corners = int(np.prod(counts))
    if n_corners > 60_000_000:
        raise ValueError(f"a {resolution} m grid over this box has {n_corners:,} corners "
                         "(> 60M); pass a coarser resolution or smaller bounds")

    key = f"{mesh_hash(mesh)}_{resolution:.6g}_{pad:.6g}"
    if bounds is not None:
        key += "_" + "_".join(f"{b:.6g}" for b in box.ravel())
    key += f"_{mode}"
    cache_path = None
    if cache is not False:
        folder = default_cache_dir() if cache is True else Path(cache)
        cache_path = folder / f"{key}.npz"
        if cache_path.is_file():
            try:
                return SDFGrid.load(cache_path)
            except (ValueError, OSError, EOFError, zipfile.BadZipFile):
                pass  # a stale or truncated entry is rebuilt and overwritten

    axes = [box[0, i] + resolution * np.arange(counts[i]) for i in range(3)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    verts = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if mode == "closed":
        values = _signed_distance(pts, verts, faces, "PSEUDONORMAL")[0]
    elif mode == "open":
        _check_winding(mesh, resolution)
        dist = _signed_distance(pts, verts, faces, "UNSIGNED")[0]
        inside = np.abs(_winding_numbers(verts, faces, axes, resolution, dist)) > 0.5
        values = np.where(inside, -dist, dist)
        if not np.any(values < -0.5 * resolution):
            raise MeshError("the open surface encloses no corner of the grid by its winding "
                            "number (a one-sided sheet such as a floor or a terrain, or bounds "
                            "that leave out the solid); pass surface='open' with support_side "
                            "(e.g. '+z', the side objects rest on), or bounds that include "
                            "the solid below the surface")
    else:
        dist = _signed_distance(pts, verts, faces, "UNSIGNED")[0]
        inside = _support_inside(verts, faces, axes, resolution, support_side).reshape(-1)
        values = np.where(inside, -dist, dist)
    values = np.asarray(values, dtype=np.float64).reshape(*counts)
    grads = np.stack(np.gradient(values, resolution), axis=-1)
    # A support-side surface's inside runs on past the box (below a floor).
    inside_box = support_side is None and bool(
        np.all(box[0] < mesh.bounds[0]) and np.all(box[1] > mesh.bounds[1]))
    grid = SDFGrid(values=values, gradients=grads, origin=box[0], resolution=resolution,
                   encloses_solid=inside_box, surface=kind, support_side=support_side)
    if cache_path is not None:
        grid.save(cache_path)
    return grid


def _resolve_surface(mesh: trimesh.Trimesh, surface: str) -> trimesh.Trimesh:
    """The closed solid or the cleaned open surface ``surface`` asks for."""
    if surface == "closed":
        return as_watertight(mesh)
    if surface == "open":
        _check_mesh(mesh, "mesh")
        return clean_open(mesh, "mesh")
    return as_surface(mesh)


# Largest area fraction of an open surface whose outer side the winding
# number may call inside before the winding-number sign is refused.
_MAX_CONTRADICTION = 0.01


def _check_winding(mesh: trimesh.Trimesh, resolution: float) -> None:
    """Raise unless the winding number agrees with the open surface's own outer side."""
    bad = winding_contradiction(mesh, 0.1 * resolution)
    if bad > _MAX_CONTRADICTION:
        raise MeshError(
            f"the winding number calls the space in front of {bad:.0%} of this open surface "
            "inside, so its sign would be wrong there. A surface concave towards its outside "
            "whose far side is missing (a bowl or a terrain scanned from above): pass "
            "surface='open' with support_side (e.g. '+z', the side objects rest on). Thin parts "
            "whose other side is missing (boards scanned without their undersides) cannot be "
            "signed from one side: close the scan in a mesh editor (e.g. MeshLab, Blender). "
            "Faces wound inward: fix their orientation")


def _signed_distance(pts: np.ndarray, verts: np.ndarray, faces: np.ndarray,
                     sign_type: str) -> tuple[np.ndarray, np.ndarray]:
    """libigl's distance and closest points, ``sign_type`` one of its SIGNED_DISTANCE_TYPE_*."""
    import igl

    s, _, c, _ = igl.signed_distance(pts, verts, faces,
                                     sign_type=getattr(igl, f"SIGNED_DISTANCE_TYPE_{sign_type}"))
    return s, c


# Winding numbers are computed exactly (fast winding number) on a lattice of
# every _WN_STRIDE-th corner and at corners near the surface; elsewhere they
# are interpolated from the lattice (w is harmonic, so smooth, off the surface).
_WN_STRIDE = 4


def _winding_numbers(verts: np.ndarray, faces: np.ndarray, axes: list[np.ndarray],
                     resolution: float, dist: np.ndarray) -> np.ndarray:
    """Generalised winding number (N,) at the grid corners (x slowest, z fastest).

    ``dist`` (N,) is the corners' distance to the surface. A corner farther
    than ``1.5 * sqrt(3) * _WN_STRIDE`` cells from the surface lies in a
    lattice cell with no surface in it, where trilinear interpolation of the
    lattice values is smooth; the rest are exact.
    """
    import igl
    from scipy.ndimage import map_coordinates

    k = _WN_STRIDE
    counts = [len(a) for a in axes]
    coarse = [a[0] + k * resolution * np.arange((n - 1) // k + 2) for a, n in zip(axes, counts,
                                                                                   strict=True)]
    lattice = np.stack(np.meshgrid(*coarse, indexing="ij"), axis=-1).reshape(-1, 3)
    w_lattice = igl.fast_winding_number(verts, faces, lattice).reshape([len(c) for c in coarse])
    near = dist <= 1.5 * np.sqrt(3.0) * k * resolution
    w = np.empty(len(dist))
    far = np.flatnonzero(~near)
    w[far] = map_coordinates(w_lattice, np.stack(np.unravel_index(far, counts)) / k, order=1,
                             mode="nearest")
    close = np.unravel_index(np.flatnonzero(near), counts)
    w[near] = igl.fast_winding_number(
        verts, faces, np.column_stack([axes[i][close[i]] for i in range(3)]))
    return w


def _support_inside(verts: np.ndarray, faces: np.ndarray, axes: list[np.ndarray],
                    resolution: float, side: str) -> np.ndarray:
    """(nx, ny, nz) bool: corners whose ray towards ``side`` crosses the surface oddly often.

    The crossings of each grid line along the side's axis with every
    triangle are found exactly (the lines are shifted off the grid by
    1e-7 of a cell, so a line through a shared edge or vertex is not
    counted twice) and counted per corner by a cumulative sum.
    """
    a = "xyz".index(side[1])
    towards_plus = side[0] == "+"
    u, v = (i for i in range(3) if i != a)
    nu, nv, na = len(axes[u]), len(axes[v]), len(axes[a])
    shift = resolution * 1e-7 * np.array([np.sqrt(2.0), np.sqrt(3.0)])
    ou, ov = axes[u][0] + shift[0], axes[v][0] + shift[1]
    tri = verts[faces]
    pu, pv, pa = tri[:, :, u], tri[:, :, v], tri[:, :, a]
    area2 = ((pu[:, 1] - pu[:, 0]) * (pv[:, 2] - pv[:, 0])
             - (pu[:, 2] - pu[:, 0]) * (pv[:, 1] - pv[:, 0]))
    # Faces parallel to the ray (walls) are never crossed.
    keep = np.abs(area2) > 1e-12 * resolution**2
    pu, pv, pa, area2 = pu[keep], pv[keep], pa[keep], area2[keep]
    i0 = np.clip(np.ceil((pu.min(axis=1) - ou) / resolution), 0, nu).astype(np.int64)
    i1 = np.clip(np.floor((pu.max(axis=1) - ou) / resolution), -1, nu - 1).astype(np.int64)
    j0 = np.clip(np.ceil((pv.min(axis=1) - ov) / resolution), 0, nv).astype(np.int64)
    j1 = np.clip(np.floor((pv.max(axis=1) - ov) / resolution), -1, nv - 1).astype(np.int64)
    ni, nj = np.maximum(i1 - i0 + 1, 0), np.maximum(j1 - j0 + 1, 0)
    per = ni * nj
    starts, stops = [], []
    # Chunks of about a million (triangle, line) pairs bound the memory.
    group = (np.cumsum(per) - per) // 1_000_000
    for t_idx in np.split(np.arange(len(per)), np.flatnonzero(np.diff(group)) + 1):
        cnt = per[t_idx]
        if cnt.sum() == 0:
            continue
        t = np.repeat(t_idx, cnt)
        local = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        ii = i0[t] + local // nj[t]
        jj = j0[t] + local % nj[t]
        x, y = ou + ii * resolution, ov + jj * resolution
        q = pu[t], pv[t]
        w0 = ((q[0][:, 1] - x) * (q[1][:, 2] - y) - (q[0][:, 2] - x) * (q[1][:, 1] - y)) / area2[t]
        w1 = ((q[0][:, 2] - x) * (q[1][:, 0] - y) - (q[0][:, 0] - x) * (q[1][:, 2] - y)) / area2[t]
        w2 = 1.0 - w0 - w1
        hit = (w0 >= 0) & (w1 >= 0) & (w2 >= 0)
        za = (w0 * pa[t, 0] + w1 * pa[t, 1] + w2 * pa[t, 2])[hit]
        line = (ii * nv + jj)[hit] * (na + 1)
        k = (za - axes[a][0]) / resolution
        if towards_plus:
            # Corners below the crossing (c_k < z) see it on their ray upwards.
            m = np.clip(np.ceil(k), 0, na).astype(np.int64)
            lo_idx, hi_idx = line, line + m
        else:
            m = np.clip(np.floor(k) + 1, 0, na).astype(np.int64)
            lo_idx, hi_idx = line + m, line + na
        starts.append(lo_idx)
        stops.append(hi_idx)
    size = nu * nv * (na + 1)
    diff = np.zeros(size, dtype=np.int32)
    if starts:
        diff += np.bincount(np.concatenate(starts), minlength=size).astype(np.int32)
        diff -= np.bincount(np.concatenate(stops), minlength=size).astype(np.int32)
    crossings = np.cumsum(diff.reshape(nu * nv, na + 1)[:, :na], axis=1, dtype=np.int32)
    inside = (crossings % 2 == 1).reshape(nu, nv, na)
    return np.transpose(inside, np.argsort([u, v, a]))
