"""The STOCS tasks file: its typed schema, and the problems its tasks build.

Each dataclass below is one level of ``stocs_tasks.yaml``, field for field;
:func:`~contactbench.reproduce.stocs.tasks_file.load_tasks` reads a file
through :func:`contactbench.typed.load_dataclass`,
so an unknown key, a missing one or a wrong type is an error that names the
file, the task and the field. Rules between fields (pose length, inertia,
bounds) are checked in ``__post_init__``. README.md ("STOCS tasks file")
documents the schema field by field.

Versions: the file's top-level ``version`` is :data:`TASKS_FILE_VERSION` (2).
A file without one is version 1, read as before: its ``start_tol`` /
``goal_tol`` become ``relaxation: {start, goal}``; a version 2 file refuses
the old names and says what to write instead.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Annotated, Literal, get_args

import numpy as np
import trimesh

from contactbench.geometry import MeshError, build_sdf, get_mesh, surface_points
from contactbench.geometry.assets import ASSETS_DIR_ENV
from contactbench.geometry.pointcloud import planar_contour
from contactbench.geometry.transforms import quat_to_matrix
from contactbench.planners.stocs import ManipulatorContact, MuStrategy, StocsProblem
from contactbench.reproduce.stocs.settle import rest_pose, rest_pose_planar, settle_pose
from contactbench.typed import Bounds, FieldError, Length

DEFAULT_TASKS_FILE = Path(__file__).with_name("stocs_tasks.yaml")
TASKS_FILE_VERSION = 2
"""The tasks-file schema this module writes and reads (it also reads version 1)."""
USER_TABLE = "user"
"""What :func:`select_tasks` calls the tasks that belong to no thesis table."""

Table = Literal["4.1", "4.2"]
SettleMode = Literal["never", "always", "fallback", "rest"]
Dynamics = Literal["quasi_static", "quasi_dynamic"]
TABLES: tuple[str, ...] = get_args(Table)
SETTLE_MODES: tuple[str, ...] = get_args(SettleMode)

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]
Surface = Literal["auto", "closed", "open"]
SupportSide = Literal["+x", "-x", "+y", "-y", "+z", "-z"]
Positive = Annotated[float, Bounds(gt=0)]
NonNegative = Annotated[float, Bounds(ge=0)]
Text = Annotated[str, Length(min=1)]
Scale = Positive | tuple[Positive, Positive, Positive]

_POSE_LAYOUT = {True: (3, "[x, z, theta]"), False: (7, "[x, y, z, qx, qy, qz, qw]")}
_BOUNDS_FORM = "[[xmin, ymin, zmin], [xmax, ymax, zmax]] with max > min"
_LINEAR_FORM = ("a non-singular 3 x 3 matrix (rows) [[a, b, c], [d, e, f], [g, h, i]] "
                "(smallest singular value > 1e-9 times the largest)")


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
    linear
        (3, 3) matrix (rows) applied after ``scale`` and before ``pose``
        (shear, reflection, any non-singular map); None: identity. The mass
        properties are computed from the transformed mesh.
    pose
        Placement applied after scaling and ``linear``.
    resolution_m
        Overrides the owning spec's cloud / SDF resolution for this mesh
        (a stand-in may need another spacing to match the thesis' point count).
    """

    asset: Text
    scale: Scale = (1.0, 1.0, 1.0)
    linear: Mat3 | None = None
    pose: MeshPose = field(default_factory=MeshPose)
    resolution_m: Positive | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "scale", _scale3(self.scale))
        _check_linear(self.linear)

    @property
    def translation(self) -> tuple[float, float, float]:
        return self.pose.translation

    @property
    def rotation(self) -> tuple[float, float, float, float]:
        return self.pose.rotation

    @property
    def needs_assets_dir(self) -> bool:
        return self.asset.startswith("stocs3d:")

    def load(self, assets_dir: Path | None = None, allow_open: bool = False,
             ) -> trimesh.Trimesh:
        """The mesh, scaled and placed (a fresh copy); ``allow_open``: an open scan stays open."""
        mesh = get_mesh(self.asset, assets_dir=assets_dir, allow_open=allow_open)
        if self.scale != (1.0, 1.0, 1.0):
            mesh.apply_transform(np.diag([*self.scale, 1.0]))
        if self.linear is not None:
            tf = np.eye(4)
            tf[:3, :3] = self.linear
            mesh.apply_transform(tf)  # trimesh reverses the faces of a reflection
        if self.translation != (0.0, 0.0, 0.0) or self.rotation != (0.0, 0.0, 0.0, 1.0):
            tf = np.eye(4)
            tf[:3, :3] = quat_to_matrix(np.asarray(self.rotation))
            tf[:3, 3] = self.translation
            mesh.apply_transform(tf)
        return mesh


def _check_linear(linear: Sequence[Sequence[float]] | None) -> None:
    if linear is None:
        return
    sv = np.linalg.svd(np.asarray(linear, dtype=float), compute_uv=False)
    if not sv[-1] > 1e-9 * sv[0]:
        raise FieldError("linear", _LINEAR_FORM, [list(r) for r in linear])


def _as_ref(fallback: str | MeshRef | None) -> MeshRef | None:
    return MeshRef(asset=fallback) if isinstance(fallback, str) else fallback


@dataclass(frozen=True)
class ObjectSpec:
    """The manipulated object: its mesh (object frame), stand-in, and point-cloud spacing.

    ``asset``, ``scale``, ``linear``, ``pose`` and ``resolution_m`` are the
    mesh's own fields (:class:`MeshRef`, also as ``mesh``); ``fallback`` is
    an asset name or a mesh entry, used when the mesh needs the STOCS-3D
    assets and none are given (only then is the task's geometry a stand-in).
    """

    asset: Text
    cloud_resolution_m: Positive
    scale: Scale = (1.0, 1.0, 1.0)
    linear: Mat3 | None = None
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
    object.__setattr__(spec, "mesh", MeshRef(asset=spec.asset, scale=spec.scale,
                                             linear=spec.linear, pose=spec.pose,
                                             resolution_m=spec.resolution_m))


@dataclass(frozen=True)
class EnvironmentSpec:
    """The environment: its mesh (world frame), stand-in, SDF spacing and workspace box.

    Mesh fields as in :class:`ObjectSpec`. ``bounds`` is the (2, 3) box
    [[xmin, ymin, zmin], [xmax, ymax, zmax]] the SDF is sampled in (None: the
    mesh's padded bounds). ``surface`` and ``support_side`` choose how the
    SDF is signed (:func:`contactbench.geometry.build_sdf`): ``"auto"``
    signs a closed (or repairable) mesh as a solid and an open scan by its
    winding number; ``"open"`` with a ``support_side`` (``"+z"`` for a floor
    or terrain) by the side objects rest on.
    """

    asset: Text
    sdf_resolution_m: Positive
    scale: Scale = (1.0, 1.0, 1.0)
    linear: Mat3 | None = None
    pose: MeshPose = field(default_factory=MeshPose)
    resolution_m: Positive | None = None
    fallback: Text | MeshRef | None = None
    bounds: tuple[Vec3, Vec3] | None = None
    surface: Surface = "auto"
    support_side: SupportSide | None = None
    mesh: MeshRef = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.support_side is not None and self.surface != "open":
            raise FieldError("support_side", 'no support_side, or surface: "open" with it '
                             "(a support side signs an open surface)", self.support_side)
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
class Relaxation:
    """How far the first and last knots may be from ``start`` and ``goal``.

    A box tolerance on every pose coordinate: metres on positions, and on
    the quaternion's components (3-D) or on theta in radians (planar).
    """

    start: NonNegative = 1e-3
    goal: NonNegative = 1e-3


@dataclass(frozen=True)
class ThesisFigures:
    """One row of Table 4.1 / 4.2 (None where the table gives nothing)."""

    points: Annotated[int, Bounds(ge=1)] | None = None
    outer_iters: Annotated[int, Bounds(ge=1)] | None = None
    index_points: NonNegative | None = None
    time_s: Positive | None = None

    @property
    def given(self) -> bool:
        """True if any figure is given."""
        return any(v is not None for v in (self.points, self.outer_iters, self.index_points,
                                           self.time_s))


@dataclass(frozen=True, kw_only=True)
class StocsTask:
    """One STOCS task, of Table 4.1 or 4.2 or a user's own, as data.

    Attributes
    ----------
    name, table, row
        Identifier; ``"4.1"`` or ``"4.2"``, or None for a user task that
        belongs to no thesis table (it may not give ``thesis`` figures); and
        the row label (default: the name).
    object, environment
        Geometry (see :class:`ObjectSpec`, :class:`EnvironmentSpec`).
    planar
        2-D task in the x-z plane; poses are then [x, z, theta].
    start, goal
        (7,) [x, y, z, qx, qy, qz, qw] or, planar, (3,) [x, z, theta].
    state_bounds
        (2, 3) box [[xmin, ymin, zmin], [xmax, ymax, zmax]] on the object
        frame's origin (world frame) at every knot, the planner's
        ``position_bounds`` (planar: only x and z are used); start and goal
        must lie in it. None: unbounded.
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
    relaxation
        Box tolerance on every pose coordinate of the first / last knot
        (:class:`Relaxation`; also as ``start_tol`` / ``goal_tol``, the
        version 1 names).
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
    table: Table | None = None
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
    state_bounds: tuple[Vec3, Vec3] | None = None
    settle: SettleMode = "never"
    com: Vec3 | None = None
    inertia: tuple[Vec3, Vec3, Vec3] | None = None
    knots: Annotated[int, Bounds(ge=2)] = 11
    dt: Positive = 0.1
    dynamics: Dynamics = "quasi_dynamic"
    relaxation: Relaxation = field(default_factory=Relaxation)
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
        if self.state_bounds is not None:
            self._check_state_bounds()
        if self.table is None and self.thesis.given:
            raise FieldError("thesis", "no thesis figures on a task with no table (set "
                             "table: '4.1' or '4.2', or leave thesis out)",
                             asdict(self.thesis))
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

    def _check_state_bounds(self) -> None:
        lo, hi = (np.asarray(b, dtype=float) for b in self.state_bounds)
        box = [list(b) for b in self.state_bounds]
        if not np.all(hi > lo):
            raise FieldError("state_bounds", _BOUNDS_FORM, box)
        # Planar poses are [x, z, theta]; the box's y range is not used.
        cols = [0, 2] if self.planar else [0, 1, 2]
        for key in ("start", "goal"):
            pose = getattr(self, key)
            pos = np.array([pose[0], 0.0, pose[1]]) if self.planar else np.asarray(pose[:3])
            if not np.all((lo[cols] <= pos[cols]) & (pos[cols] <= hi[cols])):
                raise FieldError(key, f"a position inside state_bounds {box} (or widen "
                                 "state_bounds)", list(pose))

    @property
    def start_tol(self) -> float:
        return self.relaxation.start

    @property
    def goal_tol(self) -> float:
        return self.relaxation.goal

    @property
    def is_user_task(self) -> bool:
        """True for a task of no thesis table."""
        return self.table is None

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
        or ``$CONTACTBENCH_ASSETS_DIR``), its fallback otherwise. The task
        uses a stand-in exactly when a fallback replaces a requested mesh: a
        mesh the file asks for (a path, a ``pybullet:`` or procedural name)
        is what the user chose, not a stand-in.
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
        replaced = chosen[0] is not self.object.mesh or chosen[1] is not self.environment.mesh
        return chosen[0], chosen[1], replaced

    def uses_stand_in(self, assets_dir: str | Path | None = None) -> bool:
        """True if a fallback replaces a mesh of this task (see :meth:`meshes_used`)."""
        return self.meshes_used(assets_dir)[2]

    def thesis_geometry(self, assets_dir: str | Path | None = None) -> bool | None:
        """Whether the thesis' own meshes are built: both are STOCS-3D scans.

        None for a user task (no thesis to compare with); False where either
        mesh is not a scan: a fallback, or a procedural mesh for one the
        thesis did not publish.
        """
        if self.is_user_task:
            return None
        obj, env, _ = self.meshes_used(assets_dir)
        return obj.needs_assets_dir and env.needs_assets_dir

    def build(self, assets_dir: str | Path | None = None) -> tuple[StocsProblem, dict]:
        """Meshes, cloud, SDF (disk-cached by :func:`build_sdf`) and the problem.

        Returns
        -------
        problem
            The :class:`StocsProblem`.
        info
            ``stand_in`` (bool: a fallback replaced a mesh),
            ``thesis_geometry`` (see :meth:`thesis_geometry`),
            ``object_asset``, ``environment_asset``, ``setup_s`` and the
            settled ``start`` / ``goal``.

        Raises
        ------
        MeshError
            A mesh that cannot be closed (:mod:`contactbench.geometry.mesh`).
        ValueError
            Any other geometry that cannot be built (unknown asset, missing
            file, a planar cloud off the plane, ...).
        """
        t0 = time.perf_counter()
        root = _assets_root(assets_dir)
        obj_ref, env_ref, stand_in = self.meshes_used(assets_dir)
        obj = obj_ref.load(root if obj_ref.needs_assets_dir else None)
        env = env_ref.load(root if env_ref.needs_assets_dir else None,
                           allow_open=self.environment.surface != "closed")
        res = obj_ref.resolution_m or self.object.cloud_resolution_m
        cloud = planar_contour(obj, res) if self.object.planar_contour else surface_points(
            obj, res, seed=0)
        if self.planar and np.abs(cloud.points[:, 1]).max() > 1e-9:
            raise ValueError(f"task {self.name!r}: planar tasks need the object cloud in the "
                             "y = 0 plane; set object.planar_contour: true")
        bounds = None if self.environment.bounds is None else np.asarray(self.environment.bounds)
        try:
            sdf = build_sdf(env, env_ref.resolution_m or self.environment.sdf_resolution_m,
                            bounds=bounds, surface=self.environment.surface,
                            support_side=self.environment.support_side)
        except MeshError as exc:  # say which mesh: a tasks file names several
            raise MeshError(f"environment mesh {env_ref.asset!r}: {exc}") from exc
        com, inertia = self._mass_properties(obj)
        start, goal = np.asarray(self.start, float), np.asarray(self.goal, float)
        if self.settle == "rest":
            rest = rest_pose_planar if self.planar else rest_pose
            start = rest(cloud.points, sdf, start, com)
            goal = rest(cloud.points, sdf, goal, com)
        elif self.settle == "always" or (self.settle == "fallback" and stand_in):
            start = settle_pose(cloud.points, sdf, start, self.planar)
            goal = settle_pose(cloud.points, sdf, goal, self.planar)
        problem = StocsProblem(
            cloud=cloud, env_sdf=sdf, mass=self.mass, com=com, inertia=inertia,
            mu_env=self.mu_env, mu_mnp=self.mu_mnp,
            contact=ManipulatorContact(np.asarray(self.contact_points),
                                       np.asarray(self.contact_normals)),
            start=start, goal=goal, knots=self.knots, dt=self.dt, dynamics=self.dynamics,
            planar=self.planar, friction_edges=2 if self.planar else 6,
            start_tol=self.start_tol, goal_tol=self.goal_tol,
            position_bounds=None if self.state_bounds is None else np.asarray(
                self.state_bounds, dtype=float))
        info = {"stand_in": stand_in, "thesis_geometry": self.thesis_geometry(assets_dir),
                "object_asset": obj_ref.asset,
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
