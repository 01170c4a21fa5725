"""A generalisation suite for STOCS: pushes and pivots of meshes nothing here was tuned on.

The thesis' tasks (``stocs_tasks.yaml``) are the ones STOCS was developed on.
This suite draws tasks on the meshes of ``pybullet_data`` instead: its
``random_urdfs`` blobs, the duck, the teddy, the Stanford bunny, the torus,
two toys and the soccer ball, each rested on a plane at a drawn scale and
friction, and plans them with the configuration a task of the tasks file
gets when it leaves every field at its default (:func:`suite_config`).

Tasks
-----
:func:`suite_tasks` draws task ``i`` from its own generator seeded with
``(seed, i)``, so a seed always gives the same tasks and a longer suite
starts with the tasks of a shorter one. Each task draws

- a mesh: half of the draws one of :data:`NAMED_MESHES`, half a
  ``random_urdfs`` blob (of :data:`RANDOM_URDFS`); a pivot needs a bottom
  edge, so it draws no mesh of :data:`PUSH_ONLY` (the soccer ball);
- a scale: the longest extent in :data:`EXTENT_RANGE_M`;
- the environment's friction ``mu_env`` in :data:`MU_ENV_RANGE` (the
  manipulator's is :data:`MU_MNP`);
- a heading: the horizontal direction of the motion, uniform in angle;
- a push distance (:data:`PUSH_DISTANCE_RANGE_M`) or a pivot angle
  (:data:`PIVOT_ANGLE_RANGE_DEG`).

Kinds alternate in the order given (``push, pivot, push, ...``).

Geometry (:meth:`SuiteTask.build`)
----------------------------------
The mesh is closed by the geometry layer's exact repair stages only (a mesh
that needs the remesh stage is a ``GEOMETRY_ERROR``: remeshing resamples the
geometry and takes about a minute per blob), turned onto its most probable
resting face (``trimesh.poses.compute_stable_poses``), scaled, and placed with
its COM above the origin and its lowest point at z = 0, which is the object
frame. The environment is the procedural ``plane``. The start is the
identity pose, dropped onto the plane by :func:`settle_pose`.

push
    The goal is the start moved along the heading. The manipulator patch is
    where rays along the heading first meet the object's side facing away
    from the motion (the side a pusher touches), at the first height of
    :data:`PUSH_HEIGHTS` (fractions of the object's height: 40%, then lower
    and higher) where that side faces the motion; four rays: centre, either
    side, and one higher.
pivot
    The object turns about the horizontal axis through its support's
    farthest point along the heading, tipping forward; the goal is that
    rotation, dropped back onto the plane. The patch is on the same side,
    higher (:data:`PIVOT_HEIGHTS`: 75%, then lower), where a push tips the
    object rather than sliding it. The drawn angle is capped at
    :data:`PIVOT_TIP_FRACTION` of the angle at which the COM passes above
    the pivot: beyond it the object falls forward, away from a push-only
    contact, and no plan holds it. The row gives the angle used; a cap under
    :data:`PIVOT_MIN_DEG` is no pivot and a ``GEOMETRY_ERROR``.

Every patch point keeps an inward normal at least :data:`MIN_FACING` along the
heading; a task with none at any of its heights is a ``GEOMETRY_ERROR``. Mass
:data:`MASS_KG`, inertia from the mesh at uniform density.

Rows and summary
----------------
:func:`run_suite` gives one row per task (:func:`run_suite_task`) and the
summary of :func:`summarise`: the success rate, the median planner time and
the failure causes (:func:`failure_cause`).
"""

from __future__ import annotations

import math
import os
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh

from contactbench.geometry import MeshError, SDFGrid, build_sdf, get_mesh, surface_points
from contactbench.geometry.mesh import is_open_surface
from contactbench.geometry.transforms import quat_to_matrix, rotvec_to_quat
from contactbench.planners import sip
from contactbench.planners.stocs import ManipulatorContact, StocsConfig, StocsProblem, plan
from contactbench.reproduce.stocs.run import ERROR, GEOMETRY_ERROR, MIN_SLOTS
from contactbench.reproduce.stocs.settle import settle_pose
from contactbench.reproduce.stocs.tasks import OracleThresholds, Relaxation, StocsTask

__all__ = ["DEFAULT_N", "DEFAULT_TIME_LIMIT_S", "KINDS", "NAMED_MESHES", "SuiteTask",
           "failure_cause", "parse_kinds", "run_suite", "run_suite_task", "suite_config",
           "suite_tasks", "summarise"]

KINDS = ("push", "pivot")
"""Task kinds, in the order :func:`suite_tasks` alternates them."""
DEFAULT_N = 36
"""Tasks of the default suite: about 12 minutes on one core (seed 0, 60 s limit)."""
DEFAULT_TIME_LIMIT_S = 60.0
"""Planner seconds per task."""
ORACLE = "tamvo+sd+ts"
"""The thesis' default oracle, as ``reproduce stocs`` uses it."""

PYBULLET_DATA = "pybullet_data/"
"""Prefix of a mesh inside ``pybullet_data.getDataPath()`` (rows carry no machine paths)."""
NAMED_MESHES = tuple(PYBULLET_DATA + p for p in (
    "duck_vhacd.obj", "teddy2_VHACD_CHs.obj", "bunny.obj", "torus/torus_textured.obj",
    "toys/prism.obj", "toys/cylinder.obj", "soccerball.obj"))
"""pybullet_data's meshes other than the random blobs (teddy: the convex hulls of its URDF)."""
PUSH_ONLY = (PYBULLET_DATA + "soccerball.obj",)
"""Meshes with no bottom edge to pivot about (a ball rolls)."""
RANDOM_URDFS = 1000
"""``random_urdfs/000`` to ``random_urdfs/999``."""

EXTENT_RANGE_M = (0.04, 0.15)
MU_ENV_RANGE = (0.3, 0.8)
PUSH_DISTANCE_RANGE_M = (0.03, 0.05)
PIVOT_ANGLE_RANGE_DEG = (30.0, 60.0)
PIVOT_TIP_FRACTION = 0.9
PIVOT_MIN_DEG = 5.0
MU_MNP = 1.0  # as every task of the tasks file
MASS_KG = 0.1  # as every task of the tasks file
PUSH_HEIGHTS = (0.4, 0.3, 0.5)
PIVOT_HEIGHTS = (0.75, 0.6, 0.5, 0.4)
MIN_FACING = 0.25
# Cloud spacing = longest extent / 12: a few hundred points, as the thesis' box (764).
CLOUD_SPACINGS_PER_EXTENT = 12
# The plane's SDF is linear, so the grid's interpolation is exact at any spacing.
SDF_RESOLUTION_M = 0.005
_PATCH_RAYS = ((0.0, 0.0), (-0.15, 0.0), (0.15, 0.0), (0.0, 0.1))  # (side, height) offsets

_CHECK_FAILURE = ("penetration", "balance", "friction cone", "complementarity",
                  "force beyond the activity threshold", "start pose", "goal pose",
                  "integration", "friction power")
"""The checker's tests, as its failure messages begin (``check.check_trajectory``)."""


def _pybullet_root() -> str:
    import pybullet_data

    return pybullet_data.getDataPath()


def _portable(text: str) -> str:
    """``text`` with the pybullet_data folder written as ``pybullet_data``."""
    return text.replace(_pybullet_root().rstrip(os.sep) + os.sep, PYBULLET_DATA)


@dataclass(frozen=True)
class SuiteTask:
    """One drawn task (plain data; :meth:`build` makes its problem).

    Attributes
    ----------
    name
        ``NN_kind_mesh``.
    mesh
        ``pybullet_data/<path>`` (a file in ``pybullet_data``), or anything
        :func:`~contactbench.geometry.get_mesh` takes (an asset name, a path).
    kind
        ``"push"`` or ``"pivot"``.
    extent_m
        Longest extent of the scaled mesh, m.
    mu_env
        Friction between the object and the plane.
    heading_rad
        Direction of the motion, about +z from +x.
    amount
        Push distance (m) or drawn pivot angle (rad).
    cloud_resolution_m
        Point spacing; None: ``extent_m / 12``.
    knots
        N = T + 1 (the tasks file's default: 11).
    """

    name: str
    mesh: str
    kind: str
    extent_m: float
    mu_env: float
    heading_rad: float
    amount: float
    cloud_resolution_m: float | None = None
    knots: int = StocsTask.__dataclass_fields__["knots"].default

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {', '.join(KINDS)}; got {self.kind!r}")
        for key in ("extent_m", "amount"):
            if not (math.isfinite(getattr(self, key)) and getattr(self, key) > 0):
                raise ValueError(f"{key} must be a positive number; got {getattr(self, key)!r}")
        if not (math.isfinite(self.mu_env) and self.mu_env >= 0):
            raise ValueError(f"mu_env must be a number >= 0; got {self.mu_env!r}")
        if self.cloud_resolution_m is not None and not self.cloud_resolution_m > 0:
            raise ValueError("cloud_resolution_m must be > 0 (or None for extent_m / "
                             f"{CLOUD_SPACINGS_PER_EXTENT}); got {self.cloud_resolution_m!r}")
        if self.knots < 2:
            raise ValueError(f"knots must be >= 2; got {self.knots!r}")

    @property
    def heading(self) -> np.ndarray:
        """(3,) unit horizontal direction of the motion."""
        return np.array([math.cos(self.heading_rad), math.sin(self.heading_rad), 0.0])

    def build(self) -> tuple[StocsProblem, dict[str, Any]]:
        """The mesh at rest on the plane, its cloud, the plane's SDF and the problem.

        Returns
        -------
        problem
            The :class:`StocsProblem`.
        info
            ``n_contact`` (patch points), ``patch_height`` (the fraction of
            the height it is at), ``height_m`` (of the rested object),
            ``angle_deg`` (pivot: the angle used, after the cap; None for a
            push) and ``geometry_s``.

        Raises
        ------
        ValueError
            Geometry that cannot be built: a missing file, a mesh no exact
            repair stage closes (:class:`MeshError`), no surface facing the
            motion at the patch height.
        """
        t0 = time.perf_counter()
        mesh = _rested(_load(self.mesh), self.extent_m)
        res = self.cloud_resolution_m or self.extent_m / CLOUD_SPACINGS_PER_EXTENT
        cloud = surface_points(mesh, res, seed=0)
        span = 0.05 + 1.5 * self.extent_m
        bounds = np.array([[-span, -span, -0.04], [span, span, 0.05 + 1.5 * self.extent_m]])
        sdf = build_sdf(get_mesh("plane"), SDF_RESOLUTION_M, bounds=bounds)
        start = settle_pose(cloud.points, sdf, np.array([0, 0, 0, 0, 0, 0, 1.0]))
        d = self.heading
        angle = None
        if self.kind == "push":
            contact, height = _patch(mesh, d, PUSH_HEIGHTS, self.mesh)
            goal = start.copy()
            goal[:3] += d * self.amount
        else:
            contact, height = _patch(mesh, d, PIVOT_HEIGHTS, self.mesh)
            goal, angle = _pivot_goal(mesh, cloud.points, sdf, start, d, self.amount)
        inertia = np.asarray(mesh.moment_inertia, dtype=float) * (MASS_KG / mesh.volume)
        relax = Relaxation()
        defaults = StocsTask.__dataclass_fields__
        problem = StocsProblem(
            cloud=cloud, env_sdf=sdf, mass=MASS_KG, com=np.asarray(mesh.center_mass),
            inertia=inertia, mu_env=self.mu_env, mu_mnp=MU_MNP, contact=contact,
            start=start, goal=goal, knots=self.knots, dt=defaults["dt"].default,
            dynamics=defaults["dynamics"].default, start_tol=relax.start,
            goal_tol=relax.goal)
        info = {"n_contact": len(contact.points), "patch_height": height,
                "height_m": float(mesh.extents[2]),
                "angle_deg": None if angle is None else math.degrees(angle),
                "geometry_s": time.perf_counter() - t0}
        return problem, info


def _load(name: str) -> trimesh.Trimesh:
    """The mesh ``name`` names, closed by the exact repair stages only."""
    src = name
    if name.startswith(PYBULLET_DATA):
        src = os.path.join(_pybullet_root(), *name[len(PYBULLET_DATA):].split("/"))
    mesh = get_mesh(src, allow_open=True)
    if is_open_surface(mesh):
        why = _portable(mesh.metadata.get("repair_failed", ""))
        why = why.removeprefix(f"{_portable(src)}: ")
        raise MeshError(f"{name}: no exact repair stage closes it ({why}); the suite does not "
                        "remesh objects (it resamples the geometry, about a minute a mesh): "
                        "pass a closed mesh")
    return mesh


def _rested(mesh: trimesh.Trimesh, extent_m: float) -> trimesh.Trimesh:
    """``mesh`` on its most probable resting face, longest extent ``extent_m``, COM over 0."""
    tfs, _ = trimesh.poses.compute_stable_poses(mesh, sigma=0.0, n_samples=1, seed=0)
    if len(tfs) == 0:
        raise ValueError("the mesh has no stable resting face on a plane; pass another mesh")
    out = mesh.copy()
    out.apply_transform(tfs[0])
    out.apply_scale(extent_m / float(out.extents.max()))
    com = out.center_mass
    out.apply_translation([-com[0], -com[1], -out.bounds[0, 2]])
    return out


def _patch(mesh: trimesh.Trimesh, d: np.ndarray, heights: Sequence[float], name: str
           ) -> tuple[ManipulatorContact, float]:
    """Where rays along ``d`` first meet the mesh, at the first of ``heights`` that faces ``d``.

    Returns the patch and the height (a fraction of the mesh's) it is at.
    """
    side = np.cross([0.0, 0.0, 1.0], d)
    half_width = float(np.abs(mesh.vertices @ side).max())
    reach = float(np.linalg.norm(mesh.extents)) + 1.0
    for height in heights:
        points, normals = [], []
        for ds, dz in _PATCH_RAYS:
            origin = side * ds * half_width + np.array([0, 0, (height + dz) * mesh.extents[2]])
            origin = origin - d * reach
            hits, _, tri = mesh.ray.intersects_location([origin], [d])
            if len(hits) == 0:
                continue
            k = int(np.argmin((hits - origin) @ d))
            inward = -mesh.face_normals[tri[k]]
            if inward @ d >= MIN_FACING:
                points.append(hits[k])
                normals.append(inward)
        if points:
            return ManipulatorContact(np.array(points), np.array(normals)), height
    raise ValueError(f"{name}: no surface faces the motion at "
                     f"{', '.join(f'{h:.0%}' for h in heights)} of the object's height; pass "
                     "another heading or mesh")


def _pivot_goal(mesh: trimesh.Trimesh, points: np.ndarray, sdf: SDFGrid, start: np.ndarray,
                d: np.ndarray, angle: float) -> tuple[np.ndarray, float]:
    """The start turned forward by ``angle`` (capped) about its front support edge, settled."""
    z = mesh.vertices[:, 2]
    base = mesh.vertices[z <= z.min() + 1e-6 * mesh.extents.max()]
    pivot = base[int(np.argmax(base @ d))].copy()
    pivot[2] = 0.0
    pivot = pivot + start[:3]
    r = mesh.center_mass + start[:3] - pivot
    tip = math.atan2(-float(r @ d), float(r[2]))  # the COM is above the pivot at this angle
    angle = min(angle, PIVOT_TIP_FRACTION * tip)
    if not angle >= math.radians(PIVOT_MIN_DEG):
        raise ValueError(f"the object tips over after {math.degrees(tip):.1f} deg about its "
                         f"front edge along this heading, so no pivot of {PIVOT_MIN_DEG:g} deg "
                         "or more stays on a push-only contact; pass another heading or mesh")
    q = rotvec_to_quat(np.cross([0.0, 0.0, 1.0], d) * angle)
    pos = pivot + quat_to_matrix(q) @ (start[:3] - pivot)
    return settle_pose(points, sdf, np.concatenate([pos, q])), angle


def suite_config(time_limit: float = DEFAULT_TIME_LIMIT_S) -> StocsConfig:
    """What :func:`~contactbench.reproduce.stocs.run_task` plans a default-field task with."""
    defaults = StocsTask.__dataclass_fields__
    oracle = OracleThresholds()
    return StocsConfig(mu_strategy=defaults["mu_strategy"].default, min_slots=MIN_SLOTS,
                       oracle=sip.OracleConfig.named(ORACLE, d_min=oracle.d_min,
                                                     d_max=oracle.d_max),
                       exchange=sip.ExchangeConfig(time_limit=float(time_limit)))


def parse_kinds(kinds: str | Sequence[str]) -> tuple[str, ...]:
    """``"push,pivot"`` (or a list) as a tuple of kinds, each once, in the order given."""
    items = kinds.split(",") if isinstance(kinds, str) else list(kinds)
    out = tuple(dict.fromkeys(k.strip() for k in items if k.strip()))
    bad = [k for k in out if k not in KINDS]
    if bad or not out:
        raise ValueError(f"kinds must be a comma-separated list of {', '.join(KINDS)}; got "
                         f"{kinds!r}")
    return out


_SHORT = {"duck_vhacd": "duck", "teddy2_VHACD_CHs": "teddy", "torus_textured": "torus"}


def _short(mesh: str) -> str:
    stem = os.path.splitext(mesh.rsplit("/", 1)[-1])[0]
    return f"blob{stem}" if "random_urdfs/" in mesh else _SHORT.get(stem, stem)


def suite_tasks(n: int = DEFAULT_N, seed: int = 0,
                kinds: str | Sequence[str] = KINDS) -> list[SuiteTask]:
    """Draw ``n`` tasks (see the module docstring); the same arguments give the same tasks.

    Parameters
    ----------
    n
        Number of tasks, >= 1.
    seed
        Integer >= 0; task ``i`` is drawn from ``numpy.random.default_rng((seed, i))``.
    kinds
        Kinds to alternate, e.g. ``("push", "pivot")`` or ``"push"``.

    Returns
    -------
    list of SuiteTask
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"n must be an integer >= 1 (tasks to draw); got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0; got {seed!r}")
    order = parse_kinds(kinds)
    tasks = []
    for i in range(n):
        rng = np.random.default_rng((int(seed), i))
        kind = order[i % len(order)]
        if rng.random() < 0.5:
            named = [m for m in NAMED_MESHES if kind == "push" or m not in PUSH_ONLY]
            mesh = named[int(rng.integers(len(named)))]
        else:
            k = int(rng.integers(RANDOM_URDFS))
            mesh = f"{PYBULLET_DATA}random_urdfs/{k:03d}/{k:03d}.obj"
        extent, mu = rng.uniform(*EXTENT_RANGE_M), rng.uniform(*MU_ENV_RANGE)
        heading = rng.uniform(0.0, 2.0 * math.pi)
        amount = (rng.uniform(*PUSH_DISTANCE_RANGE_M) if kind == "push"
                  else math.radians(rng.uniform(*PIVOT_ANGLE_RANGE_DEG)))
        tasks.append(SuiteTask(name=f"{i:02d}_{kind}_{_short(mesh)}", mesh=mesh, kind=kind,
                               extent_m=round(float(extent), 4), mu_env=round(float(mu), 3),
                               heading_rad=float(heading), amount=float(amount)))
    return tasks


# -- running ---------------------------------------------------------------------------------


def _base_row(task: SuiteTask) -> dict[str, Any]:
    return {"task": task.name, "mesh": task.mesh, "kind": task.kind,
            "extent_m": task.extent_m, "mu_env": task.mu_env,
            "heading_deg": math.degrees(task.heading_rad),
            "distance_m": task.amount if task.kind == "push" else None,
            "angle_deg": None, "patch_height": None, "status": None, "failure": None,
            "check_failures": [],
            "time_s": None, "outer_iters": None, "index_points": None, "n_points": None,
            "n_contact": None, "geometry_s": None, "diagnostics": []}


def _message(exc: BaseException) -> str:
    return _portable(f"{type(exc).__name__}: {exc}")


def _check_names(diagnostics: Sequence[str]) -> list[str]:
    """The checker's failed tests among ``diagnostics`` (its messages, not the planner's)."""
    return [name for msg in diagnostics for name in _CHECK_FAILURE
            if msg.startswith(name + " ") and " exceeds " in msg]


def run_suite_task(task: SuiteTask, time_limit: float = DEFAULT_TIME_LIMIT_S
                   ) -> dict[str, Any]:
    """Build and plan one task; never raises for the task's sake.

    Returns
    -------
    dict
        task, mesh, kind, extent_m, mu_env, heading_deg, distance_m (push),
        angle_deg (pivot, the angle used), patch_height (fraction of the
        object's height the patch is at), status (a ``PlanStatus`` value,
        ``GEOMETRY_ERROR`` when the geometry could not be built, ``ERROR``
        when building or planning raised anything else), failure
        (:func:`failure_cause`; None on SUCCESS), check_failures (the
        checker's failed tests), time_s (planner), outer_iters,
        index_points (mean per step), n_points, n_contact, geometry_s and
        diagnostics (the planner's messages or the error). Keys a row has no
        value for are None.
    """
    row = _base_row(task)
    try:
        problem, info = task.build()
    except ValueError as exc:  # MeshError is one
        row.update(status=GEOMETRY_ERROR, diagnostics=[_message(exc)])
    except Exception as exc:  # a bug or a resource limit; keep the suite going
        row.update(status=ERROR, diagnostics=[_message(exc)])
    else:
        row.update(angle_deg=info["angle_deg"], patch_height=info["patch_height"],
                   n_points=len(problem.cloud),
                   n_contact=info["n_contact"], geometry_s=info["geometry_s"])
        try:
            result = plan(problem, suite_config(time_limit))
        except Exception as exc:  # the planner promises values, not exceptions
            row.update(status=ERROR, diagnostics=[_message(exc)])
        else:
            stats, diagnostics = result.stats, [d for d in result.diagnostics if d]
            row.update(status=str(result.status), diagnostics=diagnostics,
                       check_failures=_check_names(diagnostics[1:]),
                       time_s=_float(stats.get("time_s")), outer_iters=stats.get("outer_iters"),
                       index_points=_float(stats.get("index_points")))
    row["failure"] = failure_cause(row)
    return row


def _float(x: Any) -> float | None:
    return None if x is None or not math.isfinite(float(x)) else float(x)


def failure_cause(row: Mapping[str, Any]) -> str | None:
    """A short cause for a row that is not a SUCCESS; None for a SUCCESS.

    NOT_CONVERGED (which is also what a converged run the checker rejects
    becomes): the checker's first failed test (``"friction cone"``,
    ``"complementarity"``, ...) if it failed one, else ``"NOT_CONVERGED"``.
    Any other status (INFEASIBLE, TIMEOUT, GEOMETRY_ERROR, ERROR, ...) is
    its own cause.
    """
    status = row["status"]
    if status == "SUCCESS":
        return None
    checks = row.get("check_failures") or []
    return checks[0] if status == "NOT_CONVERGED" and checks else str(status)


def summarise(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """success_rate (of all rows), time_median_s (planner, over the rows planned) and failures.

    Returns
    -------
    dict
        ``success_rate`` (0.0 without rows), ``time_median_s`` (0.0 when no
        row was planned) and ``failures``: {cause: count}, most frequent
        first (ties by name), over the rows that are not a SUCCESS.
    """
    times = [r["time_s"] for r in rows if r.get("time_s") is not None]
    causes = Counter(failure_cause(r) for r in rows if r["status"] != "SUCCESS")
    ok = sum(r["status"] == "SUCCESS" for r in rows)
    return {"success_rate": ok / len(rows) if rows else 0.0,
            "time_median_s": float(np.median(times)) if times else 0.0,
            "failures": dict(sorted(causes.items(), key=lambda kv: (-kv[1], kv[0])))}


def run_suite(tasks: Sequence[SuiteTask], time_limit: float = DEFAULT_TIME_LIMIT_S,
              progress: Callable[[SuiteTask, dict[str, Any] | None], None] | None = None,
              ) -> dict[str, Any]:
    """Plan every task; one row each, whatever happens to the others.

    Parameters
    ----------
    tasks
        From :func:`suite_tasks`.
    time_limit
        Planner seconds per task (past it: TIMEOUT).
    progress
        Called as ``progress(task, None)`` before and ``progress(task, row)``
        after each task.

    Returns
    -------
    dict
        Exactly ``tasks`` (the rows of :func:`run_suite_task`),
        ``success_rate``, ``time_median_s`` and ``failures`` (see
        :func:`summarise`).
    """
    if not (isinstance(time_limit, int | float) and time_limit > 0):
        raise ValueError(f"time_limit must be > 0 seconds; got {time_limit!r}")
    rows = []
    for task in tasks:
        if progress is not None:
            progress(task, None)
        rows.append(run_suite_task(task, time_limit))
        if progress is not None:
            progress(task, rows[-1])
    return {"tasks": rows, **summarise(rows)}
