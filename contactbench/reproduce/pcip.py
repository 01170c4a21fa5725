"""Thesis Figs. 7.7 and 7.8 (PCIP), re-run: ``contactbench reproduce pcip``.

The protocol (section 7.4.4): every method of Table 7.3 plus open loop,
trained with three seeds on the train contexts under the narrow
perturbation, then scored

- Fig. 7.7: in distribution (train contexts) and out of distribution (test
  contexts), narrow perturbation;
- Fig. 7.8: train contexts under no, narrow and wide perturbation.

Across training seeds each cell is aggregated with the interquartile mean
and a 95% stratified-bootstrap interval (rliable). The thesis gives these
figures only as bar charts, with no numbers in its text, so the table
prints the thesis' stated findings beside the measured cells and says
whether each holds.

Every training run and every evaluation is a file under ``out``; a rerun
skips what exists, so an interrupted reproduction resumes.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from contactbench.envs.registry import ENVS as REGISTERED
from contactbench.envs.registry import task_spec
from contactbench.evaluation import episode_seeds, evaluate
from contactbench.paths import atomic_write_text
from contactbench.policies import OpenLoopPolicy, load_policy
from contactbench.policies.config import make_config
from contactbench.policies.methods import METHODS
from contactbench.policies.runner import Trainer, read_curve
from contactbench.stats import interval_estimates, iqm_per_task

# Every shipped family whose spec says it is in the PCIP figures.
ENVS = tuple(e.id for e in REGISTERED if "7.7" in e.task.protocol.reproduce)
ALL_METHODS = ("open-loop", *METHODS)
# (figure, split, perturbation)
CONDITIONS: tuple[tuple[str, str, str], ...] = (
    ("7.7", "train", "narrow"), ("7.7", "test", "narrow"),
    ("7.8", "train", "none"), ("7.8", "train", "narrow"), ("7.8", "train", "wide"),
)
EPISODES = {"smoke": 1, "cpu-small": 30, "cpu-medium": 50, "full": 100}
EVAL_SEED_BASE = 10_000  # evaluation seeds never overlap the training seeds



@dataclass(frozen=True)
class Cell:
    env_id: str
    method: str
    seed: int
    split: str
    perturbation: str

    def name(self) -> str:
        env = self.env_id.split("/")[-1]
        return f"{env}/{self.method}/s{self.seed}/{self.split}-{self.perturbation}.json"


def _env_kwargs(env_id: str, budget: str) -> dict[str, Any]:
    return dict(task_spec(env_id).protocol.smoke_kwargs) if budget == "smoke" else {}


def run(budget: str, out: Path, *, envs: Sequence[str] = ENVS,
        methods: Sequence[str] = ALL_METHODS, seeds: Sequence[int] = (0, 1, 2),
        episodes: int | None = None,
        progress: Callable[[str], None] | None = None,
        workers: int = 1) -> list[dict[str, Any]]:
    """Train what is missing, evaluate every cell, return one row per cell.

    ``workers`` processes evaluate each cell's episodes in parallel
    (:func:`~contactbench.evaluation.evaluate`; the same episodes as one).

    Raises
    ------
    ValueError
        For an unknown env, method or budget (nothing is run).
    """
    bad = [m for m in methods if m not in ALL_METHODS]
    if bad:
        raise ValueError(f"methods must come from {ALL_METHODS}; got {bad}")
    bad = [e for e in envs if e not in ENVS]
    if bad:
        raise ValueError(f"envs must come from {ENVS}; got {bad}")
    if budget not in EPISODES:
        raise ValueError(f"budget must be one of {tuple(EPISODES)}; got {budget!r}")
    n_eps = episodes or EPISODES[budget]
    rows = []
    for env_id in envs:
        kw = _env_kwargs(env_id, budget)
        for method in methods:
            for seed in (seeds if method != "open-loop" else seeds[:1]):
                policy = _policy(env_id, method, budget, seed, out, kw, progress)
                for fig, split, pert in CONDITIONS:
                    cell = Cell(env_id, method, seed, split, pert)
                    rows.append(_evaluate(cell, fig, policy, out, kw, n_eps, progress, workers))
    return rows


def run_dir(out: Path, env_id: str, method: str, budget: str, seed: int) -> Path:
    """Where ``run`` trains (and resumes) one method, budget and seed."""
    return out / "runs" / env_id.split("/")[-1] / f"{method}-{budget}-s{seed}"


def _policy(env_id, method, budget, seed, out, kw, progress):
    if method == "open-loop":
        return OpenLoopPolicy()
    directory = run_dir(out, env_id, method, budget, seed)
    trainer = Trainer(make_config(env_id, method, budget, seed, env_kwargs=kw), directory)
    if trainer.done_iterations < trainer.cfg.budget.iterations:
        if progress is not None:
            progress(f"train {method} {env_id} seed {seed}")
        trainer.run()
    return load_policy(directory)


def _evaluate(cell: Cell, fig: str, policy, out: Path, kw, n_eps, progress, workers: int = 1
              ) -> dict[str, Any]:
    path = out / "eval" / cell.name()
    if path.exists():
        doc = json.loads(path.read_text())
    else:
        if progress is not None:
            progress(f"eval {cell.method} {cell.env_id} s{cell.seed} {cell.split}/"
                     f"{cell.perturbation}")
        # The same contexts for every method and training seed of a condition.
        doc = evaluate(cell.env_id, policy, split=cell.split, perturbation=cell.perturbation,
                       seeds=episode_seeds(EVAL_SEED_BASE, n_eps), env_kwargs=kw,
                       workers=workers)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, json.dumps(doc))
    return {"env_id": cell.env_id, "method": cell.method, "seed": cell.seed, "figure": fig,
            "split": cell.split, "perturbation": cell.perturbation,
            "success_rate": doc["summary"]["success_rate"],
            "episodes": doc["summary"]["episodes"]}


def condition_label(split: str, perturbation: str) -> str:
    return f"{'ID' if split == 'train' else 'OOD'} {perturbation}"


def aggregate(rows: Sequence[dict[str, Any]], reps: int = 50_000, seed: int = 0
              ) -> dict[str, dict[str, dict[str, dict[str, float]]]]:
    """IQM and 95% stratified-bootstrap CI per env, method and condition (rliable).

    Returns ``{env: {method: {condition: {"iqm", "lo", "hi", "runs"}}}}``.
    """
    out: dict[str, dict[str, dict[str, dict[str, float]]]] = {}
    conds = sorted({(r["split"], r["perturbation"]) for r in rows})
    for env_id in sorted({r["env_id"] for r in rows}):
        out[env_id] = {}
        for method in [m for m in ALL_METHODS if any(r["method"] == m for r in rows)]:
            sel = [r for r in rows if r["env_id"] == env_id and r["method"] == method]
            seeds = sorted({r["seed"] for r in sel})
            table = np.full((len(seeds), len(conds)), np.nan)
            for r in sel:
                table[seeds.index(r["seed"]), conds.index((r["split"], r["perturbation"]))] = \
                    r["success_rate"] if r["success_rate"] is not None else np.nan
            cols = [j for j in range(len(conds)) if not np.isnan(table[:, j]).any()]
            if not cols:
                continue
            pt, ci = interval_estimates(table[:, cols], iqm_per_task, reps=reps, seed=seed)
            point, ci = {method: pt}, {method: ci}
            out[env_id][method] = {
                condition_label(*conds[j]): {"iqm": float(point[method][i]),
                                             "lo": float(ci[method][0, i]),
                                             "hi": float(ci[method][1, i]),
                                             "runs": len(seeds)}
                for i, j in enumerate(cols)}
    return out


def findings(agg: dict[str, dict[str, dict[str, dict[str, float]]]]) -> list[dict[str, Any]]:
    """Section 7.4.6's claims, checked on the IQMs (None where a cell is missing)."""
    def iqm(env, method, cond):
        return agg.get(env, {}).get(method, {}).get(cond, {}).get("iqm")

    def gt(env, a, b, conds):
        vals = [(iqm(env, a, c), iqm(env, b, c)) for c in conds]
        if any(x is None or y is None for x, y in vals):
            return None
        return all(x > y for x, y in vals)

    out = []
    for env in agg:
        short = env.split("/")[-1]
        for a, b, conds, claim in (
            ("pcip", "rrl", ("ID narrow", "OOD narrow"), "PCIP > RRL, ID and OOD (Fig. 7.7)"),
            ("rrl", "rl", ("ID narrow", "OOD narrow"), "RRL > RL, ID and OOD (Fig. 7.7)"),
            ("pcip", "open-loop", ("ID none", "ID narrow", "ID wide"),
             "PCIP > open loop at every perturbation (Fig. 7.8)"),
            ("pcip", "pcip-nc", ("ID narrow", "OOD narrow"), "PCIP > PCIP(NC) (Fig. 7.7)"),
        ):
            out.append({"env": short, "claim": claim, "holds": gt(env, a, b, conds)})
    return out


def plot(agg, out: Path) -> list[Path]:
    """One PNG per env and figure: IQM bars with their 95% CIs, by method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for env, methods in agg.items():
        for fig_id, conds in (("7.7", ("ID narrow", "OOD narrow")),
                              ("7.8", ("ID none", "ID narrow", "ID wide"))):
            names = [m for m in methods if any(c in methods[m] for c in conds)]
            if not names:
                continue
            fig, ax = plt.subplots(figsize=(1.2 + 1.1 * len(names), 3.2))
            width = 0.8 / len(conds)
            for k, c in enumerate(conds):
                xs, ys, lo, hi = [], [], [], []
                for i, m in enumerate(names):
                    if c in methods[m]:
                        v = methods[m][c]
                        xs.append(i + (k - (len(conds) - 1) / 2) * width)
                        ys.append(v["iqm"])
                        lo.append(v["iqm"] - v["lo"])
                        hi.append(v["hi"] - v["iqm"])
                ax.bar(xs, ys, width, yerr=[lo, hi], capsize=3, label=c)
            ax.set_xticks(range(len(names)), names, rotation=30, ha="right")
            ax.set(ylim=(0, 1.05), ylabel="success (IQM, 95% CI)",
                   title=f"Fig. {fig_id}: {env.split('/')[-1]}")
            paths.append(_save(fig, ax, out / f"fig{fig_id.replace('.', '_')}_"
                                            f"{env.split('/')[-1]}.png"))
    return paths


def _save(fig, ax, path: Path) -> Path:
    """Legend, layout, the PNG at ``path``, the figure closed."""
    import matplotlib.pyplot as plt

    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


CURVE_WINDOW = 10
"""Iterations pooled per point of a learning curve: cpu-small finishes about one episode per
iteration, so a single iteration's success rate is 0 or 1."""


def windowed_success(rows: Sequence[Mapping[str, str]], window: int = CURVE_WINDOW
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Success over the episodes that finished in the last ``window`` iterations of a run.

    Parameters
    ----------
    rows
        ``curve.csv`` rows (:func:`~contactbench.policies.runner.read_curve`).
    window
        Iterations pooled, >= 1.

    Returns
    -------
    env_steps : (I,) float64
    success : (I,) float64
        Episode-weighted success rate; NaN where no episode finished in the window.
    """
    if window < 1:
        raise ValueError(f"window must be >= 1 iteration; got {window!r}")
    steps = np.array([float(r["env_steps"]) for r in rows])
    eps = np.array([float(r["episodes"] or 0) for r in rows])
    rate = np.array([float(r["success_rate"]) if r["success_rate"] not in ("", None) else 0.0
                     for r in rows])
    wins, n = np.cumsum(rate * eps), np.cumsum(eps)
    lag = np.arange(len(rows)) - window
    wins = wins - np.where(lag >= 0, wins[np.maximum(lag, 0)], 0.0)
    n = n - np.where(lag >= 0, n[np.maximum(lag, 0)], 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return steps, np.where(n > 0, wins / np.where(n > 0, n, 1.0), np.nan)


def learning_curves(out: Path, budget: str, *, envs: Sequence[str] = ENVS,
                    methods: Sequence[str] = ALL_METHODS, seeds: Sequence[int] = (0, 1, 2),
                    window: int = CURVE_WINDOW) -> dict[str, dict[str, dict[str, Any]]]:
    """Mean windowed success over training seeds with a 95% Student-t interval, per env step.

    Reads the ``curve.csv`` of every trained run :func:`run` left under
    ``out``; runs not trained yet are skipped, and a method's curve stops at
    its shortest run.

    Returns
    -------
    dict
        ``{env: {method: {"env_steps", "mean", "lo", "hi" (lists), "runs"}}}``;
        the interval is the mean's where only one run exists.
    """
    from scipy import stats

    curves: dict[str, dict[str, dict[str, Any]]] = {}
    for env_id in envs:
        for method in (m for m in methods if m != "open-loop"):
            runs = []
            for seed in seeds:
                path = run_dir(out, env_id, method, budget, seed) / "curve.csv"
                if path.exists():
                    runs.append(windowed_success(read_curve(path), window))
            if not runs:
                continue
            length = min(len(r[0]) for r in runs)
            table = np.stack([r[1][:length] for r in runs])
            valid = ~np.isnan(table)
            k = valid.sum(axis=0)
            with np.errstate(invalid="ignore", divide="ignore"):
                mean = np.where(k > 0, np.nansum(table, axis=0) / np.maximum(k, 1), np.nan)
                sd = np.sqrt(np.nansum((table - mean) ** 2, axis=0) / np.maximum(k - 1, 1))
            t = np.array([stats.t.ppf(0.975, n - 1) if n > 1 else 0.0 for n in k])
            half = t * sd / np.sqrt(np.maximum(k, 1))
            curves.setdefault(env_id, {})[method] = {
                "env_steps": runs[0][0][:length].tolist(), "mean": _nan_list(mean),
                "lo": _nan_list(np.clip(mean - half, 0.0, 1.0)),
                "hi": _nan_list(np.clip(mean + half, 0.0, 1.0)), "runs": len(runs)}
    return curves


def _nan_list(a: np.ndarray) -> list[float | None]:
    return [None if math.isnan(x) else float(x) for x in a]


def plot_curves(curves: Mapping[str, Mapping[str, Mapping[str, Any]]], out: Path,
                window: int = CURVE_WINDOW) -> list[Path]:
    """``curves_<env>.png``: every method's mean success and its 95% band against env steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for env, methods in curves.items():
        fig, ax = plt.subplots(figsize=(6.4, 3.6))
        for method, c in methods.items():
            x = np.asarray(c["env_steps"])
            y, lo, hi = (np.array([np.nan if v is None else v for v in c[key]])
                         for key in ("mean", "lo", "hi"))
            (line,) = ax.plot(x, y, label=f"{method} ({c['runs']} runs)")
            ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, linewidth=0)
        ax.set(xlabel="env steps", ylim=(-0.05, 1.05),
               ylabel=f"success, last {window} iterations",
               title=f"{env.split('/')[-1]}: mean over training seeds, 95% t-interval")
        paths.append(_save(fig, ax, out / f"curves_{env.split('/')[-1]}.png"))
    return paths


__all__ = ["ALL_METHODS", "CONDITIONS", "CURVE_WINDOW", "ENVS", "aggregate", "findings",
           "learning_curves", "plot", "plot_curves", "run", "run_dir", "windowed_success"]
