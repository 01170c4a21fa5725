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
The other way round (top against the block, base outwards) would end with
the pushed face, the base, under the object on the table, so the base is
the end that starts against the block.

The robot's sticking contact c_mnp (eq. 4.5: push-only, inside the cone
mu_mnp) is one point on the far end face, the top, pushing along the
surface's inward normal there (-z on a flat top). It is the only face a
pusher can keep touching all the way:
lying, it faces away from the block, and the push presses the object onto
the block while the sticking friction (mu_mnp = 1) lifts the far end, which
is the torque that stands it up; upright, it is the top, and the push holds
the object on the table and against the block. Along that face the point
sits at ``contact_offset`` of the half-thickness from the axis, positive
towards the object's +x side (the table side while lying, away from the
block when upright); see :data:`DEFAULT_CONTACT_OFFSET`.

Thesis equations
----------------
Start and goal are the box constraints of eq. 4.7b (``start_tol``,
``goal_tol``); the pose, force and velocity bounds are eq. 4.2; each
environment index point gets the distance complementarity of eq. 4.3 (phi
from the block-and-table SDF), the polyhedral cone of eq. 4.4 (mu_env, two
edges in 2-D) and the sliding complementarity of eq. 4.7e; c_mnp the
push-only cone of eq. 4.5; every knot the quasi-dynamic balance of eq. 4.6
and backward Euler, eq. 4.7d; the finite MPCC is eq. 4.8, solved by the
exchange loop of Alg. 4.1 (:func:`contactbench.planners.stocs.plan`).
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
import trimesh

from contactbench.geometry.assets import make_bottle, make_box, make_extrusion, make_peg
from contactbench.geometry.mesh import as_watertight
from contactbench.geometry.pointcloud import PointCloud, planar_contour
from contactbench.geometry.sdf import SDFGrid, build_sdf
from contactbench.geometry.transforms import quat_to_matrix, transform_points, xz_to_se3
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

STANDARD_MASS = {"peg": PEG_DENSITY * float(make_peg("rect", 16).volume), "box": 0.3,
                 "bottle": 0.3}
"""Standard masses, kg (thesis Table 7.4 multiplies them by U[0.8, 1.2]).

peg: steel at 8000 kg/m^3 over its 1.2731e-5 m^3 (15.96 mm square, 50 mm
long), 0.102 kg. box: 0.3 kg (250 kg/m^3, a filled cardboard box). bottle:
0.3 kg (400 kg/m^3, a half-empty mustard bottle; a full YCB 006 bottle is
0.6 kg). The thesis gives no masses.
"""

STANDARD_MU_ENV = 0.5
"""Object vs table and block: the thesis' 2-D STOCS experiments use 0.5 (ch. 4)."""

STANDARD_MU_MNP = 1.0
"""Finger vs object: the thesis' STOCS default."""

DEFAULT_CLOUD_RESOLUTION = {"peg": 0.002, "box": 0.006, "bottle": 0.004}
"""Contour spacing per object, m: about 60-100 points (plus the hull corners).

The box's faces are flat, so 6 mm loses nothing against 4 mm and was
faster (10 samples with the MVO oracle: median 6.8 s against 11.5 s, all
SUCCESS); the bottle's curved shoulders keep 4 mm (6 mm was no faster).
"""

DEFAULT_CONTACT_OFFSET = {"peg": 0.8, "box": 0.8, "bottle": 0.4}
"""c_mnp's place on the top face per object (:attr:`PivotProblem.contact_offset`).

These are the values the Pivot-v0 environment chose in simulation (its
fingertip slid off the bottle at 0.8, which lies on the bottle's shoulder).
On the peg and the box, 0.8 is 1.6 and 6 mm from the top face's +x edge. On
the bottle the top face is the nozzle's 10.8 mm flat tip (offsets up to
0.18); 0.4 is x = 12 mm on the nozzle's cone, whose inward normal is 56 deg
off the axis, so the push there also lifts the lying bottle directly. For
planning the choice matters little as long as the point is on the top
(see :func:`plan_pivot` for the success rates); off it, it fails: at -0.5
the bottle's point is on the cap's side and 0 of 10 planned (BENCHMARKS.md,
"Pivot planner defaults"). A mesh object gets 0, the centre.
"""

ACTIVE_FORCE_N = 1e-3
"""An environment index point counts as a contact in :class:`PivotPlan` above this force."""


# -- geometry (cached) -----------------------------------------------------------------


def pivot_object_mesh(name: str) -> trimesh.Trimesh:
    """The named object's mesh in the Pivot object frame (a fresh copy).

    peg: ``make_peg("rect", 16)``, 15.96 mm square, 50 mm long; box:
    :data:`BOX_EXTENTS_M`;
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
def environment_sdf(block_height: float, resolution: float = 0.001,
                    reach: float = 0.30) -> SDFGrid:
    """SDF of the table and the block in the block frame, cached per process.

    The scene is an extrusion along y of an L-shaped profile: the table slab
    (z in [-0.05, 0]) and the block (x in [-0.1, 0], z up to
    ``block_height``). The grid covers x and z in [-0.04, reach] and two
    corners either side of y = 0 (planar STOCS queries y = 0 only), with
    corners on x = 0 and z = 0, so both faces are sampled exactly. It
    depends only on these three numbers, hence the in-process cache: every
    env reset after the first reuses it (a build at 1 mm takes about 0.7 s).

    Parameters
    ----------
    block_height, resolution
        m.
    reach
        m: the grid's extent past the block face and above the table; it
        must hold the object in every pose (:func:`stocs_problem` sizes it).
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
    # No disk cache: the build is short, and env resets should not write files.
    return build_sdf(scene, res, bounds=bounds, cache=False)


@dataclass(frozen=True, eq=False)
class _ObjectModel:
    """What planar STOCS needs of the object (derived from the mesh once)."""

    cloud: PointCloud
    com: np.ndarray  # (3,) object frame
    unit_inertia: np.ndarray  # (3, 3) about the COM per kg
    length: float  # extent along z, m
    x_range: tuple[float, float]  # of the y = 0 section, m


@functools.lru_cache(maxsize=16)
def _named_model(name: str, resolution: float, inset: float) -> _ObjectModel:
    return _model(_object_mesh(name), resolution, inset)


def _model(mesh: trimesh.Trimesh, resolution: float, inset: float) -> _ObjectModel:
    cloud = section_cloud(mesh, resolution, inset)
    p = cloud.points
    return _ObjectModel(
        cloud=cloud, com=np.asarray(mesh.center_mass, dtype=float),
        unit_inertia=np.asarray(mesh.moment_inertia, dtype=float) / mesh.volume,
        length=float(p[:, 2].max() - p[:, 2].min()),
        x_range=(float(p[:, 0].min()), float(p[:, 0].max())))


def section_vertices(mesh: trimesh.Trimesh) -> np.ndarray:
    """(V, 2) float64: (x, z) vertices of the mesh's section by y = 0 (object frame)."""
    lines = trimesh.intersections.mesh_plane(mesh, plane_normal=[0.0, 1.0, 0.0],
                                             plane_origin=[0.0, 0.0, 0.0])
    return np.unique(np.round(lines.reshape(-1, 3)[:, [0, 2]], 12), axis=0)


def section_cloud(mesh: trimesh.Trimesh, resolution: float,
                  corner_inset: float = 1e-3) -> PointCloud:
    """The y = 0 section's contour cloud plus points at the corners of its convex hull.

    Only hull vertices can touch a plane first, and the table and the block
    face are planes; the evenly spaced contour
    (:func:`~contactbench.geometry.pointcloud.planar_contour`) misses the
    section's corners by up to ``resolution / 2``, which a pivot, turning
    about those corners, turns into penetration of the real shape. So every
    hull vertex is added, except that a sharp one (turning by 45 deg or
    more) is replaced by two points ``corner_inset`` from it along its two
    edges: an exact corner would sit in the block's inner corner at the
    start and the goal, where the SDF's gradient (one cell each side) is the
    average of the two faces' normals; measured (MVO, 1e-3 tolerances), 5
    of 10 pegs and 7 of 10 boxes then failed the checker (friction cone or
    friction power). With the inset equal to the SDF spacing (1 mm) all 20
    planned and the real
    corner penetrates at most ``corner_inset * sin(45 deg)`` (0.71 mm
    measured; the contour alone let the box's corners in by 2.1 mm). The
    inset must exceed the oracle's duplicate radius d_min / sqrt(2) (0.71
    mm) or only one of the pair is ever instantiated: at 0.5 mm none of 20
    pegs and boxes planned. Contour points closer than ``resolution / 2``
    to an added point are dropped.

    Returns
    -------
    PointCloud
        points (N, 3), object frame, y = 0; normals (N, 3) outward (at a hull
        vertex the bisector of its two hull edges' normals).
    """
    from scipy.spatial import ConvexHull

    contour = planar_contour(mesh, resolution)
    xz = section_vertices(mesh)
    v = xz[ConvexHull(xz).vertices]  # counter-clockwise in (x, z)
    edge = np.roll(v, -1, axis=0) - v  # from v[i] to v[i + 1]
    length = np.linalg.norm(edge, axis=1)
    u = edge / length[:, None]
    n_edge = np.stack([u[:, 1], -u[:, 0]], axis=1)  # outward for counter-clockwise
    u_in, n_in = np.roll(u, 1, axis=0), np.roll(n_edge, 1, axis=0)  # the edge ending at v[i]
    turn = np.arccos(np.clip(np.sum(u_in * u, axis=1), -1.0, 1.0))
    pts, nrm = [], []
    for i in range(len(v)):
        if turn[i] < np.pi / 4:
            n = n_in[i] + n_edge[i]
            pts.append(v[i])
            nrm.append(n / np.linalg.norm(n))
        else:
            d_in = min(corner_inset, 0.5 * float(np.roll(length, 1)[i]))
            d_out = min(corner_inset, 0.5 * float(length[i]))
            pts += [v[i] - d_in * u_in[i], v[i] + d_out * u[i]]
            nrm += [n_in[i], n_edge[i]]
    extra = np.asarray(pts)
    near = (np.linalg.norm(contour.points[:, None, [0, 2]] - extra[None], axis=2).min(axis=1)
            < 0.5 * resolution)
    zeros = np.zeros((len(extra), 1))
    return PointCloud(
        np.concatenate([contour.points[~near], np.hstack([extra[:, :1], zeros, extra[:, 1:]])]),
        np.concatenate([contour.normals[~near],
                        np.hstack([np.asarray(nrm)[:, :1], zeros, np.asarray(nrm)[:, 1:]])]))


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
        for a mesh). COM and inertia follow from the mesh at uniform density.
    mu_env
        Friction object vs table and block (default :data:`STANDARD_MU_ENV`).
    mu_mnp
        Friction finger vs object, > 0 (default 1.0, the thesis' value).
    block_height
        m. 8 cm: taller than every object's lying thickness (1.6 cm peg,
        6 cm box and bottle), so the base's upper edge slides down the
        block face and never meets its top edge.
    knots, dt
        N = T + 1 knots and the step, s: the thesis' (STOCS-3D's) 11 and
        0.1, a 1 s pivot.
    cloud_resolution
        Spacing of the 2-D contour cloud (:func:`section_cloud`), m; None:
        :data:`DEFAULT_CLOUD_RESOLUTION` (a mesh object: 4 mm).
    sdf_resolution
        Environment SDF grid spacing, m, and the corner inset of
        :func:`section_cloud` (at least 1 mm). 1 mm instead of the 2 mm of the thesis' 2-D
        tasks: the SDF's gradient is blurred one cell around the block's
        inner corner, where the object starts and ends, and 2 mm failed the
        checker's friction cone 5 times as often (BENCHMARKS.md, "Pivot
        planner defaults").
    contact_offset
        Where c_mnp sits on the top face: abscissa ``contact_offset *
        thickness / 2`` from the section's centre line, object frame, +1 the
        +x edge. None: :data:`DEFAULT_CONTACT_OFFSET`.
    start_tol, goal_tol
        Box tolerance on x, z and theta at the first / last knot (eq. 4.7b).
        1e-5 instead of STOCS-3D's 1e-3: both poses are known exactly
        (:func:`touching_pose`), and a 1 mm box let knot 0's contacts
        wander into the blurred corner cell of the SDF, so the first run
        failed the cone check more often and the retry ran (slower, same
        successes: BENCHMARKS.md, "Pivot planner defaults"). The goal is then
        upright within 4e-5 rad.
    time_limit
        Seconds for :func:`plan_pivot` (all its runs) before TIMEOUT.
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
    contact_offset: float | None = None
    start_tol: float = 1e-5
    goal_tol: float = 1e-5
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
        if off is not None and (isinstance(off, bool)
                                or not isinstance(off, int | float | np.floating)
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
        return DEFAULT_CLOUD_RESOLUTION[self.object] if isinstance(self.object, str) else 0.004

    @property
    def offset(self) -> float:
        """The contact offset in use (``contact_offset`` or its default)."""
        if self.contact_offset is not None:
            return float(self.contact_offset)
        return DEFAULT_CONTACT_OFFSET[self.object] if isinstance(self.object, str) else 0.0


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
        block frame, N; push-only: robot_forces[t] . R_t n >= 0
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
    # The corner inset: one SDF cell, but never under the oracle's 1 mm
    # duplicate radius (see section_cloud).
    inset = max(float(p.sdf_resolution), sip.OracleConfig().d_min)
    if isinstance(p.object, str):
        model = _named_model(p.object, p.resolution, inset)
    else:  # a mesh object is sampled again on every call
        model = _model(p.mesh, p.resolution, inset)
    reach = max(0.30, math.ceil((model.length + 0.06) / 0.05) * 0.05)
    sdf = environment_sdf(float(p.block_height), float(p.sdf_resolution), reach)
    x0, x1 = model.x_range
    centre, half = 0.5 * (x0 + x1), 0.5 * (x1 - x0)
    point, normal = _top_point(p.mesh, centre + p.offset * half)
    mass = p.object_mass
    pts = model.cloud.points
    return StocsProblem(
        cloud=model.cloud, env_sdf=sdf, mass=mass, com=model.com,
        inertia=model.unit_inertia * mass, mu_env=float(p.mu_env), mu_mnp=float(p.mu_mnp),
        contact=ManipulatorContact(point[None], normal[None]),
        start=touching_pose(pts, -np.pi / 2), goal=touching_pose(pts, 0.0),
        knots=int(p.knots), dt=float(p.dt), dynamics="quasi_dynamic", planar=True,
        friction_edges=2, start_tol=float(p.start_tol), goal_tol=float(p.goal_tol))


def default_config(problem: PivotProblem, attempt: int = 0) -> StocsConfig:
    """STOCS settings for a pivot: the thesis' defaults but for two measured deviations.

    Kept: TAMVO + SD + TS (Alg. 4.3, n_t = 1, N_s = [1e-2]), N^max = 20 and
    the exchange's other settings. Changed:

    - tau (the eq. 4.3 / 4.7e relaxation) runs from 1e-4, STOCS-3D's fixed
      value, down to 1e-6 instead of :class:`ComplementaritySchedule`'s
      1e-2 to 1e-4: at 1e-4 a point 2-4 mm off the block or the table may
      still carry 0.03-0.05 N, and near the block's inner corner, where the
      SDF's normal swaps from one face to the other, such forces left the
      friction cone in the checker or the iterate wandered off (10 samples
      per object, seed 0: 26 of 30 SUCCESS with the default schedule, one
      peg knot 7 cm deep in the table; 30 of 30 with this one).
    - penalty floor 10 instead of 1 (mu of eq. 4.9 via eq. 3.6): with 1,
      the standard peg's line search rejected every step from the second
      iteration on (alpha = 0.8^20 was then taken regardless, Alg. 3.1) while the
      balance residual crept up to 4.5e-3 over 20 iterations; the force
      and velocity regularisation outweighed violations of that size. A
      strict retry retraces that path, so it is fixed here; on random
      samples the floor made no difference (seed 1, 20 per object, single
      runs: 58 of 60 SUCCESS with 1, 57 with 10).

    ``attempt`` picks the run of :func:`plan_pivot`'s retry: 0 as above; 1
    also ``stable_index_stop=False`` (stop only when all four conditions of
    section 4.3.2 hold); 2 that with MVO (Alg. 4.2), another index-set path.
    """
    if attempt not in (0, 1, 2):
        raise ValueError(f"attempt must be 0, 1 or 2; got {attempt!r}")
    return StocsConfig(
        oracle=sip.OracleConfig(kind="mvo") if attempt == 2 else sip.OracleConfig(),
        complementarity=ComplementaritySchedule(tau_0=1e-4, rho=0.1, tau_min=1e-6),
        # probe_rejected off: not measured on Pivot-v0's nominals, whose banks it would change.
        exchange=sip.ExchangeConfig(time_limit=float(problem.time_limit), penalty_floor=10.0,
                                    stable_index_stop=attempt == 0, probe_rejected=False))


def plan_pivot(problem: PivotProblem, cfg: StocsConfig | None = None,
               ) -> PlanResult[PivotPlan]:
    """Plan the pivot with STOCS (Alg. 4.1) and check it on the full contour.

    With ``cfg=None`` it runs ``default_config(problem, 0)`` and, while the
    result is not a SUCCESS and ``problem.time_limit`` allows, attempts 1
    and 2. The first run stops as soon as the index set is stable and
    conditions 2-4 hold; when its last step was still large, the SDF
    normals it linearised (eqs. 4.3 / 4.4 at the previous iterate) no longer
    match the final poses and the checker may find friction just outside
    the cone (3 of 60 samples, seed 1, by 1e-3 to 3e-3 N); attempt 1, which
    iterates until the step is small too, planned all three. It is the
    fallback, not the default, because it is slower (BENCHMARKS.md, "Pivot
    planner defaults").

    Measured (this machine, one thread, masses and mu_env the standard
    values times U[0.8, 1.2], :data:`DEFAULT_CONTACT_OFFSET`): seed 0, 10
    per object, 30 of 30 SUCCESS, all at the first run; median / max time
    peg 0.9 / 1.5 s, box 2.5 / 7.0 s, bottle 2.1 / 3.1 s. Seed 1, 20 per
    object: 60 of 60, three after the retry (max 9.5 s). The real section's
    vertices entered the table or block by at most 0.71 mm at the knots.

    Parameters
    ----------
    problem
        The request; geometry (contour cloud, environment SDF) is cached per
        process, so repeated calls only pay for the optimisation.
    cfg
        STOCS settings for a single run instead of the attempts above.

    Returns
    -------
    PlanResult[PivotPlan]
        SUCCESS only when STOCS converged and its independent checker passed
        (penetration <= 1 mm, balance, cones, complementarity, start / goal);
        otherwise INFEASIBLE, NOT_CONVERGED or TIMEOUT with the checker's and
        the exchange's diagnostics (a trajectory is still attached when
        STOCS produced one). ``stats`` are the last run's, with ``time_s``
        over all runs and ``attempts``. Never raises for a planning failure.
    """
    t0 = time.perf_counter()
    sp = stocs_problem(problem)
    tries = [cfg] if cfg is not None else [default_config(problem, i) for i in range(3)]
    diagnostics: list[str] = []
    attempts = 0
    for c in tries:
        left = float(problem.time_limit) - (time.perf_counter() - t0)
        if attempts and left < 1.0:
            break
        if cfg is None:
            c = replace(c, exchange=replace(c.exchange, time_limit=left))
        res = plan(sp, c)
        attempts += 1
        diagnostics += [f"attempt {attempts}: {d}" for d in res.diagnostics if d]
        if res.ok:
            break
    stats = {**res.stats, "time_s": time.perf_counter() - t0, "attempts": attempts,
             "object": problem.object if isinstance(problem.object, str) else "mesh",
             "mass": problem.object_mass, "mu_env": float(problem.mu_env)}
    plan_out = None if res.trajectory is None else _to_plan(sp, res.trajectory)
    return PlanResult(res.status, plan_out, stats, diagnostics)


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
        env_pts.append(transform_points(poses[t], traj.contact_points[t][keep]))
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
    "DEFAULT_CLOUD_RESOLUTION",
    "DEFAULT_CONTACT_OFFSET",
    "OBJECTS",
    "PEG_DENSITY",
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
    "section_cloud",
    "section_vertices",
    "stocs_problem",
    "touching_pose",
]
