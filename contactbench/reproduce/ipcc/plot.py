"""Fig. 3.4: the sweep's success per start, as polar plots (one per oracle).

matplotlib's object API on the Agg canvas (no pyplot), so it runs headless.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["plot_sweep"]


def plot_sweep(rows: Sequence[dict[str, Any]], path: str | Path) -> Path:
    """Write the polar success plot of sweep rows (angle: the start's angle; radius: cm).

    Green is SUCCESS and yellow any other status, as in thesis Fig. 3.4.
    """
    oracles = [o for o in ("lso", "mvo") if any(r["oracle"] == o for r in rows)]
    if not oracles:
        raise ValueError("no sweep rows to plot; run the sweep first")
    fig = Figure(figsize=(5.5 * len(oracles), 6.0))
    FigureCanvasAgg(fig)
    for i, oracle in enumerate(oracles):
        ax = fig.add_subplot(1, len(oracles), i + 1, projection="polar")
        mine = [r for r in rows if r["oracle"] == oracle]
        ok = np.array([r["status"] == "SUCCESS" for r in mine])
        th = np.deg2rad([r["angle_deg"] for r in mine])
        rad = 100.0 * np.array([r["distance_m"] for r in mine])
        ax.scatter(th[ok], rad[ok], c="tab:green", s=60, label="success")
        ax.scatter(th[~ok], rad[~ok], c="gold", s=60, edgecolors="k", label="fail")
        ax.set_rmin(0.0)
        ax.set_rmax(float(rad.max()) + 1.0)
        ax.set_title(f"{oracle.upper()}: {ok.sum()} / {len(ok)} "
                     f"({100.0 * ok.mean():.1f}%)", pad=18)
        ax.legend(loc="lower right", fontsize="small")
    fig.suptitle("IPCC sphere sweep (thesis Fig. 3.4)\nangle: start angle; radius: "
                 "palm-to-centre distance, cm", fontsize="medium")
    fig.subplots_adjust(top=0.8)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    return out
