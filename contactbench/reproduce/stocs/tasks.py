"""The STOCS tasks file: its typed schema, its loader, and the problems its tasks build.

Each dataclass below is one level of ``stocs_tasks.yaml``, field for field;
:func:`load_tasks` reads a file through :func:`contactbench.typed.load_dataclass`,
so an unknown key, a missing one or a wrong type is an error that names the
file, the task and the field. Rules between fields (pose length, inertia,
bounds) are checked in ``__post_init__``.
"""

from __future__ import annotations

import difflib
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

import numpy as np
import trimesh

from contactbench.geometry import build_sdf, get_mesh, surface_points
from contactbench.geometry.assets import ASSETS_DIR_ENV
from contactbench.geometry.pointcloud import planar_contour
from contactbench.geometry.transforms import quat_to_matrix
from contactbench.planners.stocs import ManipulatorContact, MuStrategy, StocsProblem
from contactbench.reproduce.stocs.settle import rest_pose, rest_pose_planar, settle_pose
from contactbench.typed import Bounds, FieldError, Length, load_dataclass

DEFAULT_TASKS_FILE = Path(__file__).with_name("stocs_tasks.yaml")

Table = Literal["4.1", "4.2"]
SettleMode = Literal["never", "always", "fallback", "rest"]
Dynamics = Literal["quasi_static", "quasi_dynamic"]
TABLES: tuple[str, ...] = get_args(Table)
SETTLE_MODES: tuple[str, ...] = get_args(SettleMode)

Vec3 = tuple[float, float, float]
Positive = Annotated[float, Bounds(gt=0)]
NonNegative = Annotated[float, Bounds(ge=0)]
Text = Annotated[str, Length(min=1)]
Scale = Positive | tuple[Positive, Positive, Positive]

_POSE_LAYOUT = {True: (3, "[x, z, theta]"), False: (7, "[x, y, z, qx, qy, qz, qw]")}
_BOUNDS_FORM = "[[xmin, ymin, zmin], [xmax, ymax, zmax]] with max > min"


def _text(s: str) -> str:
    return " ".join(s.split())


def _scale3(scale: float | Sequence[float]) -> tuple[float, float, float]:
    if isinstance(scale, int | float):
        return (float(scale),) * 3
    return tuple(float(s) for s in scale)  # type: ignore[return-value]


@dataclass(frozen=True)
class MeshPose:
    """Where a mesh goes after scaling: (3,) metres and a (4,) [qx, qy, qz, qw] rotation.

    The rotation is normalised; a zero quaternion is refused.
    """

    translation: Vec3 = (0.0, 0.0, 0.0)
    rotation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        norm = float(np.linalg.norm(self.rotation))
        if norm < 1e-9:
            raise FieldError("rotation", "4 numbers [qx, qy, qz, qw] with a non-zero norm",
                             list(self.rotation))
        object.__setattr__(self, "rotation", tuple(float(q) / norm for q in self.rotation))


@dataclass(frozen=True)
class MeshRef:
    """One mesh and where it goes.

    Attributes
    ----------
    asset
        A procedural asset name, ``stocs3d:<name>``, ``pybullet:<name>`` or a
        mesh file path.
    scale
        Per-axis scale, applied first; one number scales all three axes
        (stored as three).
    pose
        Placement applied after scaling.
    resolution_m
        Overrides the owning spec's cloud / SDF resolution for this mesh
        (a stand-in may need another spacing to match the thesis' point count).
    """

    asset: Text
    scale: Scale = (1.0, 1.0, 1.0)
    pose: MeshPose = field(default_factory=MeshPose)
    resolution_m: Positive | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "scale", _scale3(self.scale))

    @property
    def translation(self) -> tuple[float, float, float]:
        return self.pose.translation

    @property
    def rotation(self) -> tuple[float, float, float, float]:
        return self.pose.rotation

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


def _as_ref(fallback: str | MeshRef | None) -> MeshRef | None:
    return MeshRef(asset=fallback) if isinstance(fallback, str) else fallback


@dataclass(frozen=True)
class ObjectSpec:
    """The manipulated object: its mesh (object frame), stand-in, and point-cloud spacing.

    ``asset``, ``scale``, ``pose`` and ``resolution_m`` are the mesh's own
    fields (:class:`MeshRef`, also as ``mesh``); ``fallback`` is an asset
    name or a mesh entry, used when the mesh needs the STOCS-3D assets and
    none are given.
    """

    asset: Text
    cloud_resolution_m: Positive
    scale: Scale = (1.0, 1.0, 1.0)
    pose: MeshPose = field(default_factory=MeshPose)
    resolution_m: Positive | None = None
    fallback: Text | MeshRef | None = None
    planar_contour: bool = False
    mesh: MeshRef = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _finish_mesh_fields(self)


def _finish_mesh_fields(spec: ObjectSpec | EnvironmentSpec) -> None:
    """Normalise the mesh fields an object and an environment share, and build ``mesh``."""
    object.__setattr__(spec, "scale", _scale3(spec.scale))
    object.__setattr__(spec, "fallback", _as_ref(spec.fallback))
    object.__setattr__(spec, "mesh", MeshRef(spec.asset, spec.scale, spec.pose,
                                             spec.resolution_m))


@dataclass(frozen=True)
class EnvironmentSpec:
    """The environment: its mesh (world frame), stand-in, SDF spacing and workspace box.

    Mesh fields as in :class:`ObjectSpec`. ``bounds`` is the (2, 3) box
    [[xmin, ymin, zmin], [xmax, ymax, zmax]] the SDF is sampled in (None: the
    mesh's padded bounds).
    """

    asset: Text
    sdf_resolution_m: Positive
    scale: Scale = (1.0, 1.0, 1.0)
    pose: MeshPose = field(default_factory=MeshPose)
    resolution_m: Positive | None = None
    fallback: Text | MeshRef | None = None
    bounds: tuple[Vec3, Vec3] | None = None
    mesh: MeshRef = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.bounds is not None and not all(
                hi > lo for lo, hi in zip(*self.bounds, strict=True)):
            raise FieldError("bounds", _BOUNDS_FORM, [list(b) for b in self.bounds])
        _finish_mesh_fields(self)


@dataclass(frozen=True)
class ContactPatch:
    """The manipulator patch: (K, 3) points and as many inward normals, object frame."""

    points: Annotated[tuple[Vec3, ...], Length(min=1)]
    normals: tuple[Vec3, ...]

    def __post_init__(self) -> None:
        k = len(self.points)
        what = f"a list of {k} non-zero normals [nx, ny, nz], one per point"
        if len(self.normals) != k or any(np.linalg.norm(n) < 1e-9 for n in self.normals):
            raise FieldError("normals", what, [list(n) for n in self.normals])


@dataclass(frozen=True)
class OracleThresholds:
    """Oracle thresholds, m: duplicate radius d_min and activity threshold d_max.

    STOCS-3D calls them ``add_threshold`` and ``active_threshold``.
    """

    d_min: NonNegative = 1e-3
    d_max: Positive = 1e-2


@dataclass(frozen=True)
class ThesisFigures:
    """One row of Table 4.1 / 4.2 (None where the table gives nothing)."""

    points: Annotated[int, Bounds(ge=1)] | None = None
    outer_iters: Annotated[int, Bounds(ge=1)] | None = None
    index_points: NonNegative | None = None
    time_s: Positive | None = None


@dataclass(frozen=True)
class StocsTask:
    """One STOCS task of Table 4.1 or 4.2, as data.

    Attributes
    ----------
    name, table, row
        Identifier, ``"4.1"`` or ``"4.2"``, and the thesis' row label
        (default: the name).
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
    manipulator_contact
        (K, 3) manipulator patch, object frame, normals pointing inward
        (also as ``contact_points`` / ``contact_normals``).
    mu_env, mu_mnp, mass
        Friction coefficients and kg.
    com, inertia
        (3,) object frame and (3, 3) about the COM; None: from the mesh
        (uniform density, scaled to ``mass``).
    knots, dt, dynamics
        N = T + 1 knots, step in s, ``"quasi_static"`` or ``"quasi_dynamic"``.
    start_tol, goal_tol
        Box tolerance on every pose coordinate.
    oracle
        Oracle thresholds (also as ``d_min`` / ``d_max``).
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

    name: Text
    table: Table
    object: ObjectSpec
    environment: EnvironmentSpec
    start: tuple[float, ...]
    goal: tuple[float, ...]
    manipulator_contact: ContactPatch
    mu_env: NonNegative
    mu_mnp: NonNegative
    mass: Positive
    row: Text | None = None
    planar: bool = False
    settle: SettleMode = "never"
    com: Vec3 | None = None
    inertia: tuple[Vec3, Vec3, Vec3] | None = None
    knots: Annotated[int, Bounds(ge=2)] = 11
    dt: Positive = 0.1
    dynamics: Dynamics = "quasi_dynamic"
    start_tol: NonNegative = 1e-3
    goal_tol: NonNegative = 1e-3
    oracle: OracleThresholds = field(default_factory=OracleThresholds)
    mu_strategy: MuStrategy = "adaptive"
    proximal_weight: NonNegative | None = None
    thesis: ThesisFigures = field(default_factory=ThesisFigures)
    stand_in: str = ""
    notes: str = ""
    source: str = ""

    def __post_init__(self) -> None:
        n, layout = _POSE_LAYOUT[self.planar]
        for key in ("start", "goal"):
            pose = getattr(self, key)
            if len(pose) != n:
                raise FieldError(key, f"{n} numbers {layout}", list(pose))
            if not self.planar and np.linalg.norm(pose[3:]) < 1e-9:
                raise FieldError(key, f"{n} numbers {layout} with a non-zero quaternion",
                                 list(pose))
        if self.planar and not self.object.planar_contour:
            raise FieldError("object.planar_contour", "true for a planar task (the object "
                             "cloud must lie in the y = 0 plane)", self.object.planar_contour)
        if self.inertia is not None:
            mat = np.asarray(self.inertia)
            if not np.allclose(mat, mat.T, rtol=0, atol=1e-12 + 1e-9 * np.abs(mat).max()) or (
                    np.linalg.eigvalsh(0.5 * (mat + mat.T)).min() <= 0):
                raise FieldError("inertia", "a symmetric positive-definite 3 x 3 matrix (rows)",
                                 [list(r) for r in self.inertia])
        object.__setattr__(self, "row", _text(self.name if self.row is None else self.row))
        for key in ("stand_in", "notes", "source"):
            object.__setattr__(self, key, _text(getattr(self, key)))

    @property
    def contact_points(self) -> tuple[Vec3, ...]:
        return self.manipulator_contact.points

    @property
    def contact_normals(self) -> tuple[Vec3, ...]:
        return self.manipulator_contact.normals

    @property
    def d_min(self) -> float:
        return self.oracle.d_min

    @property
    def d_max(self) -> float:
        return self.oracle.d_max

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


def _assets_root(assets_dir: str | Path | None) -> Path | None:
    raw = assets_dir if assets_dir is not None else os.environ.get(ASSETS_DIR_ENV)
    return Path(raw).expanduser() if raw else None


# -- the file -------------------------------------------------------------------------------


@dataclass(frozen=True)
class _TasksFile:
    tasks: tuple[Any, ...]  # each loaded on its own, so its errors name the task
    version: Literal[1] = 1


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
        the message names the file, the task and the field, e.g. ``tasks file
        stocs_tasks.yaml, task 'plane_box_push', field 'mu_env': expected a
        number >= 0; got 'abc'``.
    """
    import yaml

    p = Path(path) if path is not None else DEFAULT_TASKS_FILE
    where = f"tasks file {p.name if path is None else str(path)}"
    if not p.is_file():
        raise ValueError(f"{where} does not exist; pass the path of a YAML file with a "
                         "'tasks:' list (default: the shipped stocs_tasks.yaml)")
    try:
        data = yaml.safe_load(p.read_text())
    except (yaml.YAMLError, OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{where} is not valid YAML: {exc}") from None
    tasks: list[StocsTask] = []
    seen: dict[str, int] = {}
    for i, raw in enumerate(load_dataclass(_TasksFile, data, where=where).tasks):
        name = raw.get("name") if isinstance(raw, Mapping) else None
        label = repr(name) if isinstance(name, str) and name.strip() else f"#{i + 1}"
        task = load_dataclass(StocsTask, raw, where=f"{where}, task {label}")
        if task.name in seen:
            raise ValueError(f"{where}, task {label}, field 'name': expected a name no other "
                             f"task has; got {task.name!r}, also task #{seen[task.name] + 1}")
        seen[task.name] = i
        tasks.append(task)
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
            close = difflib.get_close_matches(n, list(by_name), n=3)
            hint = f" (did you mean {', '.join(map(repr, close))}?)" if close else ""
            raise ValueError(f"unknown task {n!r}{hint}; pass names from: "
                             f"{', '.join(by_name)} (or 'all', '4.1', '4.2')")
    if not out:
        raise ValueError("no tasks selected; pass at least one task name")
    return list(dict.fromkeys(out))  # drop repeats, keep order
