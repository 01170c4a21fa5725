"""The outer loop of STOCS (Alg. 4.1): exchange, then the independent check."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np

from contactbench.planners import sip
from contactbench.planners.result import PlanResult, PlanStatus
from contactbench.planners.stocs.check import check_trajectory
from contactbench.planners.stocs.nlp import StocsNLP
from contactbench.planners.stocs.problem import StocsConfig, StocsProblem, StocsTrajectory

__all__ = ["plan"]


def plan(problem: StocsProblem, cfg: StocsConfig | None = None,
         progress: Callable[[sip.IterationRecord], None] | None = None,
         ) -> PlanResult[StocsTrajectory]:
    """Run STOCS (Alg. 4.1) and check the result on the full geometry.

    Returns
    -------
    PlanResult
        ``status`` is SUCCESS only if the exchange converged *and* the
        independent checker passed; ``stats`` holds ``outer_iters``,
        ``index_points`` (mean per step over iterations, as Table 4.2),
        ``structures`` (symbolic NLPs derived, see :mod:`.structure`),
        ``time_s``, ``penetration_m``, ``balance_residual`` and the checker's
        other figures.
    """
    cfg = cfg or StocsConfig()
    t0 = time.perf_counter()
    try:
        nlp = StocsNLP(problem, cfg)
    except ValueError as exc:
        return PlanResult(PlanStatus.INFEASIBLE, None, {"time_s": 0.0}, [str(exc)])

    def oracle(poses: np.ndarray, index: sip.IndexSet) -> sip.IndexSet:
        return sip.run_oracle(poses, index, nlp.closest, cfg.oracle, nlp.disturb)

    # The activity threshold of the check is the oracle's: points farther off
    # are never in the index set, so they may carry no force.
    check = dataclasses.replace(cfg.check, activity_m=cfg.oracle.d_max)

    def accept(w: np.ndarray) -> list[str]:
        return check_trajectory(problem, nlp.trajectory(w), check).failures

    out = sip.exchange(nlp, oracle, cfg.exchange, progress, accept)
    elapsed = time.perf_counter() - t0
    stats = {"outer_iters": len(out.history),
             "index_points": sip.mean_index_points(out.history),
             "time_s": elapsed, "n_points": len(problem.cloud),
             "inner_iterations": int(sum(h.inner_iterations for h in out.history)),
             "structures": len(nlp.structures_built),
             # Where the time went: oracle queries, NLP set-up, IPOPT, and the
             # line search / convergence test with their full-geometry queries;
             # derive: deriving each new structure (in set-up) and creating
             # solvers on it (in the solve).
             **{f"time_{part}_s": float(sum(getattr(h, f"{part}_s") for h in out.history))
                for part in ("oracle", "setup", "solve", "line_search", "derive")}}
    if out.w is None:
        return PlanResult(out.status, None, stats, [out.message])
    traj = nlp.trajectory(out.w)
    report = check_trajectory(problem, traj, check)
    stats.update(report.figures())
    diagnostics = [out.message, *report.failures]
    status = out.status
    if status is PlanStatus.SUCCESS and not report.passed:
        status = PlanStatus.NOT_CONVERGED
    return PlanResult(status, traj, stats, diagnostics)
