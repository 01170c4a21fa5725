"""The outer loop of IPCC (Alg. 3.1) on the exchange core, then the independent check."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from scipy.spatial import cKDTree

from contactbench.planners import sip
from contactbench.planners.ipcc.check import check_grasp
from contactbench.planners.ipcc.nlp import IpccNLP
from contactbench.planners.ipcc.oracle import IpccOracle
from contactbench.planners.ipcc.problem import IpccConfig, IpccGrasp, IpccProblem
from contactbench.planners.result import PlanResult, PlanStatus

__all__ = ["plan"]


def plan(problem: IpccProblem, cfg: IpccConfig | None = None,
         progress: Callable[[sip.IterationRecord], None] | None = None,
         ) -> PlanResult[IpccGrasp]:
    """Find a stable grasp (Alg. 3.1); SUCCESS only if :func:`check_grasp` passes.

    Returns
    -------
    PlanResult
        ``trajectory`` is an :class:`IpccGrasp`; ``stats`` holds
        ``outer_iters``, ``index_points`` (mean over iterations), ``active_index``
        (index points carrying force at the end), ``structures``, ``time_s``,
        ``dof``, ``points`` and the checker's figures.
    """
    cfg = cfg or IpccConfig()
    t0 = time.perf_counter()
    kdtree = cKDTree(problem.points)  # one tree for the oracle and every penetration query
    nlp = IpccNLP(problem, cfg, kdtree)
    oracle = IpccOracle(problem, cfg, kdtree)

    def run_oracle(poses: np.ndarray, index: sip.IndexSet) -> sip.IndexSet:
        return oracle(poses[0], index, nlp.residual_wrench())

    def accept(w: np.ndarray) -> list[str]:
        return check_grasp(problem, _grasp(nlp, w), cfg.check).failures

    out = sip.exchange(nlp, run_oracle, cfg.exchange, progress, accept)
    elapsed = time.perf_counter() - t0
    stats = {"outer_iters": len(out.history),
             "index_points": sip.mean_index_points(out.history),
             "time_s": elapsed, "points": len(problem.points), "dof": problem.robot.dof,
             "inner_iterations": int(sum(h.inner_iterations for h in out.history)),
             "structures": len(nlp.structures_built)}
    if out.w is None:
        return PlanResult(out.status, None, stats, [out.message])
    grasp = _grasp(nlp, out.w)
    report = check_grasp(problem, grasp, cfg.check)
    stats.update(report.figures())
    stats["active_index"] = int(np.sum(np.linalg.norm(grasp.forces, axis=1) > 1e-3))
    status = out.status
    if status is PlanStatus.SUCCESS and not report.passed:
        status = PlanStatus.NOT_CONVERGED
    return PlanResult(status, grasp, stats, [out.message, *report.failures])


def _grasp(nlp: IpccNLP, w: np.ndarray) -> IpccGrasp:
    points, forces, links = nlp.forces_of(w)
    return IpccGrasp(q=w[: nlp.n].copy(), points=points, forces=forces, links=links)
