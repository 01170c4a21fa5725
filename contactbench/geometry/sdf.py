"""Signed distance field grids: build, query, save, cache, and a CasADi form.

Convention: negative inside the solid, positive outside, in metres. Values sit
on voxel *corners* ``origin + resolution * (i, j, k)``; between corners the
field is trilinear. Gradients are stored per corner (central differences of
the values, as STOCS-3D stores them) and interpolated trilinearly too, so the
returned gradient is continuous across cells, which the NLP solvers need.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from contactbench.geometry import _kernels
from contactbench.geometry.mesh import as_watertight, mesh_hash
from contactbench.paths import home

SDF_FORMAT_VERSION = 1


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
        mesh bounds, false for a cropped workspace). It decides the lower
        bound used outside the box, see :meth:`value`.
    """

    values: np.ndarray
    gradients: np.ndarray
    origin: np.ndarray
    resolution: float
    encloses_solid: bool = True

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
            if version != SDF_FORMAT_VERSION:
                raise ValueError(f"{str(path)!r} has SDF format {version}, expected "
                                 f"{SDF_FORMAT_VERSION}; rebuild it with build_sdf")
            return cls(values=data["values"], gradients=data["gradients"],
                       origin=data["origin"], resolution=float(data["resolution"]),
                       encloses_solid=bool(data["encloses_solid"]))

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
                       encloses_solid=False)


def build_sdf(mesh: trimesh.Trimesh, resolution: float, *, padding: float | None = None,
              bounds: np.ndarray | None = None, cache: bool | str | Path = True) -> SDFGrid:
    """Sample the signed distance of a watertight mesh on a regular grid.

    Parameters
    ----------
    mesh
        Watertight solid in its own frame (non-watertight meshes are repaired or
        rejected by :func:`~contactbench.geometry.mesh.as_watertight`).
    resolution
        Corner spacing in metres (STOCS-3D uses 2 mm for small objects, 5 mm
        for larger scenes).
    padding
        Margin around the mesh bounds, metres. Default ``max(4 * resolution,
        1 cm)``: the STOCS oracle looks at points within 1 cm of contact.
    bounds
        (2, 3) box to sample instead of the padded mesh bounds, e.g. to keep
        only the workspace part of a large environment.
    cache
        ``True`` uses :func:`default_cache_dir`, a path uses that folder,
        ``False`` disables caching. Entries are keyed by mesh hash, resolution,
        padding and bounds.

    Returns
    -------
    SDFGrid
        Exact distances (libigl's AABB tree, pseudonormal sign) at the corners.
    """
    import igl

    if not (np.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be a positive number of metres; got {resolution!r}")
    mesh = as_watertight(mesh)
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
    cache_path = None
    if cache is not False:
        folder = default_cache_dir() if cache is True else Path(cache)
        cache_path = folder / f"{key}.npz"
        if cache_path.is_file():
            try:
                return SDFGrid.load(cache_path)
            except (ValueError, OSError, EOFError):
                pass  # a stale or truncated entry is rebuilt and overwritten

    axes = [box[0, i] + resolution * np.arange(counts[i]) for i in range(3)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    dist = igl.signed_distance(pts, np.asarray(mesh.vertices, dtype=np.float64),
                               np.asarray(mesh.faces, dtype=np.int64),
                               sign_type=igl.SIGNED_DISTANCE_TYPE_PSEUDONORMAL)[0]
    values = np.asarray(dist, dtype=np.float64).reshape(*counts)
    grads = np.stack(np.gradient(values, resolution), axis=-1)
    inside = bool(np.all(box[0] < mesh.bounds[0]) and np.all(box[1] > mesh.bounds[1]))
    grid = SDFGrid(values=values, gradients=grads, origin=box[0], resolution=resolution,
                   encloses_solid=inside)
    if cache_path is not None:
        grid.save(cache_path)
    return grid
