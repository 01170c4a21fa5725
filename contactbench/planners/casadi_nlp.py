"""What the CasADi + IPOPT planners share: deriving an NLP once, and one inner solve.

STOCS and IPCC build each inner problem as one parametric CasADi graph per
slot count (:mod:`contactbench.planners.stocs.structure`,
:mod:`contactbench.planners.ipcc.nlp`); both derive it and solve it here.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from contactbench.planners import sip

__all__ = ["derive", "solve"]


def derive(obj: ca.SX, g: ca.SX, w: ca.SX, par: ca.SX) -> tuple[dict, float]:
    """IPOPT's gradient, constraint Jacobian and Lagrangian Hessian of (obj, g) over w.

    Returns
    -------
    derived : dict
        ``grad_f``, ``jac_g``, ``hess_lag`` functions of (w, par), to pass to
        ``ca.nlpsol`` so that creating a solver re-derives nothing.
    seconds : float
        Time spent deriving.
    """
    t0 = time.perf_counter()
    lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", g.numel())
    hess = ca.triu(ca.hessian(lam_f * obj + ca.dot(lam_g, g), w)[0])
    derived = {
        "grad_f": ca.Function("grad_f", [w, par], [obj, ca.gradient(obj, w)],
                              ["x", "p"], ["f", "grad_f_x"]),
        "jac_g": ca.Function("jac_g", [w, par], [g, ca.jacobian(g, w)],
                             ["x", "p"], ["g", "jac_g_x"]),
        "hess_lag": ca.Function("hess_lag", [w, par, lam_f, lam_g], [hess],
                                ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
    }
    return derived, time.perf_counter() - t0


def solve(make_solver, w0: np.ndarray, built: dict) -> sip.InnerSolution:
    """One IPOPT solve of a built inner problem, as a status (never an exception).

    Parameters
    ----------
    make_solver : () -> ca.Function
        Creates the solver (timed into ``derive_s``).
    w0 : start point, clipped to the bounds
    built : dict
        ``params``, ``lbx``, ``ubx``, ``lbg``, ``ubg`` and ``derive_s`` (seconds
        already spent deriving this problem's structure).
    """
    t0 = time.perf_counter()
    solver = make_solver()
    derive_s = built["derive_s"] + time.perf_counter() - t0
    w0c = np.clip(w0, built["lbx"], built["ubx"])
    try:
        out = solver(x0=w0c, p=built["params"], lbx=built["lbx"], ubx=built["ubx"],
                     lbg=built["lbg"], ubg=built["ubg"])
    except RuntimeError as exc:  # IPOPT evaluation errors come back as exceptions
        return sip.InnerSolution(w0, False, False, 0, f"solver error: {exc}", derive_s)
    st = solver.stats()
    status = st.get("return_status", "")
    return sip.InnerSolution(
        w=np.asarray(out["x"]).ravel(), success=bool(st.get("success", False)),
        infeasible=status == "Infeasible_Problem_Detected",
        iterations=int(st.get("iter_count", 0)), message=status, derive_s=derive_s)
