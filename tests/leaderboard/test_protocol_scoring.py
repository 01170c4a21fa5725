"""Protocol seeds and the scoring: IQM, stratified-bootstrap CIs, recomputed rates."""

from __future__ import annotations

import numpy as np
import pytest
from rliable.metrics import aggregate_iqm

from contactbench.evaluation import episode_seeds
from contactbench.leaderboard.protocol import (
    CONDITIONS,
    PROTOCOLS,
    SMOKE,
    STANDARD,
    Condition,
    get_protocol,
)
from contactbench.leaderboard.scoring import (
    ConditionScore,
    RunScores,
    aggregate,
    condition_score,
    iqm,
    runs_bootstrap_ci,
)
from tests.leaderboard.lb_helpers import INSERT, PIVOT, make_doc

SECRET = bytes(range(32))


def test_conditions_are_id_ood_times_three_perturbations():
    assert [c.key for c in CONDITIONS] == [
        "train/none", "train/narrow", "train/wide", "test/none", "test/narrow", "test/wide"]
    assert Condition("test", "wide").label == "OOD wide"


def test_standard_protocol_is_meaningful_and_dev_seeds_are_eval_seeds():
    for env_id in (INSERT, PIVOT):
        e = STANDARD.env(env_id)
        assert e.episodes_per_condition >= 50
        assert e.env_kwargs == {}
        # What `contactbench eval --seed 0 --episodes 50` runs.
        assert e.dev_seeds() == episode_seeds(e.dev_seed, e.episodes_per_condition)
    assert "--episodes 50 --seed 0" in STANDARD.eval_commands(INSERT)[0]


def test_hidden_seeds_depend_on_secret_version_env_and_condition():
    c0, c1 = CONDITIONS[0], CONDITIONS[5]
    a = STANDARD.hidden_seeds(SECRET, INSERT, c0)
    assert a == STANDARD.hidden_seeds(SECRET, INSERT, c0)            # deterministic
    assert len(a) == 50 and len(set(a)) == 50
    assert all(0 <= s < 2**31 - 1 for s in a)
    assert a != STANDARD.hidden_seeds(bytes(32), INSERT, c0)          # secret
    assert a != STANDARD.hidden_seeds(SECRET, PIVOT, c0)              # env
    assert a != STANDARD.hidden_seeds(SECRET, INSERT, c1)             # condition
    assert SMOKE.hidden_seeds(SECRET, INSERT, c0)[0] not in a[:1]     # version
    assert not set(a) & set(STANDARD.env(INSERT).dev_seeds())         # not the public ones


def test_hidden_seeds_refuse_a_short_secret():
    with pytest.raises(ValueError, match="16 bytes"):
        STANDARD.hidden_seeds(b"short", INSERT, CONDITIONS[0])


def test_unknown_env_and_version_name_the_choices():
    with pytest.raises(ValueError, match="Insert-v0"):
        STANDARD.env("contactbench/Nope-v0")
    with pytest.raises(ValueError, match="smoke-1"):
        get_protocol("7")
    assert set(PROTOCOLS) == {"1", "smoke-1"}


def test_public_protocol_holds_no_secret_material():
    pub = STANDARD.public()
    assert pub["envs"][INSERT]["dev_seeds"] == STANDARD.env(INSERT).dev_seeds()
    assert "hidden" not in str(pub).lower() and "secret" not in str(pub).lower()


def test_condition_score_recomputes_from_episodes_and_drops_invalid():
    doc = make_doc(INSERT, "train", "none", [True, True, False, True], STANDARD,
                   seeds=[1, 2, 3, 4], invalid=[False, False, False, True])
    doc["summary"]["success_rate"] = 1.0   # a lie; never read
    c = condition_score(doc)
    assert (c.key, c.successes, c.valid_episodes, c.episodes) == ("train/none", 2, 3, 4)
    assert c.rate == pytest.approx(2 / 3)
    assert ConditionScore("train/none", (), 3).rate == 0.0


def test_iqm_is_rliable_iqm():
    rng = np.random.default_rng(0)
    m = rng.uniform(size=(5, 6))
    assert iqm(m) == pytest.approx(float(aggregate_iqm(m)))
    # IQM drops the outer quartiles: one failed run of five (20% of the
    # scores) hardly moves it, while it drags the mean down by a fifth.
    m = 0.5 + rng.normal(0, 0.02, size=(5, 6))
    m2 = m.copy()
    m2[0] = 0.0
    assert abs(iqm(m2) - iqm(m)) < 0.25 * abs(m2.mean() - m.mean())


def _runs(matrix: np.ndarray, n: int = 50) -> list[RunScores]:
    out = []
    for i, row in enumerate(matrix):
        out.append(RunScores(i, tuple(
            ConditionScore(c.key, tuple([True] * round(r * n) + [False] * (n - round(r * n))), n)
            for c, r in zip(CONDITIONS, row, strict=True))))
    return out


def test_runs_bootstrap_ci_brackets_the_iqm_and_shrinks_with_more_seeds():
    rng = np.random.default_rng(1)
    truth = np.array([0.9, 0.7, 0.5, 0.6, 0.4, 0.2])
    few = np.clip(truth + rng.normal(0, 0.1, size=(3, 6)), 0, 1)
    many = np.clip(truth + rng.normal(0, 0.1, size=(30, 6)), 0, 1)
    lo3, hi3 = runs_bootstrap_ci(few)
    lo30, hi30 = runs_bootstrap_ci(many)
    assert lo3 <= iqm(few) <= hi3 and lo30 <= iqm(many) <= hi30
    assert hi30 - lo30 < hi3 - lo3
    assert runs_bootstrap_ci(few) == runs_bootstrap_ci(few)            # seeded
    # Identical runs: nothing to resample, zero width.
    same = np.tile(truth, (4, 1))
    assert runs_bootstrap_ci(same) == pytest.approx((iqm(same), iqm(same)))


def test_runs_bootstrap_matches_rliable_library_where_it_imports():
    try:
        from rliable import library as rly
    except Exception as exc:  # arch 7.2 + pandas 3 do not import together
        pytest.skip(f"rliable.library does not import here ({type(exc).__name__}: {exc})")
    rng = np.random.default_rng(2)
    m = rng.uniform(size=(8, 6))
    _, ci = rly.get_interval_estimates({"m": m}, lambda x: np.array([aggregate_iqm(x)]),
                                       reps=4000)
    lo, hi = runs_bootstrap_ci(m, reps=4000)
    assert lo == pytest.approx(ci["m"][0][0], abs=0.02)
    assert hi == pytest.approx(ci["m"][1][0], abs=0.02)


def test_one_training_seed_gets_an_episode_bootstrap_not_a_zero_width_interval():
    agg = aggregate(_runs(np.array([[0.9, 0.7, 0.5, 0.6, 0.4, 0.2]])))
    assert agg.ci_method == "episodes" and agg.n_runs == 1
    assert agg.ci_low < agg.iqm < agg.ci_high
    assert 0.05 < agg.ci_high - agg.ci_low < 0.3      # 50 episodes per condition
    assert agg.per_condition["train/none"] == pytest.approx(0.9)


def test_aggregate_over_seeds_uses_the_runs_bootstrap_and_ranks_sensibly():
    good = aggregate(_runs(np.array([[0.9] * 6, [0.8] * 6, [0.85] * 6])))
    bad = aggregate(_runs(np.array([[0.3] * 6, [0.2] * 6, [0.25] * 6])))
    assert good.ci_method == "runs" and good.n_runs == 3
    # 18 rates (0.9, 0.84, 0.8 x 6), 4 cut at each end: (2*0.8 + 6*0.84 + 2*0.9) / 10
    assert good.iqm == pytest.approx(0.844)
    assert bad.ci_high < good.ci_low
