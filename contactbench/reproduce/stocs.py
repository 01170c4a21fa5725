"""Thesis Tables 4.1 and 4.2 (STOCS), re-run beside the thesis' numbers.

The tasks are data (``stocs_tasks.yaml`` next to this module): each names its
object and environment meshes, poses, manipulator patch, physical constants,
oracle thresholds and the thesis' figures. :func:`load_tasks` reads and
validates such a file into frozen :class:`StocsTask` values;
:meth:`StocsTask.to_problem` builds the geometry (point cloud, SDF, mass
properties) into a :class:`~contactbench.planners.stocs.StocsProblem`; and
:func:`run_tasks` plans every task and returns one flat, JSON-friendly row
per task.

Meshes
------
A mesh entry names an asset (anything :func:`~contactbench.geometry.get_mesh`
understands) with an optional per-axis scale and a pose placing it in the
task's frame (object frame for the object, world for the environment). The
STOCS-3D scans (``stocs3d:<name>``) are read only when an assets folder is
given (argument or ``$CONTACTBENCH_ASSETS_DIR``); otherwise the entry's
``fallback``, a procedural stand-in placed in the same frame, is used, and
the row says so (``stand_in``).

Planar tasks
------------
Table 4.1's scenes are extrusions along y. With ``object.planar_contour``
the object cloud is the contour of the object's section at y = 0 (points at
y = 0, in-plane outward normals), which is what planar STOCS expects; the
environment SDF stays 3-D, sampled in a thin band around y = 0.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from contactbench.geometry import build_sdf, closest_points, get_mesh, surface_points
from contactbench.geometry.assets import ASSETS_DIR_ENV
from contactbench.geometry.pointcloud import planar_contour
from contactbench.geometry.sdf import SDFGrid
from contactbench.geometry.transforms import (
    quat_multiply,
    quat_to_matrix,
    rotvec_to_quat,
    xz_to_se3,
)
from contactbench.planners import sip
from contactbench.planners.stocs import (
    MU_STRATEGIES,
    ManipulatorContact,
    StocsConfig,
    StocsProblem,
    plan,
)

DEFAULT_TASKS_FILE = Path(__file__).with_name("stocs_tasks.yaml")
ORACLES = ("mvo", "tamvo", "tamvo+sd", "tamvo+ts", "tamvo+sd+ts")
"""The oracle variants of thesis Figs. 4.7 / 4.8 (see :meth:`OracleConfig.named`)."""
SETTLE_MODES = ("never", "always", "fallback", "rest")
TABLES = ("4.1", "4.2")

__all__ = [
    "DEFAULT_TASKS_FILE",
    "ORACLES",
    "EnvironmentSpec",
    "MeshRef",
    "ObjectSpec",
    "StocsTask",
    "ThesisFigures",
    "load_tasks",
    "oracle_matrix_table",
    "oracle_summary_table",
    "planar_contour",
    "rest_pose",
    "rest_pose_planar",
    "results_table",
    "run_task",
    "run_tasks",
    "select_tasks",
    "settle_pose",
    "summarise_oracles",
]


# -- typed task description ---------------------------------------------------------------


@dataclass(frozen=True)
class MeshRef:
    """One mesh and where it goes.

    Attributes
    ----------
    asset
        A procedural asset name, ``stocs3d:<name>``, ``pybullet:<name>`` or a
        mesh file path.
    scale
        (3,) per-axis scale, applied first.
    translation, rotation
        Pose applied after scaling: (3,) metres and (4,) unit quaternion
        [qx, qy, qz, qw].
    resolution_m
        Overrides the owning spec's cloud / SDF resolution for this mesh
        (a stand-in may need another spacing to match the thesis' point count).
    """

    asset: str
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    resolution_m: float | None = None

    @property
    def needs_assets_dir(self) -> bool:
        return self.asset.startswith("stocs3d:")

    def load(self, assets_dir: Path | None = None) -> trimesh.Trimesh:
        """The mesh, scaled and placed (a fresh copy)."""
        mesh = get_mesh(self.asset, assets_dir=assets_dir)
        if self.scale != (1.0, 1.0, 1.0):
            mesh.apply_transform(np.diag([*self.scale, 1.0]))
        if self.translation != (0.0, 0.0, 0.0) or self.rotation != (0.0, 0.0, 0.0, 1.0):
            tf = np.eye(4)
            tf[:3, :3] = quat_to_matrix(np.asarray(self.rotation))
            tf[:3, 3] = self.translation
            mesh.apply_transform(tf)
        return mesh


@dataclass(frozen=True)
class ObjectSpec:
    """The manipulated object: its mesh (object frame), stand-in, and point-cloud spacing."""

    mesh: MeshRef
    cloud_resolution_m: float
    fallback: MeshRef | None = None
    planar_contour: bool = False


@dataclass(frozen=True)
class EnvironmentSpec:
    """The environment: its mesh (world frame), stand-in, SDF spacing and workspace box.

    ``bounds`` is the (2, 3) box [[xmin, ymin, zmin], [xmax, ymax, zmax]] the
    SDF is sampled in (None: the mesh's padded bounds).
    """

    mesh: MeshRef
    sdf_resolution_m: float
    fallback: MeshRef | None = None
    bounds: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None


@dataclass(frozen=True)
class ThesisFigures:
    """One row of Table 4.1 / 4.2 (None where the table gives nothing)."""

    points: int | None = None
    outer_iters: int | None = None
    index_points: float | None = None
    time_s: float | None = None


@dataclass(frozen=True)
class StocsTask:
    """One STOCS task of Table 4.1 or 4.2, as data.

    Attributes
    ----------
    name, table, row
        Identifier, ``"4.1"`` or ``"4.2"``, and the thesis' row label.
    object, environment
        Geometry (see :class:`ObjectSpec`, :class:`EnvironmentSpec`).
    planar
        2-D task in the x-z plane; poses are then [x, z, theta].
    start, goal
        (7,) [x, y, z, qx, qy, qz, qw] or, planar, (3,) [x, z, theta].
    settle
        ``"always"``: lower (or raise) start and goal along z until the
        object touches the support below; ``"fallback"``: only when a
        stand-in replaces a mesh (the poses were measured on the real one);
        ``"rest"``: also tilt it until it rests (:func:`rest_pose_planar`,
        :func:`rest_pose`); ``"never"``.
    contact_points, contact_normals
        (K, 3) manipulator patch, object frame, normals pointing inward.
    mu_env, mu_mnp, mass
        Friction coefficients and kg.
    com, inertia
        (3,) object frame and (3, 3) about the COM; None: from the mesh
        (uniform density, scaled to ``mass``).
    knots, dt, dynamics
        N = T + 1 knots, step in s, ``"quasi_static"`` or ``"quasi_dynamic"``.
    start_tol, goal_tol
        Box tolerance on every pose coordinate.
    d_min, d_max
        Oracle duplicate radius (STOCS-3D ``add_threshold``) and activity
        threshold (``active_threshold``), m.
    mu_strategy
        IPOPT's barrier update (:attr:`StocsConfig.mu_strategy`).
    proximal_weight
        Weight of the proximal term (:attr:`StocsConfig.proximal_weight`);
        None: the planner's default.
    thesis
        The thesis' figures for this row.
    stand_in, notes, source
        How the procedural stand-in differs from the original; remarks;
        where the numbers come from.
    """

    name: str
    table: str
    row: str
    object: ObjectSpec
    environment: EnvironmentSpec
    start: tuple[float, ...]
    goal: tuple[float, ...]
    contact_points: tuple[tuple[float, float, float], ...]
    contact_normals: tuple[tuple[float, float, float], ...]
    mu_env: float
    mu_mnp: float
    mass: float
    planar: bool = False
    settle: str = "never"
    com: tuple[float, float, float] | None = None
    inertia: tuple[tuple[float, float, float], ...] | None = None
    knots: int = 11
    dt: float = 0.1
    dynamics: str = "quasi_dynamic"
    start_tol: float = 1e-3
    goal_tol: float = 1e-3
    d_min: float = 1e-3
    d_max: float = 1e-2
    mu_strategy: str = "adaptive"
    proximal_weight: float | None = None
    thesis: ThesisFigures = field(default_factory=ThesisFigures)
    stand_in: str = ""
    notes: str = ""
    source: str = ""

    # -- geometry -------------------------------------------------------------------------
    def meshes_used(self, assets_dir: str | Path | None = None,
                    ) -> tuple[MeshRef, MeshRef, bool]:
        """The object and environment entries that will be built, and whether a stand-in is.

        A ``stocs3d:`` mesh is used when an assets folder is known (argument
        or ``$CONTACTBENCH_ASSETS_DIR``), its fallback otherwise. Any mesh
        that is not a STOCS-3D scan counts as a stand-in.
        """
        root = _assets_root(assets_dir)
        chosen = []
        for label, spec in (("object", self.object), ("environment", self.environment)):
            ref = spec.mesh
            if ref.needs_assets_dir and root is None:
                if spec.fallback is None:
                    raise ValueError(
                        f"task {self.name!r}: {label} asset {ref.asset!r} needs the STOCS-3D "
                        f"meshes and the task has no fallback; pass assets_dir (CLI: "
                        f"--assets-dir) or set {ASSETS_DIR_ENV}")
                ref = spec.fallback
            chosen.append(ref)
        # The thesis used scanned or modelled meshes throughout: anything but a
        # STOCS-3D scan is a stand-in for the original.
        return chosen[0], chosen[1], any(not ref.needs_assets_dir for ref in chosen)

    def uses_stand_in(self, assets_dir: str | Path | None = None) -> bool:
        """True if any mesh built for this task is a procedural stand-in."""
        return self.meshes_used(assets_dir)[2]

    def build(self, assets_dir: str | Path | None = None) -> tuple[StocsProblem, dict]:
        """Meshes, cloud, SDF (disk-cached by :func:`build_sdf`) and the problem.

        Returns
        -------
        problem
            The :class:`StocsProblem`.
        info
            ``stand_in`` (bool), ``object_asset``, ``environment_asset``,
            ``setup_s`` and the settled ``start`` / ``goal``.
        """
        t0 = time.perf_counter()
        root = _assets_root(assets_dir)
        obj_ref, env_ref, stand_in = self.meshes_used(assets_dir)
        obj = obj_ref.load(root if obj_ref.needs_assets_dir else None)
        env = env_ref.load(root if env_ref.needs_assets_dir else None)
        res = obj_ref.resolution_m or self.object.cloud_resolution_m
        cloud = planar_contour(obj, res) if self.object.planar_contour else surface_points(
            obj, res, seed=0)
        if self.planar and np.abs(cloud.points[:, 1]).max() > 1e-9:
            raise ValueError(f"task {self.name!r}: planar tasks need the object cloud in the "
                             "y = 0 plane; set object.planar_contour: true")
        bounds = None if self.environment.bounds is None else np.asarray(self.environment.bounds)
        sdf = build_sdf(env, env_ref.resolution_m or self.environment.sdf_resolution_m,
                        bounds=bounds)
        com, inertia = self._mass_properties(obj)
        start, goal = np.asarray(self.start, float), np.asarray(self.goal, float)
        replaced = obj_ref is not self.object.mesh or env_ref is not self.environment.mesh
        if self.settle == "rest":
            rest = rest_pose_planar if self.planar else rest_pose
            start = rest(cloud.points, sdf, start, com)
            goal = rest(cloud.points, sdf, goal, com)
        elif self.settle == "always" or (self.settle == "fallback" and replaced):
            start = settle_pose(cloud.points, sdf, start, self.planar)
            goal = settle_pose(cloud.points, sdf, goal, self.planar)
        problem = StocsProblem(
            cloud=cloud, env_sdf=sdf, mass=self.mass, com=com, inertia=inertia,
            mu_env=self.mu_env, mu_mnp=self.mu_mnp,
            contact=ManipulatorContact(np.asarray(self.contact_points),
                                       np.asarray(self.contact_normals)),
            start=start, goal=goal, knots=self.knots, dt=self.dt, dynamics=self.dynamics,
            planar=self.planar, friction_edges=2 if self.planar else 6,
            start_tol=self.start_tol, goal_tol=self.goal_tol)
        info = {"stand_in": stand_in, "object_asset": obj_ref.asset,
                "environment_asset": env_ref.asset, "setup_s": time.perf_counter() - t0,
                "start": problem.start.tolist(), "goal": problem.goal.tolist()}
        return problem, info

    def to_problem(self, assets_dir: str | Path | None = None) -> StocsProblem:
        """The :class:`StocsProblem` of this task (see :meth:`build`)."""
        return self.build(assets_dir)[0]

    def _mass_properties(self, mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
        """COM (3,) and inertia (3, 3) about it: given values, or the mesh's at uniform density."""
        centroid = np.asarray(mesh.center_mass, dtype=float)
        com = centroid if self.com is None else np.asarray(self.com, dtype=float)
        if self.inertia is not None:
            return com, np.asarray(self.inertia, dtype=float)
        # trimesh: density 1, so mass = volume; rescale to the task's mass.
        inertia = np.asarray(mesh.moment_inertia, dtype=float) * (self.mass / mesh.volume)
        d = com - centroid  # parallel-axis shift when the COM is given but not the inertia
        inertia = inertia + self.mass * (d @ d * np.eye(3) - np.outer(d, d))
        return com, inertia


# -- geometry helpers ----------------------------------------------------------------------


def _assets_root(assets_dir: str | Path | None) -> Path | None:
    raw = assets_dir if assets_dir is not None else os.environ.get(ASSETS_DIR_ENV)
    return Path(raw).expanduser() if raw else None


def settle_pose(points: np.ndarray, sdf: SDFGrid, pose: np.ndarray, planar: bool = False,
                *, tol: float = 1e-6, max_iter: int = 50) -> np.ndarray:
    """Shift a pose along z until the cloud's closest point touches the environment.

    Parameters
    ----------
    points : (N, 3) float64, object frame
    sdf
        Environment SDF (world frame).
    pose : (7,) [x, y, z, qx, qy, qz, qw] or, planar, (3,) [x, z, theta]
    planar
        Pose layout.

    Returns
    -------
    (7,) or (3,) float64
        The pose with its height changed so that the minimum signed distance
        is 0 (within ``tol``): z <- z - phi_min, repeated, which converges for
        a support below the object (a floor, a seat, terrain).
    """
    p = np.array(pose, dtype=float)
    zi = 1 if planar else 2
    for _ in range(max_iter):
        se3 = xz_to_se3(p) if planar else p
        d = float(closest_points(points, sdf, se3).distance)
        if abs(d) <= tol:
            break
        p[zi] -= d
    return p


def rest_pose_planar(points: np.ndarray, sdf: SDFGrid, pose: np.ndarray, com: np.ndarray,
                     *, span: float = 0.35, step: float = 2e-3) -> np.ndarray:
    """The resting planar pose nearest ``pose``: dropped (as :func:`settle_pose`) and rocked.

    :func:`settle_pose` only lowers the object until one point touches; on
    uneven ground that single support can lie beside the COM, and no
    push-only contact holds such a pose at rest (v_0 = 0 in eq. 4.6), so
    P_k is infeasible at t = 0. Here theta also changes: starting from the
    given theta, it walks downhill in the settled COM height (minimum
    potential energy, the pose the object rocks into) on a ``step`` grid
    within +/- ``span`` rad, x kept.

    Parameters
    ----------
    points : (N, 3) float64, object frame, y = 0
    pose : (3,) [x, z, theta]
    com : (3,) object frame

    Returns
    -------
    (3,) float64
    """
    p0 = np.asarray(pose, dtype=float)
    n = round(span / step)

    def settled(i: int) -> tuple[float, np.ndarray]:
        p = settle_pose(points, sdf, np.array([p0[0], p0[1], p0[2] + i * step]), planar=True)
        se3 = xz_to_se3(p)
        return float((quat_to_matrix(se3[3:]) @ com + se3[:3])[2]), p

    best_h, best = settled(0)
    for direction in (-1, 1):
        h, p, i = best_h, best, 0
        while abs(i + direction) <= n:
            h_next, p_next = settled(i + direction)
            if h_next >= h:
                break
            h, p, i = h_next, p_next, i + direction
        if h < best_h:
            best_h, best = h, p
    return best


def rest_pose(points: np.ndarray, sdf: SDFGrid, pose: np.ndarray, com: np.ndarray,
              *, steps: Sequence[float] = (0.04, 0.01, 2e-3), span: float = 0.8,
              ) -> np.ndarray:
    """The 3-D counterpart of :func:`rest_pose_planar`: dropped and rocked to rest.

    Tilts about the world x and y axes through the COM (the COM's x, y are
    kept), each candidate dropped with :func:`settle_pose`, and a pattern
    search walks downhill in the settled COM height with the step sizes
    ``steps`` (rad), in all at most ``span`` rad from ``pose`` per axis.

    Parameters
    ----------
    points : (N, 3) float64, object frame
    pose : (7,) [x, y, z, qx, qy, qz, qw]
    com : (3,) object frame

    Returns
    -------
    (7,) float64
    """
    p0 = np.asarray(pose, dtype=float)
    rot0 = quat_to_matrix(p0[3:])
    com_w = rot0 @ com + p0[:3]

    def settled(a: np.ndarray) -> tuple[float, np.ndarray]:
        dq = rotvec_to_quat(np.array([a[0], a[1], 0.0]))
        q = quat_multiply(dq, p0[3:])
        rot = quat_to_matrix(q)
        p = settle_pose(points, sdf, np.concatenate([com_w - rot @ com, q]))
        return float((rot @ com + p[:3])[2]), p

    a = np.zeros(2)
    best_h, best = settled(a)
    for h_step in steps:
        moved = True
        while moved:
            moved = False
            for axis in (0, 1):
                for sign in (-1.0, 1.0):
                    trial = a.copy()
                    trial[axis] += sign * h_step
                    if abs(trial[axis]) > span:
                        continue
                    h, p = settled(trial)
                    if h < best_h - 1e-9:
                        a, best_h, best, moved = trial, h, p, True
    return best


# -- loading and validation -----------------------------------------------------------------

_TASK_FIELDS = {
    "name", "table", "row", "object", "environment", "planar", "settle", "start", "goal",
    "manipulator_contact", "mu_env", "mu_mnp", "mass", "com", "inertia", "knots", "dt",
    "dynamics", "start_tol", "goal_tol", "oracle", "mu_strategy", "proximal_weight", "thesis",
    "stand_in", "notes", "source",
}
_REQUIRED = ("name", "table", "object", "environment", "start", "goal", "manipulator_contact",
             "mu_env", "mu_mnp", "mass")
_MISSING = object()


class _Reader:
    """Typed access to one task's mapping; every error names the task and the field."""

    def __init__(self, task: str, data: Mapping[str, Any], prefix: str = "") -> None:
        self.task, self.data, self.prefix = task, data, prefix

    def fail(self, key: str, what: str, value: Any) -> ValueError:
        return ValueError(f"task {self.task!r}: field {self.prefix + key!r} must be {what}; "
                          f"got {value!r}")

    def sub(self, key: str, allowed: set[str], required: Sequence[str] = ()) -> _Reader:
        value = self.data.get(key)
        if not isinstance(value, Mapping):
            raise self.fail(key, "a mapping", value)
        reader = _Reader(self.task, value, f"{self.prefix}{key}.")
        reader.check_keys(allowed, required)
        return reader

    def check_keys(self, allowed: set[str], required: Sequence[str] = ()) -> None:
        for k in self.data:
            if k not in allowed:
                raise ValueError(f"task {self.task!r}: unknown field {self.prefix + str(k)!r}; "
                                 f"known fields are {', '.join(sorted(allowed))}")
        for k in required:
            if k not in self.data:
                raise ValueError(f"task {self.task!r}: field {self.prefix + k!r} is missing")

    def has(self, key: str) -> bool:
        return key in self.data and self.data[key] is not None

    def number(self, key: str, default: Any = _MISSING, *, lo: float | None = None,
               strict: bool = False) -> float:
        if not self.has(key):
            if default is _MISSING:
                raise ValueError(f"task {self.task!r}: field {self.prefix + key!r} is missing")
            return default
        v = self.data[key]
        what = "a number" + ("" if lo is None else f" {'>' if strict else '>='} {lo:g}")
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.fail(key, what, v)
        if lo is not None and (v <= lo if strict else v < lo):
            raise self.fail(key, what, v)
        return float(v)

    def integer(self, key: str, default: Any = _MISSING, *, lo: int = 0) -> int:
        if not self.has(key):
            if default is _MISSING:
                raise ValueError(f"task {self.task!r}: field {self.prefix + key!r} is missing")
            return default
        v = self.data[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise self.fail(key, f"an integer >= {lo}", v)
        return int(v)

    def string(self, key: str, default: Any = _MISSING) -> str:
        if not self.has(key):
            if default is _MISSING:
                raise ValueError(f"task {self.task!r}: field {self.prefix + key!r} is missing")
            return default
        v = self.data[key]
        if not isinstance(v, str) or not v.strip():
            raise self.fail(key, "a non-empty string", v)
        return " ".join(v.split())

    def choice(self, key: str, options: Sequence[str], default: Any = _MISSING) -> str:
        v = self.data.get(key, default)
        if v is _MISSING:
            raise ValueError(f"task {self.task!r}: field {self.prefix + key!r} is missing")
        if v not in options:
            raise self.fail(key, "one of " + ", ".join(repr(o) for o in options), v)
        return v

    def boolean(self, key: str, default: bool = False) -> bool:
        v = self.data.get(key, default)
        if not isinstance(v, bool):
            raise self.fail(key, "true or false", v)
        return v

    def vector(self, key: str, n: int, what: str | None = None, default: Any = _MISSING,
               *, positive: bool = False) -> tuple[float, ...]:
        if not self.has(key):
            if default is _MISSING:
                raise ValueError(f"task {self.task!r}: field {self.prefix + key!r} is missing")
            return default
        v = self.data[key]
        desc = what or f"a list of {n} numbers"
        if (not isinstance(v, list | tuple) or len(v) != n
                or not all(_is_number(x) and (x > 0 or not positive) for x in v)):
            raise self.fail(key, desc, v)
        return tuple(float(x) for x in v)

    def rows(self, key: str, width: int, n: int | None = None, what: str | None = None,
             default: Any = _MISSING) -> tuple[tuple[float, ...], ...]:
        if not self.has(key):
            if default is _MISSING:
                raise ValueError(f"task {self.task!r}: field {self.prefix + key!r} is missing")
            return default
        v = self.data[key]
        desc = what or (f"a list of {n if n else 'K >= 1'} rows of {width} numbers")
        ok = (isinstance(v, list | tuple) and len(v) >= 1 and (n is None or len(v) == n)
              and all(isinstance(r, list | tuple) and len(r) == width
                      and all(_is_number(x) for x in r) for r in v))
        if not ok:
            raise self.fail(key, desc, v)
        return tuple(tuple(float(x) for x in r) for r in v)


def _is_number(x: Any) -> bool:
    return not isinstance(x, bool) and isinstance(x, int | float) and math.isfinite(x)


_MESH_FIELDS = {"asset", "scale", "pose", "resolution_m"}


def _mesh_from(m: _Reader) -> MeshRef:
    """The mesh fields (asset, scale, pose, resolution_m) of a mapping."""
    scale: tuple[float, ...] = (1.0, 1.0, 1.0)
    if m.has("scale"):
        s = m.data["scale"]
        if _is_number(s) and s > 0:
            scale = (float(s),) * 3
        else:
            scale = m.vector("scale", 3, "a positive number or 3 positive numbers",
                             positive=True)
    translation: tuple[float, ...] = (0.0, 0.0, 0.0)
    rotation: tuple[float, ...] = (0.0, 0.0, 0.0, 1.0)
    if m.has("pose"):
        p = m.sub("pose", {"translation", "rotation"})
        translation = p.vector("translation", 3, default=translation)
        what = "4 numbers [qx, qy, qz, qw] with a non-zero norm"
        rotation = p.vector("rotation", 4, what, default=rotation)
        norm = float(np.linalg.norm(rotation))
        if norm < 1e-9:
            raise p.fail("rotation", what, list(rotation))
        rotation = tuple(float(q) / norm for q in rotation)
    return MeshRef(asset=m.string("asset"), scale=scale, translation=translation,
                   rotation=rotation, resolution_m=m.number("resolution_m", None, lo=0,
                                                            strict=True))


def _fallback(r: _Reader) -> MeshRef | None:
    """``fallback``: an asset name or a mapping {asset, scale, pose, resolution_m}."""
    if not r.has("fallback"):
        return None
    value = r.data["fallback"]
    if isinstance(value, str):
        return MeshRef(asset=r.string("fallback"))
    if not isinstance(value, Mapping):
        raise r.fail("fallback", "an asset name or a mapping with 'asset'", value)
    return _mesh_from(r.sub("fallback", _MESH_FIELDS, ("asset",)))


def _parse_task(raw: Any, index: int) -> StocsTask:
    if not isinstance(raw, Mapping):
        raise ValueError(f"task #{index + 1}: each task must be a mapping with a 'name'; got "
                         f"{raw!r}")
    name = raw.get("name")
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"task #{index + 1}: field 'name' must be a non-empty string; got "
                         f"{name!r}")
    r = _Reader(name, raw)
    r.check_keys(_TASK_FIELDS, _REQUIRED)
    planar = r.boolean("planar")
    pose_n, layout = (3, "[x, z, theta]") if planar else (7, "[x, y, z, qx, qy, qz, qw]")
    start = r.vector("start", pose_n, f"{pose_n} numbers {layout}")
    goal = r.vector("goal", pose_n, f"{pose_n} numbers {layout}")
    for key, pose in (("start", start), ("goal", goal)):
        if not planar and np.linalg.norm(pose[3:]) < 1e-9:
            raise r.fail(key, f"{pose_n} numbers {layout} with a non-zero quaternion",
                         list(pose))

    o = r.sub("object", _MESH_FIELDS | {"fallback", "cloud_resolution_m", "planar_contour"},
              ("asset", "cloud_resolution_m"))
    obj = ObjectSpec(
        mesh=_mesh_from(o), fallback=_fallback(o),
        cloud_resolution_m=o.number("cloud_resolution_m", lo=0, strict=True),
        planar_contour=o.boolean("planar_contour"))
    if planar and not obj.planar_contour:
        raise ValueError(f"task {name!r}: field 'object.planar_contour' must be true for a "
                         "planar task (the object cloud must lie in the y = 0 plane)")
    e = r.sub("environment", _MESH_FIELDS | {"fallback", "sdf_resolution_m", "bounds"},
              ("asset", "sdf_resolution_m"))
    bounds = e.rows("bounds", 3, 2, "[[xmin, ymin, zmin], [xmax, ymax, zmax]] with max > min",
                    default=None)
    if bounds is not None and not all(hi > lo for lo, hi in zip(*bounds, strict=True)):
        raise e.fail("bounds", "[[xmin, ymin, zmin], [xmax, ymax, zmax]] with max > min",
                     [list(b) for b in bounds])
    env = EnvironmentSpec(
        mesh=_mesh_from(e), fallback=_fallback(e),
        sdf_resolution_m=e.number("sdf_resolution_m", lo=0, strict=True),
        bounds=bounds)  # type: ignore[arg-type]

    c = r.sub("manipulator_contact", {"points", "normals"}, ("points", "normals"))
    points = c.rows("points", 3)
    normals = c.rows("normals", 3, len(points),
                     f"a list of {len(points)} rows of 3 numbers (one per point), non-zero")
    if any(np.linalg.norm(n) < 1e-9 for n in normals):
        raise c.fail("normals", f"a list of {len(points)} rows of 3 numbers (one per point), "
                     "non-zero", [list(n) for n in normals])

    inertia = r.rows("inertia", 3, 3, "a symmetric positive-definite 3 x 3 matrix (rows)",
                     default=None)
    if inertia is not None:
        mat = np.asarray(inertia)
        if not np.allclose(mat, mat.T, rtol=0, atol=1e-12 + 1e-9 * np.abs(mat).max()) or (
                np.linalg.eigvalsh(0.5 * (mat + mat.T)).min() <= 0):
            raise r.fail("inertia", "a symmetric positive-definite 3 x 3 matrix (rows)",
                         [list(x) for x in inertia])

    oracle = r.sub("oracle", {"d_min", "d_max"}) if r.has("oracle") else None
    d_min = oracle.number("d_min", 1e-3, lo=0) if oracle else 1e-3
    d_max = oracle.number("d_max", 1e-2, lo=0, strict=True) if oracle else 1e-2

    thesis = ThesisFigures()
    if r.has("thesis"):
        t = r.sub("thesis", {"points", "outer_iters", "index_points", "time_s"})
        thesis = ThesisFigures(points=t.integer("points", None, lo=1),
                               outer_iters=t.integer("outer_iters", None, lo=1),
                               index_points=t.number("index_points", None, lo=0),
                               time_s=t.number("time_s", None, lo=0, strict=True))

    knots = r.integer("knots", 11, lo=2)
    return StocsTask(
        name=name, table=r.choice("table", TABLES), row=r.string("row", name),
        object=obj, environment=env, planar=planar, start=start, goal=goal,
        settle=r.choice("settle", SETTLE_MODES, "never"),
        contact_points=points, contact_normals=normals,  # type: ignore[arg-type]
        mu_env=r.number("mu_env", lo=0), mu_mnp=r.number("mu_mnp", lo=0),
        mass=r.number("mass", lo=0, strict=True),
        com=r.vector("com", 3, default=None),  # type: ignore[arg-type]
        inertia=inertia, knots=knots, dt=r.number("dt", 0.1, lo=0, strict=True),
        dynamics=r.choice("dynamics", ("quasi_static", "quasi_dynamic"), "quasi_dynamic"),
        start_tol=r.number("start_tol", 1e-3, lo=0), goal_tol=r.number("goal_tol", 1e-3, lo=0),
        d_min=d_min, d_max=d_max,
        mu_strategy=r.choice("mu_strategy", MU_STRATEGIES, "adaptive"),
        proximal_weight=r.number("proximal_weight", None, lo=0), thesis=thesis,
        stand_in=r.string("stand_in", ""), notes=r.string("notes", ""),
        source=r.string("source", ""))


def load_tasks(path: str | Path | None = None) -> list[StocsTask]:
    """Read and validate a tasks file (default: the shipped ``stocs_tasks.yaml``).

    Parameters
    ----------
    path
        YAML file with a top-level ``tasks:`` list (see the shipped file).

    Returns
    -------
    list of StocsTask
        In file order.

    Raises
    ------
    ValueError
        Missing or unreadable file, YAML syntax error, or a malformed task;
        the message names the task and the field, e.g. ``task
        'plane_box_push': field 'mu_env' must be a number >= 0; got 'abc'``.
    """
    import yaml

    p = Path(path) if path is not None else DEFAULT_TASKS_FILE
    if not p.is_file():
        raise ValueError(f"tasks file {str(p)!r} does not exist; pass the path of a YAML file "
                         "with a 'tasks:' list (default: the shipped stocs_tasks.yaml)")
    try:
        data = yaml.safe_load(p.read_text())
    except (yaml.YAMLError, OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"tasks file {str(p)!r} is not valid YAML: {exc}") from None
    if not isinstance(data, Mapping) or not isinstance(data.get("tasks"), list):
        raise ValueError(f"tasks file {str(p)!r} must be a mapping with a 'tasks:' list")
    tasks = [_parse_task(raw, i) for i, raw in enumerate(data["tasks"])]
    seen: set[str] = set()
    for t in tasks:
        if t.name in seen:
            raise ValueError(f"task {t.name!r}: field 'name' must be unique; it appears twice "
                             f"in {str(p)!r}")
        seen.add(t.name)
    return tasks


def select_tasks(tasks: Sequence[StocsTask], names: str | Sequence[str] | None
                 ) -> list[StocsTask]:
    """The tasks named in ``names`` (comma-separated string or list), in that order.

    ``None`` or ``"all"`` selects every task; ``"4.1"`` / ``"4.2"`` one table.
    """
    if names is None:
        return list(tasks)
    items = [n.strip() for n in (names.split(",") if isinstance(names, str) else names)]
    items = [n for n in items if n]
    by_name = {t.name: t for t in tasks}
    out: list[StocsTask] = []
    for n in items:
        if n == "all":
            out += list(tasks)
        elif n in TABLES:
            out += [t for t in tasks if t.table == n]
        elif n in by_name:
            out.append(by_name[n])
        else:
            import difflib

            close = difflib.get_close_matches(n, list(by_name), n=3)
            hint = f" (did you mean {', '.join(map(repr, close))}?)" if close else ""
            raise ValueError(f"unknown task {n!r}{hint}; pass names from: "
                             f"{', '.join(by_name)} (or 'all', '4.1', '4.2')")
    if not out:
        raise ValueError("no tasks selected; pass at least one task name")
    return list(dict.fromkeys(out))  # drop repeats, keep order


# -- running ----------------------------------------------------------------------------------


def _num(x: Any) -> float | None:
    if x is None or isinstance(x, bool):
        return None
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def run_task(task: StocsTask, oracle: str = "tamvo+sd+ts", time_limit: float = 600.0,
             assets_dir: str | Path | None = None, plot_dir: str | Path | None = None,
             max_outer: int | None = None) -> dict[str, Any]:
    """Plan one task; see :func:`run_tasks` for the row's keys."""
    cfg = StocsConfig(
        mu_strategy=task.mu_strategy,
        **({} if task.proximal_weight is None else {"proximal_weight": task.proximal_weight}),
        oracle=sip.OracleConfig.named(oracle, d_min=task.d_min, d_max=task.d_max),
        exchange=sip.ExchangeConfig(time_limit=float(time_limit),
                                    **({} if max_outer is None else {"max_outer": max_outer})))
    problem, info = task.build(assets_dir)
    row: dict[str, Any] = {
        "task": task.name, "table": task.table, "row": task.row, "oracle": oracle,
        "stand_in": info["stand_in"], "object_asset": info["object_asset"],
        "environment_asset": info["environment_asset"], "geometry_s": info["setup_s"],
        "n_points": len(problem.cloud)}
    try:
        result = plan(problem, cfg)
    except Exception as exc:  # the planner promises values, not exceptions; keep the batch
        result = None
        row.update(status="ERROR", diagnostics=[f"{type(exc).__name__}: {exc}"])
    stats = result.stats if result is not None else {}
    if result is not None:
        row.update(status=str(result.status), diagnostics=[d for d in result.diagnostics if d])
    row.update(
        outer_iters=stats.get("outer_iters"), index_points=_num(stats.get("index_points")),
        time_s=_num(stats.get("time_s")), penetration_m=_num(stats.get("penetration_m")),
        balance_residual=_num(stats.get("balance_residual")),
        inner_iterations=stats.get("inner_iterations"),
        **{k: _num(stats.get(k)) for k in ("time_oracle_s", "time_setup_s", "time_solve_s",
                                           "time_derive_s", "time_line_search_s")},
        thesis_points=task.thesis.points, thesis_outer_iters=task.thesis.outer_iters,
        thesis_index_points=task.thesis.index_points, thesis_time_s=task.thesis.time_s)
    t_ours, t_thesis = row["time_s"], task.thesis.time_s
    row["time_ratio"] = t_thesis / t_ours if t_ours and t_thesis else None
    row["plot"] = None
    if plot_dir is not None:
        from contactbench.reproduce.stocs_plot import plot_task

        out = Path(plot_dir) / f"{task.name}_{oracle.replace('+', '_')}.png"
        row["plot"] = str(plot_task(problem, result, out, title=_plot_title(task, row)))
    return row


def _plot_title(task: StocsTask, row: Mapping[str, Any]) -> str:
    tag = " (stand-in)" if row["stand_in"] else ""
    return f"{task.name}{tag}: {task.row}, {row['oracle']}, {row['status']}"


def run_tasks(tasks: Sequence[StocsTask], oracle: str = "tamvo+sd+ts",
              time_limit: float = 600.0, assets_dir: str | Path | None = None,
              progress: Callable[[StocsTask, dict[str, Any] | None], None] | None = None,
              plot_dir: str | Path | None = None, max_outer: int | None = None,
              ) -> list[dict[str, Any]]:
    """Plan every task with one oracle; one row per task.

    Parameters
    ----------
    tasks
        From :func:`load_tasks` (optionally :func:`select_tasks`).
    oracle
        One of :data:`ORACLES`.
    time_limit
        Seconds per task (the exchange stops with TIMEOUT past it).
    assets_dir
        STOCS-3D meshes; without it (and without ``$CONTACTBENCH_ASSETS_DIR``)
        the stand-ins are used.
    progress
        Called as ``progress(task, None)`` before and ``progress(task, row)``
        after each task.
    plot_dir
        If given, one PNG per task is written there (:mod:`.stocs_plot`).
    max_outer
        Overrides N^max (default 20).

    Returns
    -------
    list of dict
        Keys: task, table, row, oracle, status (a :class:`PlanStatus` value,
        or ``ERROR`` if the planner raised), stand_in, n_points,
        outer_iters, index_points (mean per step), time_s (planner),
        geometry_s (meshes, cloud and SDF), time_oracle_s, time_setup_s,
        time_solve_s (of it time_derive_s: creating the solver, i.e. the
        symbolic Jacobian and Hessian), time_line_search_s (where the
        planner's time went),
        inner_iterations, penetration_m, balance_residual (checker maxima;
        None without a trajectory), thesis_points, thesis_outer_iters,
        thesis_index_points, thesis_time_s, time_ratio (thesis time / ours),
        diagnostics, plot, object_asset, environment_asset.

    Raises
    ------
    ValueError
        Unknown oracle, or geometry that cannot be built (bad input); a
        planner failure is a row, never an exception.
    """
    sip.OracleConfig.named(oracle)  # unknown names fail before any work
    if not (time_limit > 0):
        raise ValueError(f"time_limit must be > 0 seconds; got {time_limit!r}")
    rows = []
    for task in tasks:
        if progress is not None:
            progress(task, None)
        row = run_task(task, oracle, time_limit, assets_dir, plot_dir, max_outer)
        rows.append(row)
        if progress is not None:
            progress(task, row)
    return rows


def summarise_oracles(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per-oracle success and index points, as thesis Figs. 4.7 and 4.8.

    Parameters
    ----------
    rows
        Rows of :func:`run_tasks` for several oracles over the same tasks.

    Returns
    -------
    list of dict
        Per oracle (in :data:`ORACLES` order): oracle, tasks, solved,
        success_rate, index_points (mean per step over the tasks every
        oracle solved, Fig. 4.8a; None if there are none), time_s (mean over
        the same tasks, Fig. 4.8b), index_points_all (mean over its own
        solved tasks) and common_tasks.
    """
    oracles = [o for o in ORACLES if any(r["oracle"] == o for r in rows)]
    oracles += sorted({r["oracle"] for r in rows} - set(oracles))
    solved = {o: {r["task"] for r in rows if r["oracle"] == o and r["status"] == "SUCCESS"}
              for o in oracles}
    common = set.intersection(*solved.values()) if solved else set()

    def mean(vals: list[float | None]) -> float | None:
        v = [x for x in vals if x is not None]
        return float(np.mean(v)) if v else None

    out = []
    for o in oracles:
        mine = [r for r in rows if r["oracle"] == o]
        ok = [r for r in mine if r["status"] == "SUCCESS"]
        shared = [r for r in ok if r["task"] in common]
        out.append({"oracle": o, "tasks": len(mine), "solved": len(ok),
                    "success_rate": len(ok) / len(mine) if mine else 0.0,
                    "index_points": mean([r["index_points"] for r in shared]),
                    "time_s": mean([r["time_s"] for r in shared]),
                    "index_points_all": mean([r["index_points"] for r in ok]),
                    "common_tasks": sorted(common)})
    return out


# -- tables ------------------------------------------------------------------------------------


def _cell(ours: Any, thesis: Any, fmt: str) -> str:
    a = "-" if ours is None else format(ours, fmt)
    return a if thesis is None else f"{a} ({format(thesis, fmt)})"


def _status_cell(status: str) -> str:
    return f"[green]{status}[/green]" if status == "SUCCESS" else f"[red]{status}[/red]"


def results_table(rows: Sequence[Mapping[str, Any]], title: str = "STOCS"):
    """A :class:`rich.table.Table` of :func:`run_tasks` rows: ours, then the thesis' in brackets."""
    from rich import box
    from rich.table import Table

    table = Table(title=title, box=box.SIMPLE_HEAD, pad_edge=False, collapse_padding=True,
                  caption_justify="left",
                  caption="(thesis) in brackets; ratio = thesis time / ours; * procedural "
                  "stand-in geometry (see stocs_tasks.yaml); pen mm and balance (N, N m): the "
                  "checker's maxima over all knots and the whole cloud")
    for col in ("task", "points", "iters", "index/step", "time s", "ratio", "status",
                "pen mm", "balance"):
        table.add_column(col, justify="left" if col in ("task", "status") else "right",
                         no_wrap=True)
    last = None
    for r in rows:
        if r["table"] != last:
            if last is not None:
                table.add_section()
            table.add_row(f"[bold]Table {r['table']}[/bold]")
        last = r["table"]
        ratio = r.get("time_ratio")
        pen, bal = r.get("penetration_m"), r.get("balance_residual")
        table.add_row(
            r["task"] + ("*" if r.get("stand_in") else ""),
            _cell(r.get("n_points"), r.get("thesis_points"), ","),
            _cell(r.get("outer_iters"), r.get("thesis_outer_iters"), "d"),
            _cell(r.get("index_points"), r.get("thesis_index_points"), ".2f"),
            _cell(r.get("time_s"), r.get("thesis_time_s"), ".1f"),
            "-" if ratio is None else f"{ratio:.2f}",
            _status_cell(r["status"]),
            "-" if pen is None else f"{1e3 * pen:.2f}",
            "-" if bal is None else f"{bal:.0e}")
    return table


def oracle_matrix_table(rows: Sequence[Mapping[str, Any]]):
    """Per task and oracle: status and mean index points per step (rich table)."""
    from rich.table import Table

    oracles = [o for o in ORACLES if any(r["oracle"] == o for r in rows)]
    table = Table(title="STOCS oracles per task: status, index points per step")
    table.add_column("task", no_wrap=True)
    for o in oracles:
        table.add_column(o.upper(), justify="right", no_wrap=True)
    for task in dict.fromkeys(r["task"] for r in rows):
        cells = []
        for o in oracles:
            r = next((x for x in rows if x["task"] == task and x["oracle"] == o), None)
            if r is None:
                cells.append("")
            elif r["status"] == "SUCCESS":
                cells.append(f"[green]ok[/green] {r['index_points']:.2f}")
            else:
                cells.append(f"[red]{r['status'].lower()}[/red]")
        table.add_row(task, *cells)
    return table


def oracle_summary_table(summary: Sequence[Mapping[str, Any]]):
    """Figs. 4.7 / 4.8 as a table: success rate and mean index points per oracle."""
    from rich.table import Table

    n_common = len(summary[0]["common_tasks"]) if summary else 0
    table = Table(title="STOCS oracles (thesis Figs. 4.7 / 4.8): MVO 67% in the thesis, "
                  "TAMVO+SD+TS 100%",
                  caption=f"index points and time: mean over the {n_common} tasks every oracle "
                  "solved (Fig. 4.8); 'all solved': over the oracle's own successes",
                  caption_justify="left")
    for col in ("oracle", "solved", "success", "index pts/step", "time s",
                "index pts (all solved)"):
        table.add_column(col, justify="left" if col == "oracle" else "right", no_wrap=True)
    for s in summary:
        table.add_row(
            s["oracle"].upper(), f"{s['solved']}/{s['tasks']}", f"{100 * s['success_rate']:.0f}%",
            "-" if s["index_points"] is None else f"{s['index_points']:.2f}",
            "-" if s["time_s"] is None else f"{s['time_s']:.1f}",
            "-" if s["index_points_all"] is None else f"{s['index_points_all']:.2f}")
    return table
