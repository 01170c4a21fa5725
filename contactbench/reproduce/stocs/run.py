"""Solving the tasks: one planner run (and its independent check) per task, one row each.

Each task is isolated: a task whose geometry cannot be built is a
``GEOMETRY_ERROR`` row, one whose build or planner raises anything else an
``ERROR`` row, and the batch goes on. Every row has the same keys.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from contactbench.planners import sip
from contactbench.planners.stocs import StocsConfig, StocsProblem, plan
from contactbench.reproduce.stocs.robust import perturb_config, perturb_problem, robust_summary
from contactbench.reproduce.stocs.tasks import StocsTask

ORACLES = ("mvo", "tamvo", "tamvo+sd", "tamvo+ts", "tamvo+sd+ts")
"""The oracle variants of thesis Figs. 4.7 / 4.8 (see :meth:`OracleConfig.named`)."""

MIN_SLOTS = 8
"""StocsConfig.min_slots of every reproduce task: starting at 8 slots instead of 4 derives
fewer structures; in one A/B run on six tasks it was 1.7-1.9x faster on the tool and the
shoe and the same (0.98-1.05x) on the others (BENCHMARKS.md, benchmarks/stocs_ab.py)."""

GEOMETRY_ERROR = "GEOMETRY_ERROR"
"""Row status: the task's geometry could not be built (a MeshError or ValueError)."""
ERROR = "ERROR"
"""Row status: building or planning raised anything else."""
INTERRUPTED = "INTERRUPTED"
"""Row status: the batch was interrupted (Ctrl-C) before the task finished."""

__all__ = ["ERROR", "GEOMETRY_ERROR", "INTERRUPTED", "MIN_SLOTS", "ORACLES", "failed_row",
           "run_task", "run_tasks"]

_STATS = ("time_oracle_s", "time_setup_s", "time_solve_s", "time_derive_s",
          "time_line_search_s")


def _num(x: Any) -> float | None:
    if x is None or isinstance(x, bool):
        return None
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _config(task: StocsTask, oracle: str, time_limit: float, max_outer: int | None
            ) -> StocsConfig:
    return StocsConfig(
        mu_strategy=task.mu_strategy, min_slots=MIN_SLOTS,
        **({} if task.proximal_weight is None else {"proximal_weight": task.proximal_weight}),
        oracle=sip.OracleConfig.named(oracle, d_min=task.d_min, d_max=task.d_max),
        exchange=sip.ExchangeConfig(time_limit=float(time_limit),
                                    **({} if max_outer is None else {"max_outer": max_outer})))


def _message(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def _base_row(task: StocsTask, oracle: str) -> dict[str, Any]:
    """Every key of a row, with what is known before building; the rest None."""
    th = task.thesis
    return {
        "task": task.name, "table": task.table, "row": task.row, "oracle": oracle,
        "status": None, "diagnostics": [], "stand_in": None, "thesis_geometry": None,
        "object_asset": None, "environment_asset": None, "geometry_s": None,
        "n_points": None, "outer_iters": None, "index_points": None, "time_s": None,
        "penetration_m": None, "balance_residual": None, "inner_iterations": None,
        **dict.fromkeys(_STATS),
        "thesis_points": th.points, "thesis_outer_iters": th.outer_iters,
        "thesis_index_points": th.index_points, "thesis_time_s": th.time_s,
        "time_ratio": None, "plot": None, "robust_success": None, "robust_statuses": []}


def failed_row(task: StocsTask, oracle: str, status: str, message: str) -> dict[str, Any]:
    """The row of a task that gave no plan: ``status`` and ``message`` in ``diagnostics``."""
    return {**_base_row(task, oracle), "status": status, "diagnostics": [message]}


def _solve(problem: StocsProblem, cfg: StocsConfig) -> tuple[Any, str, list[str]]:
    """(result or None, status, diagnostics): a raising planner is an ERROR, not an exception."""
    try:
        result = plan(problem, cfg)
    except Exception as exc:  # the planner promises values, not exceptions; keep the batch
        return None, ERROR, [_message(exc)]
    return result, str(result.status), [d for d in result.diagnostics if d]


def run_task(task: StocsTask, oracle: str = "tamvo+sd+ts", time_limit: float = 600.0,
             assets_dir: str | Path | None = None, plot_dir: str | Path | None = None,
             max_outer: int | None = None, robustness: int = 0,
             on_solve: Callable[[StocsTask, int], None] | None = None) -> dict[str, Any]:
    """Plan one task (and ``robustness`` perturbed copies); see :func:`run_tasks`.

    Never raises for the task's own sake: a geometry that cannot be built is
    a ``GEOMETRY_ERROR`` row, any other exception an ``ERROR`` row.
    """
    cfg = _config(task, oracle, time_limit, max_outer)
    row = _base_row(task, oracle)
    try:
        problem, info = task.build(assets_dir)
    except ValueError as exc:  # MeshError is one: a mesh no repair could close
        return {**row, "status": GEOMETRY_ERROR, "diagnostics": [_message(exc)]}
    except Exception as exc:  # a bug or a resource limit; keep the batch
        return {**row, "status": ERROR, "diagnostics": [_message(exc)]}
    row.update(stand_in=info["stand_in"], thesis_geometry=info["thesis_geometry"],
               object_asset=info["object_asset"], environment_asset=info["environment_asset"],
               geometry_s=info["setup_s"], n_points=len(problem.cloud))
    result, status, diagnostics = _solve(problem, cfg)
    if on_solve is not None:
        on_solve(task, 0)
    stats = result.stats if result is not None else {}
    row.update(
        status=status, diagnostics=diagnostics,
        outer_iters=stats.get("outer_iters"), index_points=_num(stats.get("index_points")),
        time_s=_num(stats.get("time_s")), penetration_m=_num(stats.get("penetration_m")),
        balance_residual=_num(stats.get("balance_residual")),
        inner_iterations=stats.get("inner_iterations"),
        **{k: _num(stats.get(k)) for k in _STATS})
    t_ours, t_thesis = row["time_s"], task.thesis.time_s
    row["time_ratio"] = t_thesis / t_ours if t_ours and t_thesis else None
    if plot_dir is not None:
        row["plot"] = _plot(task, problem, result, row, plot_dir)
    statuses = []
    for copy in range(1, robustness + 1):
        statuses.append(_solve(perturb_problem(problem, copy), perturb_config(cfg, copy))[1])
        if on_solve is not None:
            on_solve(task, copy)
    if robustness:
        row.update(robust_summary(statuses))
    return row


def _plot(task: StocsTask, problem: StocsProblem, result: Any, row: dict[str, Any],
          plot_dir: str | Path) -> str | None:
    from contactbench.reproduce.stocs.plot import plot_task

    out = Path(plot_dir) / f"{task.name}_{row['oracle'].replace('+', '_')}.png"
    try:
        # The file's name in the --plot folder: results files carry no machine paths.
        return plot_task(problem, result, out, title=_plot_title(task, row)).name
    except Exception as exc:  # a figure is not worth the row
        row["diagnostics"] = [*row["diagnostics"], f"plot not written: {_message(exc)}"]
        return None


def _plot_title(task: StocsTask, row: Mapping[str, Any]) -> str:
    tag = " (stand-in)" if row["stand_in"] else ""
    return f"{task.name}{tag}: {task.row}, {row['oracle']}, {row['status']}"


def run_tasks(tasks: Sequence[StocsTask], oracle: str = "tamvo+sd+ts",
              time_limit: float = 600.0, assets_dir: str | Path | None = None,
              progress: Callable[[StocsTask, dict[str, Any] | None], None] | None = None,
              plot_dir: str | Path | None = None, max_outer: int | None = None,
              robustness: int = 0, on_solve: Callable[[StocsTask, int], None] | None = None,
              ) -> list[dict[str, Any]]:
    """Plan every task with one oracle; one row per task, whatever happens to the others.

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
        If given, one PNG per task is written there (:mod:`.plot`).
    max_outer
        Overrides N^max (default 20).
    robustness
        K >= 0: also solve K perturbed copies of each task
        (:mod:`~contactbench.reproduce.stocs.robust`, copies 1..K).
    on_solve
        Called as ``on_solve(task, copy)`` after each solve (copy 0: the
        task itself); a task that cannot be built has none.

    Returns
    -------
    list of dict
        Keys: task, table (None for a user task), row, oracle, status (a
        :class:`PlanStatus` value; :data:`GEOMETRY_ERROR` if the geometry
        could not be built; :data:`ERROR` if building or planning raised
        anything else), stand_in (a fallback replaced a requested mesh),
        thesis_geometry (both meshes are the thesis' STOCS-3D scans; None
        for a user task), n_points,
        outer_iters, index_points (mean per step), time_s (planner),
        geometry_s (meshes, cloud and SDF), time_oracle_s, time_setup_s,
        time_solve_s (of it time_derive_s: creating the solver, i.e. the
        symbolic Jacobian and Hessian), time_line_search_s (where the
        planner's time went),
        inner_iterations, penetration_m, balance_residual (checker maxima;
        None without a trajectory), thesis_points, thesis_outer_iters,
        thesis_index_points, thesis_time_s, time_ratio (thesis time / ours),
        diagnostics (the planner's, or the error message), plot,
        object_asset, environment_asset, robust_success (fraction of the
        perturbed copies that are SUCCESS; None without them) and
        robust_statuses (their statuses, in copy order). Keys a row has no
        value for are None.

    Raises
    ------
    ValueError
        Unknown oracle, a time limit <= 0 or a negative ``robustness``
        (before any work); a task's failure is a row, never an exception.
    """
    sip.OracleConfig.named(oracle)  # unknown names fail before any work
    if not (time_limit > 0):
        raise ValueError(f"time_limit must be > 0 seconds; got {time_limit!r}")
    if isinstance(robustness, bool) or not isinstance(robustness, int) or robustness < 0:
        raise ValueError(f"robustness must be an integer >= 0 (perturbed copies per task); "
                         f"got {robustness!r}")
    rows = []
    for task in tasks:
        if progress is not None:
            progress(task, None)
        row = run_task(task, oracle, time_limit, assets_dir, plot_dir, max_outer, robustness,
                       on_solve)
        rows.append(row)
        if progress is not None:
            progress(task, row)
    return rows
