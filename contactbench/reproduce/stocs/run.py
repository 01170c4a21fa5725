"""Solving the tasks: one planner run (and its independent check) per task, one row each."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from contactbench.planners import sip
from contactbench.planners.stocs import StocsConfig, plan
from contactbench.reproduce.stocs.tasks import StocsTask

ORACLES = ("mvo", "tamvo", "tamvo+sd", "tamvo+ts", "tamvo+sd+ts")
"""The oracle variants of thesis Figs. 4.7 / 4.8 (see :meth:`OracleConfig.named`)."""

__all__ = ["ORACLES", "run_task", "run_tasks"]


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
        from contactbench.reproduce.stocs.plot import plot_task

        out = Path(plot_dir) / f"{task.name}_{oracle.replace('+', '_')}.png"
        # The file's name in the --plot folder: results files carry no machine paths.
        row["plot"] = plot_task(problem, result, out, title=_plot_title(task, row)).name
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
        If given, one PNG per task is written there (:mod:`.plot`).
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
