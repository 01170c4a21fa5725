"""The inner problem of STOCS: the MPCC P(Y^k) of eqs. 4.8a-d, built in CasADi, solved by IPOPT.

:class:`StocsNLP` implements :class:`contactbench.planners.sip.ExchangeProblem`;
the variables, constraints and the first-order SDF model are described in
:mod:`contactbench.planners.stocs`.
"""

from __future__ import annotations

import numpy as np

from contactbench.geometry.queries import closest_points
from contactbench.geometry.transforms import (
    pose_disturbances,
    quat_multiply,
    quat_to_matrix,
    quat_to_rotvec,
    rotvec_to_quat,
    xz_to_se3,
)
from contactbench.planners import casadi_nlp, sip
from contactbench.planners.stocs.problem import StocsConfig, StocsProblem, StocsTrajectory
from contactbench.planners.stocs.structure import (
    PAD_SLOT,
    Layout,
    MpccStructure,
    cone_edges,
    slot_bucket,
    tangent_basis,
    transported_tangents,
)


class StocsNLP:
    """The exchange problem of STOCS: builds P(Y^k), solves it, measures it.

    Implements :class:`contactbench.planners.sip.ExchangeProblem`.
    """

    def __init__(self, problem: StocsProblem, cfg: StocsConfig) -> None:
        self.p = problem
        self.cfg = cfg
        self.n_steps = problem.knots
        self.d = problem.friction_edges
        self.K = len(problem.contact.points)
        self.n_pose = 6 if problem.planar else 13
        self.edges = cone_edges(self.d, problem.planar)
        self._built: dict | None = None
        self._structures: dict[int, MpccStructure] = {}
        # (knot, cloud id) -> the index point's t1 at its last linearisation.
        self._tangents: dict[tuple[int, int], np.ndarray] = {}

    # -- geometry ------------------------------------------------------------------
    def poses(self, x: np.ndarray) -> np.ndarray:
        """(N, 7) SE(3) poses of the knot variables."""
        kv = x[: self.n_steps * self.n_pose].reshape(self.n_steps, self.n_pose)
        if self.p.planar:
            return xz_to_se3(kv[:, :3])
        return np.concatenate([kv[:, :3], kv[:, 3:7] / np.linalg.norm(kv[:, 3:7], axis=1,
                                                                       keepdims=True)], axis=1)

    def closest(self, poses: np.ndarray):
        res = closest_points(self.p.cloud.points, self.p.env_sdf, poses)
        return res.point, res.index, res.distance

    def disturb(self, poses: np.ndarray, n_s: float) -> np.ndarray:
        dp = pose_disturbances(poses, n_s)
        if self.p.planar:
            # In the plane only x, z and the rotation about y move (6 of 12).
            dp = dp[:, [0, 1, 4, 5, 8, 9]]
        return dp

    # -- initial guess ---------------------------------------------------------------
    def initial_guess(self) -> np.ndarray:
        """Straight-line (slerp) trajectory from start to goal, zero manipulator force."""
        n, dt = self.n_steps, self.p.dt
        s = np.linspace(0.0, 1.0, n)
        kv = np.zeros((n, self.n_pose))
        if self.p.planar:
            q = self.p.start[None] + s[:, None] * (self.p.goal - self.p.start)[None]
            kv[:, :3] = q
            kv[1:, 3] = np.diff(q[:, 2]) / dt
            kv[1:, 4] = np.diff(q[:, 0]) / dt
            kv[1:, 5] = np.diff(q[:, 1]) / dt
        else:
            q0, q1 = self.p.start[3:], self.p.goal[3:]
            if np.dot(q0, q1) < 0:
                q1 = -q1
            rel = quat_to_rotvec(quat_multiply(q1, q0 * [-1, -1, -1, 1]))
            quats = quat_multiply(rotvec_to_quat(s[:, None] * rel[None]), q0[None])
            quats *= np.sign(quats @ q0)[:, None]
            kv[:, :3] = self.p.start[:3] + s[:, None] * (self.p.goal[:3] - self.p.start[:3])
            kv[:, 3:7] = quats
            kv[1:, 7:10] = rel / ((n - 1) * dt)
            kv[1:, 10:13] = np.diff(kv[:, :3], axis=0) / dt
        mnp = np.zeros((n, self.K, 1 + self.d))
        return np.concatenate([kv.ravel(), mnp.ravel()])

    # -- packing ---------------------------------------------------------------------
    def zero_forces(self, index: sip.IndexSet) -> list[np.ndarray]:
        return [np.zeros((m, 2 + self.d)) for m in index.counts()]

    def pack(self, x: np.ndarray, z: list[np.ndarray]) -> np.ndarray:
        """One NLP vector of the current structure: z's rows fill each knot's first slots."""
        st = self._built["structure"]
        w = np.zeros(st.layout.size)
        w[: st.layout.mnp.stop] = x
        for t, zt in enumerate(z):
            sl = st.layout.env[t]
            w[sl.start: sl.start + zt.size] = zt.ravel()
        return w

    def index_activity(self, x: np.ndarray, z: list[np.ndarray], index: sip.IndexSet,
                       ) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Normal forces and true signed distances of the index points at x."""
        poses = self.poses(x)
        rots = quat_to_matrix(poses[:, 3:])
        dist = [self.p.env_sdf.value(index.points[t] @ rots[t].T + poses[t, :3])
                if len(index.points[t]) else np.zeros(0) for t in range(self.n_steps)]
        return [zt[:, 0].copy() for zt in z], dist

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        lay = self._built["layout"]
        counts = self._built["index"].counts()
        x = w[: lay.mnp.stop].copy()
        z = [w[s].reshape(-1, 2 + self.d)[:m].copy() for s, m in zip(lay.env, counts,
                                                                       strict=True)]
        return x, z

    def interpolate(self, w0: np.ndarray, w1: np.ndarray, alpha: float) -> np.ndarray:
        """Linear blend, then unit quaternions re-normalised (nlerp)."""
        w = (1 - alpha) * w0 + alpha * w1
        if not self.p.planar:
            kv = w[: self.n_steps * self.n_pose].reshape(self.n_steps, self.n_pose)
            nrm = np.linalg.norm(kv[:, 3:7], axis=1, keepdims=True)
            kv[:, 3:7] /= np.where(nrm > 1e-12, nrm, 1.0)
        return w

    # -- the MPCC --------------------------------------------------------------------
    @property
    def structures_built(self) -> list[int]:
        """Slot counts of the structures derived so far."""
        return sorted(self._structures)

    def structure(self, needed: int) -> MpccStructure:
        """The cached structure with enough slots for ``needed`` points per knot."""
        fits = [n for n in self._structures if needed <= n <= 2 * max(needed, 2)]
        if fits:
            return self._structures[min(fits)]
        st = MpccStructure(self.p, self.cfg, slot_bucket(max(needed, self.cfg.min_slots)))
        self._structures[st.slots] = st
        return st

    def build(self, index: sip.IndexSet, k: int, x: np.ndarray) -> None:
        """P(Y^k): the parameters of a cached structure at the iterate x (eq. 4.8)."""
        p, d, N = self.p, self.d, self.n_steps
        counts = index.counts()
        n_built = len(self._structures)
        st = self.structure(int(max(counts.max(initial=0), 1)))
        # Reported with the solve it is made for, as creating a solver was before.
        derive_s = st.derive_s if len(self._structures) > n_built else 0.0
        S = st.slots
        par = np.tile(PAD_SLOT, (N, S, 1))
        poses_now = self.poses(x)
        bases: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        for t in range(N):
            pts = index.points[t]
            if not len(pts):
                continue
            rot_now = quat_to_matrix(poses_now[t, 3:])
            pw_now = pts @ rot_now.T + poses_now[t, :3]
            phi_now, grad_now = p.env_sdf.query(pw_now)
            nrm = grad_now / np.maximum(np.linalg.norm(grad_now, axis=1, keepdims=True), 1e-12)
            nrm[~np.any(grad_now, axis=1)] = [0.0, 0.0, 1.0]
            for i in range(len(pts)):
                if p.planar or not self.cfg.keep_tangents:
                    t1, t2 = tangent_basis(nrm[i], p.planar)
                else:
                    key = (t, int(index.ids[t][i]))
                    t1, t2 = transported_tangents(nrm[i], self._tangents.get(key))
                    self._tangents[key] = t1
                bases.append((nrm[i], t1, t2))
                par[t, i] = np.r_[pts[i], pw_now[i], phi_now[i], nrm[i], t1, t2]
        values = par.reshape(-1)
        if self.cfg.proximal_weight > 0:
            values = np.concatenate([values, x[st.layout.pose]])
        tau = self.cfg.complementarity.at(k)
        used = np.zeros(N * S, dtype=bool)
        for t in range(N):
            used[t * S: t * S + counts[t]] = True
        in_use = np.where(st.g_slot >= 0, used[np.maximum(st.g_slot, 0)], True)
        lbg = np.where(in_use, st.lbg_used, st.lbg_free)
        ubg = np.where(in_use, np.nan_to_num(st.ubg_used, nan=tau), st.ubg_free)
        lay = st.layout
        lbx, ubx = self._bounds(lay, counts)
        n_used = int(counts.sum())
        # The constraint functions at this P(Y^k)'s parameters.
        g_fn, f_fn = st.g, st.f
        self._built = dict(
            structure=st, layout=lay, params=values, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg,
            f=lambda w: f_fn(w, values), g=lambda w: g_fn(w, values), bases=bases,
            n_cc=n_used * (2 + d), index=index.copy(), tau=tau, derive_s=derive_s,
            comp_used=in_use[st.comp_rows], comp_vel_used=in_use[st.comp_vel_rows])

    def _ipopt(self, max_iter: int, time_left: float) -> dict:
        return {"ipopt.print_level": 5 if self.cfg.verbose else 0, "print_time": False,
                "ipopt.sb": "yes", "ipopt.tol": self.cfg.ipopt_tol,
                "ipopt.max_iter": max_iter, "ipopt.mu_strategy": self.cfg.mu_strategy,
                **self.cfg.ipopt_extra,
                "ipopt.max_cpu_time": max(float(time_left), 1.0)}

    def _bounds(self, lay: Layout, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p, N = self.p, self.n_steps
        lo = np.full(lay.size, -np.inf)
        hi = np.full(lay.size, np.inf)
        kl = lo[lay.pose].reshape(N, self.n_pose)
        kh = hi[lay.pose].reshape(N, self.n_pose)
        vmax = p.velocity_max
        if p.planar:
            kl[:, 3:6], kh[:, 3:6] = -vmax * 4, vmax * 4  # omega (rad/s), v
            kl[:, 4:6], kh[:, 4:6] = -vmax, vmax
            kl[0, 3:6] = kh[0, 3:6] = 0.0
            pose_cols = slice(0, 3)
        else:
            kl[:, 3:7], kh[:, 3:7] = -1.0, 1.0
            # |omega| dt / 2 <= 0.3 keeps the Taylor exponential exact (and <= pi).
            wmax = min(np.pi, 0.6 / (np.sqrt(3) * p.dt))
            kl[:, 7:10], kh[:, 7:10] = -wmax, wmax
            kl[:, 10:13], kh[:, 10:13] = -vmax, vmax
            kl[0, 7:13] = kh[0, 7:13] = 0.0
            pose_cols = slice(0, 7)
        if p.position_bounds is not None:
            cols = [0, 2] if p.planar else [0, 1, 2]
            kl[:, :len(cols)] = np.maximum(kl[:, :len(cols)], p.position_bounds[0, cols])
            kh[:, :len(cols)] = np.minimum(kh[:, :len(cols)], p.position_bounds[1, cols])
        goal = p.goal.copy()
        if not p.planar and np.dot(goal[3:], p.start[3:]) < 0:
            goal[3:] = -goal[3:]
        kl[0, pose_cols], kh[0, pose_cols] = p.start - p.start_tol, p.start + p.start_tol
        kl[-1, pose_cols], kh[-1, pose_cols] = goal - p.goal_tol, goal + p.goal_tol
        lo[lay.pose], hi[lay.pose] = kl.ravel(), kh.ravel()
        lo[lay.mnp], hi[lay.mnp] = 0.0, p.force_max
        for t, sl in enumerate(lay.env):
            bhi = np.zeros(((sl.stop - sl.start) // (2 + self.d), 2 + self.d))
            bhi[: counts[t]] = p.force_max
            bhi[: counts[t], -1] = 10.0  # gamma, a sliding speed (m/s)
            lo[sl], hi[sl] = 0.0, bhi.ravel()
        return lo, hi

    # -- solve and measure -------------------------------------------------------------
    def solve(self, w0: np.ndarray, max_iter: int, time_left: float) -> sip.InnerSolution:
        options = self._ipopt(max_iter, time_left)
        return casadi_nlp.solve(lambda: self._built["structure"].solver(options), w0,
                                self._built)

    def step_norm(self, w0: np.ndarray, w1: np.ndarray) -> float:
        """||[dx, dz]|| with dz measured on the contact force vectors.

        The edge coefficients of a polyhedral cone are not unique (a sticking
        contact's force can be split over its edges in many ways), and IPOPT
        flips between such splits from one outer iteration to the next
        (measured on the cube push: edge forces swapping 0.13 N while the net
        force stays put), so condition 1 uses the physical forces instead.
        """
        lay = self._built["layout"]
        dx = np.linalg.norm(w1[: lay.mnp.stop] - w0[: lay.mnp.stop])
        df = [self._env_forces(w1, t) - self._env_forces(w0, t) for t in range(self.n_steps)]
        return float(np.sqrt(dx**2 + sum(float(np.sum(f * f)) for f in df)))

    def _env_forces(self, w: np.ndarray, t: int) -> np.ndarray:
        """(M_t, 3) world contact forces of knot t in the frames the NLP was built with."""
        b = self._built
        counts = b["index"].counts()
        blk = w[b["layout"].env[t]].reshape(-1, 2 + self.d)[: counts[t]]
        start = int(sum(counts[:t]))
        out = np.zeros((len(blk), 3))
        for i in range(len(blk)):
            n0, t1, t2 = b["bases"][start + i]
            out[i] = blk[i, 0] * n0 + sum(blk[i, 1 + j] * (a * t1 + c * t2)
                                          for j, (a, c) in enumerate(self.edges))
        return out

    def objective(self, w: np.ndarray) -> float:
        return float(self._built["f"](w))

    def full_geometry_distance(self, w: np.ndarray) -> np.ndarray:
        """(N,) min signed distance of the whole cloud at each knot (g* of eq. 4.9)."""
        return closest_points(self.p.cloud.points, self.p.env_sdf, self.poses(w)).distance

    def violation(self, w: np.ndarray) -> np.ndarray:
        b = self._built
        g = np.asarray(b["g"](w)).ravel()
        v_g = np.maximum(b["lbg"] - g, 0) + np.maximum(g - b["ubg"], 0)
        v_x = np.maximum(b["lbx"] - w, 0) + np.maximum(w - b["ubx"], 0)
        # The NLP sees a linearised SDF; the merit adds the true penetration of
        # the index points and of the whole cloud (g*^- of eq. 4.9).
        poses = self.poses(w)
        rots = quat_to_matrix(poses[:, 3:])
        index = b["index"]
        true_pen = [np.minimum(self.p.env_sdf.value(index.points[t] @ rots[t].T + poses[t, :3]),
                               0.0) for t in range(self.n_steps) if len(index.points[t])]
        g_star = np.minimum(self.full_geometry_distance(w), 0.0)
        return np.concatenate([v_g, v_x, np.abs(g_star), *[np.abs(v) for v in true_pen]])

    def convergence(self, w: np.ndarray, step_norm: float) -> sip.ConvergenceTerms:
        b = self._built
        g = np.asarray(b["g"](w)).ravel()
        st = b["structure"]
        comp = np.concatenate([g[st.comp_rows][b["comp_used"]],
                               g[st.comp_vel_rows][b["comp_vel_used"]]])
        comp_vel = g[st.comp_vel_rows][b["comp_vel_used"]]
        bal = g[st.balance_rows]
        pen = np.abs(np.minimum(self.full_geometry_distance(w), 0.0)).sum()
        # The per-pair bound on f_n * phi uses the true SDF, as the checker does.
        fn, dist = self.index_activity(*self.unpack(w), b["index"])
        pair = [np.maximum(f, 0) * np.maximum(d, 0) for f, d in zip(fn, dist, strict=True)]
        comp_max = max([float(np.abs(comp_vel).max(initial=0.0)),
                        *[float(v.max(initial=0.0)) for v in pair]])
        return sip.ConvergenceTerms(step_norm=step_norm, n_xz=len(w),
                                    comp_gap=float(np.abs(comp).sum()), n_cc=b["n_cc"],
                                    balance=float(np.abs(bal).sum()), n_steps=self.n_steps,
                                    penetration=float(pen), relaxation=b["tau"],
                                    relaxation_final=self.cfg.complementarity.tau_min,
                                    comp_max=comp_max)

    # -- output ----------------------------------------------------------------------
    def trajectory(self, w: np.ndarray) -> StocsTrajectory:
        """Numeric outputs of section 4.3.1 from an NLP vector."""
        p, d, K, N = self.p, self.d, self.K, self.n_steps
        lay = self._built["layout"]
        index = self._built["index"]
        poses = self.poses(w)
        kv = w[lay.pose].reshape(N, self.n_pose)
        if p.planar:
            lin = np.stack([kv[:, 4], np.zeros(N), kv[:, 5]], axis=1)
            ang = np.stack([np.zeros(N), -kv[:, 3], np.zeros(N)], axis=1)
        else:
            lin = kv[:, 10:13].copy()
            ang = kv[:, 7:10].copy()
        rots = quat_to_matrix(poses[:, 3:])
        mnp = w[lay.mnp].reshape(N, K, 1 + d)
        cn = p.contact.normals
        ct = [tangent_basis(n, p.planar) for n in cn]
        m_pts = np.einsum("nij,kj->nki", rots, p.contact.points) + poses[:, None, :3]
        m_force = np.zeros((N, K, 3))
        for j in range(K):
            dirs = np.stack([cn[j]] + [a * ct[j][0] + b * ct[j][1] for a, b in self.edges])
            m_force[:, j] = np.einsum("nij,nj->ni", rots, mnp[:, j] @ dirs)
        c_pts = [index.points[t].copy() for t in range(N)]
        c_force = [self._env_forces(w, t) for t in range(N)]
        return StocsTrajectory(times=np.arange(N) * p.dt, poses=poses, linear_velocity=lin,
                               angular_velocity=ang, manipulator_points=m_pts,
                               manipulator_forces=m_force, contact_points=c_pts,
                               contact_forces=c_force)
