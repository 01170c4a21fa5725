"""The exchange method shared by the infinite-programming planners (thesis ch. 3 and 4).

An infinite program with complementarity constraints (eq. 3.2 / 4.7) is solved
as a sequence of finite MPCCs (eq. 3.3 / 4.8), each instantiated on an index
set of points chosen by an oracle. This module holds the problem-independent
parts of Alg. 3.1 and Alg. 4.1:

- :class:`IndexSet`: per-time-step index points, and the deletion rule of
  Alg. 3.1 line 6 (:class:`DeletionRule`; IPCC uses it, Alg. 4.1 keeps
  every point);
- the oracles MVO (Alg. 4.2) and TAMVO (Alg. 4.3), generic over a
  closest-point query and a pose disturbance;
- the merit function (eq. 3.5 / 4.9), the penalty choice (eq. 3.6, doubled)
  and the backtracking line search;
- the four convergence conditions of section 4.3.2;
- :func:`exchange`, the outer loop, driving any :class:`ExchangeProblem`.

No planner-specific code belongs here.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from contactbench.planners.result import PlanStatus

# -- index sets -------------------------------------------------------------------------


class IndexSet:
    """Index points per time step, in the object frame.

    ``points[t]`` is (M_t, D) float64; ``ids[t]`` the (M_t,) int64 cloud
    indices they came from. Points are appended in order, so per-point data
    (forces) kept in the same order warm-starts by padding with zeros.
    """

    def __init__(self, n_steps: int, dim: int = 3) -> None:
        if n_steps < 1:
            raise ValueError(f"n_steps must be >= 1; got {n_steps}")
        self.dim = dim
        self.points = [np.zeros((0, dim)) for _ in range(n_steps)]
        self.ids = [np.zeros(0, dtype=np.int64) for _ in range(n_steps)]

    @property
    def n_steps(self) -> int:
        return len(self.points)

    def copy(self) -> IndexSet:
        out = IndexSet(self.n_steps, self.dim)
        out.points = [p.copy() for p in self.points]
        out.ids = [i.copy() for i in self.ids]
        return out

    def counts(self) -> np.ndarray:
        """(T,) int64: index points per step."""
        return np.array([len(p) for p in self.points], dtype=np.int64)

    def total(self) -> int:
        return int(self.counts().sum())

    def is_new(self, t: int, y: np.ndarray, d_min: float) -> bool:
        """True if ``y`` is farther than ``d_min`` from every point of step ``t``."""
        p = self.points[t]
        return len(p) == 0 or bool(np.min(np.linalg.norm(p - y, axis=1)) > d_min)

    def add(self, t: int, y: np.ndarray, cloud_id: int, d_min: float) -> bool:
        """Append ``y`` to step ``t`` unless a point lies within ``d_min``; True if added."""
        y = np.asarray(y, dtype=np.float64).reshape(self.dim)
        if not self.is_new(t, y, d_min):
            return False
        self.points[t] = np.vstack([self.points[t], y[None]])
        self.ids[t] = np.append(self.ids[t], np.int64(cloud_id))
        return True

    def keep(self, t: int, mask: np.ndarray) -> None:
        """Delete the points of step ``t`` where ``mask`` is False (IPCC's exchange)."""
        m = np.asarray(mask, dtype=bool)
        self.points[t] = self.points[t][m]
        self.ids[t] = self.ids[t][m]


@dataclass(frozen=True)
class DeletionRule:
    """Alg. 3.1 line 6: keep index point y^i only if z^i >= z_min and g(x_k, y^i) <= g_max.

    z^i is the point's normal force and g its signed distance at the current
    iterate x_k. Defaults delete nothing. ``keep_if="either"`` is the rule of
    the thesis' text instead (ch. 3: delete the points that are farther than
    g_max *and* carry less than z_min), which keeps a near point whose force
    is still zero.
    """

    z_min: float = 0.0
    g_max: float = float("inf")
    keep_if: str = "both"

    def __post_init__(self) -> None:
        if not (self.z_min >= 0 and self.g_max > 0):
            raise ValueError(f"need z_min >= 0 and g_max > 0; got {self.z_min}, {self.g_max}")
        if self.keep_if not in ("both", "either"):
            raise ValueError(f"keep_if must be 'both' or 'either'; got {self.keep_if!r}")

    def masks(self, forces: Sequence[np.ndarray], distances: Sequence[np.ndarray],
              ) -> list[np.ndarray]:
        """Per step, True where the point stays.

        Parameters
        ----------
        forces, distances : sequence of (M_t,) arrays
            Normal force and signed distance of each index point of step t.
        """
        if len(forces) != len(distances):
            raise ValueError(f"forces and distances need one array per step; got "
                             f"{len(forces)} and {len(distances)}")
        if self.keep_if == "either":
            return [(np.asarray(f) >= self.z_min) | (np.asarray(g) <= self.g_max)
                    for f, g in zip(forces, distances, strict=True)]
        return [(np.asarray(f) >= self.z_min) & (np.asarray(g) <= self.g_max)
                for f, g in zip(forces, distances, strict=True)]


# -- oracles ----------------------------------------------------------------------------

ClosestFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]
"""poses (..., P) -> (points (..., D) object frame, cloud ids (...,), distances (...,))."""
DisturbFn = Callable[[np.ndarray, float], np.ndarray]
"""(poses (T, P), n_s) -> disturbed poses (T, K, P)."""


@dataclass(frozen=True)
class OracleConfig:
    """Oracle choice and thresholds.

    Attributes
    ----------
    kind
        ``"mvo"`` (Alg. 4.2) or ``"tamvo"`` (Alg. 4.3).
    n_t
        Time-smoothing half window (TS); 0 disables it. Thesis default 1.
    disturbances
        Spatial-disturbance sizes N_s (SD), metres and radians; () disables
        it. Thesis default (1e-2,).
    d_max
        Activity threshold d*_max: only points closer than this are added
        (STOCS-3D ``active_threshold``, 1 cm).
    d_min
        Duplicate radius d*_min in the object frame (STOCS-3D
        ``add_threshold``, 1 mm).
    """

    kind: str = "tamvo"
    n_t: int = 1
    disturbances: tuple[float, ...] = (1e-2,)
    d_max: float = 1e-2
    d_min: float = 1e-3

    def __post_init__(self) -> None:
        if self.kind not in ("mvo", "tamvo"):
            raise ValueError(f"oracle kind must be 'mvo' or 'tamvo'; got {self.kind!r}")
        if self.n_t < 0:
            raise ValueError(f"n_t must be >= 0; got {self.n_t}")
        if any(not (s > 0) for s in self.disturbances):
            raise ValueError(f"disturbances must be positive sizes; got {self.disturbances}")
        if not (self.d_max > 0 and self.d_min >= 0):
            raise ValueError(f"need d_max > 0 and d_min >= 0; got {self.d_max}, {self.d_min}")

    @classmethod
    def named(cls, name: str, **overrides: float) -> OracleConfig:
        """The variants of thesis Figs. 4.7 / 4.8: mvo, tamvo, tamvo+sd, tamvo+ts, tamvo+sd+ts."""
        table = {
            "mvo": dict(kind="mvo", n_t=0, disturbances=()),
            "tamvo": dict(kind="tamvo", n_t=0, disturbances=()),
            "tamvo+sd": dict(kind="tamvo", n_t=0, disturbances=(1e-2,)),
            "tamvo+ts": dict(kind="tamvo", n_t=1, disturbances=()),
            "tamvo+sd+ts": dict(kind="tamvo", n_t=1, disturbances=(1e-2,)),
        }
        key = name.lower().replace(" ", "")
        if key not in table:
            raise ValueError(f"unknown oracle {name!r}; pass one of {', '.join(table)}")
        return cls(**{**table[key], **overrides})


def mvo(poses: np.ndarray, index: IndexSet, closest: ClosestFn,
        cfg: OracleConfig) -> IndexSet:
    """Maximum-violation oracle (Alg. 4.2): each step's closest point joins every step."""
    out = index.copy()
    y, ids, d = closest(poses)
    for t in range(len(poses)):
        if d[t] >= cfg.d_max:
            continue
        for s in range(out.n_steps):
            out.add(s, y[t], int(ids[t]), cfg.d_min)
    return out


def tamvo(poses: np.ndarray, index: IndexSet, closest: ClosestFn,
          cfg: OracleConfig, disturb: DisturbFn | None = None) -> IndexSet:
    """Time-active maximum-violation oracle (Alg. 4.3), with SD and TS.

    Per step t, the closest point at q_t and at each disturbed q_t (SD) is a
    candidate; step t then takes the candidates of steps t - n_t .. t + n_t
    (TS; Alg. 4.3 line 32 reads Y'[t'], the thesis' printed Y'[t] makes the
    t' loop void). Duplicates are tested against the growing set.
    """
    n = len(poses)
    y, ids, d = closest(poses)
    cand: list[list[tuple[np.ndarray, int]]] = [[] for _ in range(n)]
    for t in range(n):
        if d[t] < cfg.d_max:
            cand[t].append((y[t], int(ids[t])))
    if cfg.disturbances:
        if disturb is None:
            raise ValueError("spatial disturbances need a disturb function")
        for n_s in cfg.disturbances:
            dp = disturb(poses, n_s)  # (T, K, P)
            yk, idk, dk = closest(dp)
            for t in range(n):
                for k in range(dk.shape[1]):
                    if dk[t, k] < cfg.d_max and all(c[1] != idk[t, k] for c in cand[t]):
                        cand[t].append((yk[t, k], int(idk[t, k])))
    out = index.copy()
    for t in range(n):
        for tp in range(max(0, t - cfg.n_t), min(n, t + cfg.n_t + 1)):
            for yc, ic in cand[tp]:
                out.add(t, yc, ic, cfg.d_min)
    return out


def run_oracle(poses: np.ndarray, index: IndexSet, closest: ClosestFn, cfg: OracleConfig,
               disturb: DisturbFn | None = None) -> IndexSet:
    if cfg.kind == "mvo":
        return mvo(poses, index, closest, cfg)
    return tamvo(poses, index, closest, cfg, disturb)


# -- merit, penalty, line search --------------------------------------------------------


def merit(f: float, violation: np.ndarray, mu: float) -> float:
    """phi = f + mu * ||b||_1 (eq. 3.5 / 4.9); ``violation`` holds |b| entries."""
    return float(f + mu * np.sum(np.abs(violation)))


def choose_penalty(grad_f_dot_p: float, violation_l1: float, floor: float = 1.0) -> float:
    """mu from eq. 3.6, doubled as the thesis does, never below ``floor``.

    The right-hand side of eq. 3.6 is non-positive for a descent direction of
    f and undefined with no violation, so the floor keeps the constraints in
    the merit (STOCS-3D sums violations with weight 1 and a zero cost).
    """
    if violation_l1 <= 0 or not np.isfinite(grad_f_dot_p):
        return floor
    return max(2.0 * grad_f_dot_p / violation_l1, floor)


@dataclass(frozen=True)
class LineSearchResult:
    alpha: float
    accepted: bool
    steps: int
    merit: float


def backtracking(phi: Callable[[float], float], phi0: float, *, shrink: float = 0.8,
                 max_steps: int = 20) -> LineSearchResult:
    """Backtrack alpha from 1 by ``shrink`` until phi(alpha) <= phi0 (Alg. 4.1 l. 15).

    Plain decrease, no Armijo term, as in the thesis. Trial steps are
    1, shrink, ..., shrink^max_steps (N_LS^max = ``max_steps`` reductions).
    If none decreases the merit, ``alpha = 0`` is returned with
    ``accepted=False`` and ``merit=phi0``: Alg. 4.1 only moves by a step that
    satisfies phi(x_k + alpha dx) <= phi(x_k). (Alg. 3.1 lines 31-32 took the
    smallest trial step regardless, which let a rejected step move the
    iterate and raise the merit.)
    """
    if not (0 < shrink < 1):
        raise ValueError(f"shrink must be in (0, 1); got {shrink}")
    if max_steps < 0:
        raise ValueError(f"max_steps must be >= 0; got {max_steps}")
    alpha = 1.0
    for step in range(max_steps + 1):
        value = phi(alpha)
        if value <= phi0:
            return LineSearchResult(alpha, True, step, value)
        alpha *= shrink
    return LineSearchResult(0.0, False, max_steps, float(phi0))


# -- convergence ------------------------------------------------------------------------


@dataclass(frozen=True)
class Tolerances:
    """epsilon_x, epsilon_gap, epsilon_s, epsilon_p of section 4.3.2 (ch. 5 uses 1e-4 each)."""

    step: float = 1e-4
    gap: float = 1e-4
    balance: float = 1e-4
    penetration: float = 1e-4


@dataclass(frozen=True)
class ConvergenceTerms:
    """The quantities of the four conditions of section 4.3.2."""

    step_norm: float  # alpha * ||[dx, dz]||
    n_xz: int  # number of variables
    comp_gap: float  # |z|^T |g| + |w|^T |h|
    n_cc: int  # number of complementarity pairs
    balance: float  # sum over steps of |s|
    n_steps: int  # T
    penetration: float  # sum over steps of |min(g*, 0)| on the full geometry
    # The complementarity relaxation P_k was built with, and the one the
    # schedule ends at (thesis ch. 3: relax, then drive down). Condition 2
    # bounds the gap summed over all pairs, so a solution of a P_k that is
    # still relaxed can pass it with single pairs far above the final bound.
    relaxation: float = 0.0
    relaxation_final: float = 0.0
    # The largest single pair's gap (true geometry where the problem has it):
    # the summed condition 2 alone passes a few pairs far over the bound.
    comp_max: float = 0.0


def convergence_failures(c: ConvergenceTerms, tol: Tolerances) -> list[str]:
    """Names of the section 4.3.2 conditions that fail (empty when converged)."""
    fails = []
    if c.step_norm > tol.step * max(c.n_xz, 1):
        fails.append(f"step {c.step_norm:.3g} > {tol.step * max(c.n_xz, 1):.3g}")
    if c.comp_gap > tol.gap * max(c.n_cc, 1):
        fails.append(f"complementarity {c.comp_gap:.3g} > {tol.gap * max(c.n_cc, 1):.3g}")
    if c.comp_max > tol.gap:
        fails.append(f"complementarity of one pair {c.comp_max:.3g} > {tol.gap:.3g}")
    if c.balance > tol.balance * c.n_steps:
        fails.append(f"balance {c.balance:.3g} > {tol.balance * c.n_steps:.3g}")
    if not c.penetration < tol.penetration * c.n_steps:
        fails.append(f"penetration {c.penetration:.3g} >= {tol.penetration * c.n_steps:.3g}")
    if c.relaxation > c.relaxation_final:
        fails.append(f"relaxation {c.relaxation:.3g} not yet at its final "
                     f"{c.relaxation_final:.3g}")
    return fails


# -- the outer loop ---------------------------------------------------------------------


@dataclass
class InnerSolution:
    """What one inner NLP solve returns (x includes every variable, z the index forces)."""

    w: np.ndarray
    success: bool
    infeasible: bool
    iterations: int
    message: str
    # Seconds of the solve spent creating the solver (for CasADi: deriving
    # the Jacobian and Hessian of the symbolic NLP) before its first iteration.
    derive_s: float = 0.0


class ExchangeProblem(Protocol):
    """What :func:`exchange` needs from a planner's problem (e.g. STOCS)."""

    n_steps: int

    def initial_guess(self) -> np.ndarray:
        """Variables (without index-point forces) of the initial trajectory."""

    def poses(self, x: np.ndarray) -> np.ndarray:
        """(T, P) object poses of a variable vector, for the oracle."""

    def build(self, index: IndexSet, k: int, x: np.ndarray) -> None:
        """Instantiate the finite MPCC P(Y^k) on ``index`` at iterate ``x``, iteration ``k``."""

    def pack(self, x: np.ndarray, z: list[np.ndarray]) -> np.ndarray:
        """Full NLP vector w from the index-free part x and per-step forces z."""

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        """Inverse of :meth:`pack`."""

    def zero_forces(self, index: IndexSet) -> list[np.ndarray]:
        """Per-step force arrays for ``index`` filled with zeros."""

    def solve(self, w0: np.ndarray, max_iter: int, time_left: float) -> InnerSolution:
        """Run the NLP solver on the built problem from ``w0``."""

    def interpolate(self, w0: np.ndarray, w1: np.ndarray, alpha: float) -> np.ndarray:
        """The line-search point between two NLP vectors (nlerp for rotations)."""

    def violation(self, w: np.ndarray) -> np.ndarray:
        """|b| entries of eq. 4.9 at w: the built NLP's violations plus g*^- per step."""

    def objective(self, w: np.ndarray) -> float:
        """f at w."""

    def convergence(self, w: np.ndarray, step_norm: float) -> ConvergenceTerms:
        """Section 4.3.2 quantities at w."""

    def step_norm(self, w0: np.ndarray, w1: np.ndarray) -> float:
        """||[dx, dz]|| of condition 1 between two NLP vectors."""

    def index_activity(self, x: np.ndarray, z: list[np.ndarray], index: IndexSet,
                       ) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Per step, (M_t,) normal forces and signed distances at x (for a DeletionRule)."""


@dataclass(frozen=True)
class ExchangeConfig:
    """Outer-loop settings of Alg. 4.1.

    Attributes
    ----------
    max_outer
        N^max (STOCS-3D: 20).
    inner_iters
        S_k as (base, slope, cap): S_k = min(base + slope * k, cap). Chapter 5
        runs IPOPT with min(30 + 10 k, 200); IPOPT is used here too.
    shrink, max_line_steps
        Line search: 0.8 and 20 (thesis ch. 3; STOCS-3D).
    penalty_floor
        Lower bound on mu (see :func:`choose_penalty`).
    time_limit
        Wall-clock seconds; past it the loop stops with TIMEOUT.
    deletion
        Alg. 3.1's deletion rule, applied before each oracle call (the
        deleted points' forces go with them); None keeps every point, as
        Alg. 4.1 line 6 does.
    """

    max_outer: int = 20
    inner_iters: tuple[int, int, int] = (30, 10, 200)
    shrink: float = 0.8
    max_line_steps: int = 20
    penalty_floor: float = 1.0
    tolerances: Tolerances = field(default_factory=Tolerances)
    time_limit: float = 600.0
    # Also stop when conditions 2-4 hold and the oracle adds no point. With
    # IPOPT on degenerate MPCCs (redundant contacts, polyhedral edges) each
    # re-solve of the same P(Y^k) lands on another split of the same net
    # wrench, so condition 1 alone never held on the cube push (step 0.27
    # against 0.14 after 20 iterations, measured); SNOPT, which STOCS-3D uses,
    # stays at a vertex instead.
    stable_index_stop: bool = True
    # Continue an inner solve that hit its iteration cap when its point raised
    # the merit, once, instead of repeating the same P_k from the same x_k
    # (plane koala pivot: six outer iterations with the step rejected).
    continue_unfinished: bool = True
    # Alg. 4.1 returns INFEASIBLE as soon as P_k is infeasible. IPOPT's
    # verdict is local (a point of least infeasibility, no certificate), and
    # P_k changes with the index set, so by default the loop goes on as
    # STOCS-3D does and INFEASIBLE is reported only if the last P_k was.
    stop_on_infeasible: bool = False
    deletion: DeletionRule | None = None
    # After a rejected step, also query the oracle at the rejected inner solution, as
    # Alg. 3.1 adds the points its line search runs into: the merit rose because
    # the step met geometry P_k did not hold, and without those points the next
    # P_k is the same problem from the same iterate.
    probe_rejected: bool = True

    def inner_cap(self, k: int) -> int:
        base, slope, cap = self.inner_iters
        return int(min(base + slope * k, cap))


@dataclass
class IterationRecord:
    k: int
    index_points: int
    mean_index_per_step: float
    inner_iterations: int
    inner_success: bool
    alpha: float
    accepted: bool
    merit: float
    failures: list[str]
    time_s: float
    # Where the iteration's time went (s): oracle queries, NLP set-up, the NLP
    # solver, and the line search with its full-geometry merit evaluations.
    oracle_s: float = 0.0
    setup_s: float = 0.0
    solve_s: float = 0.0
    line_search_s: float = 0.0
    # Deriving the NLP's gradient, Jacobian and Hessian (in setup_s when a new
    # structure is built) and creating the solver (in solve_s).
    derive_s: float = 0.0


@dataclass
class ExchangeOutcome:
    status: PlanStatus
    w: np.ndarray | None
    index: IndexSet
    history: list[IterationRecord]
    message: str


def exchange(problem: ExchangeProblem, oracle: Callable[[np.ndarray, IndexSet], IndexSet],
             cfg: ExchangeConfig, progress: Callable[[IterationRecord], None] | None = None,
             accept: Callable[[np.ndarray], list[str]] | None = None,
             ) -> ExchangeOutcome:
    """Alg. 4.1 (with Alg. 3.1's line search and penalty) on any exchange problem.

    Never raises for a planning failure: an inner solver that proves
    infeasibility gives INFEASIBLE, an exhausted iteration budget
    NOT_CONVERGED, and the time limit TIMEOUT. ``accept(w)``, if given, is
    the final test an iterate must also pass to count as converged (its
    failures are reported like the conditions'), so that the loop never
    stops on an iterate the planner's own checker would reject.
    """
    t0 = time.perf_counter()
    index = IndexSet(problem.n_steps)
    last_infeasible = False
    x = problem.initial_guess()
    z = problem.zero_forces(index)
    history: list[IterationRecord] = []
    w = None
    last_signature: bytes | None = None
    probe: np.ndarray | None = None
    for k in range(cfg.max_outer):
        left = cfg.time_limit - (time.perf_counter() - t0)
        if left <= 0:
            return ExchangeOutcome(PlanStatus.TIMEOUT, w, index, history,
                                   f"time limit {cfg.time_limit:.0f} s reached after {k} "
                                   "outer iterations")
        t_it = time.perf_counter()
        if cfg.deletion is not None and index.total():
            keep = cfg.deletion.masks(*problem.index_activity(x, z, index))
            index = index.copy()
            for t, m in enumerate(keep):
                index.keep(t, m)
                z[t] = z[t][m]
        new_index = oracle(problem.poses(x), index)
        if probe is not None:
            new_index = oracle(probe, new_index)
            probe = None
        added = new_index.total() - index.total()
        t_or = time.perf_counter()
        # Warm start: kept points keep their forces, new points start at 0.
        z_new = problem.zero_forces(new_index)
        for t in range(problem.n_steps):
            z_new[t][: len(z[t])] = z[t]
        index, z = new_index, z_new
        problem.build(index, k, x)
        w_k = problem.pack(x, z)
        t_bd = time.perf_counter()
        sol = problem.solve(w_k, cfg.inner_cap(k), left)
        t_sv = time.perf_counter()
        if sol.infeasible and cfg.stop_on_infeasible:
            return ExchangeOutcome(PlanStatus.INFEASIBLE, w_k, index, history,
                                   f"inner problem infeasible at outer iteration {k}: "
                                   f"{sol.message}")
        ls = _line_search(problem, w_k, sol.w, cfg)
        more_s = 0.0
        if cfg.continue_unfinished and not ls.accepted and not sol.success \
                and not sol.infeasible and time.perf_counter() - t0 < cfg.time_limit:
            # The inner solve stopped at its cap short of a solution, and the point
            # it reached raises the merit: the next outer iteration would re-solve
            # the same P_k from the same x_k; continue this solve instead.
            t_more = time.perf_counter()
            more = problem.solve(sol.w, cfg.inner_cap(k),
                                 cfg.time_limit - (t_more - t0))
            more_s = time.perf_counter() - t_more
            sol = dataclasses.replace(more, iterations=sol.iterations + more.iterations,
                                      derive_s=sol.derive_s + more.derive_s)
            ls = _line_search(problem, w_k, sol.w, cfg)
        last_infeasible = sol.infeasible
        if cfg.probe_rejected and not ls.accepted:
            probe = problem.poses(problem.unpack(sol.w)[0])
        w = problem.interpolate(w_k, sol.w, ls.alpha)
        x, z = problem.unpack(w)
        step_norm = float(ls.alpha * problem.step_norm(w_k, sol.w))
        terms = problem.convergence(w, step_norm)
        fails = convergence_failures(terms, cfg.tolerances)
        if accept is not None and (not fails or all(f.startswith("step") for f in fails)):
            fails += [f"check: {f}" for f in accept(w)]
        if not ls.accepted:
            # alpha = 0 makes condition 1 hold trivially; a rejected step is
            # no evidence that the iterates have settled.
            fails.insert(0, f"line search: no decrease of the merit in "
                            f"{cfg.max_line_steps} reductions (step rejected)")
        rec = IterationRecord(k=k, index_points=index.total(),
                              mean_index_per_step=float(index.counts().mean()),
                              inner_iterations=sol.iterations, inner_success=sol.success,
                              alpha=ls.alpha, accepted=ls.accepted, merit=ls.merit,
                              failures=fails, time_s=time.perf_counter() - t0,
                              oracle_s=t_or - t_it, setup_s=t_bd - t_or,
                              solve_s=t_sv - t_bd + more_s,
                              line_search_s=time.perf_counter() - t_sv - more_s,
                              derive_s=sol.derive_s)
        history.append(rec)
        if progress is not None:
            progress(rec)
        if not fails:
            return ExchangeOutcome(PlanStatus.SUCCESS, w, index, history, "converged")
        signature = None
        if not ls.accepted and sol.iterations < cfg.inner_cap(k):
            # What this rejected solve saw: if the next sees the same, it is the
            # same deterministic solve again (neither hit its cap).
            signature = b"".join([w_k.tobytes(), *(i.tobytes() for i in index.ids),
                                  np.float64(terms.relaxation).tobytes()])
        repeat = signature is not None and signature == last_signature
        last_signature = signature
        if repeat:
            # Same index set, iterate, forces and relaxation as the iteration before,
            # step rejected again, the solve finished below its cap: every later
            # iteration would repeat it exactly, so stop now.
            status = PlanStatus.INFEASIBLE if sol.infeasible else PlanStatus.NOT_CONVERGED
            return ExchangeOutcome(status, w, index, history,
                                   f"stalled at outer iteration {k}: it repeated iteration "
                                   f"{k - 1} exactly (same index set, iterate and relaxation; "
                                   f"inner solve {sol.message}, step rejected): "
                                   + "; ".join(fails))
        only_step = all(f.startswith("step" if ls.accepted else "line search") for f in fails)
        if cfg.stable_index_stop and added == 0 and sol.success and only_step:
            # Conditions 2-4 hold on the full geometry and the oracle found
            # nothing new: the semi-infinite problem is solved; only the step
            # has not settled (see ExchangeConfig.stable_index_stop). After a
            # rejected step w is x_k itself, measured on P_k linearised at
            # x_k, and the next P_k would be the same problem from the same
            # point; w is never a point along the rejected step.
            how = ("the solved P_k's step raised the merit, x_k kept" if not ls.accepted
                   else "conditions 2-4 met")
            return ExchangeOutcome(PlanStatus.SUCCESS, w, index, history,
                                   f"converged: index set stable, {how}")
    last = "; ".join(history[-1].failures if history else [])
    if history and not history[-1].inner_success and last_infeasible:
        return ExchangeOutcome(PlanStatus.INFEASIBLE, w, index, history,
                               f"the last inner problem was locally infeasible after "
                               f"{cfg.max_outer} outer iterations: {last}")
    return ExchangeOutcome(PlanStatus.NOT_CONVERGED, w, index, history,
                           f"not converged in {cfg.max_outer} outer iterations: {last}")


def _line_search(problem: ExchangeProblem, w0: np.ndarray, w1: np.ndarray,
                 cfg: ExchangeConfig) -> LineSearchResult:
    """Alg. 3.1's backtracking on the merit of eq. 3.6 along w0 -> w1, its penalty from eq. 3.6."""
    viol0 = problem.violation(w0)
    # grad f . p of eq. 3.6, by a central difference of f along the step.
    h = 1e-6
    slope = (problem.objective(problem.interpolate(w0, w1, h))
             - problem.objective(problem.interpolate(w0, w1, -h))) / (2 * h)
    mu = choose_penalty(slope, float(np.sum(viol0)), cfg.penalty_floor)
    phi0 = merit(problem.objective(w0), viol0, mu)
    return backtracking(_merit_along(problem, w0, w1, mu), phi0, shrink=cfg.shrink,
                        max_steps=cfg.max_line_steps)


def _merit_along(problem: ExchangeProblem, w0: np.ndarray, w1: np.ndarray,
                 mu: float) -> Callable[[float], float]:
    def phi(alpha: float) -> float:
        w = problem.interpolate(w0, w1, alpha)
        return merit(problem.objective(w), problem.violation(w), mu)

    return phi


def mean_index_points(history: Sequence[IterationRecord]) -> float:
    """Average index points per step over iterations (Table 4.1 / 4.2 'Index points')."""
    return float(np.mean([h.mean_index_per_step for h in history])) if history else 0.0
