"""The exchange-method core: index sets, oracles, merit, line search, convergence."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from contactbench.planners import sip


def _fake_closest(table):
    """closest(poses) that reads the answer for pose value p from ``table[p]``."""

    def closest(poses):
        keys = np.asarray(poses)[..., 0].astype(int)
        y = np.zeros((*keys.shape, 3))
        ids = np.zeros(keys.shape, dtype=np.int64)
        d = np.zeros(keys.shape)
        for idx in np.ndindex(keys.shape):
            pid, dist = table[int(keys[idx])]
            y[idx] = [pid * 0.01, 0, 0]
            ids[idx] = pid
            d[idx] = dist
        return y, ids, d

    return closest


def test_index_set_rejects_duplicates_and_keeps_order():
    s = sip.IndexSet(3)
    assert s.add(0, np.array([0.0, 0, 0]), 7, d_min=1e-3)
    assert not s.add(0, np.array([0.0005, 0, 0]), 8, d_min=1e-3)
    assert s.add(0, np.array([0.002, 0, 0]), 9, d_min=1e-3)
    assert s.counts().tolist() == [2, 0, 0]
    assert s.ids[0].tolist() == [7, 9]
    s.keep(0, np.array([False, True]))
    assert s.ids[0].tolist() == [9]
    c = s.copy()
    c.add(1, np.zeros(3), 1, 1e-3)
    assert s.total() == 1 and c.total() == 2


def test_mvo_adds_each_steps_closest_point_to_every_step():
    # pose values 0, 1, 2 -> closest points 10, 11 (too far: 0.5 m), 12
    closest = _fake_closest({0: (10, 0.0), 1: (11, 0.5), 2: (12, 0.001)})
    poses = np.array([[0.0], [1.0], [2.0]])
    out = sip.mvo(poses, sip.IndexSet(3), closest, sip.OracleConfig.named("mvo"))
    for t in range(3):
        assert sorted(out.ids[t].tolist()) == [10, 12]


def test_tamvo_keeps_points_at_their_step_and_smooths_in_time():
    closest = _fake_closest({0: (10, 0.0), 1: (11, 0.0), 2: (12, 0.0), 3: (13, 0.0)})
    poses = np.array([[0.0], [1.0], [2.0], [3.0]])
    plain = sip.tamvo(poses, sip.IndexSet(4), closest, sip.OracleConfig.named("tamvo"))
    assert [p.tolist() for p in plain.ids] == [[10], [11], [12], [13]]
    ts = sip.tamvo(poses, sip.IndexSet(4), closest, sip.OracleConfig.named("tamvo+ts"))
    assert [sorted(p.tolist()) for p in ts.ids] == [[10, 11], [10, 11, 12], [11, 12, 13],
                                                    [12, 13]]


def test_tamvo_spatial_disturbance_adds_points_of_disturbed_poses():
    # Disturbed poses carry value 100 + k; each maps to its own point.
    table = {0: (10, 0.0), **{100 + k: (20 + k, 0.005) for k in range(12)}}
    closest = _fake_closest(table)

    def disturb(poses, n_s):
        return np.stack([np.full((len(poses), 1), 100.0 + k) for k in range(12)], axis=1)

    out = sip.tamvo(np.array([[0.0]]), sip.IndexSet(1), closest,
                    sip.OracleConfig.named("tamvo+sd"), disturb)
    assert sorted(out.ids[0].tolist()) == [10, *range(20, 32)]
    # Beyond the activity threshold nothing from the disturbances is added.
    far = sip.OracleConfig.named("tamvo+sd", d_max=0.004)
    out = sip.tamvo(np.array([[0.0]]), sip.IndexSet(1), closest, far, disturb)
    assert out.ids[0].tolist() == [10]


def test_oracle_names_and_validation():
    assert sip.OracleConfig.named("TAMVO+SD+TS") == sip.OracleConfig()
    with pytest.raises(ValueError, match="pass one of"):
        sip.OracleConfig.named("best")
    with pytest.raises(ValueError, match="kind"):
        sip.OracleConfig(kind="greedy")


def test_merit_and_penalty():
    assert sip.merit(1.0, np.array([0.5, -0.25]), 2.0) == pytest.approx(2.5)
    # eq. 3.6 doubled: mu = 2 * (grad_f . p) / ||v||, floored.
    assert sip.choose_penalty(3.0, 0.5, floor=1.0) == pytest.approx(12.0)
    assert sip.choose_penalty(-3.0, 0.5, floor=1.0) == 1.0
    assert sip.choose_penalty(3.0, 0.0, floor=1.0) == 1.0


def test_backtracking_shrinks_until_decrease():
    calls = []

    def phi(a):
        calls.append(a)
        return (a - 0.3) ** 2  # below phi0 = 0.1 once alpha <= 0.616

    res = sip.backtracking(phi, 0.1, shrink=0.8, max_steps=20)
    assert res.accepted
    assert res.alpha == pytest.approx(0.8**3)
    assert calls[:4] == pytest.approx([1.0, 0.8, 0.64, 0.512])
    tried = []
    fail = sip.backtracking(lambda a: tried.append(a) or 1.0, 0.0, shrink=0.5, max_steps=3)
    # Every trial step raises the merit: no step is taken (Alg. 4.1 line 15).
    assert tried == pytest.approx([1.0, 0.5, 0.25, 0.125])
    assert not fail.accepted and fail.alpha == 0.0 and fail.steps == 3 and fail.merit == 0.0


def test_convergence_conditions_each_can_fail():
    ok = sip.ConvergenceTerms(step_norm=1e-5, n_xz=100, comp_gap=1e-4, n_cc=10, balance=1e-4,
                              n_steps=10, penetration=0.0)
    tol = sip.Tolerances()
    assert sip.convergence_failures(ok, tol) == []
    for field, value, word in [("step_norm", 1.0, "step"), ("comp_gap", 1.0, "complement"),
                               ("balance", 1.0, "balance"), ("penetration", 1e-2, "penet"),
                               ("relaxation", 1e-3, "relaxation")]:
        bad = dataclasses.replace(ok, **{field: value})
        fails = sip.convergence_failures(bad, tol)
        assert len(fails) == 1 and fails[0].startswith(word)


class _FakeProblem:
    """A one-variable exchange problem whose inner solve and measures are scripted."""

    n_steps = 2

    def __init__(self, *, step=1.0, balance=0.0, success=True, infeasible=False,
                 uphill=False):
        self.step, self.balance = step, balance
        self.uphill = uphill  # every step away from the start raises the merit
        self.success, self.infeasible = success, infeasible
        self.builds = 0

    def initial_guess(self):
        return np.zeros(1)

    def poses(self, x):
        return np.zeros((2, 1))

    def build(self, index, k, x):
        self.builds += 1

    def pack(self, x, z):
        return np.concatenate([x, *[zi.ravel() for zi in z]])

    def unpack(self, w):
        return w[:1], [np.zeros((0, 1)), np.zeros((0, 1))]

    def zero_forces(self, index):
        return [np.zeros((m, 1)) for m in index.counts()]

    def solve(self, w0, max_iter, time_left):
        return sip.InnerSolution(w0 + 1.0, self.success, self.infeasible, 3, "scripted")

    def interpolate(self, w0, w1, alpha):
        return (1 - alpha) * w0 + alpha * w1

    def violation(self, w):
        return np.abs(w[:1]) if self.uphill else np.zeros(1)

    def objective(self, w):
        return 0.0

    def step_norm(self, w0, w1):
        return self.step

    def convergence(self, w, step_norm):
        return sip.ConvergenceTerms(step_norm=step_norm, n_xz=1, comp_gap=0.0, n_cc=1,
                                    balance=self.balance, n_steps=2, penetration=0.0)


def _no_new_points(poses, index):
    return index


def test_exchange_converges_on_all_four_conditions():
    prob = _FakeProblem(step=0.0)
    out = sip.exchange(prob, _no_new_points, sip.ExchangeConfig(max_outer=5))
    assert out.status is sip.PlanStatus.SUCCESS and out.message == "converged"
    assert len(out.history) == 1


def test_exchange_stops_when_the_index_set_is_stable():
    prob = _FakeProblem(step=1.0)
    out = sip.exchange(prob, _no_new_points, sip.ExchangeConfig(max_outer=5))
    assert out.status is sip.PlanStatus.SUCCESS and "index set stable" in out.message
    strict = sip.exchange(_FakeProblem(step=1.0), _no_new_points,
                          sip.ExchangeConfig(max_outer=5, stable_index_stop=False))
    assert strict.status is sip.PlanStatus.NOT_CONVERGED and len(strict.history) == 5
    # A failed inner solve is never taken as converged.
    failed = sip.exchange(_FakeProblem(step=1.0, success=False), _no_new_points,
                          sip.ExchangeConfig(max_outer=4))
    assert failed.status is sip.PlanStatus.NOT_CONVERGED


def test_exchange_reports_balance_failures_and_infeasibility_as_statuses():
    out = sip.exchange(_FakeProblem(step=0.0, balance=1.0), _no_new_points,
                       sip.ExchangeConfig(max_outer=3))
    assert out.status is sip.PlanStatus.NOT_CONVERGED and "balance" in out.message
    inf = sip.exchange(_FakeProblem(success=False, infeasible=True, balance=1.0),
                       _no_new_points, sip.ExchangeConfig(max_outer=3))
    assert inf.status is sip.PlanStatus.INFEASIBLE and len(inf.history) == 3
    early = sip.exchange(_FakeProblem(success=False, infeasible=True), _no_new_points,
                         sip.ExchangeConfig(max_outer=3, stop_on_infeasible=True))
    assert early.status is sip.PlanStatus.INFEASIBLE and not early.history


def test_rejected_line_search_keeps_the_iterate_and_is_not_convergence():
    # The inner solution raises the merit at every trial step: the iterate must
    # stay put, and alpha = 0 must not pass condition 1 (step norm 0).
    out = sip.exchange(_FakeProblem(step=0.0, uphill=True), _no_new_points,
                       sip.ExchangeConfig(max_outer=3, stable_index_stop=False))
    assert out.status is sip.PlanStatus.NOT_CONVERGED
    assert np.array_equal(out.w, np.zeros(1))
    assert all(h.alpha == 0.0 and not h.accepted for h in out.history)
    assert all(h.failures and h.failures[0].startswith("line search") for h in out.history)


def test_stable_index_stop_after_a_rejected_step_keeps_the_iterate():
    # Index set stable, inner solve successful, conditions 2-4 met: after a
    # rejected step the stop returns x_k itself, never a point along the step.
    rejected = sip.exchange(_FakeProblem(step=1.0, uphill=True), _no_new_points,
                            sip.ExchangeConfig(max_outer=4))
    assert rejected.status is sip.PlanStatus.SUCCESS and len(rejected.history) == 1
    assert np.array_equal(rejected.w, np.zeros(1)) and "raised the merit" in rejected.message
    # A failed inner solve whose step is rejected is no reason to stop as solved;
    # the second identical iteration (same index set, iterate and relaxation, the
    # solve below its cap) is a stall: every later one would repeat it.
    failed = sip.exchange(_FakeProblem(step=1.0, uphill=True, success=False), _no_new_points,
                          sip.ExchangeConfig(max_outer=4))
    assert failed.status is sip.PlanStatus.NOT_CONVERGED and len(failed.history) == 2
    assert failed.message.startswith("stalled at outer iteration 1")
    assert np.array_equal(failed.w, np.zeros(1))
    # A relaxation still shrinking makes the next problem another one: no stall.
    shrinking = _FakeProblem(step=1.0, uphill=True, success=False)
    shrinking.convergence = lambda w, step_norm, p=shrinking: sip.ConvergenceTerms(
        step_norm=step_norm, n_xz=1, comp_gap=0.0, n_cc=1, balance=0.0, n_steps=2,
        penetration=0.0, relaxation=1.0 / p.builds)
    out = sip.exchange(shrinking, _no_new_points, sip.ExchangeConfig(max_outer=4))
    assert len(out.history) == 4
    # A solve that hit its cap may go further with the next, larger cap: no stall.
    capped = sip.exchange(_FakeProblem(step=1.0, uphill=True, success=False), _no_new_points,
                          sip.ExchangeConfig(max_outer=4, inner_iters=(6, 0, 6)))
    assert capped.status is sip.PlanStatus.NOT_CONVERGED and len(capped.history) == 4
    accepted = sip.exchange(_FakeProblem(step=1.0), _no_new_points,
                            sip.ExchangeConfig(max_outer=4))
    assert accepted.status is sip.PlanStatus.SUCCESS and len(accepted.history) == 1
    assert np.array_equal(accepted.w, np.ones(1))


def test_deletion_rule_masks():
    rule = sip.DeletionRule(z_min=0.1, g_max=0.01)
    keep = rule.masks([np.array([0.5, 0.05, 0.2]), np.zeros(0)],
                      [np.array([0.0, 0.0, 0.02]), np.zeros(0)])
    assert [k.tolist() for k in keep] == [[True, False, False], []]
    assert sip.DeletionRule().masks([np.array([0.0])], [np.array([5.0])])[0].tolist() == [True]
    with pytest.raises(ValueError, match="z_min >= 0 and g_max > 0"):
        sip.DeletionRule(z_min=-1.0)
    with pytest.raises(ValueError, match="one array per step"):
        rule.masks([np.zeros(1)], [])


class _ForceProblem(_FakeProblem):
    """Index points 1, 2 (step 0) and 3 (step 1) with scripted forces and distances."""

    def __init__(self):
        super().__init__(step=1.0)
        self.FORCE = {1: 0.5, 2: 0.0, 3: 0.2}
        self.DIST = {1: 0.0, 2: 0.0, 3: 0.5}
        self.warm_starts = []

    def build(self, index, k, x):
        super().build(index, k, x)
        self.index = index.copy()

    def unpack(self, w):
        z, off = [], 1
        for m in self.index.counts():
            z.append(w[off:off + m].reshape(m, 1))
            off += m
        return w[:1], z

    def solve(self, w0, max_iter, time_left):
        _, z = self.unpack(w0)
        self.warm_starts.append([zt.ravel().tolist() for zt in z])
        forces = [np.array([[self.FORCE[int(i)]] for i in ids]).reshape(-1, 1)
                  for ids in self.index.ids]
        return sip.InnerSolution(self.pack(w0[:1] + 1.0, forces), True, False, 3, "scripted")

    def index_activity(self, x, z, index):
        return ([zt[:, 0] for zt in z],
                [np.array([self.DIST[int(i)] for i in ids]) for ids in index.ids])


def test_exchange_applies_the_deletion_rule_and_drops_the_deleted_forces():
    def oracle(poses, index):
        out = index.copy()
        if index.total() == 0 and not getattr(oracle, "done", False):
            oracle.done = True
            for t, i in ((0, 1), (0, 2), (1, 3)):
                out.add(t, np.array([i, 0.0, 0.0]), i, 1e-3)
        return out

    prob = _ForceProblem()
    cfg = sip.ExchangeConfig(max_outer=5, deletion=sip.DeletionRule(z_min=0.1, g_max=0.1))
    out = sip.exchange(prob, oracle, cfg)
    assert out.status is sip.PlanStatus.SUCCESS
    assert [ids.tolist() for ids in out.index.ids] == [[1], []]
    # Iteration 0 starts from zero forces; iteration 1 keeps point 1's 0.5 N only.
    assert prob.warm_starts == [[[0.0, 0.0], [0.0]], [[0.5], []]]
    # Without a rule every point stays (Alg. 4.1).
    oracle.done = False
    kept = sip.exchange(_ForceProblem(), oracle, sip.ExchangeConfig(max_outer=5))
    assert [ids.tolist() for ids in kept.index.ids] == [[1, 2], [3]]


class _UnfinishedProblem(_FakeProblem):
    """An inner solve that stops short (cap reached) at a point that raises the merit.

    f(w) = (w - 2)^2 - 4: from 0 the capped solve stops at -1 (f = 5, every step
    towards it raises f); solving on from -1 reaches the minimum at 2.
    """

    def __init__(self):
        super().__init__(step=0.0)
        self.starts = []

    def solve(self, w0, max_iter, time_left):
        self.starts.append(float(w0[0]))
        done = w0[0] != 0.0
        return sip.InnerSolution(np.array([2.0 if done else -1.0]), done, False, 5,
                                 "scripted" if done else "Maximum_Iterations_Exceeded")

    def objective(self, w):
        return float((w[0] - 2.0) ** 2 - 4.0)


def test_an_unfinished_inner_solve_that_raises_the_merit_is_continued():
    prob = _UnfinishedProblem()
    out = sip.exchange(prob, _no_new_points, sip.ExchangeConfig(max_outer=1))
    assert prob.starts == [0.0, -1.0]  # the second solve starts where the first stopped
    assert out.history[0].accepted and np.array_equal(out.w, [2.0])
    assert out.history[0].inner_iterations == 10
    off = _UnfinishedProblem()
    out = sip.exchange(off, _no_new_points,
                       sip.ExchangeConfig(max_outer=1, continue_unfinished=False))
    assert off.starts == [0.0] and not out.history[0].accepted
