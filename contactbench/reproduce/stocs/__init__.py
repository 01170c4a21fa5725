"""Thesis Tables 4.1 and 4.2 (STOCS), re-run beside the thesis' numbers; and users' own tasks.

The tasks are data (``stocs_tasks.yaml`` in this package; README.md, "STOCS
tasks file", documents the versioned schema): each names its object and
environment meshes, poses, manipulator patch, physical constants, oracle
thresholds and, for a thesis row, the thesis' figures; a user task belongs
to no table. :func:`load_tasks` reads and validates such a file, strictly
(:mod:`contactbench.typed`), into frozen :class:`StocsTask` values;
:meth:`StocsTask.to_problem` builds the geometry (point cloud, SDF, mass
properties) into a :class:`~contactbench.planners.stocs.StocsProblem`; and
:func:`run_tasks` plans every task and returns one flat, JSON-friendly row
per task, a task that cannot be built or planned included
(``GEOMETRY_ERROR`` / ``ERROR``). With ``robustness=K`` each task is also
solved under K perturbations at rounding level (:mod:`.robust`).

Meshes
------
A mesh entry names an asset (anything :func:`~contactbench.geometry.get_mesh`
understands) with an optional per-axis scale and a pose placing it in the
task's frame (object frame for the object, world for the environment). The
STOCS-3D scans (``stocs3d:<name>``) are read only when an assets folder is
given (argument or ``$CONTACTBENCH_ASSETS_DIR``); otherwise the entry's
``fallback``, a procedural stand-in placed in the same frame, is used, and
the row says so (``stand_in``). A mesh the file names itself (a path, a
``pybullet:`` or procedural name) is never a stand-in.

Planar tasks
------------
Table 4.1's scenes are extrusions along y. With ``object.planar_contour``
the object cloud is the contour of the object's section at y = 0 (points at
y = 0, in-plane outward normals), which is what planar STOCS expects; the
environment SDF stays 3-D, sampled in a thin band around y = 0.

Modules, each importing only ones listed above it:

- :mod:`~contactbench.reproduce.stocs.settle`: start and goal poses brought to rest;
- :mod:`~contactbench.reproduce.stocs.robust`: perturbed copies of a problem;
- :mod:`~contactbench.reproduce.stocs.tasks`: the tasks file's schema and the problems it builds;
- :mod:`~contactbench.reproduce.stocs.tasks_file`: reading a file (versions, the loader, selection);
- :mod:`~contactbench.reproduce.stocs.plot`: the figures (not imported here: matplotlib);
- :mod:`~contactbench.reproduce.stocs.run`: planning the tasks, one row each;
- :mod:`~contactbench.reproduce.stocs.tables`: Tables 4.1 / 4.2 and the oracle comparison.
"""

from contactbench.geometry.pointcloud import planar_contour
from contactbench.reproduce.stocs.robust import perturb_config, perturb_problem, robust_summary
from contactbench.reproduce.stocs.run import (
    ERROR,
    GEOMETRY_ERROR,
    INTERRUPTED,
    ORACLES,
    failed_row,
    run_task,
    run_tasks,
)
from contactbench.reproduce.stocs.settle import rest_pose, rest_pose_planar, settle_pose
from contactbench.reproduce.stocs.tables import (
    failure_notes,
    oracle_matrix_table,
    oracle_summary_table,
    results_table,
    results_tables,
    summarise_oracles,
    user_results_table,
)
from contactbench.reproduce.stocs.tasks import (
    DEFAULT_TASKS_FILE,
    SETTLE_MODES,
    TABLES,
    TASKS_FILE_VERSION,
    USER_TABLE,
    ContactPatch,
    EnvironmentSpec,
    MeshPose,
    MeshRef,
    ObjectSpec,
    OracleThresholds,
    Relaxation,
    StocsTask,
    ThesisFigures,
)
from contactbench.reproduce.stocs.tasks_file import load_tasks, select_tasks

__all__ = [
    "DEFAULT_TASKS_FILE",
    "ERROR",
    "GEOMETRY_ERROR",
    "INTERRUPTED",
    "ORACLES",
    "SETTLE_MODES",
    "TABLES",
    "TASKS_FILE_VERSION",
    "USER_TABLE",
    "ContactPatch",
    "EnvironmentSpec",
    "MeshPose",
    "MeshRef",
    "ObjectSpec",
    "OracleThresholds",
    "Relaxation",
    "StocsTask",
    "ThesisFigures",
    "failed_row",
    "failure_notes",
    "load_tasks",
    "oracle_matrix_table",
    "oracle_summary_table",
    "perturb_config",
    "perturb_problem",
    "planar_contour",
    "rest_pose",
    "rest_pose_planar",
    "results_table",
    "results_tables",
    "robust_summary",
    "run_task",
    "run_tasks",
    "select_tasks",
    "settle_pose",
    "summarise_oracles",
    "user_results_table",
]
