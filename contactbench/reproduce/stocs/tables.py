"""Tables 4.1 / 4.2 beside the thesis' numbers, user tasks, and the oracle comparison.

The oracle comparison is that of thesis Figs. 4.7 / 4.8.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from contactbench.reproduce.stocs.run import ERROR, GEOMETRY_ERROR, INTERRUPTED, ORACLES

__all__ = ["failure_notes", "oracle_matrix_table", "oracle_summary_table", "results_table",
           "results_tables", "summarise_oracles", "user_results_table"]

_NO_PLAN = (GEOMETRY_ERROR, ERROR, INTERRUPTED)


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


def _cell(ours: Any, thesis: Any, fmt: str) -> str:
    a = "-" if ours is None else format(ours, fmt)
    return a if thesis is None else f"{a} ({format(thesis, fmt)})"


def _status_cell(status: str) -> str:
    return f"[green]{status}[/green]" if status == "SUCCESS" else f"[red]{status}[/red]"


def _robust_cell(r: Mapping[str, Any]) -> str:
    seen = r.get("robust_statuses") or []
    return "-" if not seen else f"{sum(s == 'SUCCESS' for s in seen)}/{len(seen)}"


def _checker_cells(r: Mapping[str, Any]) -> tuple[str, str]:
    pen, bal = r.get("penetration_m"), r.get("balance_residual")
    return "-" if pen is None else f"{1e3 * pen:.2f}", "-" if bal is None else f"{bal:.0e}"


_CHECKER = ("pen mm and balance (N, N m): the checker's maxima over all knots and the whole "
            "cloud")
_ROBUST = "robust: perturbed copies solved (--robustness)"


def results_table(rows: Sequence[Mapping[str, Any]], title: str = "STOCS"):
    """A :class:`rich.table.Table` of the thesis rows: ours, then the thesis' in brackets.

    Rows of user tasks (``table`` None) are left out: see :func:`user_results_table`.
    """
    from rich import box
    from rich.table import Table

    rows = [r for r in rows if r.get("table") is not None]
    robust = any(r.get("robust_statuses") for r in rows)
    table = Table(title=title, box=box.SIMPLE_HEAD, pad_edge=False, collapse_padding=True,
                  caption_justify="left",
                  caption="(thesis) in brackets; ratio = thesis time / ours; * geometry other "
                  "than the thesis' (a procedural stand-in, see stocs_tasks.yaml); "
                  + _CHECKER + ("; " + _ROBUST if robust else ""))
    for col in ("task", "points", "iters", "index/step", "time s", "ratio", "status",
                "pen mm", "balance", *(("robust",) if robust else ())):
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
        table.add_row(
            r["task"] + ("*" if r.get("thesis_geometry") is False else ""),
            _cell(r.get("n_points"), r.get("thesis_points"), ","),
            _cell(r.get("outer_iters"), r.get("thesis_outer_iters"), "d"),
            _cell(r.get("index_points"), r.get("thesis_index_points"), ".2f"),
            _cell(r.get("time_s"), r.get("thesis_time_s"), ".1f"),
            "-" if ratio is None else f"{ratio:.2f}",
            _status_cell(r["status"]),
            *_checker_cells(r),
            *((_robust_cell(r),) if robust else ()))
    return table


def user_results_table(rows: Sequence[Mapping[str, Any]], title: str = "STOCS, user tasks"):
    """A :class:`rich.table.Table` of the user tasks' rows (``table`` None): no thesis columns."""
    from rich import box
    from rich.table import Table

    rows = [r for r in rows if r.get("table") is None]
    robust = any(r.get("robust_statuses") for r in rows)
    table = Table(title=title, box=box.SIMPLE_HEAD, pad_edge=False, collapse_padding=True,
                  caption_justify="left",
                  caption="* a fallback replaced a requested mesh; " + _CHECKER
                  + ("; " + _ROBUST if robust else ""))
    for col in ("task", "points", "iters", "index/step", "time s", "status", "pen mm",
                "balance", *(("robust",) if robust else ())):
        table.add_column(col, justify="left" if col in ("task", "status") else "right",
                         no_wrap=True)
    for r in rows:
        table.add_row(
            r["task"] + ("*" if r.get("stand_in") else ""),
            _cell(r.get("n_points"), None, ","),
            _cell(r.get("outer_iters"), None, "d"),
            _cell(r.get("index_points"), None, ".2f"),
            _cell(r.get("time_s"), None, ".1f"),
            _status_cell(r["status"]),
            *_checker_cells(r),
            *((_robust_cell(r),) if robust else ()))
    return table


def results_tables(rows: Sequence[Mapping[str, Any]], title: str = "STOCS",
                   user_title: str = "STOCS, user tasks") -> list:
    """The tables of :func:`run_tasks` rows: the thesis rows', then the user tasks' (if any)."""
    out = []
    if any(r.get("table") is not None for r in rows):
        out.append(results_table(rows, title))
    if any(r.get("table") is None for r in rows):
        out.append(user_results_table(rows, user_title))
    return out


def failure_notes(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """``"task (oracle): STATUS: message"`` for each row that gave no plan (see ``run``)."""
    return [f"{r['task']} ({r['oracle']}): {r['status']}: "
            f"{'; '.join(r.get('diagnostics') or []) or 'no message'}"
            for r in rows if r.get("status") in _NO_PLAN]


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
                ip = r.get("index_points")
                cells.append("[green]ok[/green] " + ("-" if ip is None else f"{ip:.2f}"))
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
