"""STOCS problem types: the inputs, the settings and the trajectory (thesis section 4.3.1).

Plain data with their own validation; the NLP, the planner loop and the
checker all build on these and nothing here imports them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, get_args

import numpy as np

from contactbench.geometry.pointcloud import PointCloud
from contactbench.geometry.sdf import SDFGrid
from contactbench.geometry.transforms import xz_to_se3
from contactbench.planners import sip

GRAVITY = 9.81

MuStrategy = Literal["adaptive", "monotone"]
"""IPOPT's barrier update: adaptive, or monotone (Fiacco-McCormick)."""
MU_STRATEGIES: tuple[str, ...] = get_args(MuStrategy)


@dataclass(frozen=True)
class ManipulatorContact:
    """The robot's sticking contact patch c_mnp (1 point, or 3-5 for a patch).

    Attributes
    ----------
    points : (K, 3) float64, object frame
    normals : (K, 3) float64, unit, pointing into the object (the push direction)
    """

    points: np.ndarray
    normals: np.ndarray

    def __post_init__(self) -> None:
        p = np.asarray(self.points, dtype=np.float64).reshape(-1, 3)
        n = np.asarray(self.normals, dtype=np.float64).reshape(-1, 3)
        if p.shape != n.shape or len(p) == 0:
            raise ValueError("manipulator contact needs K >= 1 points and as many normals, "
                             f"each (K, 3); got {np.shape(self.points)} and "
                             f"{np.shape(self.normals)}")
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(n))):
            raise ValueError("manipulator contact points and normals must be finite")
        norm = np.linalg.norm(n, axis=1, keepdims=True)
        if np.any(norm < 1e-9):
            raise ValueError("manipulator contact normals must be non-zero")
        object.__setattr__(self, "points", p)
        object.__setattr__(self, "normals", n / norm)


@dataclass(frozen=True)
class StocsProblem:
    """Inputs of section 4.3.1.

    Attributes
    ----------
    cloud
        Object surface points and outward normals, object frame.
    env_sdf
        Environment SDF, world frame.
    mass, com, inertia
        kg; (3,) centre of mass in the object frame; (3, 3) inertia about the
        centre of mass, object axes.
    mu_env, mu_mnp
        Friction with the environment and with the manipulator.
    contact
        Manipulator patch c_mnp.
    start, goal
        Object poses: (7,) [x, y, z, qx, qy, qz, qw] in 3-D; (3,) [x, z, theta]
        when ``planar``.
    knots, dt
        Number of knots (T + 1) and the step, s.
    dynamics
        ``"quasi_static"`` or ``"quasi_dynamic"``.
    planar
        2-D problem in the vertical x-z plane (cloud points with y = 0).
    friction_edges
        Edges d of the polyhedral cones (2 in 2-D).
    start_tol, goal_tol
        Box tolerance on every pose coordinate at the first / last knot
        (STOCS-3D: 1e-3).
    force_max
        Upper bound on every force component, N (STOCS-3D: 10).
    velocity_max
        Bound on every linear velocity component, m/s.
    position_bounds
        (2, 3) box [[xmin, ymin, zmin], [xmax, ymax, zmax]] on the object
        frame's origin at every knot (planar: only x and z are used); None:
        unbounded. Start and goal must lie inside it.
    """

    cloud: PointCloud
    env_sdf: SDFGrid
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    mu_env: float
    mu_mnp: float
    contact: ManipulatorContact
    start: np.ndarray
    goal: np.ndarray
    knots: int = 11
    dt: float = 0.1
    dynamics: str = "quasi_dynamic"
    planar: bool = False
    friction_edges: int = 6
    start_tol: float = 1e-3
    goal_tol: float = 1e-3
    force_max: float = 10.0
    velocity_max: float = 1.0
    position_bounds: np.ndarray | None = None

    def __post_init__(self) -> None:
        dim = 3 if self.planar else 7
        for name in ("start", "goal"):
            v = np.asarray(getattr(self, name), dtype=np.float64).reshape(-1)
            if v.shape != (dim,) or not np.all(np.isfinite(v)):
                layout = "[x, z, theta]" if self.planar else "[x, y, z, qx, qy, qz, qw]"
                raise ValueError(f"{name} must be {dim} finite numbers {layout}; got "
                                 f"{getattr(self, name)!r}")
            if not self.planar:
                v = np.concatenate([v[:3], v[3:] / np.linalg.norm(v[3:])])
            object.__setattr__(self, name, v)
        com = np.asarray(self.com, dtype=np.float64).reshape(-1)
        inertia = np.asarray(self.inertia, dtype=np.float64)
        if com.shape != (3,) or inertia.shape != (3, 3):
            raise ValueError(f"com must be (3,) and inertia (3, 3); got {com.shape} and "
                             f"{inertia.shape}")
        object.__setattr__(self, "com", com)
        object.__setattr__(self, "inertia", inertia)
        if not (self.mass > 0 and self.mu_env >= 0 and self.mu_mnp >= 0):
            raise ValueError("mass must be > 0 and friction coefficients >= 0")
        if self.knots < 2 or not self.dt > 0:
            raise ValueError(f"need knots >= 2 and dt > 0; got {self.knots}, {self.dt}")
        if self.dynamics not in ("quasi_static", "quasi_dynamic"):
            raise ValueError("dynamics must be 'quasi_static' or 'quasi_dynamic'; got "
                             f"{self.dynamics!r}")
        if self.friction_edges < 2:
            raise ValueError(f"friction_edges must be >= 2; got {self.friction_edges}")
        if self.planar and self.friction_edges != 2:
            raise ValueError("planar problems use friction_edges=2 (the two tangent "
                             "directions of the plane)")
        if self.position_bounds is not None:
            box = np.asarray(self.position_bounds, dtype=np.float64)
            if box.shape != (2, 3) or not np.all(np.isfinite(box)) or np.any(box[1] <= box[0]):
                raise ValueError("position_bounds must be a (2, 3) box [[xmin, ymin, zmin], "
                                 f"[xmax, ymax, zmax]] with max > min; got "
                                 f"{self.position_bounds!r}")
            object.__setattr__(self, "position_bounds", box)
            cols = [0, 2] if self.planar else [0, 1, 2]
            for name in ("start", "goal"):
                pos = self.se3(getattr(self, name))[:3]
                if np.any(pos[cols] < box[0, cols]) or np.any(pos[cols] > box[1, cols]):
                    raise ValueError(f"{name} position {pos.tolist()} lies outside "
                                     f"position_bounds {box.tolist()}; widen the bounds or "
                                     f"move the {name}")

    def se3(self, poses: np.ndarray) -> np.ndarray:
        """(..., 7) SE(3) poses of problem poses ((..., 3) when planar)."""
        return xz_to_se3(poses) if self.planar else np.asarray(poses, dtype=np.float64)


@dataclass(frozen=True)
class ComplementaritySchedule:
    """tau_k = max(tau_0 * rho^k, tau_min) for both complementarities.

    Defaults: start loose (IPCC's 0.01 of thesis ch. 3 code) and end, from
    the fourth iteration on, at half the checker's per-point bound (STOCS-3D
    ends at the bound itself): pairs sit at their bound at a solution, and
    the true SDF differs from the linearised one the bound applies to, so a
    bound equal to the acceptance test leaves acceptance to rounding. rho
    0.15 (ch. 3: 0.2) keeps the fourth iteration.
    """

    tau_0: float = 1e-2
    rho: float = 0.15
    tau_min: float = 5e-5

    def at(self, k: int) -> float:
        return max(self.tau_0 * self.rho**k, self.tau_min)


@dataclass(frozen=True)
class CheckTolerances:
    """Thresholds of the independent checker (thesis ch. 3 experiment criteria).

    penetration_m: deepest penetration of any cloud point (1 mm);
    balance: per-knot net wrench residual (0.01 N and N m);
    cone: friction-cone excess |f_t| - mu f_n (N);
    complementarity: f_n * max(phi, 0) of every point carrying force (N m),
    true SDF, per point as STOCS-3D bounds f_n * d (its comp_threshold 1e-4);
    a per-knot mean (condition 2 of section 4.3.2 read literally) let a
    scanned plate carry 0.8 N on points 0.4-0.8 mm off its support;
    activity_m: beyond this distance a point may carry no normal force above
    the balance tolerance (a force the balance test could not tell from
    zero; for activity_m >= 1 cm the per-point bound already implies it);
    the planner sets it to its oracle's d_max;
    integration: backward-Euler residual between knots (m, rad).
    Start and goal are checked against the problem's own tolerances.
    """

    penetration_m: float = 1e-3
    balance: float = 1e-2
    cone: float = 1e-3
    complementarity: float = 1e-4
    activity_m: float = 1e-2
    integration: float = 1e-6


@dataclass(frozen=True)
class StocsConfig:
    """Planner settings (thesis defaults: TAMVO + SD + TS with n_t = 1, N_s = [1e-2])."""

    oracle: sip.OracleConfig = field(default_factory=sip.OracleConfig)
    exchange: sip.ExchangeConfig = field(default_factory=sip.ExchangeConfig)
    complementarity: ComplementaritySchedule = field(default_factory=ComplementaritySchedule)
    check: CheckTolerances = field(default_factory=CheckTolerances)
    ipopt_tol: float = 1e-6
    # Adaptive by default: monotone on every task fails more of them (BENCHMARKS.md, STOCS).
    mu_strategy: MuStrategy = "adaptive"
    ipopt_extra: dict = field(default_factory=dict)
    # Weights of f in eq. 4.7a: with f = 0 (STOCS-3D) redundant contact forces and the speed
    # profile are free, so inner solutions wander and the step condition of 4.3.2 never holds.
    force_weight: float = 1e-2
    velocity_weight: float = 1e-2
    # rho of rho * ||x - x_k||^2 over poses and velocities, the part SNOPT's warm-started
    # active set plays in STOCS-3D; not in Alg. 4.1, so off unless a task sets it.
    proximal_weight: float = 0.0
    # Index-point slots of the first structure derived: each new slot count derives the
    # MPCC's Hessian again, and padded slots cost little in the solve.
    min_slots: int = 4
    # Carry each index point's pyramid tangents over between linearisations
    # (structure.transported_tangents) instead of re-picking the axis, which on a
    # floor turns warm-started edge forces by 90 deg at rounding-level ties. With
    # probe_rejected, the thesis tables: 16 of 16, the koala pivots in half the outer
    # iterations; alone, it lost the shoe push (BENCHMARKS.md, "Pyramid tangents").
    keep_tangents: bool = True
    verbose: bool = False

    def __post_init__(self) -> None:
        if self.min_slots < 1:
            raise ValueError(f"min_slots must be >= 1; got {self.min_slots!r}")
        if not (self.proximal_weight >= 0):
            raise ValueError(f"proximal_weight must be >= 0; got {self.proximal_weight!r}")
        if self.mu_strategy not in MU_STRATEGIES:
            raise ValueError(f"mu_strategy must be one of {', '.join(MU_STRATEGIES)}; got "
                             f"{self.mu_strategy!r}")


@dataclass(frozen=True)
class StocsTrajectory:
    """Outputs of section 4.3.1, per knot t.

    Attributes
    ----------
    times : (N,) s
    poses : (N, 7) object poses q_t (SE(3), also for planar problems)
    linear_velocity, angular_velocity : (N, 3) world frame
    manipulator_points : (N, K, 3) world positions of the manipulator contact
    manipulator_forces : (N, K, 3) world forces u_t the manipulator applies
    contact_points : list of N (M_t, 3) object-frame index points y_t
    contact_forces : list of N (M_t, 3) world forces z_t on the object
    """

    times: np.ndarray
    poses: np.ndarray
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray
    manipulator_points: np.ndarray
    manipulator_forces: np.ndarray
    contact_points: list[np.ndarray]
    contact_forces: list[np.ndarray]

