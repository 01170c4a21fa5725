"""Scoring values worked out by hand: rates, the score matrix, IQM, both bootstrap CIs.

The bootstraps are pinned on tiny inputs whose replicate distribution can be
enumerated (or is a point mass), so the percentile interval is known exactly.
"""

from __future__ import annotations

import numpy as np
import pytest

from contactbench.leaderboard.scoring import (
    BOOTSTRAP_REPS,
    Aggregate,
    ConditionScore,
    RunScores,
    _percentile_ci,
    aggregate,
    condition_score,
    episodes_bootstrap_ci,
    iqm,
    runs_bootstrap_ci,
    score_matrix,
)


def _cond(key: str, successes: int, valid: int, episodes: int | None = None) -> ConditionScore:
    outcomes = tuple([True] * successes + [False] * (valid - successes))
    return ConditionScore(key, outcomes, valid if episodes is None else episodes)


def _ep(success: bool, invalid: bool) -> dict:
    return {"success": success, "invalid": invalid}


def test_condition_score_keeps_valid_outcomes_in_file_order():
    doc = {"split": "test", "perturbation": "wide",
           "episodes": [_ep(True, False), _ep(False, False), _ep(True, True),
                        _ep(False, True), _ep(True, False)]}
    c = condition_score(doc)
    # Valid: episodes 0, 1, 4 -> (T, F, T); 2 of 3 valid succeed; 5 in the file.
    assert c.key == "test/wide"
    assert c.outcomes == (True, False, True)
    assert (c.successes, c.valid_episodes, c.episodes) == (2, 3, 5)
    assert c.rate == 2 / 3
    assert type(c.successes) is int


def test_condition_score_of_only_invalid_or_only_failed_episodes():
    doc = {"split": "train", "perturbation": "none",
           "episodes": [_ep(True, True), _ep(False, True)]}
    c = condition_score(doc)
    assert (c.outcomes, c.successes, c.valid_episodes, c.episodes) == ((), 0, 0, 2)
    assert c.rate == 0.0                               # no valid episode scores 0
    failed = condition_score({"split": "train", "perturbation": "narrow",
                              "episodes": [_ep(False, False)] * 3})
    assert (failed.outcomes, failed.rate) == ((False, False, False), 0.0)
    assert _cond("k", 3, 4).rate == 0.75                 # 3 / 4
    assert _cond("k", 4, 4).rate == 1.0


def test_score_matrix_is_seeds_by_conditions():
    runs = [RunScores(0, (_cond("a", 1, 2), _cond("b", 0, 0))),
            RunScores(7, (_cond("a", 3, 4), _cond("b", 1, 1)))]
    m = score_matrix(runs)
    assert m.dtype == np.float64 and m.shape == (2, 2)
    assert m.tolist() == [[0.5, 0.0], [0.75, 1.0]]


def test_score_matrix_refuses_no_runs_and_ragged_runs():
    with pytest.raises(ValueError, match=r"^pass at least one training seed's scores$"):
        score_matrix([])
    ragged = [RunScores(0, (_cond("a", 1, 1),)), RunScores(1, (_cond("a", 1, 1), _cond("b", 0, 1)))]
    with pytest.raises(ValueError, match=r"^every training seed must cover the same conditions$"):
        score_matrix(ragged)


def test_iqm_by_hand():
    # 8 entries 0..7: a quarter (2) cut at each end -> mean(2, 3, 4, 5) = 3.5.
    assert iqm(np.array([[0, 1, 2, 3], [4, 5, 6, 7]])) == 3.5
    # 4 entries: 1 cut at each end -> mean(0.5, 0.5) = 0.5.
    assert iqm(np.array([[1.0, 0.0], [0.5, 0.5]])) == 0.5
    assert type(iqm(np.array([[1.0]]))) is float


def test_iqm_is_computed_in_double_precision():
    # float32 scores 0, 1, 1 + 2^-23, 3: the middle two average to 1 + 2^-24, which
    # float32 arithmetic would round (to even) back to 1.
    m = np.array([[0.0, 1.0, 1.0 + 2**-23, 3.0]], dtype=np.float32)
    assert iqm(m) == 1.0 + 2**-24


def test_percentile_ci_is_the_2_5_and_97_5_percentiles():
    # 0..1000: the q-th percentile of 1001 evenly spaced points is 10 q exactly.
    assert _percentile_ci(np.arange(1001.0)) == (25.0, 975.0)
    lo, hi = _percentile_ci(np.arange(1001.0))
    assert type(lo) is float and type(hi) is float


def test_runs_bootstrap_ci_of_two_seeds_one_condition():
    # Resample 2 of {0, 1}: means 0 (p 1/4), 0.5 (1/2), 1 (1/4); the 2.5 / 97.5
    # percentiles of 2000 such draws are the extremes 0 and 1.
    assert runs_bootstrap_ci(np.array([[0.0], [1.0]]), reps=400) == (0.0, 1.0)


def test_runs_bootstrap_ci_of_two_seeds_two_conditions():
    # Column a from {1, .5}, column b from {0, .5}; the IQM of 4 is the mean of the
    # middle two = (max b + min a) / 2: 0.25 (p 3/16), 0.5 (10/16), 0.75 (3/16).
    # 3/16 > 2.5% on each side, so the interval is (0.25, 0.75).
    m = np.array([[1.0, 0.0], [0.5, 0.5]])
    assert runs_bootstrap_ci(m, reps=400) == (0.25, 0.75)


def test_runs_bootstrap_ci_is_seeded():
    m = np.random.default_rng(3).uniform(size=(4, 3))
    a = runs_bootstrap_ci(m, reps=200, seed=1)
    assert a == runs_bootstrap_ci(m, reps=200, seed=1)
    assert a != runs_bootstrap_ci(m, reps=200, seed=2)
    assert a[0] < iqm(m) < a[1]


def test_episodes_bootstrap_of_certain_outcomes_is_a_point():
    # Rates 1, 1, 0, 0, 0 and a condition without valid episodes (0): every draw is
    # the same 6 values; sorted 0 0 0 0 1 1, one cut each end -> mean(0, 0, 0, 1) = 0.25.
    run = RunScores(0, (_cond("a", 2, 2), _cond("b", 3, 3), _cond("c", 0, 2),
                        _cond("d", 0, 1), _cond("e", 0, 4), _cond("f", 0, 0, 2)))
    assert episodes_bootstrap_ci(run, reps=50) == (0.25, 0.25)
    lo, hi = episodes_bootstrap_ci(run, reps=50)
    assert type(lo) is float and type(hi) is float


def test_episodes_bootstrap_of_one_coin():
    # One condition, 1 success of 2: draws 0, 0.5, 1 (p 1/4, 1/2, 1/4) -> (0, 1).
    run = RunScores(0, (_cond("a", 1, 2),))
    assert episodes_bootstrap_ci(run, reps=400) == (0.0, 1.0)


def test_episodes_bootstrap_is_seeded():
    run = RunScores(0, tuple(_cond(k, s, 20) for k, s in zip("abcdef", (18, 14, 10, 12, 8, 4),
                                                           strict=True)))
    a = episodes_bootstrap_ci(run, reps=300, seed=5)
    assert a == episodes_bootstrap_ci(run, reps=300, seed=5)
    assert a != episodes_bootstrap_ci(run, reps=300, seed=6)


def test_aggregate_of_two_seeds_by_hand():
    runs = [RunScores(0, (_cond("train/none", 2, 2), _cond("train/wide", 0, 2))),
            RunScores(1, (_cond("train/none", 1, 2), _cond("train/wide", 1, 2)))]
    agg = aggregate(runs, reps=400)
    # Matrix [[1, 0], [.5, .5]]: IQM 0.5, runs interval (0.25, 0.75) as above;
    # per condition the mean over seeds: (1 + .5) / 2 = .75 and (0 + .5) / 2 = .25.
    assert agg == Aggregate(0.5, 0.25, 0.75, "runs", 2, {"train/none": 0.75, "train/wide": 0.25})
    assert agg.to_json() == {"iqm": 0.5, "ci95": [0.25, 0.75], "ci_method": "runs",
                             "training_seeds": 2,
                             "per_condition": {"train/none": 0.75, "train/wide": 0.25}}
    assert type(agg.to_json()["per_condition"]) is dict
    assert all(type(v) is float for v in agg.per_condition.values())


def test_aggregate_passes_reps_and_seed_to_both_bootstraps():
    m = np.random.default_rng(4).uniform(size=(3, 6))
    runs = [RunScores(i, tuple(_cond(str(j), round(20 * r), 20) for j, r in enumerate(row)))
            for i, row in enumerate(m)]
    assert aggregate(runs, reps=200, seed=1) == aggregate(runs, reps=200, seed=1)
    assert aggregate(runs, reps=200, seed=1) != aggregate(runs, reps=200, seed=2)
    assert aggregate(runs, reps=200, seed=1) != aggregate(runs, reps=5, seed=1)
    one = runs[:1]
    assert aggregate(one, reps=200, seed=1) == aggregate(one, reps=200, seed=1)
    assert aggregate(one, reps=200, seed=1) != aggregate(one, reps=200, seed=2)
    # 2 replicates give a narrower interval than 200 (rates on a 1/40 grid).
    assert aggregate(one, reps=200, seed=1) != aggregate(one, reps=2, seed=1)


def test_aggregate_of_one_seed_uses_the_episodes_bootstrap():
    run = RunScores(3, (_cond("a", 2, 2), _cond("b", 3, 3), _cond("c", 0, 2),
                        _cond("d", 0, 1), _cond("e", 0, 4), _cond("f", 0, 0, 2)))
    # Point mass at 0.25 (see above); the IQM of the rates is the same 0.25.
    agg = aggregate([run], reps=50)
    assert agg == Aggregate(0.25, 0.25, 0.25, "episodes", 1,
                            {"a": 1.0, "b": 1.0, "c": 0.0, "d": 0.0, "e": 0.0, "f": 0.0})


@pytest.mark.parametrize(("seed", "want"), [(4, (0.5, 0.5, 1.0)), (3, (0.5, 0.0, 0.5))])
def test_aggregate_keeps_the_point_inside_its_interval(seed, want):
    # One replicate: numpy's default_rng(4) draws Binomial(2, .5) = 2, i.e. rate 1,
    # so the raw interval (1, 1) misses the point 0.5 and is widened to (0.5, 1);
    # default_rng(3) draws 0: (0, 0) -> (0, 0.5).
    agg = aggregate([RunScores(0, (_cond("a", 1, 2),))], reps=1, seed=seed)
    assert (agg.iqm, agg.ci_low, agg.ci_high) == want
    assert agg.ci_method == "episodes"


def test_default_bootstrap_size():
    assert BOOTSTRAP_REPS == 2000
