"""The one-screen scorecard ``contactbench eval`` prints for a results document."""

from __future__ import annotations

from typing import Any

import numpy as np
from rich.console import Group
from rich.panel import Panel
from rich.table import Table


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.1f}%"


def scorecard(doc: dict[str, Any]) -> Panel:
    """A rich renderable: the headline success with its CI, then per-episode figures."""
    s = doc["summary"]
    eps = doc["episodes"]
    ci = s["ci95"]
    head = Table.grid(padding=(0, 2))
    head.add_column(style="bold")
    head.add_column()
    head.add_row("env", doc["env_id"])
    head.add_row("policy", f"{doc['policy']['name']}  (obs {doc['policy']['obs_features']}, "
                           f"{doc['policy']['action_mode']} actions)")
    head.add_row("contexts", f"{doc['split']} split, {doc['perturbation']} perturbation, "
                             f"seed {doc.get('seed')}")
    wins = sum(e["success"] for e in eps)
    head.add_row("success", f"[bold]{_pct(s['success_rate'])}[/bold]  "
                            f"95% CI [{_pct(ci[0]) if ci else 'n/a'}, "
                            f"{_pct(ci[1]) if ci else 'n/a'}]  (Wilson)  "
                            f"{wins}/{s['valid_episodes']} valid episodes")
    head.add_row("guard", f"{s['invalid_episodes']} episode(s) dropped by the 1 mm "
                          "interpenetration guard")
    rets = np.array([e["return"] for e in eps])
    pens = np.array([e["max_penetration_m"] for e in eps])
    steps = np.array([e["steps"] for e in eps])
    head.add_row("return", f"mean {rets.mean():.1f}, min {rets.min():.1f}, max {rets.max():.1f}")
    head.add_row("penetration", f"median {1e3 * np.median(pens):.2f} mm, "
                                f"max {1e3 * pens.max():.2f} mm")
    head.add_row("steps", f"{int(steps.sum())} env steps, {steps.mean():.0f} per episode")
    t = doc.get("timing") or {}
    if t.get("wall_s"):
        head.add_row("time", f"{t['wall_s']:.1f} s wall, {t['steps_per_s']:.0f} env steps/s")
    head.add_row("version", f"contactbench {doc['versions'].get('contactbench')}, commit "
                            f"{(doc.get('git_commit') or 'n/a')[:10]}")
    outcome = "".join("[green]S[/green]" if e["success"] else
                      ("[yellow]x[/yellow]" if e["invalid"] else "[red].[/red]") for e in eps)
    legend = "episodes: [green]S[/green] success  [red].[/red] failure  [yellow]x[/yellow] guard"
    return Panel(Group(head, "", legend, outcome), title="contactbench scorecard",
                 expand=False)


__all__ = ["scorecard"]
