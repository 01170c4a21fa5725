"""Scores: success rate per condition and training seed, IQM across them, bootstrap CIs.

Every score is recomputed from the episodes of the results documents; a
document's own ``summary`` is never read. An episode the interpenetration
guard marked invalid is left out of its condition's rate, as in
:func:`contactbench.evaluation.summarize`; a condition with no valid episode
scores 0 (the policy did not show success there).

Aggregation follows Agarwal et al. (2021, *Deep RL at the edge of the
statistical precipice*), the method of :mod:`rliable`: the score matrix is
``(training seeds, conditions)``; the point estimate is its interquartile
mean (:func:`rliable.metrics.aggregate_iqm`), and the 95% interval is the
percentile interval of a *stratified* bootstrap that resamples training
seeds independently within each condition. With a single training seed
that bootstrap has nothing to resample and would give a zero-width
interval, so the interval is then a stratified bootstrap over the episodes
of each condition instead (``ci_method = "episodes"``); the page says which.

The runs bootstrap is ``rliable.library.get_interval_estimates``
(:func:`contactbench.stats.interval_estimates`); the
episodes bootstrap (one training seed) is drawn here with numpy, as
binomial counts per condition.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from rliable.metrics import aggregate_iqm
from scipy.stats import trim_mean

from contactbench.stats import interval_estimates, iqm_overall

#: Bootstrap replicates; 2000 keeps a percentile CI's Monte-Carlo error below
#: 0.01 on rates and the scoring of a submission well under a second.
BOOTSTRAP_REPS = 2000
BOOTSTRAP_SEED = 0


@dataclass(frozen=True)
class ConditionScore:
    """One condition of one training seed, recomputed from its episodes.

    Attributes
    ----------
    key
        Condition key, ``"train/none"``.
    outcomes
        Success of each *valid* episode, in file order.
    episodes
        All episodes, invalid ones included.
    """

    key: str
    outcomes: tuple[bool, ...]
    episodes: int

    @property
    def valid_episodes(self) -> int:
        return len(self.outcomes)

    @property
    def successes(self) -> int:
        return int(sum(self.outcomes))

    @property
    def rate(self) -> float:
        """Success rate over valid episodes (0.0 when there are none)."""
        return self.successes / self.valid_episodes if self.outcomes else 0.0


@dataclass(frozen=True)
class RunScores:
    """All conditions of one training seed, in protocol order."""

    training_seed: int
    conditions: tuple[ConditionScore, ...]


@dataclass(frozen=True)
class Aggregate:
    """The leaderboard score of an entry.

    Attributes
    ----------
    iqm
        Interquartile mean of the (training seeds x conditions) success rates.
    ci_low, ci_high
        95% stratified-bootstrap percentile interval of ``iqm``.
    ci_method
        ``"runs"`` (resampled training seeds, rliable) or ``"episodes"``
        (one training seed: resampled episodes within each condition).
    n_runs
        Training seeds.
    per_condition
        Mean success rate across training seeds, by condition key.
    """

    iqm: float
    ci_low: float
    ci_high: float
    ci_method: str
    n_runs: int
    per_condition: Mapping[str, float]

    def to_json(self) -> dict[str, Any]:
        return {"iqm": self.iqm, "ci95": [self.ci_low, self.ci_high],
                "ci_method": self.ci_method, "training_seeds": self.n_runs,
                "per_condition": dict(self.per_condition)}


def condition_score(doc: Mapping[str, Any]) -> ConditionScore:
    """The score of one results document, from its episodes only."""
    eps = doc["episodes"]
    outcomes = tuple(bool(e["success"]) and not bool(e["invalid"]) for e in eps
                     if not bool(e["invalid"]))
    return ConditionScore(f"{doc['split']}/{doc['perturbation']}", outcomes, len(eps))


def score_matrix(runs: Sequence[RunScores]) -> np.ndarray:
    """``(training seeds, conditions)`` success rates."""
    if not runs:
        raise ValueError("pass at least one training seed's scores")
    width = {len(r.conditions) for r in runs}
    if len(width) != 1:
        raise ValueError("every training seed must cover the same conditions")
    return np.array([[c.rate for c in r.conditions] for r in runs], dtype=np.float64)


def iqm(matrix: np.ndarray) -> float:
    """rliable's interquartile mean of all entries of ``matrix``."""
    return float(aggregate_iqm(np.asarray(matrix, dtype=np.float64)))


def _percentile_ci(replicates: np.ndarray) -> tuple[float, float]:
    lo, hi = np.percentile(replicates, [2.5, 97.5])
    return float(lo), float(hi)


def runs_bootstrap_ci(matrix: np.ndarray, reps: int = BOOTSTRAP_REPS,
                      seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
    """rliable's stratified bootstrap: resample rows (seeds) independently per column.

    Parameters
    ----------
    matrix
        ``(R, C)`` scores, R training seeds by C conditions.
    """
    _, ci = interval_estimates(np.asarray(matrix, dtype=np.float64), iqm_overall, reps=reps,
                               seed=seed)
    return float(ci[0, 0]), float(ci[1, 0])


def episodes_bootstrap_ci(run: RunScores, reps: int = BOOTSTRAP_REPS,
                          seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
    """Stratified bootstrap over the episodes of each condition of one training seed.

    Resampling ``n`` Bernoulli outcomes with replacement gives a success
    count ``Binomial(n, rate)``, which is what is drawn.
    """
    rng = np.random.default_rng(seed)
    cols = []
    for c in run.conditions:
        n = c.valid_episodes
        cols.append(rng.binomial(n, c.rate, size=reps) / n if n else np.zeros(reps))
    stats = trim_mean(np.stack(cols, axis=1), 0.25, axis=1)
    return _percentile_ci(stats)


def aggregate(runs: Sequence[RunScores], reps: int = BOOTSTRAP_REPS,
              seed: int = BOOTSTRAP_SEED) -> Aggregate:
    """IQM and 95% CI of an entry's training seeds (see the module docstring)."""
    m = score_matrix(runs)
    if len(runs) > 1:
        lo, hi, method = *runs_bootstrap_ci(m, reps, seed), "runs"
    else:
        lo, hi, method = *episodes_bootstrap_ci(runs[0], reps, seed), "episodes"
    point = iqm(m)
    # A percentile interval of a trimmed mean can miss its own point estimate
    # by a hair; the table should never show a point outside its bar.
    lo, hi = min(lo, point), max(hi, point)
    keys = [c.key for c in runs[0].conditions]
    return Aggregate(point, lo, hi, method, len(runs),
                     {k: float(v) for k, v in zip(keys, m.mean(axis=0), strict=True)})


__all__ = ["BOOTSTRAP_REPS", "Aggregate", "ConditionScore", "RunScores", "aggregate",
           "condition_score", "episodes_bootstrap_ci", "iqm", "runs_bootstrap_ci",
           "score_matrix"]
