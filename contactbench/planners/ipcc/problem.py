"""Inputs, settings and outputs of IPCC (thesis ch. 3, eqs. 3.2-3.6, Alg. 3.1)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from contactbench.geometry.robots import KinematicTree, LinkSDFs
from contactbench.planners import sip

GRAVITY = 9.81
OracleKind = Literal["mvo", "lso", "gso"]
ORACLES = ("mvo", "lso", "gso")


@dataclass(frozen=True)
class IpccProblem:
    """A stable grasp to find: the robot's configuration and its contact forces.

    Attributes
    ----------
    points : (N, 3) float64
        The object's surface cloud, world frame (thesis: 1 mm spacing); the
        semi-infinite domain Y of eq. 3.2.
    robot : KinematicTree
        With its floating base: the base "can provide arbitrary large force
        and torque" (ch. 3), so only the object's balance is constrained.
    link_sdfs : LinkSDFs
        The robot's link SDFs (thesis: 0.8 mm).
    q_init : (dof,) float64
        Initial guess x_init of Alg. 3.1.
    mass : kg; com : (3,) world centre of mass of the object
    mu : friction coefficient (SIPCC_ICRA2021 default 0.7)
    friction_edges : edges of the friction pyramid (SIPCC: 6)
    """

    points: np.ndarray
    robot: KinematicTree
    link_sdfs: LinkSDFs
    q_init: np.ndarray
    mass: float
    com: np.ndarray
    mu: float = 0.7
    friction_edges: int = 6

    def __post_init__(self) -> None:
        pts = np.ascontiguousarray(self.points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0 or not np.isfinite(pts).all():
            raise ValueError(f"points must be a finite, non-empty (N, 3) array; got shape "
                             f"{np.shape(self.points)}")
        q = np.asarray(self.q_init, dtype=np.float64).reshape(-1)
        if q.shape != (self.robot.dof,) or not np.isfinite(q).all():
            raise ValueError(f"q_init must be a finite ({self.robot.dof},) configuration of "
                             f"{self.robot.name}; got shape {np.shape(self.q_init)}")
        com = np.asarray(self.com, dtype=np.float64).reshape(-1)
        if com.shape != (3,):
            raise ValueError(f"com must be a (3,) point; got shape {np.shape(self.com)}")
        if not (self.mass > 0 and self.mu >= 0):
            raise ValueError(f"need mass > 0 and mu >= 0; got {self.mass}, {self.mu}")
        if self.friction_edges < 3:
            raise ValueError(f"friction_edges must be >= 3; got {self.friction_edges}")
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "q_init", q)
        object.__setattr__(self, "com", com)

    @property
    def gravity_force(self) -> np.ndarray:
        """(3,) the object's weight, N."""
        return np.array([0.0, 0.0, -GRAVITY * self.mass])


@dataclass(frozen=True)
class IpccCheckTolerances:
    """The thesis' success rule (ch. 3, L645), recomputed on the whole cloud.

    penetration_sum_m: summed penetration over every cloud point (1 mm);
    comp_gap: sum of f_n * max(g, 0) over the contact points (1e-2 N m);
    balance: net wrench residual on the object (0.01 N and N m);
    cone: friction-cone excess |f_t| - mu f_n about the true normal (N);
    joint_limit: how far q may leave the robot's limits (rad or m).
    """

    penetration_sum_m: float = 1e-3
    comp_gap: float = 1e-2
    balance: float = 1e-2
    cone: float = 1e-3
    joint_limit: float = 1e-6


@dataclass(frozen=True)
class IpccConfig:
    """Planner settings; thesis / SIPCC_ICRA2021 defaults where they exist.

    Attributes
    ----------
    oracle
        MVO (closest point per link), LSO (the best-scoring point among the
        ``lso_points`` nearest the MVO point) or GSO (best-scoring anywhere).
    lso_points
        LSO neighbourhood size (thesis: 2,000 points).
    score_weights
        (w1, w2) of the LSO / GSO score w1 * (-s_0 . s_z(y, 1)) + w2 * exp(-g / g_scale).
    g_min
        Alg. 3.1 l. 22: a point deeper than this joins the index set at once
        (thesis: -1 mm); the constraint itself is g >= 0 (eq. 3.3b).
    d_min
        Index points at least this far apart (SIPCC: 1 mm).
    exchange
        Outer loop: up to 100 outer iterations (SIPCC); deletion with z_min
        0.01 N and g_max 1 cm (SIPCC), of points both far and idle (the
        text's rule: Alg. 3.1 l. 6 as printed also drops a near point whose
        force is still 0, and after a failed inner solve every force is 0).
    tau_0, tau_rho, tau_min
        Complementarity relaxation g f_n <= tau_k = max(tau_0 rho^k, floor), the
        floor tau_min or less with many index points (:meth:`tau_floor`).
    force_weight, config_weight
        Objective f of eq. 3.3a: force_weight * ||z||^2 (a unique force
        split) + config_weight * ||q - q_init||^2 (stay near the start).
    """

    oracle: OracleKind = "lso"
    lso_points: int = 2000
    score_weights: tuple[float, float] = (1.0, 1.0)
    g_scale: float = 1e-2
    g_min: float = -1e-3
    d_min: float = 1e-3
    # Inner iterations: IPOPT's, which do far less than SNOPT's major iterations
    # (SIPCC: 10 + 2k, cap 50), so STOCS's IPOPT schedule.
    exchange: sip.ExchangeConfig = field(default_factory=lambda: sip.ExchangeConfig(
        max_outer=100, inner_iters=(30, 10, 200),
        tolerances=sip.Tolerances(step=1e-4, gap=1e-2, balance=1e-2, penetration=1e-3),
        deletion=sip.DeletionRule(z_min=0.01, g_max=1e-2, keep_if="either"),
        # Not yet measured on the sphere sweep; off keeps Table 3.2's planner.
        probe_rejected=False))
    tau_0: float = 1e-2
    tau_rho: float = 0.2
    tau_min: float = 1e-4
    force_weight: float = 1e-2
    config_weight: float = 1e-1
    force_max: float = 100.0
    # The largest box on each coordinate's change per inner solve (m or rad): the SDF
    # model is first order, and SIPCC bounds SNOPT's major steps (0.005) to the same end.
    trust_region: float = 0.01
    # Per-coordinate adaptation of that box (IpccNLP.adapt_radius): 1.0 and 1.0 keep it fixed.
    trust_shrink: float = 0.5
    trust_grow: float = 1.2
    check: IpccCheckTolerances = field(default_factory=IpccCheckTolerances)
    ipopt_tol: float = 1e-6
    # More IPOPT options, as (name, value) pairs without the "ipopt." prefix.
    ipopt_options: tuple[tuple[str, float | int | str], ...] = ()

    def __post_init__(self) -> None:
        if self.oracle not in ORACLES:
            raise ValueError(f"oracle must be one of {', '.join(ORACLES)}; got {self.oracle!r}")
        if self.lso_points < 1:
            raise ValueError(f"lso_points must be >= 1; got {self.lso_points}")
        try:
            opts = tuple((str(k), v) for k, v in self.ipopt_options)
        except (TypeError, ValueError):
            raise ValueError(f"ipopt_options must be (name, value) pairs, e.g. "
                             f"(('mu_init', 1e-3),); got {self.ipopt_options!r}") from None
        object.__setattr__(self, "ipopt_options", opts)
        if not (0 < self.trust_shrink <= 1 <= self.trust_grow and self.trust_region > 0):
            raise ValueError(f"need trust_region > 0 and 0 < trust_shrink <= 1 <= trust_grow; "
                             f"got {self.trust_region}, {self.trust_shrink}, {self.trust_grow}")
        if not (self.g_min <= 0 and self.d_min >= 0 and self.g_scale > 0):
            raise ValueError("need g_min <= 0, d_min >= 0 and g_scale > 0")

    def tau(self, k: int, m: int = 1) -> float:
        """The relaxation of outer iteration k with m index points."""
        return max(self.tau_0 * self.tau_rho**k, self.tau_floor(m))

    def tau_floor(self, m: int = 1) -> float:
        """``tau_min``, or less where m pairs at the bound would sum to more than half
        the gap tolerance: the success rule bounds the sum of f_n * g over the index
        points (thesis L645), so a per-pair 1e-4 alone fails it beyond 50 contacts
        (the humanoid carried 170)."""
        return min(self.tau_min, 0.5 * self.exchange.tolerances.gap / max(m, 1))

    def with_time_limit(self, seconds: float) -> IpccConfig:
        """These settings with the outer loop stopped (TIMEOUT) after ``seconds``."""
        return replace(self, exchange=replace(self.exchange, time_limit=float(seconds)))


@dataclass(frozen=True)
class IpccGrasp:
    """A planned grasp.

    Attributes
    ----------
    q : (dof,) robot configuration
    points : (M, 3) world index points (object surface) carrying the forces
    forces : (M, 3) world forces the robot applies to the object there
    links : (M,) link index of the robot at each point
    """

    q: np.ndarray
    points: np.ndarray
    forces: np.ndarray
    links: np.ndarray
