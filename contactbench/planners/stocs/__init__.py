"""STOCS: simultaneous trajectory optimisation and contact selection (thesis ch. 4).

Alg. 4.1 on the exchange core of :mod:`contactbench.planners.sip`. Each outer
iteration instantiates the MPCC of eqs. 4.8a-d on the current index set and
solves it with IPOPT through CasADi:

- per knot t: object pose q_t (3-D: position + unit quaternion; 2-D: x, z,
  theta in the vertical x-z plane), linear velocity v_t and world-frame
  angular velocity omega_t. STOCS-3D writes omega as a unit axis times a
  magnitude; that axis is undetermined whenever the object does not turn
  (every push), which left IPOPT with singular steps, so omega is a plain
  3-vector here;
- manipulator patch c_mnp: per point a normal force along its inward normal
  and ``friction_edges`` edge forces of a polyhedral cone with mu_mnp: the
  push-only, sticking contact of eq. 4.5;
- per index point of knot t: a normal force and edge forces (polyhedral cone,
  eq. 4.4), the relaxed distance complementarity f_n * phi <= tau with
  phi >= 0 (eq. 4.3), and the sliding complementarity of eq. 4.7e
  (gamma + v_tan . t_j >= 0, (gamma + v_tan . t_j) f_j <= tau,
  psi = mu f_n - sum f_j >= 0, psi * gamma <= tau);
- force and torque balance (eq. 4.6): quasi-static (net wrench 0) or
  quasi-dynamic (net wrench = M v_t / dt, world-frame inertia);
- backward-Euler integration (eq. 4.7d): p_t = p_{t-1} + v_t dt and
  q_t = exp(omega_t dt) (x) q_{t-1}, with the exponential's sin(s)/s and
  cos(s) as Taylor series in s^2 (exact to 1e-12 for |omega| dt / 2 <= 0.3),
  so it stays smooth at omega = 0 and keeps |q_t| = 1; only q_0 carries a
  unit-norm constraint (more would be redundant and make the Jacobian
  rank-deficient).

Inside P(Y^k) the environment SDF at each index point is its first-order
model at the current iterate (value and normal from the grid): exact on
planar faces, re-linearised every outer iteration, and far cheaper for
IPOPT than differentiating the grid interpolant (0.1 s against 0.4 s per
IPOPT iteration on the cube push). The merit function and the
checker use the true SDF.

The objective is a small force / velocity regularisation (eq. 4.7a's f is
zero in STOCS-3D), optionally with a proximal term rho ||x - x_k||^2 that
keeps each inner solution near the iterate it was linearised at
(``StocsConfig.proximal_weight``, off by default).

The relaxation tau follows tau_k = max(tau_0 rho^k, tau_min) (thesis ch. 3:
relax, then drive down; STOCS-3D keeps tau_min = 1e-4 fixed); the exchange
does not stop before tau_k has reached tau_min. The result is
re-checked on the full geometry by :mod:`contactbench.planners.stocs.check`;
only a passing check is a SUCCESS.

Modules, each importing only ones listed above it:

- :mod:`~contactbench.planners.stocs.problem`: problem, settings and trajectory types;
- :mod:`~contactbench.planners.stocs.check`: the independent checker;
- :mod:`~contactbench.planners.stocs.nlp`: the inner problem P(Y^k) (CasADi / IPOPT);
- :mod:`~contactbench.planners.stocs.planner`: :func:`plan`, the outer loop.
"""

from contactbench.planners.stocs.check import CheckReport, check_trajectory
from contactbench.planners.stocs.nlp import StocsNLP
from contactbench.planners.stocs.planner import plan
from contactbench.planners.stocs.problem import (
    GRAVITY,
    MU_STRATEGIES,
    CheckTolerances,
    ComplementaritySchedule,
    ManipulatorContact,
    MuStrategy,
    StocsConfig,
    StocsProblem,
    StocsTrajectory,
)

__all__ = [
    "GRAVITY",
    "MU_STRATEGIES",
    "CheckReport",
    "CheckTolerances",
    "ComplementaritySchedule",
    "ManipulatorContact",
    "MuStrategy",
    "StocsConfig",
    "StocsNLP",
    "StocsProblem",
    "StocsTrajectory",
    "check_trajectory",
    "plan",
]
