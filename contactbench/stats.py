"""Aggregate scores across training runs: IQM with stratified-bootstrap CIs (rliable).

Agarwal et al. (2021), *Deep RL at the edge of the statistical precipice*.
One wrapper, used by ``reproduce pcip`` and the leaderboard, so both report
the same statistic with the same seeded bootstrap.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def interval_estimates(scores: np.ndarray, func: Callable[[np.ndarray], np.ndarray], *,
                       reps: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """rliable's point estimate and 95% stratified-bootstrap interval of ``func``.

    Parameters
    ----------
    scores : (R, C)
        R runs (training seeds) by C tasks (conditions); the bootstrap
        resamples runs independently within each task.
    func
        ``(R, C) -> (K,)`` statistics.

    Returns
    -------
    point : (K,)
    ci : (2, K)
        Lower and upper bounds.

    Notes
    -----
    rliable hands ``random_state`` to arch, which (7.x) ignores it and draws
    from numpy's global generator; so the global generator is seeded for
    the call and restored after it, which makes the interval reproducible.
    """
    from rliable import library as rly

    saved = np.random.get_state()  # noqa: NPY002 (arch draws from the global generator)
    try:
        np.random.seed(seed)  # noqa: NPY002
        point, ci = rly.get_interval_estimates({"x": np.asarray(scores, np.float64)}, func,
                                               reps=reps)
    finally:
        np.random.set_state(saved)  # noqa: NPY002
    return np.asarray(point["x"]), np.asarray(ci["x"])


def iqm_per_task(x: np.ndarray) -> np.ndarray:
    """IQM over runs of each task (column): ``(R, C) -> (C,)``."""
    from rliable import metrics

    return np.array([metrics.aggregate_iqm(x[:, j]) for j in range(x.shape[1])])


def iqm_overall(x: np.ndarray) -> np.ndarray:
    """IQM over every run and task: ``(R, C) -> (1,)``."""
    from rliable import metrics

    return np.array([metrics.aggregate_iqm(x)])


__all__ = ["interval_estimates", "iqm_overall", "iqm_per_task"]
