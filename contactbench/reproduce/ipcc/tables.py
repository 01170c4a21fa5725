"""The printed Table 3.2: ours beside the thesis' (rich)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rich.table import Table

__all__ = ["table_3_2"]


def _f(v: float | None, fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def table_3_2(summary: Sequence[dict[str, Any]], title: str) -> Table:
    """One row per oracle and statistic, each cell ``ours (thesis)``."""
    t = Table(title=title)
    for col in ("oracle", "", "time s", "pen m", "comp gap N m", "bal res", "success",
                "thesis' rule"):
        t.add_column(col, justify="left" if col in ("oracle", "") else "right")
    for row in summary:
        for i, stat in enumerate(("mean", "std", "median")):
            cells = [f"{_f(row[f'time_{stat}_s'], '.2f')} ({row[f'thesis_time_{stat}_s']:.2f})"]
            for name in ("penetration", "comp_gap", "balance"):
                cells.append(f"{_f(row[f'{name}_{stat}'], '.1e')} "
                             f"({row[f'thesis_{name}_{stat}']:.1e})")
            success = (f"{row['successes']}/{row['trials']} = {100 * row['success_rate']:.2f}% "
                       f"({100 * row['thesis_success_rate']:.2f}%)") if i == 0 else ""
            rule = f"{100 * row['thesis_rule_rate']:.2f}%" if i == 0 else ""
            t.add_row(row["oracle"].upper() if i == 0 else "", stat, *cells, success, rule)
    return t
