"""Figures of the STOCS reproduction: one per task (as thesis Figs. 4.3 / 4.6) and Figs. 4.7 / 4.8.

Uses matplotlib's object API on the Agg canvas (no pyplot, no global backend
switch), so it runs headless and leaves the caller's matplotlib state alone.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from contactbench.geometry.sdf import SDFGrid
from contactbench.geometry.transforms import quat_to_matrix
from contactbench.planners.result import PlanResult
from contactbench.planners.stocs import StocsProblem, StocsTrajectory

__all__ = ["environment_surface", "plot_oracles", "plot_task"]

_MNP_COLOUR = "tab:red"
_FORCE_COLOUR = "tab:blue"


def environment_surface(sdf: SDFGrid, *, max_points: int = 4000, seed: int = 0) -> np.ndarray:
    """Grid corners on the environment's surface (|phi| < half a cell), subsampled.

    Returns
    -------
    (M, 3) float64
        World positions, M <= ``max_points``.
    """
    idx = np.argwhere(np.abs(sdf.values) < 0.5 * sdf.resolution)
    pts = sdf.origin + idx * sdf.resolution
    if len(pts) > max_points:
        pts = pts[np.random.default_rng(seed).choice(len(pts), max_points, replace=False)]
    return pts


def _world(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    return points @ quat_to_matrix(pose[3:]).T + pose[:3]


def _force_scale(traj: StocsTrajectory | None, extent: float) -> float:
    """Metres per newton so that the largest force arrow is a quarter of the scene."""
    if traj is None:
        return 0.0
    mags = [np.linalg.norm(traj.manipulator_forces, axis=-1).ravel()]
    mags += [np.linalg.norm(f, axis=1) for f in traj.contact_forces if len(f)]
    peak = max((float(m.max()) for m in mags if m.size), default=0.0)
    return 0.25 * extent / peak if peak > 1e-9 else 0.0


def plot_task(problem: StocsProblem, result: PlanResult[StocsTrajectory] | None,
              path: str | Path, *, title: str = "", max_cloud: int = 300,
              seed: int = 0) -> Path:
    """Draw one STOCS task: the object at its knots over the environment, with contacts.

    Shown: the object cloud (``max_cloud`` points) at every knot, coloured by
    time (first, middle and last knot drawn clearly), and the COM path; the
    environment (its surface in 3-D, its filled section y = 0 in 2-D); the
    index points selected at each knot (crosses); the contact
    forces on the object (blue arrows) and the manipulator's force (red).
    Without a trajectory only the start and goal poses are drawn.

    Parameters
    ----------
    problem
        The task's problem (cloud, SDF, start and goal).
    result
        The planner's answer, or None.
    path
        PNG file to write (folders are created).

    Returns
    -------
    Path
        ``path``.
    """
    traj = result.trajectory if result is not None else None
    poses = traj.poses if traj is not None else problem.se3(np.stack([problem.start,
                                                                      problem.goal]))
    rng = np.random.default_rng(seed)
    cloud = problem.cloud.points
    sub = cloud if len(cloud) <= max_cloud else cloud[rng.choice(len(cloud), max_cloud,
                                                                 replace=False)]
    bodies = [_world(sub, q) for q in poses]
    allpts = np.concatenate(bodies)
    lo, hi = allpts.min(axis=0), allpts.max(axis=0)
    extent = float(np.max(hi - lo))
    margin = 0.15 * extent + 0.01
    lo, hi = lo - margin, hi + margin
    scale = _force_scale(traj, extent)
    colours = _knot_colours(len(poses))

    fig = Figure(figsize=(8.0, 6.5), dpi=110)
    FigureCanvasAgg(fig)
    status = str(result.status) if result is not None else "not run"
    fig.suptitle(title or f"STOCS ({status})", fontsize=10)
    if problem.planar:
        _draw_planar(fig, problem, traj, poses, bodies, colours, scale, lo, hi)
    else:
        _draw_3d(fig, problem, traj, poses, bodies, colours, scale, lo, hi)
    if result is not None and result.stats:
        st = result.stats
        fig.text(0.01, 0.01, "  ".join(
            f"{k} {_fmt(st.get(k))}" for k in ("outer_iters", "index_points", "time_s",
                                               "penetration_m", "balance_residual")
            if k in st), fontsize=7, color="0.3")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def _knot_colours(n: int) -> np.ndarray:
    from matplotlib import colormaps

    return colormaps["viridis"](np.linspace(0.0, 0.9, n))


def _legend_handles():
    from matplotlib.lines import Line2D

    return [Line2D([], [], ls="", marker=".", color="0.4", label="object cloud (knot colour)"),
            Line2D([], [], ls="", marker="x", color="k", label="index points (knot colour)"),
            Line2D([], [], ls="--", color="k", label="COM path"),
            Line2D([], [], color=_FORCE_COLOUR, label="contact force"),
            Line2D([], [], color=_MNP_COLOUR, label="manipulator force")]


def _colourbar(fig: Figure, ax, n: int) -> None:
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    cmap = colormaps["viridis"].resampled(256)
    sm = ScalarMappable(norm=Normalize(0, (n - 1) / 0.9), cmap=cmap)
    cb = fig.colorbar(sm, ax=ax, shrink=0.6, pad=0.08)
    cb.set_label("knot")
    cb.set_ticks(np.arange(n))


def _draw_3d(fig, problem, traj, poses, bodies, colours, scale, lo, hi) -> None:
    ax = fig.add_subplot(projection="3d")
    env = environment_surface(problem.env_sdf)
    inside = np.all((env >= lo) & (env <= hi), axis=1)
    env = env[inside]
    if len(env):
        ax.scatter(env[:, 0], env[:, 1], env[:, 2], s=1, c="0.75", alpha=0.4, depthshade=False)
    for t, body in enumerate(bodies):
        # Every knot faintly, the first, middle and last one clearly.
        key = t in (0, len(bodies) // 2, len(bodies) - 1)
        ax.scatter(body[:, 0], body[:, 1], body[:, 2], s=3 if key else 1, color=colours[t],
                   alpha=0.45 if key else 0.1, depthshade=False)
    com = np.array([_world(problem.com[None], q)[0] for q in poses])
    ax.plot(com[:, 0], com[:, 1], com[:, 2], color="k", lw=1.0, ls="--")
    if traj is not None:
        for t in range(len(poses)):
            y = traj.contact_points[t]
            if len(y):
                yw = _world(y, poses[t])
                ax.scatter(yw[:, 0], yw[:, 1], yw[:, 2], marker="x", s=40, linewidths=1.5,
                           color=colours[t], depthshade=False)
                f = traj.contact_forces[t] * scale
                ax.quiver(yw[:, 0], yw[:, 1], yw[:, 2], f[:, 0], f[:, 1], f[:, 2],
                          color=_FORCE_COLOUR, linewidth=1.2, arrow_length_ratio=0.25)
            mp, mf = traj.manipulator_points[t], traj.manipulator_forces[t] * scale
            ax.quiver(mp[:, 0], mp[:, 1], mp[:, 2], mf[:, 0], mf[:, 1], mf[:, 2],
                      color=_MNP_COLOUR, linewidth=1.6, arrow_length_ratio=0.25)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(hi - lo)
    ax.set_xlabel("x (m)", fontsize=8)
    ax.set_ylabel("y (m)", fontsize=8)
    ax.set_zlabel("z (m)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.legend(handles=_legend_handles(), fontsize=7, loc="upper left")
    _colourbar(fig, ax, len(poses))


def _draw_planar(fig, problem, traj, poses, bodies, colours, scale, lo, hi) -> None:
    ax = fig.add_subplot()
    sdf = problem.env_sdf
    xs, ys, zs = sdf.axes()
    j = int(np.argmin(np.abs(ys)))  # the section y = 0
    ax.contourf(xs, zs, sdf.values[:, j, :].T, levels=[-1e9, 0.0], colors=["0.8"])
    ax.contour(xs, zs, sdf.values[:, j, :].T, levels=[0.0], colors=["0.4"], linewidths=0.8)
    for t, body in enumerate(bodies):
        key = t in (0, len(bodies) // 2, len(bodies) - 1)
        ax.scatter(body[:, 0], body[:, 2], s=3 if key else 1, color=colours[t],
                   alpha=0.8 if key else 0.12, zorder=2)
    com = np.array([_world(problem.com[None], q)[0] for q in poses])
    ax.plot(com[:, 0], com[:, 2], color="k", lw=1.0, ls="--")
    if traj is not None:
        for t in range(len(poses)):
            y = traj.contact_points[t]
            if len(y):
                yw = _world(y, poses[t])
                ax.scatter(yw[:, 0], yw[:, 2], marker="x", s=30, color=colours[t], zorder=3)
                f = traj.contact_forces[t] * scale
                ax.quiver(yw[:, 0], yw[:, 2], f[:, 0], f[:, 2], color=_FORCE_COLOUR,
                          angles="xy", scale_units="xy", scale=1.0, width=0.003, zorder=4)
            mp, mf = traj.manipulator_points[t], traj.manipulator_forces[t] * scale
            ax.quiver(mp[:, 0], mp[:, 2], mf[:, 0], mf[:, 2], color=_MNP_COLOUR, angles="xy",
                      scale_units="xy", scale=1.0, width=0.004, zorder=4)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[2], hi[2])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.legend(handles=_legend_handles(), fontsize=7, loc="upper left")
    _colourbar(fig, ax, len(poses))


def plot_oracles(summary: Sequence[Mapping[str, Any]], path: str | Path) -> Path:
    """Bar charts of the oracle comparison (thesis Figs. 4.7 and 4.8a).

    Parameters
    ----------
    summary
        Rows of :func:`contactbench.reproduce.stocs.summarise_oracles`.
    path
        PNG file to write.

    Returns
    -------
    Path
        ``path``.
    """
    names = [s["oracle"].upper() for s in summary]
    x = np.arange(len(names))
    fig = Figure(figsize=(9.0, 3.8), dpi=110)
    FigureCanvasAgg(fig)
    a1, a2 = fig.subplots(1, 2)
    rate = [100.0 * s["success_rate"] for s in summary]
    a1.bar(x, rate, color="tab:green", label="success")
    a1.bar(x, [100.0 - r for r in rate], bottom=rate, color="tab:red", alpha=0.5,
           label="failure")
    a1.set_ylabel("tasks (%)")
    a1.set_title("success and failure (cf. Fig. 4.7)", fontsize=9)
    a1.legend(fontsize=7)
    n_common = len(summary[0]["common_tasks"]) if summary else 0
    # Fig. 4.8 compares the tasks every oracle solved; with none, each oracle's own.
    key = "index_points" if n_common else "index_points_all"
    idx = [s[key] if s[key] is not None else 0.0 for s in summary]
    bars = a2.bar(x, idx, color="tab:blue")
    a2.bar_label(bars, [f"{v:.2f}" if s[key] is not None else "-" for v, s in
                        zip(idx, summary, strict=True)], fontsize=7)
    a2.set_ylabel("index points per step")
    a2.set_title(f"mean index points, the {n_common} tasks solved by all (cf. Fig. 4.8a)"
                 if n_common else "mean index points over each oracle's solved tasks",
                 fontsize=9)
    for a in (a1, a2):
        a.set_xticks(x, names, rotation=20, fontsize=7)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out
