"""The independent check of a grasp: the thesis' success rule on the whole cloud, in numpy.

Everything is recomputed from the configuration and the world forces, with
the true link SDFs, never from the NLP's linearisation: summed penetration
of every cloud point (< 1 mm), complementarity gap sum f_n * max(g, 0) over
the contact points (< 1e-2 N m), the object's net wrench (< 0.01), friction
inside the cone about the true normal, and the joint limits (thesis ch. 3,
L645, plus the cone and limits the thesis' solver enforced).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from contactbench.planners.ipcc.problem import IpccCheckTolerances, IpccGrasp, IpccProblem


@dataclass(frozen=True)
class IpccCheckReport:
    penetration_sum_m: float
    max_penetration_m: float
    comp_gap: float
    balance_residual: float
    cone_violation: float
    joint_limit_excess: float
    n_contacts: int
    failures: list[str] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return not self.failures

    def figures(self) -> dict[str, float | int | bool]:
        return {"penetration_sum_m": self.penetration_sum_m,
                "penetration_m": self.max_penetration_m, "comp_gap": self.comp_gap,
                "balance_residual": self.balance_residual,
                "cone_violation": self.cone_violation,
                "joint_limit_excess": self.joint_limit_excess, "contacts": self.n_contacts,
                "check_passed": self.passed}


def check_grasp(problem: IpccProblem, grasp: IpccGrasp,
                tol: IpccCheckTolerances | None = None) -> IpccCheckReport:
    """Re-evaluate a grasp on the full cloud; ``failures`` names each broken rule."""
    tol = tol or IpccCheckTolerances()
    p = problem
    q = np.asarray(grasp.q, dtype=np.float64)
    cloud = p.link_sdfs.distance(q, p.points).distance
    pen = np.maximum(-cloud, 0.0)
    f = np.asarray(grasp.forces, dtype=np.float64).reshape(-1, 3)
    y = np.asarray(grasp.points, dtype=np.float64).reshape(-1, 3)
    net = p.gravity_force + f.sum(axis=0)
    torque = np.cross(y - p.com, f).sum(axis=0)
    gap, cone, contacts = 0.0, 0.0, 0
    if len(y):
        rd = p.link_sdfs.distance(q, y)
        fn = np.einsum("ij,ij->i", f, rd.normal)
        ft = np.linalg.norm(f - fn[:, None] * rd.normal, axis=1)
        gap = float(np.sum(np.maximum(fn, 0.0) * np.maximum(rd.distance, 0.0)))
        # A pulling force (f_n < 0) is outside every cone: count all of it.
        cone = float(np.max(np.maximum(ft - p.mu * np.maximum(fn, 0.0), 0.0)
                            + np.maximum(-fn, 0.0)))
        contacts = int(np.sum(np.linalg.norm(f, axis=1) > 1e-3))
    limit = float(np.max(np.r_[p.robot.q_lower - q, q - p.robot.q_upper, 0.0]))
    rep = dict(penetration_sum_m=float(pen.sum()), max_penetration_m=float(pen.max()),
               comp_gap=gap, balance_residual=float(max(np.abs(net).max(),
                                                        np.abs(torque).max())),
               cone_violation=cone, joint_limit_excess=limit, n_contacts=contacts)
    rules = [("penetration", rep["penetration_sum_m"], tol.penetration_sum_m,
              "m summed over the cloud"),
             ("complementarity", gap, tol.comp_gap, "N m"),
             ("balance", rep["balance_residual"], tol.balance, "N or N m"),
             ("friction cone", cone, tol.cone, "N"),
             ("joint limits", limit, tol.joint_limit, "rad or m")]
    failures = [f"{name} {value:.3g} {unit} exceeds {limit_:g}"
                for name, value, limit_, unit in rules if not value <= limit_]
    return IpccCheckReport(**rep, failures=failures)
