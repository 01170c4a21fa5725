"""Rules of the exchange core (sip.py), each pinned at its limit, on numpy stubs.

The exchange loop runs on a scripted two-step problem and a fake clock
(``sip.time`` is replaced), so every record field is an exact number.
"""

from __future__ import annotations

import dataclasses
import itertools
from fractions import Fraction

import numpy as np
import pytest

from contactbench.planners import sip
from contactbench.planners.result import PlanStatus


def _message(exc_info) -> str:
    return str(exc_info.value)


# -- IndexSet ---------------------------------------------------------------------------


def test_index_set_needs_at_least_one_step():
    assert sip.IndexSet(1).n_steps == 1
    with pytest.raises(ValueError) as e:
        sip.IndexSet(0)
    assert _message(e) == "n_steps must be >= 1; got 0"


def test_index_set_starts_empty_with_int64_ids():
    s = sip.IndexSet(2, dim=2)
    assert s.dim == 2
    assert [p.shape for p in s.points] == [(0, 2), (0, 2)]
    assert [(i.shape, i.dtype) for i in s.ids] == [((0,), np.int64), ((0,), np.int64)]
    assert s.counts().tolist() == [0, 0] and s.total() == 0


def test_add_flattens_the_point_and_returns_true():
    s = sip.IndexSet(2, dim=2)
    assert s.add(1, np.array([[0.5, 0.25]]), 7, d_min=0.0) is True
    assert s.points[1].tolist() == [[0.5, 0.25]]
    assert s.ids[1].tolist() == [7] and s.ids[1].dtype == np.int64
    assert s.counts().tolist() == [0, 1] and s.total() == 1


def test_add_stores_points_as_float64():
    # Exact fractions would otherwise make the step's array an object array.
    s = sip.IndexSet(1)
    assert s.add(0, [Fraction(1, 2), Fraction(1, 4), 1], 3, 0.0)
    assert s.points[0].dtype == np.float64 and s.points[0].tolist() == [[0.5, 0.25, 1.0]]


def test_add_rejects_a_point_within_d_min_and_returns_false():
    s = sip.IndexSet(1)
    assert s.add(0, np.zeros(3), 4, 1e-3) is True
    assert s.add(0, np.array([1.1e-3, 0, 0]), 5, 1e-3) is True  # 1.1 d_min: new
    assert s.add(0, np.array([-0.9e-3, 0, 0]), 6, 1e-3) is False  # 0.9 d_min: duplicate
    assert s.ids[0].tolist() == [4, 5]
    assert s.points[0].tolist() == [[0.0, 0, 0], [1.1e-3, 0, 0]]


def test_is_new_compares_the_nearest_point_strictly_with_d_min():
    s = sip.IndexSet(1)
    assert s.is_new(0, np.zeros(3), 0.5)  # empty step
    s.add(0, np.array([1.0, 0, 0]), 1, 0.0)
    s.add(0, np.zeros(3), 2, 0.0)
    # Nearest is point 2 (|y| away), point 1 is 1 + |y| away.
    assert not s.is_new(0, np.array([-0.5, 0, 0]), 0.5)  # exactly d_min: duplicate
    assert s.is_new(0, np.array([-0.55, 0, 0]), 0.5)
    assert not s.is_new(0, np.array([-0.45, 0, 0]), 0.5)


def test_copy_keeps_dim_and_is_independent():
    s = sip.IndexSet(3, dim=2)
    s.add(0, np.array([1.0, 2.0]), 3, 0.0)
    c = s.copy()
    assert c.dim == 2 and c.n_steps == 3
    assert c.points[0].tolist() == [[1.0, 2.0]] and c.ids[0].tolist() == [3]
    assert c.add(0, np.array([5.0, 5.0]), 4, 0.0)
    assert s.ids[0].tolist() == [3] and c.ids[0].tolist() == [3, 4]


def test_keep_reads_the_mask_as_booleans():
    s = sip.IndexSet(1)
    for i in range(3):
        s.add(0, np.array([float(i), 0, 0]), 10 + i, 0.0)
    s.keep(0, [0, 1, 1])  # 0/1 flags, not positions
    assert s.ids[0].tolist() == [11, 12]
    assert s.points[0][:, 0].tolist() == [1.0, 2.0]


# -- DeletionRule -----------------------------------------------------------------------


def test_deletion_rule_accepts_zero_z_min_and_any_positive_g_max():
    assert sip.DeletionRule().masks([np.array([0.0])], [np.array([1e300])])[0].tolist() == [True]
    sip.DeletionRule(z_min=0.0, g_max=1e-12)


@pytest.mark.parametrize("z_min, g_max, text", [(-1e-12, 1.0, "-1e-12, 1.0"),
                                                (0.0, 0.0, "0.0, 0.0")])
def test_deletion_rule_rejects_negative_z_min_or_nonpositive_g_max(z_min, g_max, text):
    with pytest.raises(ValueError) as e:
        sip.DeletionRule(z_min=z_min, g_max=g_max)
    assert _message(e) == f"need z_min >= 0 and g_max > 0; got {text}"


def test_deletion_rule_keeps_force_from_z_min_and_distance_up_to_g_max():
    rule = sip.DeletionRule(z_min=0.1, g_max=0.01)
    keep = rule.masks([[0.11, 0.1, 0.09, 0.5, 0.5, 0.5], []],
                      [[0.0, 0.0, 0.0, 0.009, 0.01, 0.011], []])
    assert [k.tolist() for k in keep] == [[True, True, False, True, True, False], []]


def test_deletion_rule_needs_one_array_per_step():
    with pytest.raises(ValueError) as e:
        sip.DeletionRule().masks([np.zeros(1)], [])
    assert _message(e) == "forces and distances need one array per step; got 1 and 0"


# -- OracleConfig -----------------------------------------------------------------------


def test_oracle_config_accepts_both_kinds_and_its_limits():
    assert sip.OracleConfig(kind="mvo").kind == "mvo"
    assert sip.OracleConfig(kind="tamvo").kind == "tamvo"
    c = sip.OracleConfig(n_t=0, disturbances=(1e-12,), d_max=1e-12, d_min=0.0)
    assert (c.n_t, c.disturbances, c.d_max, c.d_min) == (0, (1e-12,), 1e-12, 0.0)


@pytest.mark.parametrize("kw, text", [
    (dict(kind="MVO"), "oracle kind must be 'mvo' or 'tamvo'; got 'MVO'"),
    (dict(n_t=-1), "n_t must be >= 0; got -1"),
    (dict(disturbances=(1e-2, 0.0)), "disturbances must be positive sizes; got (0.01, 0.0)"),
    (dict(d_max=0.0), "need d_max > 0 and d_min >= 0; got 0.0, 0.001"),
    (dict(d_min=-1e-12), "need d_max > 0 and d_min >= 0; got 0.01, -1e-12"),
])
def test_oracle_config_rejects_each_bad_setting(kw, text):
    with pytest.raises(ValueError) as e:
        sip.OracleConfig(**kw)
    assert _message(e) == text


def test_named_oracles_are_the_thesis_variants():
    want = {"mvo": ("mvo", 0, ()), "tamvo": ("tamvo", 0, ()),
            "tamvo+sd": ("tamvo", 0, (1e-2,)), "tamvo+ts": ("tamvo", 1, ()),
            "tamvo+sd+ts": ("tamvo", 1, (1e-2,))}
    for name, (kind, n_t, dist) in want.items():
        c = sip.OracleConfig.named(name)
        assert (c.kind, c.n_t, c.disturbances, c.d_max, c.d_min) == (kind, n_t, dist, 1e-2, 1e-3)


def test_named_ignores_case_and_spaces_and_applies_overrides():
    assert sip.OracleConfig.named(" TAMVO + SD ") == sip.OracleConfig(n_t=0)
    assert sip.OracleConfig.named("mvo", n_t=2, d_max=0.02) == sip.OracleConfig(
        kind="mvo", n_t=2, disturbances=(), d_max=0.02)


def test_named_rejects_an_unknown_name_listing_the_known_ones():
    with pytest.raises(ValueError) as e:
        sip.OracleConfig.named("best")
    assert _message(e) == ("unknown oracle 'best'; pass one of "
                           "mvo, tamvo, tamvo+sd, tamvo+ts, tamvo+sd+ts")


# -- oracles ----------------------------------------------------------------------------


def _closest(table):
    """closest(poses): pose value v (first coordinate) -> table[v] = (cloud id, x, distance)."""

    def closest(poses):
        keys = np.asarray(poses)[..., 0]
        y = np.zeros((*keys.shape, 3))
        ids = np.zeros(keys.shape, dtype=np.int64)
        d = np.zeros(keys.shape)
        for idx in np.ndindex(keys.shape):
            ids[idx], y[idx][0], d[idx] = table[float(keys[idx])]
        return y, ids, d

    return closest


def _poses(*keys):
    return np.array([[float(k)] for k in keys])


def test_mvo_adds_points_closer_than_d_max_to_every_step_once():
    # Step 0 is inactive (1.1 d_max) and step 1 exactly at d_max; a later step
    # is still read. Step 4 repeats step 2's point.
    closest = _closest({0: (10, 0.1, 0.011), 1: (11, 0.2, 0.01), 2: (12, 0.3, 0.009),
                        3: (13, 0.4, -0.5)})
    index = sip.IndexSet(5)
    index.add(0, np.array([0.3005, 0, 0]), 99, 0.0)  # within d_min of point 12
    out = sip.mvo(_poses(0, 1, 2, 3, 2), index, closest, sip.OracleConfig.named("mvo"))
    assert [i.tolist() for i in out.ids] == [[99, 13], [12, 13], [12, 13], [12, 13], [12, 13]]
    assert out.points[1][:, 0].tolist() == [0.3, 0.4]
    assert [i.tolist() for i in index.ids] == [[99], [], [], [], []]  # input untouched


def test_tamvo_adds_points_closer_than_d_max_at_their_own_step():
    closest = _closest({0: (10, 0.1, 0.011), 1: (11, 0.2, 0.01), 2: (12, 0.3, 0.009)})
    index = sip.IndexSet(3)
    index.add(0, np.array([0.9, 0, 0]), 99, 0.0)
    out = sip.tamvo(_poses(0, 1, 2), index, closest, sip.OracleConfig.named("tamvo"))
    assert [i.tolist() for i in out.ids] == [[99], [], [12]]
    assert [i.tolist() for i in index.ids] == [[99], [], []]


@pytest.mark.parametrize("n_t, want", [
    (1, [[10, 11], [10, 11, 12], [11, 12, 13], [12, 13, 14], [13, 14]]),
    (2, [[10, 11, 12], [10, 11, 12, 13], [10, 11, 12, 13, 14], [11, 12, 13, 14],
         [12, 13, 14]]),
])
def test_tamvo_time_smoothing_takes_the_window_t_minus_n_t_to_t_plus_n_t(n_t, want):
    closest = _closest({k: (10 + k, 0.1 * k, 0.0) for k in range(5)})
    cfg = sip.OracleConfig(n_t=n_t, disturbances=())
    out = sip.tamvo(_poses(0, 1, 2, 3, 4), sip.IndexSet(5), closest, cfg)
    assert [i.tolist() for i in out.ids] == want


def test_tamvo_spatial_disturbances_add_new_active_ids_of_every_size():
    # Size 0.01 -> poses 100 + k, size 0.02 -> 200 + k (k = 0..2).
    closest = _closest({
        0: (10, 0.1, 0.0),
        100: (20, 0.2, 0.009),  # new id, 0.9 d_max: added
        101: (10, 0.5, 0.0),  # id of the nominal point elsewhere: not added
        102: (21, 0.6, 0.011),  # 1.1 d_max: not added
        200: (22, 0.7, 0.01),  # exactly d_max: not added
        201: (23, 0.8, -0.1),  # penetrating: added
        202: (20, 0.9, 0.0),  # id already a candidate: not added
    })
    calls = []

    def disturb(poses, n_s):
        calls.append((poses.copy(), n_s))
        base = 100.0 if n_s == 0.01 else 200.0
        return np.stack([np.full((len(poses), 1), base + k) for k in range(3)], axis=1)

    cfg = sip.OracleConfig(n_t=0, disturbances=(0.01, 0.02))
    out = sip.tamvo(_poses(0), sip.IndexSet(1), closest, cfg, disturb)
    assert out.ids[0].tolist() == [10, 20, 23]
    assert out.points[0][:, 0].tolist() == [0.1, 0.2, 0.8]
    assert [(p.tolist(), s) for p, s in calls] == [([[0.0]], 0.01), ([[0.0]], 0.02)]


def test_tamvo_spatial_disturbances_need_a_disturb_function():
    cfg = sip.OracleConfig(n_t=0, disturbances=(0.01,))
    with pytest.raises(ValueError) as e:
        sip.tamvo(_poses(0), sip.IndexSet(1), _closest({0: (10, 0.1, 0.0)}), cfg)
    assert _message(e) == "spatial disturbances need a disturb function"


def test_run_oracle_dispatches_on_kind():
    closest = _closest({0: (10, 0.1, 0.5), 1: (11, 0.2, 0.0), 100: (20, 0.3, 0.0)})
    poses = _poses(0, 1)
    mvo = sip.run_oracle(poses, sip.IndexSet(2), closest, sip.OracleConfig.named("mvo"))
    assert [i.tolist() for i in mvo.ids] == [[11], [11]]
    ta = sip.run_oracle(poses, sip.IndexSet(2), closest, sip.OracleConfig.named("tamvo"))
    assert [i.tolist() for i in ta.ids] == [[], [11]]

    def disturb(p, n_s):
        return np.full((len(p), 1, 1), 100.0)

    sd = sip.run_oracle(poses, sip.IndexSet(2), closest, sip.OracleConfig.named("tamvo+sd"),
                        disturb)
    assert [i.tolist() for i in sd.ids] == [[20], [11, 20]]


# -- merit, penalty, line search --------------------------------------------------------


def test_merit_adds_mu_times_the_l1_violation():
    assert sip.merit(1.0, np.array([0.5, -0.25]), 2.0) == 2.5
    assert sip.merit(-1.0, np.array([3.0]), 0.5) == 0.5


def test_choose_penalty_doubles_eq_3_6_above_the_floor():
    assert sip.choose_penalty(3.0, 0.5, floor=1.0) == 12.0
    assert sip.choose_penalty(0.55, 1.0) == pytest.approx(1.1)  # just above the floor 1
    assert sip.choose_penalty(0.45, 1.0) == 1.0  # 0.9 would be below it
    assert sip.choose_penalty(0.45, 1.0, floor=0.5) == pytest.approx(0.9)


def test_choose_penalty_falls_back_to_the_floor():
    assert sip.choose_penalty(3.0, 0.0, floor=2.0) == 2.0  # no violation
    assert sip.choose_penalty(3.0, -1.0, floor=2.0) == 2.0
    assert sip.choose_penalty(float("inf"), 0.5, floor=2.0) == 2.0
    assert sip.choose_penalty(float("nan"), 0.5, floor=2.0) == 2.0


def test_backtracking_accepts_the_first_step_that_does_not_raise_the_merit():
    tried = []

    def phi(a):
        tried.append(a)
        return 3.0 if a > 0.3 else 2.0  # equal to phi0 from alpha 0.25 on

    res = sip.backtracking(phi, 2.0, shrink=0.5, max_steps=5)
    assert tried == [1.0, 0.5, 0.25]
    assert (res.alpha, res.accepted, res.steps, res.merit) == (0.25, True, 2, 2.0)
    assert res.accepted is True


def test_backtracking_defaults_are_shrink_0_8_and_20_reductions():
    tried = []
    res = sip.backtracking(lambda a: tried.append(a) or 1.0, 0)
    assert len(tried) == 21 and tried[:3] == [1.0, 0.8, 0.8 * 0.8]
    assert (res.alpha, res.accepted, res.steps, res.merit) == (0.0, False, 20, 0.0)
    assert res.accepted is False and isinstance(res.merit, float)


def test_backtracking_with_no_reductions_tries_only_the_full_step():
    tried = []
    res = sip.backtracking(lambda a: tried.append(a) or 1.0, 0.5, shrink=0.5, max_steps=0)
    assert tried == [1.0]
    assert (res.alpha, res.accepted, res.steps, res.merit) == (0.0, False, 0, 0.5)


@pytest.mark.parametrize("shrink", [1e-9, 0.999])
def test_backtracking_accepts_shrink_inside_0_1(shrink):
    assert sip.backtracking(lambda a: 0.0, 0.0, shrink=shrink).accepted


@pytest.mark.parametrize("kw, text", [(dict(shrink=0.0), "shrink must be in (0, 1); got 0.0"),
                                      (dict(shrink=1.0), "shrink must be in (0, 1); got 1.0"),
                                      (dict(max_steps=-1), "max_steps must be >= 0; got -1")])
def test_backtracking_rejects_bad_settings(kw, text):
    with pytest.raises(ValueError) as e:
        sip.backtracking(lambda a: 0.0, 0.0, **kw)
    assert _message(e) == text


# -- convergence ------------------------------------------------------------------------

_OK = dict(step_norm=0.0, n_xz=1, comp_gap=0.0, n_cc=1, balance=0.0, n_steps=1,
           penetration=0.0)
_TOL = sip.Tolerances()  # 1e-4 each


def _fails(tol=_TOL, **kw):
    return sip.convergence_failures(sip.ConvergenceTerms(**{**_OK, **kw}), tol)


def test_convergence_defaults_pass():
    assert _fails() == []


@pytest.mark.parametrize("n_xz, bound", [(100, "0.01"), (0, "0.0001"), (1, "0.0001")])
def test_step_condition_bounds_the_step_by_eps_x_times_n_xz(n_xz, bound):
    limit = 1e-4 * max(n_xz, 1)
    assert _fails(step_norm=0.9 * limit, n_xz=n_xz) == []
    step = 1.1 * limit
    assert _fails(step_norm=step, n_xz=n_xz) == [f"step {step:.3g} > {bound}"]


def test_step_condition_passes_at_its_bound():
    tol = sip.Tolerances(step=0.25)
    assert _fails(tol, step_norm=1.0, n_xz=4) == []


@pytest.mark.parametrize("n_cc, bound", [(100, "0.01"), (0, "0.0001")])
def test_complementarity_condition_bounds_the_gap_by_eps_gap_times_n_cc(n_cc, bound):
    limit = 1e-4 * max(n_cc, 1)
    assert _fails(comp_gap=0.9 * limit, n_cc=n_cc) == []
    gap = 1.1 * limit
    assert _fails(comp_gap=gap, n_cc=n_cc) == [f"complementarity {gap:.3g} > {bound}"]


def test_complementarity_conditions_pass_at_their_bounds():
    tol = sip.Tolerances(gap=0.25)
    assert _fails(tol, comp_gap=1.0, n_cc=4, comp_max=0.25) == []


def test_single_pair_condition_bounds_the_largest_gap_by_eps_gap():
    assert _fails(comp_max=0.9e-4) == []
    assert _fails(comp_max=1.1e-4) == ["complementarity of one pair 0.00011 > 0.0001"]


def test_balance_condition_bounds_the_sum_by_eps_s_times_t():
    assert _fails(balance=0.9e-3, n_steps=10) == []
    assert _fails(balance=1.1e-3, n_steps=10) == ["balance 0.0011 > 0.001"]
    assert _fails(sip.Tolerances(balance=0.25), balance=1.0, n_steps=4) == []


def test_penetration_condition_is_strict_at_eps_p_times_t():
    assert _fails(penetration=0.9e-3, n_steps=10) == []
    assert _fails(penetration=1.1e-3, n_steps=10) == ["penetration 0.0011 >= 0.001"]
    # Strict: a penetration equal to the bound fails.
    assert _fails(sip.Tolerances(penetration=0.25), penetration=1.0, n_steps=4) == [
        "penetration 1 >= 1"]


def test_relaxation_condition_needs_the_final_relaxation():
    assert _fails(relaxation=1e-3, relaxation_final=1e-3) == []
    assert _fails(relaxation=0.9e-3, relaxation_final=1e-3) == []
    assert _fails(relaxation=1.1e-3, relaxation_final=1e-3) == [
        "relaxation 0.0011 not yet at its final 0.001"]


def test_all_failures_are_listed_in_order():
    assert _fails(step_norm=1.0, comp_gap=1.0, comp_max=1.0, balance=1.0, penetration=1.0,
                  relaxation=1.0) == [
        "step 1 > 0.0001", "complementarity 1 > 0.0001",
        "complementarity of one pair 1 > 0.0001", "balance 1 > 0.0001",
        "penetration 1 >= 0.0001", "relaxation 1 not yet at its final 0"]


def test_inner_cap_grows_by_slope_up_to_cap():
    cfg = sip.ExchangeConfig()  # min(30 + 10 k, 200)
    assert [cfg.inner_cap(k) for k in (0, 1, 16, 17, 18)] == [30, 40, 190, 200, 200]
    assert sip.ExchangeConfig(inner_iters=(5, 3, 11)).inner_cap(2) == 11


def _record(mean):
    return sip.IterationRecord(k=0, index_points=0, mean_index_per_step=mean,
                               inner_iterations=0, inner_success=True, alpha=1.0,
                               accepted=True, merit=0.0, failures=[], time_s=0.0)


def test_mean_index_points_averages_the_per_step_means():
    assert sip.mean_index_points([]) == 0.0
    assert sip.mean_index_points([_record(1.0), _record(2.5)]) == 1.75


# -- the exchange loop ------------------------------------------------------------------

# Seconds the stub spends per call, as exact binary fractions.
ORACLE_S, BUILD_S, SOLVE_S, CHECK_S = 1.0, 2.0, 4.0, 16.0
ITERATION_S = ORACLE_S + BUILD_S + SOLVE_S + CHECK_S  # 23


class _Clock:
    def __init__(self):
        self.now = 100.0  # nonzero, so t0 cannot cancel out

    def perf_counter(self):
        return self.now


@pytest.fixture
def clock(monkeypatch):
    c = _Clock()
    monkeypatch.setattr(sip, "time", c)
    return c


def _sol(move=1.0, success=True, infeasible=False, iterations=3, derive_s=0.0,
         message="scripted", seconds=SOLVE_S):
    return dict(move=move, success=success, infeasible=infeasible, iterations=iterations,
                derive_s=derive_s, message=message, seconds=seconds)


class _Stub:
    """Two steps; w = [x, forces of step 0, forces of step 1]; scripted solves.

    Solve i moves x by ``solves[i]["move"]`` (the last entry repeats) and sets
    the forces of the built index from ``forces`` by cloud id (else keeps them).
    ``objective`` and ``violation`` are functions of x; ``terms`` are
    ConvergenceTerms overrides per call (the last repeats).
    """

    n_steps = 2

    def __init__(self, clock, *, x0=1.0, solves=None, objective=lambda x: -x,
                 violation=lambda x: 0.0, terms=({},), forces=None, dist=None):
        self.clock, self.x0, self.script = clock, x0, list(solves or [_sol()])
        self.f, self.v, self.terms = objective, violation, list(terms)
        self.forces, self.dist = forces, dist
        self.builds, self.solves, self.checks, self.activity = [], [], [], []

    def initial_guess(self):
        return np.array([self.x0])

    def poses(self, x):
        return np.full((2, 1), x[0])

    def build(self, index, k, x):
        self.clock.now += BUILD_S
        self.index = index.copy()
        self.builds.append((k, index.counts().tolist(), float(x[0])))

    def pack(self, x, z):
        return np.concatenate([x, *z])

    def unpack(self, w):
        cuts = np.cumsum([1, *self.index.counts()])
        return w[:1], [w[a:b] for a, b in itertools.pairwise(cuts)]

    def zero_forces(self, index):
        return [np.zeros(m) for m in index.counts()]

    def solve(self, w0, max_iter, time_left):
        s = self.script[min(len(self.solves), len(self.script) - 1)]
        self.solves.append((w0.tolist(), max_iter, time_left))
        self.clock.now += s["seconds"]
        x, z = self.unpack(w0)
        if self.forces is not None:
            z = [np.array([self.forces[int(i)] for i in ids]) for ids in self.index.ids]
        w1 = self.pack(x + s["move"], z)
        return sip.InnerSolution(w1, s["success"], s["infeasible"], s["iterations"],
                                 s["message"], s["derive_s"])

    def interpolate(self, w0, w1, alpha):
        return w0 + alpha * (w1 - w0)

    def violation(self, w):
        return np.array([self.v(w[0])])

    def objective(self, w):
        return float(self.f(w[0]))

    def step_norm(self, w0, w1):
        return float(np.linalg.norm(w1 - w0))

    def convergence(self, w, step_norm):
        self.clock.now += CHECK_S
        self.checks.append((w.tolist(), step_norm))
        extra = self.terms[min(len(self.checks) - 1, len(self.terms) - 1)]
        return sip.ConvergenceTerms(**{**_OK, "n_steps": 2, "step_norm": step_norm, **extra})

    def index_activity(self, x, z, index):
        self.activity.append((x.tolist(), [zt.tolist() for zt in z], index.counts().tolist()))
        return ([zt.copy() for zt in z],
                [np.array([self.dist[int(i)] for i in ids]) for ids in index.ids])


class _Oracle:
    """Adds ``adds[k]`` = [(step, cloud id), ...] at call k (point [id, 0, 0])."""

    def __init__(self, clock, adds=()):
        self.clock, self.adds, self.poses = clock, list(adds), []

    def __call__(self, poses, index):
        self.clock.now += ORACLE_S
        self.poses.append(poses[:, 0].tolist())
        out = index.copy()
        for t, i in self.adds[len(self.poses) - 1] if len(self.poses) <= len(self.adds) else ():
            out.add(t, np.array([float(i), 0, 0]), i, 0.0)
        return out


STEP1 = "step 1 > 0.0001"


def test_exchange_records_every_iteration_exactly(clock):
    # Iteration 0 adds three points at step 0, iteration 1 none: the index is
    # stable, only the step fails, so the loop stops after iteration 1.
    prob = _Stub(clock, solves=[_sol(derive_s=0.25)])
    oracle = _Oracle(clock, [[(0, 1), (0, 2), (0, 3)]])
    seen = []
    out = sip.exchange(prob, oracle, sip.ExchangeConfig(), progress=seen.append)
    assert out.status is PlanStatus.SUCCESS
    assert out.message == "converged: index set stable, conditions 2-4 met"
    assert out.w.tolist() == [3.0, 0.0, 0.0, 0.0]
    assert [i.tolist() for i in out.index.ids] == [[1, 2, 3], []]
    assert len(seen) == 2 and all(a is b for a, b in zip(seen, out.history, strict=True))
    assert oracle.poses == [[1.0, 1.0], [2.0, 2.0]]
    assert prob.builds == [(0, [3, 0], 1.0), (1, [3, 0], 2.0)]
    assert prob.solves == [([1.0, 0, 0, 0], 30, 600.0), ([2.0, 0, 0, 0], 40, 577.0)]
    assert prob.checks == [([2.0, 0, 0, 0], 1.0), ([3.0, 0, 0, 0], 1.0)]
    want = dict(index_points=3, mean_index_per_step=1.5, inner_iterations=3,
                inner_success=True, alpha=1.0, accepted=True, failures=[STEP1],
                oracle_s=ORACLE_S, setup_s=BUILD_S, solve_s=SOLVE_S, line_search_s=CHECK_S,
                derive_s=0.25)
    for k, rec in enumerate(out.history):
        assert dataclasses.asdict(rec) == {**want, "k": k, "merit": -2.0 - k,
                                           "time_s": ITERATION_S * (k + 1)}


def test_exchange_converged_returns_its_iterate(clock):
    prob = _Stub(clock, solves=[_sol(move=0.0)])
    out = sip.exchange(prob, _Oracle(clock, [[(1, 5)]]), sip.ExchangeConfig())
    assert out.status is PlanStatus.SUCCESS and out.message == "converged"
    assert out.w.tolist() == [1.0, 0.0]
    assert [i.tolist() for i in out.index.ids] == [[], [5]]
    assert len(out.history) == 1 and out.history[0].failures == []


@pytest.mark.parametrize("limit, text, n", [(41.4, "41", 2), (46.0, "46", 2), (46.5, "46", 3),
                                           (50.6, "51", 3)])
def test_exchange_times_out_when_no_time_is_left(clock, limit, text, n):
    # 23 s per iteration: 46 s are used up exactly after two, so a third
    # starts only under a larger limit.
    prob = _Stub(clock)
    cfg = sip.ExchangeConfig(time_limit=limit, stable_index_stop=False)
    out = sip.exchange(prob, _Oracle(clock, [[(0, 1)]]), cfg)
    assert out.status is PlanStatus.TIMEOUT
    assert out.message == f"time limit {text} s reached after {n} outer iterations"
    assert len(out.history) == n and out.w.tolist() == [1.0 + n, 0.0]
    assert [i.tolist() for i in out.index.ids] == [[1], []]
    # The time left is handed to each solve.
    assert [s[2] for s in prob.solves] == pytest.approx([limit - 23.0 * k for k in range(n)])


def test_exchange_with_no_time_returns_nothing(clock):
    out = sip.exchange(_Stub(clock), _Oracle(clock), sip.ExchangeConfig(time_limit=0.0))
    assert out.status is PlanStatus.TIMEOUT
    assert out.message == "time limit 0 s reached after 0 outer iterations"
    assert out.w is None and out.history == [] and out.index.total() == 0


def test_exchange_stops_at_an_infeasible_inner_problem_when_asked(clock):
    prob = _Stub(clock, solves=[_sol(), _sol(success=False, infeasible=True,
                                             message="no feasible point")])
    cfg = sip.ExchangeConfig(stop_on_infeasible=True, stable_index_stop=False)
    out = sip.exchange(prob, _Oracle(clock, [[(0, 1)]]), cfg)
    assert out.status is PlanStatus.INFEASIBLE
    assert out.message == "inner problem infeasible at outer iteration 1: no feasible point"
    assert out.w.tolist() == [2.0, 0.0]  # x_1, the point P_1 was built at
    assert len(out.history) == 1 and [i.tolist() for i in out.index.ids] == [[1], []]


def test_exchange_reports_infeasible_when_the_last_inner_problem_was(clock):
    prob = _Stub(clock, solves=[_sol(success=False, infeasible=True)])
    out = sip.exchange(prob, _Oracle(clock), sip.ExchangeConfig(max_outer=2))
    assert out.status is PlanStatus.INFEASIBLE
    assert out.message == ("the last inner problem was locally infeasible after 2 outer "
                           f"iterations: {STEP1}")
    assert len(out.history) == 2 and out.w.tolist() == [3.0]
    assert out.index.total() == 0


@pytest.mark.parametrize("solves", [
    [_sol(success=False, infeasible=True), _sol(success=False)],  # feasible at the end
    [_sol(success=True, infeasible=True)],  # a solve reported successful
])
def test_exchange_reports_not_converged_unless_the_last_solve_failed_infeasible(clock, solves):
    prob = _Stub(clock, solves=solves, terms=[{"balance": 1.0, "penetration": 1.0}])
    out = sip.exchange(prob, _Oracle(clock), sip.ExchangeConfig(max_outer=2))
    assert out.status is PlanStatus.NOT_CONVERGED
    assert out.message == (f"not converged in 2 outer iterations: {STEP1}; balance 1 > 0.0002; "
                           "penetration 1 >= 0.0002")
    assert len(out.history) == 2 and out.w.tolist() == [3.0]
    assert out.index.total() == 0


def test_exchange_with_no_iterations_is_not_converged(clock):
    out = sip.exchange(_Stub(clock), _Oracle(clock), sip.ExchangeConfig(max_outer=0))
    assert out.status is PlanStatus.NOT_CONVERGED
    assert out.message == "not converged in 0 outer iterations: "
    assert out.w is None and out.history == []


def test_stable_index_stop_needs_no_new_point(clock):
    # One new point every iteration: added == 1 is not a stable index set.
    oracle = _Oracle(clock, [[(0, 1)], [(0, 2)], [(1, 3)]])
    out = sip.exchange(_Stub(clock), oracle, sip.ExchangeConfig(max_outer=3))
    assert out.status is PlanStatus.NOT_CONVERGED
    assert out.message == f"not converged in 3 outer iterations: {STEP1}"


@pytest.mark.parametrize("kw, solve", [(dict(stable_index_stop=False), _sol()),
                                       ({}, _sol(success=False))])
def test_stable_index_stop_needs_the_option_and_a_solved_inner_problem(clock, kw, solve):
    out = sip.exchange(_Stub(clock, solves=[solve]), _Oracle(clock),
                       sip.ExchangeConfig(max_outer=2, **kw))
    assert out.status is PlanStatus.NOT_CONVERGED and len(out.history) == 2


def test_stable_index_stop_needs_only_the_step_failing(clock):
    prob = _Stub(clock, terms=[{"balance": 1.0}])
    out = sip.exchange(prob, _Oracle(clock), sip.ExchangeConfig(max_outer=2))
    assert out.status is PlanStatus.NOT_CONVERGED
    assert out.history[0].failures == [STEP1, "balance 1 > 0.0002"]


def _uphill(clock, **kw):
    # f = x: every step of +1 raises the merit.
    return _Stub(clock, x0=0.0, objective=lambda x: x, **kw)


REJECTED = "line search: no decrease of the merit in 20 reductions (step rejected)"


def test_stable_index_stop_after_a_rejected_step_keeps_x_k(clock):
    prob = _uphill(clock)
    out = sip.exchange(prob, _Oracle(clock), sip.ExchangeConfig())
    assert out.status is PlanStatus.SUCCESS
    assert out.message == ("converged: index set stable, the solved P_k's step raised the "
                           "merit, x_k kept")
    assert out.w.tolist() == [0.0] and len(out.history) == 1
    rec = out.history[0]
    assert (rec.alpha, rec.accepted, rec.merit, rec.failures) == (0.0, False, 0.0, [REJECTED])
    assert prob.checks == [([0.0], 0.0)]
    assert len(prob.solves) == 1  # a successful solve is not continued


def test_rejected_step_is_listed_first_and_blocks_the_stop(clock):
    out = sip.exchange(_uphill(clock, terms=[{"balance": 1.0}]), _Oracle(clock),
                       sip.ExchangeConfig(max_outer=2))
    assert out.status is PlanStatus.NOT_CONVERGED
    assert out.history[0].failures == [REJECTED, "balance 1 > 0.0002"]


class _Probe:
    """An oracle that finds point 7 only where the trajectory reaches x >= 1."""

    def __init__(self):
        self.poses = []

    def __call__(self, poses, index):
        self.poses.append(poses[:, 0].tolist())
        out = index.copy()
        if poses[0, 0] >= 1.0:
            out.add(0, np.array([7.0, 0, 0]), 7, 0.0)
        return out


@pytest.mark.parametrize("probe", [True, False])
def test_a_rejected_step_queries_the_oracle_where_it_went(clock, probe):
    # Every step of +1 raises the merit (f = x) and is rejected, so x stays at 0;
    # the step went to x = 1, where the oracle finds a point x = 0 does not show.
    oracle = _Probe()
    cfg = sip.ExchangeConfig(max_outer=2, stable_index_stop=False, probe_rejected=probe)
    out = sip.exchange(_uphill(clock, terms=[{"balance": 1.0}]), oracle, cfg)
    assert [h.accepted for h in out.history] == [False, False]
    if probe:
        # iteration 1: at x_k, then at the rejected solution of iteration 0
        assert oracle.poses == [[0.0, 0.0], [0.0, 0.0], [1.0, 1.0]]
        assert [i.tolist() for i in out.index.ids] == [[7], []]
    else:
        assert oracle.poses == [[0.0, 0.0], [0.0, 0.0]]
        assert [i.tolist() for i in out.index.ids] == [[], []]


# Line search on f = x^3 with |b| = |x - 2| from x = 1 to 2: grad f . p = 3,
# ||b||_1 = 1, mu = 2 * 3 / 1 = 6, phi0 = 1 + 6 = 7 and
# phi(alpha) = (1 + alpha)^3 + 6 (1 - alpha): 8 at 1, 7.032 at 0.8,
# 6.570944 at 0.64, 6.375 at 0.5.
def _cubic(clock):
    return _Stub(clock, objective=lambda x: x**3, violation=lambda x: abs(x - 2.0))


def test_line_search_uses_the_penalty_of_eq_3_6(clock):
    prob = _cubic(clock)
    out = sip.exchange(prob, _Oracle(clock), sip.ExchangeConfig(max_outer=1))
    rec = out.history[0]
    assert rec.accepted and rec.alpha == 0.8 * 0.8
    assert rec.merit == pytest.approx(6.570944, abs=1e-8)
    assert prob.checks[0][1] == 0.8 * 0.8  # step norm alpha * ||dw||
    assert out.w.tolist() == [1.0 + 0.8 * 0.8]


def test_line_search_uses_the_configured_shrink(clock):
    out = sip.exchange(_cubic(clock), _Oracle(clock), sip.ExchangeConfig(max_outer=1,
                                                                         shrink=0.5))
    rec = out.history[0]
    assert (rec.accepted, rec.alpha) == (True, 0.5)
    assert rec.merit == pytest.approx(6.375, abs=1e-8)
    assert rec.failures == ["step 0.5 > 0.0001"]


def test_line_search_uses_the_configured_reductions(clock):
    out = sip.exchange(_cubic(clock), _Oracle(clock),
                       sip.ExchangeConfig(max_outer=1, max_line_steps=1))
    rec = out.history[0]
    assert (rec.accepted, rec.alpha) == (False, 0.0)
    assert rec.merit == pytest.approx(7.0, abs=1e-8)
    assert rec.failures == ["line search: no decrease of the merit in 1 reductions "
                            "(step rejected)"]
    assert out.w.tolist() == [1.0]


def test_line_search_uses_the_penalty_floor(clock):
    # mu = 10: phi0 = 11 > phi(1) = 8.
    out = sip.exchange(_cubic(clock), _Oracle(clock),
                       sip.ExchangeConfig(max_outer=1, penalty_floor=10.0))
    rec = out.history[0]
    assert (rec.accepted, rec.alpha, rec.merit) == (True, 1.0, 8.0)


# Continuing an unfinished solve: f = (x - 2)^2 from x = 0; the capped solve
# stops at -1 (every step towards it raises f), the continued one reaches 2.
def _unfinished(clock, first=None):
    first = first or _sol(move=-1.0, success=False, iterations=5, derive_s=0.25,
                          message="Maximum_Iterations_Exceeded")
    return _Stub(clock, x0=0.0, objective=lambda x: (x - 2.0) ** 2,
                 solves=[first, _sol(move=3.0, iterations=7, derive_s=0.5, seconds=8.0)])


def test_an_unfinished_solve_that_raises_the_merit_is_continued(clock):
    prob = _unfinished(clock)
    out = sip.exchange(prob, _Oracle(clock), sip.ExchangeConfig(max_outer=1))
    # The continuation starts where the capped solve stopped, with the time left.
    assert prob.solves == [([0.0], 30, 600.0), ([-1.0], 30, 593.0)]
    assert out.w.tolist() == [2.0]
    rec = out.history[0]
    assert (rec.accepted, rec.alpha, rec.merit, rec.inner_success) == (True, 1.0, 0.0, True)
    assert (rec.inner_iterations, rec.derive_s) == (12, 0.75)
    assert (rec.time_s, rec.oracle_s, rec.setup_s, rec.solve_s, rec.line_search_s) == (
        31.0, ORACLE_S, BUILD_S, SOLVE_S + 8.0, CHECK_S)
    assert out.message == "converged: index set stable, conditions 2-4 met"


@pytest.mark.parametrize("limit, continued", [(7.0, False), (6.3, False), (7.5, True),
                                              (7.7, True)])
def test_an_unfinished_solve_is_continued_only_with_time_left(clock, limit, continued):
    # The capped solve ends 7 s into the run.
    prob = _unfinished(clock)
    sip.exchange(prob, _Oracle(clock), sip.ExchangeConfig(max_outer=1, time_limit=limit))
    assert [s[2] for s in prob.solves] == ([limit, limit - 7.0] if continued else [limit])


@pytest.mark.parametrize("first, kw", [
    (None, dict(continue_unfinished=False)),
    (_sol(move=-1.0, success=False, infeasible=True), {}),  # infeasible
    (_sol(move=-1.0, success=True), {}),  # solved: its step is the answer
    (_sol(move=1.0, success=False), {}),  # the step decreases the merit
])
def test_an_unfinished_solve_is_not_continued_otherwise(clock, first, kw):
    prob = _unfinished(clock, first)
    sip.exchange(prob, _Oracle(clock), sip.ExchangeConfig(max_outer=1, **kw))
    assert len(prob.solves) == 1


def test_exchange_deletes_points_by_the_rule_and_warm_starts_the_rest(clock):
    # After iteration 0: point 1 is too far (1.1 g_max), 3 pushes too little
    # (0.9 z_min); 2 sits at both limits and 4 inside them.
    prob = _Stub(clock, forces={1: 0.5, 2: 0.1, 3: 0.09, 4: 0.5, 5: 0.25},
                 dist={1: 0.011, 2: 0.01, 3: 0.0, 4: 0.009, 5: 0.0})
    oracle = _Oracle(clock, [[(0, 1), (0, 2), (0, 3), (1, 4)], [(0, 5)]])
    cfg = sip.ExchangeConfig(max_outer=2, deletion=sip.DeletionRule(z_min=0.1, g_max=0.01))
    out = sip.exchange(prob, oracle, cfg)
    assert prob.activity == [([2.0], [[0.5, 0.1, 0.09], [0.5]], [3, 1])]
    # Kept points keep their forces; the new point 5 starts at 0.
    assert prob.solves[1][0] == [2.0, 0.1, 0.0, 0.5]
    assert [i.tolist() for i in out.index.ids] == [[2, 5], [4]]
    assert out.w.tolist() == [3.0, 0.1, 0.25, 0.5]


def test_exchange_without_a_rule_keeps_every_point(clock):
    prob = _Stub(clock, forces={1: 0.0, 2: 0.5}, dist={1: 1.0, 2: 1.0})
    oracle = _Oracle(clock, [[(0, 1)], [(1, 2)]])
    out = sip.exchange(prob, oracle, sip.ExchangeConfig(max_outer=2))
    assert prob.activity == []
    assert prob.solves[1][0] == [2.0, 0.0, 0.0]
    assert [i.tolist() for i in out.index.ids] == [[1], [2]]


def _accepting(answer):
    calls = []

    def accept(w):
        calls.append(w.tolist())
        return list(answer)

    return accept, calls


def test_accept_is_the_last_test_of_a_converged_iterate(clock):
    accept, calls = _accepting(["too far"])
    prob = _Stub(clock, solves=[_sol(move=0.0)])
    out = sip.exchange(prob, _Oracle(clock), sip.ExchangeConfig(max_outer=1), accept=accept)
    assert calls == [[1.0]]
    assert out.status is PlanStatus.NOT_CONVERGED
    assert out.message == "not converged in 1 outer iterations: check: too far"


def test_accept_passing_lets_the_iterate_converge(clock):
    accept, calls = _accepting([])
    out = sip.exchange(_Stub(clock, solves=[_sol(move=0.0)]), _Oracle(clock),
                       sip.ExchangeConfig(), accept=accept)
    assert calls == [[1.0]] and out.message == "converged"


def test_accept_also_judges_an_iterate_failing_only_the_step(clock):
    # Its failures then block the stable-index stop.
    accept, calls = _accepting(["x"])
    out = sip.exchange(_Stub(clock), _Oracle(clock), sip.ExchangeConfig(max_outer=1),
                       accept=accept)
    assert calls == [[2.0]]
    assert out.status is PlanStatus.NOT_CONVERGED
    assert out.history[0].failures == [STEP1, "check: x"]


def test_accept_is_not_asked_while_other_conditions_fail(clock):
    accept, calls = _accepting(["x"])
    out = sip.exchange(_Stub(clock, terms=[{"balance": 1.0}]), _Oracle(clock),
                       sip.ExchangeConfig(max_outer=1), accept=accept)
    assert calls == []
    assert out.history[0].failures == [STEP1, "balance 1 > 0.0002"]


def test_deletion_keep_if_either_drops_only_points_far_and_idle():
    # (force, distance) against z_min 0.01 N and g_max 1 cm: only far-and-idle goes.
    rule = sip.DeletionRule(z_min=0.01, g_max=1e-2, keep_if="either")
    forces = [np.array([0.0, 0.0, 0.011, 0.011])]
    dists = [np.array([0.009, 0.011, 0.011, 0.009])]
    assert rule.masks(forces, dists)[0].tolist() == [True, False, True, True]
    both = sip.DeletionRule(z_min=0.01, g_max=1e-2)
    assert both.masks(forces, dists)[0].tolist() == [False, False, False, True]


def test_deletion_keep_if_must_be_named():
    with pytest.raises(ValueError) as e:
        sip.DeletionRule(keep_if="any")
    assert _message(e) == "keep_if must be 'both' or 'either'; got 'any'"


def test_deletion_keep_if_either_keeps_a_point_exactly_at_either_limit():
    rule = sip.DeletionRule(z_min=0.01, g_max=1e-2, keep_if="either")
    # At z_min exactly and far; idle and at g_max exactly: both stay.
    assert rule.masks([np.array([0.01, 0.0])], [np.array([0.5, 1e-2])])[0].tolist() == [
        True, True]
