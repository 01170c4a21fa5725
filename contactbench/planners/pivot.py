"""Nominal trajectories of the Pivot task (thesis section 7.4.1), planned with 2-D STOCS.

"Push the target object against a static block while it is lying on a table
and rotate it 90 degrees so that it stands upright ... we use the STOCS
planner to compute 2D pivoting trajectories, including the desired contact
force between the robot and object at each timestep" (section 7.4.1). This
module sets that problem up for :func:`contactbench.planners.stocs.plan`
(Alg. 4.1 on the MPCC of eqs. 4.8a-d) and returns the plan in the form the
Pivot environment consumes.

Frames
------
Everything is in the BLOCK frame, in the vertical x-z plane (y = 0): the
table top is z = 0; the block occupies x < 0 from z = 0 to ``block_height``,
its face x = 0 is the one the object is pushed against; the object lives at
x > 0. Planar poses are [x, z, theta] with theta counter-clockwise (x right,
z up), i.e. about -y (:func:`~contactbench.geometry.transforms.xz_to_se3`).

The object frame is its mesh's frame with this convention: +z is the axis
that stands vertical at the goal, the base (the face it stands on) is its
lowest z, and the mesh's section by y = 0 is the 2-D profile planned with.
The three objects of the thesis (:data:`OBJECTS`, built by
:func:`pivot_object_mesh`) follow it.

Mechanics
---------
Start (theta = -90 deg): the object lies on the table with its +z axis along
+x, its base flat against the block face and its +x side on the table.
Goal (theta = 0): the object stands on its base, upright, its -x side
against the block face. Turning from one to the other is a +90 deg
(counter-clockwise) rotation: the far end (the top face) rises, the base's
upper edge slides down the block face and its lower edge slides away from
the block along the table by the object's thickness (a ladder standing up).
The object may only roll off that corner, never into the block or the
table; no 90 deg turn the other way stays out of both.

The robot's sticking contact c_mnp (eq. 4.5: push-only, inside the cone
mu_mnp) is one point on the far end face (the top face), pushing along its
inward normal -z. That face is the only one a pusher can keep touching all
the way: lying, it faces away from the block, so the push presses the
object onto the block while the sticking friction lifts the far end (the
torque that stands it up comes from that friction, mu_mnp = 1); upright, it
is the top, and the push holds the object down onto the table and against
the block. The point sits ``contact_offset`` of the half-thickness toward
the object's +x side (below the axis while lying, away from the block when
upright); see :class:`PivotProblem` for the measured choice.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
import trimesh

from contactbench.geometry.assets import make_bottle, make_box, make_extrusion, make_peg
from contactbench.geometry.mesh import as_watertight
from contactbench.geometry.pointcloud import PointCloud
from contactbench.geometry.sdf import SDFGrid, build_sdf
from contactbench.geometry.transforms import quat_to_matrix, xz_to_se3
from contactbench.planners import sip
from contactbench.planners.result import PlanResult
from contactbench.planners.stocs import (
    ComplementaritySchedule,
    ManipulatorContact,
    StocsConfig,
    StocsProblem,
    StocsTrajectory,
    plan,
)

# planar_contour is a geometry routine that lives in the reproduce layer;
# it should move to contactbench.geometry (planners must not import upward).
from contactbench.reproduce.stocs import planar_contour

OBJECTS = ("peg", "box", "bottle")
"""The Pivot objects of thesis Fig. 7.5."""

BOX_EXTENTS_M = (0.06, 0.10, 0.20)
"""The box: 6 cm thick (x), 10 cm deep (y, out of the plane), 20 cm tall (z).

The thesis calls it "a large box" and gives no size. 20 cm tall is as tall
as the mustard bottle, 6 cm thick as the bottle lying on its wide face, so
the three objects span 5 to 20 cm in length; lying, it rests on its
10 x 20 cm face.
"""

PEG_DENSITY = 8000.0
"""kg/m^3 (steel) for the IndustReal peg: 0.102 kg."""

STANDARD_MASS = {"peg": PEG_DENSITY * 1.273129245e-05, "box": 0.3, "bottle": 0.3}
"""Standard masses, kg (thesis Table 7.4 multiplies them by U[0.8, 1.2]).

peg: steel at 8000 kg/m^3 over its 1.2731e-5 m^3 (15.96 mm square, 50 mm
long), 0.102 kg. box: 0.3 kg
(250 kg/m^3, a filled cardboard box). bottle: 0.3 kg (400 kg/m^3, a half
empty mustard bottle; a full YCB 006 bottle is 0.6 kg). The thesis gives
no masses.
"""

STANDARD_MU_ENV = 0.5
"""Object vs table and block: the thesis' 2-D STOCS experiments use 0.5 (ch. 4)."""

STANDARD_MU_MNP = 1.0
"""Finger vs object: the thesis' STOCS default."""

ACTIVE_FORCE_N = 1e-3
"""An environment index point counts as a contact in :class:`PivotPlan` above this force."""

GRAVITY = 9.81


# -- geometry (cached) -----------------------------------------------------------------


def pivot_object_mesh(name: str) -> trimesh.Trimesh:
    """The named object's mesh in the Pivot object frame (a fresh copy).

    peg: ``make_peg("rect", 16)``, 16 x 16 x 50 mm; box: :data:`BOX_EXTENTS_M`;
    bottle: ``make_bottle()`` turned 90 deg about z so that its 6 cm depth
    lies along x, i.e. it lies on its wide face and the y = 0 section is its
    6 cm profile with the shoulders, neck and cap. All have the base centre
    at the origin and +z up when standing.
    """
    return _object_mesh(_check_name(name)).copy()


@functools.lru_cache(maxsize=8)
def _object_mesh(name: str) -> trimesh.Trimesh:
    if name == "peg":
        return make_peg("rect", 16)
    if name == "box":
        return make_box(BOX_EXTENTS_M)
    mesh = make_bottle()
    mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 0, 1]))
    return mesh


def _check_name(name: object) -> str:
    if not isinstance(name, str) or name not in OBJECTS:
        raise ValueError(f"object must be one of {', '.join(map(repr, OBJECTS))} or a "
                         f"trimesh.Trimesh; got {name!r}")
    return name


@functools.lru_cache(maxsize=16)
def environment_sdf(block_height: float, resolution: float = 0.002,
                    reach: float = 0.30) -> SDFGrid:
    """SDF of the table and the block in the block frame, cached per process.

    The scene is an extrusion along y of an L-shaped profile: the table slab
    (z in [-0.05, 0]) and the block (x in [-0.1, 0], z up to
    ``block_height``). The grid covers x, z in [-0.04, reach] and |y| <= 2
    corners (planar STOCS only queries y = 0) with corners on x = 0 and z = 0, so the
    two faces are sampled exactly. It depends only on these three numbers,
    hence the in-process cache: every env reset reuses it.

    Parameters
    ----------
    block_height, resolution, reach
        m.
    """
    res = float(resolution)
    far = reach + 0.1
    profile = np.array([[-0.1, -0.05], [far, -0.05], [far, 0.0], [0.0, 0.0],
                        [0.0, block_height], [-0.1, block_height]])
    scene = make_extrusion(profile, length=0.2)
    lo = -math.ceil(0.04 / res) * res
    hi = math.ceil(reach / res) * res
    band = 2 * res  # planar STOCS queries y = 0 only
    bounds = np.array([[lo, -band, lo], [hi, band, hi]])
    # No disk cache: a build takes ~0.2 s, and env resets should not write files.
    return build_sdf(scene, res, bounds=bounds, cache=False)


@dataclass(frozen=True, eq=False)
class _ObjectModel:
    """What planar STOCS needs of the object (derived from the mesh once)."""

    cloud: PointCloud
    com: np.ndarray  # (3,) object frame
    unit_inertia: np.ndarray  # (3, 3) about the COM per kg
    length: float  # extent along z, m
    thickness: float  # extent along x of the y = 0 section, m
    x_range: tuple[float, float]  # of the section


@functools.lru_cache(maxsize=16)
def _named_model(name: str, resolution: float) -> _ObjectModel:
    return _model(_object_mesh(name), resolution)


def _model(mesh: trimesh.Trimesh, resolution: float) -> _ObjectModel:
    cloud = planar_contour(mesh, resolution)
    p = cloud.points
    return _ObjectModel(
        cloud=cloud, com=np.asarray(mesh.center_mass, dtype=float),
        unit_inertia=np.asarray(mesh.moment_inertia, dtype=float) / mesh.volume,
        length=float(p[:, 2].max() - p[:, 2].min()),
        thickness=float(p[:, 0].max() - p[:, 0].min()),
        x_range=(float(p[:, 0].min()), float(p[:, 0].max())))


def _top_point(mesh: trimesh.Trimesh, x: float) -> tuple[np.ndarray, np.ndarray]:
    """Highest point of the y = 0 section at abscissa x and its inward normal (object frame)."""
    lines, faces = trimesh.intersections.mesh_plane(
        mesh, plane_normal=[0.0, 1.0, 0.0], plane_origin=[0.0, 0.0, 0.0], return_faces=True)
    a, b = lines[:, 0], lines[:, 1]
    span = (np.minimum(a[:, 0], b[:, 0]) <= x) & (np.maximum(a[:, 0], b[:, 0]) >= x)
    dx = b[:, 0] - a[:, 0]
    s = np.where(np.abs(dx) > 1e-12, (x - a[:, 0]) / np.where(dx == 0, 1.0, dx), 0.5)
    z = a[:, 2] + s * (b[:, 2] - a[:, 2])
    z = np.where(span, z, -np.inf)
    i = int(np.argmax(z))
    n = np.asarray(mesh.face_normals[faces[i]], dtype=float).copy()
    n[1] = 0.0
    return np.array([x, 0.0, z[i]]), -n / np.linalg.norm(n)


def touching_pose(points: np.ndarray, theta: float) -> np.ndarray:
    """(3,) [x, z, theta]: the object turned by theta, resting on the table against the block.

    points : (N, 3) object frame, y = 0. The block face and the table are
    planes, so the pose that makes the lowest point touch z = 0 and the
    point nearest the block touch x = 0 is exact.
    """
    c, s = math.cos(theta), math.sin(theta)
    wx = points[:, 0] * c - points[:, 2] * s
    wz = points[:, 0] * s + points[:, 2] * c
    return np.array([-wx.min(), -wz.min(), theta])


# -- the problem -------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PivotProblem:
    """One Pivot plan request (thesis section 7.4.1), in the block frame.

    Attributes
    ----------
    object
        ``"peg"``, ``"box"`` or ``"bottle"`` (:func:`pivot_object_mesh`), or a
        watertight ``trimesh.Trimesh`` in the object-frame convention of the
        module docstring (+z upright, base lowest, profile at y = 0).
    mass
        kg; None takes :data:`STANDARD_MASS` of a named object (required
        for a mesh). Inertia follows from the mesh at uniform density.
    mu_env
        Friction object vs table and block (default :data:`STANDARD_MU_ENV`).
    mu_mnp
        Friction finger vs object, > 0 (default 1.0, the thesis' value).
    block_height
        m. 8 cm: taller than every object's lying thickness (1.6 cm peg,
        6 cm box and bottle), so the base's upper edge slides down the
        block face and never meets its top edge.
    knots, dt
        N = T + 1 knots and the step, s (thesis / STOCS-3D: 11 and 0.1, a
        1 s pivot).
    cloud_resolution
        Spacing of the 2-D contour cloud, m; None: 2 mm for the peg (64
        points), 4 mm for the box and bottle (about 130 and 110 points).
    sdf_resolution
        Environment SDF grid spacing, m (2 mm, as the thesis' 2-D tasks).
    contact_offset
        Where c_mnp sits on the top face: abscissa ``contact_offset *
        thickness / 2`` in the object frame (+1 the +x edge, the table side
        while lying). 0.8: measured more reliable than the centre (see the
        module's reliability notes in :func:`plan_pivot`).
    start_tol, goal_tol
        Box tolerance on x, z and theta at the first / last knot (STOCS-3D
        1e-3: at most 4e-3 rad off upright).
    time_limit
        Seconds for the whole STOCS run before it stops with TIMEOUT.
    """

    object: str | trimesh.Trimesh = "peg"
    mass: float | None = None
    mu_env: float = STANDARD_MU_ENV
    mu_mnp: float = STANDARD_MU_MNP
    block_height: float = 0.08
    knots: int = 11
    dt: float = 0.1
    cloud_resolution: float | None = None
    sdf_resolution: float = 0.001
    contact_offset: float = 0.8
    start_tol: float = 1e-3
    goal_tol: float = 1e-3
    time_limit: float = 60.0
    _mesh: trimesh.Trimesh = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if isinstance(self.object, trimesh.Trimesh):
            try:
                mesh = as_watertight(self.object.copy())
            except ValueError as exc:
                raise ValueError(f"object mesh must be a watertight solid: {exc}") from None
            lo, hi = mesh.bounds
            if not (lo[1] < 0 < hi[1]):
                raise ValueError("object mesh must cross the plane y = 0 (its section there "
                                 "is the 2-D profile); move it so that y = 0 cuts it")
            if self.mass is None:
                raise ValueError("mass is required (kg) for an object given as a mesh; pass "
                                 "mass=... or a named object")
        else:
            mesh = _object_mesh(_check_name(self.object))
        object.__setattr__(self, "_mesh", mesh)
        if self.mass is not None:
            self._check_number("mass", self.mass, positive=True)
        self._check_number("mu_env", self.mu_env)
        self._check_number("mu_mnp", self.mu_mnp, positive=True)
        self._check_number("block_height", self.block_height, positive=True)
        self._check_number("dt", self.dt, positive=True)
        self._check_number("sdf_resolution", self.sdf_resolution, positive=True)
        if self.cloud_resolution is not None:
            self._check_number("cloud_resolution", self.cloud_resolution, positive=True)
        for name in ("start_tol", "goal_tol", "time_limit"):
            self._check_number(name, getattr(self, name), positive=True)
        if (isinstance(self.knots, bool) or not isinstance(self.knots, int | np.integer)
                or self.knots < 3):
            raise ValueError(f"knots must be an integer >= 3; got {self.knots!r}")
        off = self.contact_offset
        if (isinstance(off, bool) or not isinstance(off, int | float | np.floating)
                or not -0.95 <= off <= 0.95):
            raise ValueError("contact_offset must be in [-0.95, 0.95] (a fraction of the "
                             f"half-thickness from the top face's centre); got "
                             f"{self.contact_offset!r}")
        thick = float(mesh.bounds[1, 0] - mesh.bounds[0, 0])
        if self.block_height <= thick:
            raise ValueError(f"block_height must exceed the object's lying thickness "
                             f"{thick:.3g} m; got {self.block_height!r}")
        if mesh.bounds[1, 2] - mesh.bounds[0, 2] > 0.5:
            raise ValueError("object is longer than 0.5 m along z; pass a mesh in metres")

    @staticmethod
    def _check_number(name: str, value: object, positive: bool = False) -> None:
        ok = (not isinstance(value, bool) and isinstance(value, int | float | np.floating)
              and math.isfinite(value) and (value > 0 if positive else value >= 0))
        if not ok:
            raise ValueError(f"{name} must be a finite number {'> 0' if positive else '>= 0'}; "
                             f"got {value!r}")

    @property
    def mesh(self) -> trimesh.Trimesh:
        """The object's mesh in the object frame the poses refer to (do not modify)."""
        return self._mesh

    @property
    def object_mass(self) -> float:
        """kg: ``mass`` or the named object's standard mass."""
        return float(STANDARD_MASS[self.object] if self.mass is None else self.mass)

    @property
    def resolution(self) -> float:
        """The contour spacing in use, m."""
        if self.cloud_resolution is not None:
            return float(self.cloud_resolution)
        return 0.002 if self.object == "peg" else 0.004


# -- the plan ----------------------------------------------------------------------------


@dataclass(frozen=True)
class PivotSample:
    """The plan at query times (batch shape B of the times given).

    Attributes
    ----------
    time : (*B,) s, clipped to the plan's span
    pose : (*B, 7) object pose [x, y, z, qx, qy, qz, qw], block frame
    pose_planar : (*B, 3) [x, z, theta]
    robot_point : (*B, 3) the robot's contact point, block frame
    robot_force : (*B, 3) force the robot applies on the object, block frame, N
    """

    time: np.ndarray
    pose: np.ndarray
    pose_planar: np.ndarray
    robot_point: np.ndarray
    robot_force: np.ndarray


@dataclass(frozen=True)
class PivotPlan:
    """A planned pivot, per knot t = 0..N-1, in the block frame (section 4.3.1 outputs).

    Attributes
    ----------
    times : (N,) s
    poses : (N, 7) float64, object poses q_t [x, y, z, qx, qy, qz, qw], y = 0
    poses_planar : (N, 3) float64, [x, z, theta], theta about -y
    robot_points : (N, 3) float64, the robot's contact point c_mnp, block frame
    robot_point_object : (3,) float64, c_mnp in the object frame
    robot_normal_object : (3,) float64, unit, object frame, pointing into the
        object (the push direction)
    robot_forces : (N, 3) float64, force u_t the robot applies on the object,
        block frame, N; push-only: robot_forces[t] . R_t n > 0
    env_points : list of N (M_t, 3) float64, object-environment contacts y_t
        (index points carrying more than :data:`ACTIVE_FORCE_N`), block frame
    env_forces : list of N (M_t, 3) float64, the environment's forces z_t on
        the object at ``env_points``, N
    stocs : StocsTrajectory
        Everything STOCS returned (velocities, all index points, object frame).
    """

    times: np.ndarray
    poses: np.ndarray
    poses_planar: np.ndarray
    robot_points: np.ndarray
    robot_point_object: np.ndarray
    robot_normal_object: np.ndarray
    robot_forces: np.ndarray
    env_points: list[np.ndarray]
    env_forces: list[np.ndarray]
    stocs: StocsTrajectory

    @property
    def duration(self) -> float:
        """s, from the first to the last knot."""
        return float(self.times[-1] - self.times[0])

    def at(self, t: float | np.ndarray) -> PivotSample:
        """The plan at time(s) t (scalar or array), for control rates finer than dt.

        The planar pose is interpolated linearly in [x, z, theta], which for
        a rotation about one axis is exactly slerp of the quaternions; the
        robot point is c_mnp carried by that pose (it sticks to the object,
        eq. 4.5); the force is interpolated linearly between knots. Times
        outside [times[0], times[-1]] are clipped. At a knot time it returns
        the knot's values.
        """
        tq = np.clip(np.asarray(t, dtype=np.float64), self.times[0], self.times[-1])
        if not np.all(np.isfinite(tq)):
            raise ValueError(f"t must be finite times in s; got {t!r}")
        flat = tq.reshape(-1)
        planar = np.stack([np.interp(flat, self.times, self.poses_planar[:, j])
                           for j in range(3)], axis=-1)
        force = np.stack([np.interp(flat, self.times, self.robot_forces[:, j])
                          for j in range(3)], axis=-1)
        pose = xz_to_se3(planar)
        point = np.einsum("nij,j->ni", quat_to_matrix(pose[:, 3:]),
                          self.robot_point_object) + pose[:, :3]
        # Exact knot values at knot times (interp and rotation round-off aside).
        k = np.searchsorted(self.times, flat)
        hit = (k < len(self.times)) & (self.times[np.minimum(k, len(self.times) - 1)] == flat)
        kk = k[hit]
        pose[hit], planar[hit] = self.poses[kk], self.poses_planar[kk]
        point[hit], force[hit] = self.robot_points[kk], self.robot_forces[kk]
        shape = tq.shape
        return PivotSample(time=tq, pose=pose.reshape(*shape, 7),
                           pose_planar=planar.reshape(*shape, 3),
                           robot_point=point.reshape(*shape, 3),
                           robot_force=force.reshape(*shape, 3))


# -- planning ----------------------------------------------------------------------------


def stocs_problem(problem: PivotProblem) -> StocsProblem:
    """The planar :class:`StocsProblem` of a pivot (section 4.3.1 inputs).

    Start and goal touch the table and the block exactly
    (:func:`touching_pose`), at theta = -90 and 0 deg; c_mnp is one point on
    the top face (see the module docstring).
    """
    p = problem
    if isinstance(p.object, str):
        model = _named_model(p.object, p.resolution)
    else:
        model = _model(p.mesh, p.resolution)
    reach = max(0.30, math.ceil((model.length + 0.06) / 0.05) * 0.05)
    sdf = environment_sdf(float(p.block_height), float(p.sdf_resolution), reach)
    x0, x1 = model.x_range
    centre, half = 0.5 * (x0 + x1), 0.5 * (x1 - x0)
    point, normal = _top_point(p.mesh, centre + p.contact_offset * half)
    mass = p.object_mass
    pts = model.cloud.points
    return StocsProblem(
        cloud=model.cloud, env_sdf=sdf, mass=mass, com=model.com,
        inertia=model.unit_inertia * mass, mu_env=float(p.mu_env), mu_mnp=float(p.mu_mnp),
        contact=ManipulatorContact(point[None], normal[None]),
        start=touching_pose(pts, -np.pi / 2), goal=touching_pose(pts, 0.0),
        knots=int(p.knots), dt=float(p.dt), dynamics="quasi_dynamic", planar=True,
        friction_edges=2, start_tol=float(p.start_tol), goal_tol=float(p.goal_tol))


def default_config(problem: PivotProblem) -> StocsConfig:
    """STOCS settings for a pivot (deviations from the thesis' defaults measured, see below)."""
    return StocsConfig(
        oracle=sip.OracleConfig(kind="mvo"),
        complementarity=ComplementaritySchedule(tau_0=1e-4, rho=0.1, tau_min=1e-6),
        exchange=sip.ExchangeConfig(time_limit=float(problem.time_limit)))


def plan_pivot(problem: PivotProblem, cfg: StocsConfig | None = None,
               ) -> PlanResult[PivotPlan]:
    """Plan the pivot with STOCS (Alg. 4.1) and check it on the full contour.

    Parameters
    ----------
    problem
        The request; geometry (contour cloud, environment SDF) is cached per
        process, so repeated calls only pay for the optimisation.
    cfg
        STOCS settings; None: :func:`default_config`.

    Returns
    -------
    PlanResult[PivotPlan]
        SUCCESS only when STOCS converged and its independent checker passed
        (penetration <= 1 mm, balance, cones, complementarity, start / goal);
        otherwise INFEASIBLE, NOT_CONVERGED or TIMEOUT with the checker's and
        the exchange's diagnostics (a trajectory is still attached when
        STOCS produced one). Never raises for a planning failure.
    """
    cfg = cfg or default_config(problem)
    sp = stocs_problem(problem)
    res = plan(sp, cfg)
    stats = {**res.stats, "object": problem.object if isinstance(problem.object, str)
             else "mesh", "mass": problem.object_mass, "mu_env": float(problem.mu_env)}
    if res.trajectory is None:
        return PlanResult(res.status, None, stats, res.diagnostics)
    return PlanResult(res.status, _to_plan(sp, res.trajectory), stats, res.diagnostics)


def _to_plan(sp: StocsProblem, traj: StocsTrajectory) -> PivotPlan:
    poses = traj.poses
    rots = quat_to_matrix(poses[:, 3:])
    # theta from the rotation (about -y): R[2, 0] = sin(theta), R[0, 0] = cos(theta).
    theta = np.arctan2(rots[:, 2, 0], rots[:, 0, 0])
    planar = np.stack([poses[:, 0], poses[:, 2], theta], axis=1)
    env_pts, env_f = [], []
    for t in range(len(poses)):
        f = traj.contact_forces[t]
        keep = np.linalg.norm(f, axis=1) > ACTIVE_FORCE_N if len(f) else np.zeros(0, bool)
        env_pts.append(traj.contact_points[t][keep] @ rots[t].T + poses[t, :3])
        env_f.append(f[keep].copy())
    return PivotPlan(
        times=traj.times.copy(), poses=poses.copy(), poses_planar=planar,
        robot_points=traj.manipulator_points[:, 0].copy(),
        robot_point_object=sp.contact.points[0].copy(),
        robot_normal_object=sp.contact.normals[0].copy(),
        robot_forces=traj.manipulator_forces[:, 0].copy(), env_points=env_pts,
        env_forces=env_f, stocs=traj)


__all__ = [
    "ACTIVE_FORCE_N",
    "BOX_EXTENTS_M",
    "OBJECTS",
    "STANDARD_MASS",
    "STANDARD_MU_ENV",
    "STANDARD_MU_MNP",
    "PivotPlan",
    "PivotProblem",
    "PivotSample",
    "default_config",
    "environment_sdf",
    "pivot_object_mesh",
    "plan_pivot",
    "stocs_problem",
    "touching_pose",
]
