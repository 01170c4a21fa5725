"""The inner problem of STOCS: the MPCC P(Y^k) of eqs. 4.8a-d, built in CasADi, solved by IPOPT.

:class:`StocsNLP` implements :class:`contactbench.planners.sip.ExchangeProblem`;
the variables, constraints and the first-order SDF model are described in
:mod:`contactbench.planners.stocs`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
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
from contactbench.planners import sip
from contactbench.planners.stocs.problem import (
    GRAVITY,
    StocsConfig,
    StocsProblem,
    StocsTrajectory,
)

# -- symbolic helpers -------------------------------------------------------------------


def _quat_matrix_sx(q):
    x, y, z, w = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
        ca.horzcat(2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
        ca.horzcat(2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)))


def _quat_mul_sx(a, b):
    va, wa = a[:3], a[3]
    vb, wb = b[:3], b[3]
    v = wa * vb + wb * va + ca.cross(va, vb)
    return ca.vertcat(v, wa * wb - ca.dot(va, vb))


def _exp_quat_sx(r):
    """Unit quaternion of the rotation vector r: [r sin(s)/(2s)... ] with s = |r| / 2.

    sin(s)/s and cos(s) as Taylor series in s^2 (smooth at r = 0; error below
    1e-12 for s <= 0.3).
    """
    s2 = ca.sumsqr(r) / 4
    sinc = 1 - s2 / 6 + s2**2 / 120 - s2**3 / 5040 + s2**4 / 362880
    cos = 1 - s2 / 2 + s2**2 / 24 - s2**3 / 720 + s2**4 / 40320 - s2**5 / 3628800
    return ca.vertcat(r * (sinc / 2), cos)


def _tangent_basis(n: np.ndarray, planar: bool, axis: int | None = None,
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents orthogonal to unit n (numpy).

    3-D: t1 = n x e_axis normalised (``axis`` defaults to the world axis least
    aligned with n), t2 = n x t1. Planar: t1 = (n_z, 0, -n_x) in the x-z
    plane and t2 = 0.
    """
    if planar:
        return np.array([n[2], 0.0, -n[0]]), np.zeros(3)
    a = np.eye(3)[int(np.argmin(np.abs(n))) if axis is None else axis]
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(n, t1)


def _edges(d: int, planar: bool) -> np.ndarray:
    """(d, 2) coefficients of the edges on the tangent basis (t1, t2)."""
    if planar:
        return np.array([[1.0, 0.0], [-1.0, 0.0]])
    ang = 2 * np.pi * np.arange(d) / d
    return np.stack([np.cos(ang), np.sin(ang)], axis=1)


@dataclass
class _Layout:
    """Where each group of variables sits in the NLP vector w."""

    pose: slice  # all knot variables
    mnp: slice
    env: list[slice]  # per knot: (M_t, 1 + d + 1) block
    size: int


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
        self.edges = _edges(self.d, problem.planar)
        self._built: dict | None = None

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

    def _layout(self, counts: np.ndarray) -> _Layout:
        n_knot = self.n_steps * self.n_pose
        n_mnp = self.n_steps * self.K * (1 + self.d)
        env, off = [], n_knot + n_mnp
        for m in counts:
            size = int(m) * (2 + self.d)
            env.append(slice(off, off + size))
            off += size
        return _Layout(slice(0, n_knot), slice(n_knot, n_knot + n_mnp), env, off)

    def pack(self, x: np.ndarray, z: list[np.ndarray]) -> np.ndarray:
        return np.concatenate([x, *[zi.ravel() for zi in z]])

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
        x = w[: lay.mnp.stop].copy()
        z = [w[s].reshape(-1, 2 + self.d).copy() for s in lay.env]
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
    def _knot(self, kv):
        """Symbolic R, p, v, omega (world) of one knot's variables."""
        if self.p.planar:
            x, z, th, om, vx, vz = (kv[i] for i in range(6))
            c, s = ca.cos(th), ca.sin(th)
            # Rotation by theta about -y (see transforms.xz_to_se3).
            rot = ca.vertcat(ca.horzcat(c, 0, -s), ca.horzcat(0, 1, 0), ca.horzcat(s, 0, c))
            return rot, ca.vertcat(x, 0, z), ca.vertcat(vx, 0, vz), ca.vertcat(0, -om, 0)
        rot = _quat_matrix_sx(kv[3:7])
        return rot, kv[0:3], kv[10:13], kv[7:10]

    def build(self, index: sip.IndexSet, k: int, x: np.ndarray) -> None:
        p, d, K, N = self.p, self.d, self.K, self.n_steps
        lay = self._layout(index.counts())
        w = ca.SX.sym("w", lay.size)
        tau = self.cfg.complementarity.at(k)
        g, lbg, ubg = [], [], []
        comp, comp_vel, balance = [], [], []

        def add(expr, lo, hi):
            g.append(expr)
            n = expr.numel()
            lbg.append(np.full(n, lo))
            ubg.append(np.full(n, hi))

        kvs = [w[t * self.n_pose:(t + 1) * self.n_pose] for t in range(N)]
        mnp = ca.reshape(w[lay.mnp], (1 + d) * K, N)
        grav = ca.DM([0.0, 0.0, -GRAVITY * p.mass])
        cn = p.contact.normals
        ct = [_tangent_basis(n, p.planar) for n in cn]
        poses_now = self.poses(x)
        bases: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        inertia = ca.DM(p.inertia)
        for t in range(N):
            rot, pos, vel, om = self._knot(kvs[t])
            com_w = rot @ ca.DM(p.com) + pos
            force = ca.SX(grav)
            torque = ca.SX.zeros(3)
            for j in range(K):
                fk = mnp[j * (1 + d):(j + 1) * (1 + d), t]
                dirs = [cn[j]] + [a * ct[j][0] + b * ct[j][1] for a, b in self.edges]
                f_obj = sum(fk[i] * ca.DM(dirs[i]) for i in range(1 + d))
                f_w = rot @ f_obj
                add(p.mu_mnp * fk[0] - ca.sum1(fk[1:]), 0.0, ca.inf)  # eq. 4.5 cone
                force += f_w
                torque += ca.cross(rot @ ca.DM(p.contact.points[j]) + pos - com_w, f_w)
            pts = index.points[t]
            blk = ca.reshape(w[lay.env[t]], 2 + d, len(pts)) if len(pts) else None
            rot_now = quat_to_matrix(poses_now[t, 3:])
            pw_now = pts @ rot_now.T + poses_now[t, :3] if len(pts) else np.zeros((0, 3))
            phi_now, grad_now = p.env_sdf.query(pw_now) if len(pts) else (None, None)
            for i, y in enumerate(pts):
                fn, fe, gam = blk[0, i], blk[1:1 + d, i], blk[1 + d, i]
                pw = rot @ ca.DM(y) + pos
                # First-order SDF model at the current iterate: exact for planar
                # faces and re-linearised every outer iteration; the merit and
                # the checker use the true SDF (see the package docstring).
                n0 = grad_now[i] / max(np.linalg.norm(grad_now[i]), 1e-12)
                if not np.any(n0):
                    n0 = np.array([0.0, 0.0, 1.0])
                phi = phi_now[i] + ca.dot(ca.DM(n0), pw - ca.DM(pw_now[i]))
                nrm = ca.DM(n0)
                t1n, t2n = _tangent_basis(n0, p.planar)
                bases.append((n0, t1n, t2n))
                t1, t2 = ca.DM(t1n), ca.DM(t2n)
                tdirs = [a * t1 + b * t2 for a, b in self.edges]
                f_w = fn * nrm + sum(fe[j] * tdirs[j] for j in range(d))
                force += f_w
                torque += ca.cross(pw - com_w, f_w)
                add(phi, 0.0, ca.inf)  # eq. 4.3, phi >= 0
                add(fn * phi, -ca.inf, tau)  # eq. 4.3, relaxed
                psi = p.mu_env * fn - ca.sum1(fe)
                add(psi, 0.0, ca.inf)  # eq. 4.4
                vp = vel + ca.cross(om, rot @ ca.DM(y))
                vt = vp - nrm * ca.dot(nrm, vp)
                for j in range(d):
                    slip = gam + ca.dot(vt, tdirs[j])
                    add(slip, 0.0, ca.inf)  # eq. 4.7e
                    add(slip * fe[j], -ca.inf, tau)
                    comp_vel.append(slip * fe[j])
                add(psi * gam, -ca.inf, tau)
                comp.append(fn * phi)
                comp_vel.append(psi * gam)
            # Balance, eq. 4.6; quasi-dynamic: net wrench = M v_t / dt (v_0 = 0).
            if p.dynamics == "quasi_dynamic":
                force -= p.mass * vel / p.dt
                torque -= rot @ inertia @ rot.T @ om / p.dt
            res = ca.vertcat(force[0], force[2], torque[1]) if p.planar else ca.vertcat(
                force, torque)
            add(res, 0.0, 0.0)
            balance.append(res)
            if t > 0:
                _, pos0, _, _ = self._knot(kvs[t - 1])
                add(pos - pos0 - vel * p.dt, 0.0, 0.0)  # eq. 4.7d
                if p.planar:
                    add(kvs[t][2] - kvs[t - 1][2] - kvs[t][3] * p.dt, 0.0, 0.0)
                else:
                    add(kvs[t][3:7] - _quat_mul_sx(_exp_quat_sx(om * p.dt), kvs[t - 1][3:7]),
                        0.0, 0.0)
            elif not p.planar:
                add(ca.sumsqr(kvs[t][3:7]) - 1, 0.0, 0.0)
        lbx, ubx = self._bounds(lay, index)
        gv = ca.vertcat(*g)
        # Regularised feasibility problem; see StocsConfig.force_weight.
        kmat = ca.reshape(w[lay.pose], self.n_pose, N)
        vel_rows = [4, 5, 3] if p.planar else list(range(7, 13))
        obj = (self.cfg.force_weight * ca.sumsqr(w[lay.mnp.start:])
               + self.cfg.velocity_weight * ca.sumsqr(kmat[vel_rows, :]))
        if self.cfg.proximal_weight > 0:
            obj += self.cfg.proximal_weight * ca.sumsqr(w[lay.pose] - ca.DM(x[lay.pose]))
        self._built = dict(
            layout=lay, lbx=lbx, ubx=ubx, lbg=np.concatenate(lbg), ubg=np.concatenate(ubg),
            nlp={"x": w, "f": obj, "g": gv}, f=ca.Function("f", [w], [obj]),
            bases=bases,
            g=ca.Function("g", [w], [gv]),
            comp=ca.Function("comp", [w], [ca.vertcat(*comp, *comp_vel) if comp
                                            else ca.SX.zeros(0)]),
            comp_vel=ca.Function("comp_vel", [w], [ca.vertcat(*comp_vel) if comp_vel
                                                    else ca.SX.zeros(0)]),
            balance=ca.Function("bal", [w], [ca.vertcat(*balance)]),
            n_cc=len(comp) + len(comp_vel), index=index.copy(), tau=tau)

    def _ipopt(self, max_iter: int, time_left: float) -> dict:
        return {"ipopt.print_level": 5 if self.cfg.verbose else 0, "print_time": False,
                "ipopt.sb": "yes", "ipopt.tol": self.cfg.ipopt_tol,
                "ipopt.max_iter": max_iter, "ipopt.mu_strategy": self.cfg.mu_strategy,
                **self.cfg.ipopt_extra,
                "ipopt.max_cpu_time": max(float(time_left), 1.0)}

    def _bounds(self, lay: _Layout, index: sip.IndexSet) -> tuple[np.ndarray, np.ndarray]:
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
            m = index.counts()[t]
            blo = np.zeros((m, 2 + self.d))
            bhi = np.full((m, 2 + self.d), p.force_max)
            bhi[:, -1] = 10.0  # gamma, a sliding speed (m/s)
            lo[sl], hi[sl] = blo.ravel(), bhi.ravel()
        return lo, hi

    # -- solve and measure -------------------------------------------------------------
    def solve(self, w0: np.ndarray, max_iter: int, time_left: float) -> sip.InnerSolution:
        b = self._built
        t0 = time.perf_counter()
        solver = ca.nlpsol("stocs", "ipopt", b["nlp"], self._ipopt(max_iter, time_left))
        derive_s = time.perf_counter() - t0
        w0c = np.clip(w0, b["lbx"], b["ubx"])
        try:
            out = solver(x0=w0c, lbx=b["lbx"], ubx=b["ubx"], lbg=b["lbg"], ubg=b["ubg"])
        except RuntimeError as exc:  # IPOPT evaluation errors come back as exceptions
            return sip.InnerSolution(w0, False, False, 0, f"solver error: {exc}", derive_s)
        st = solver.stats()
        status = st.get("return_status", "")
        return sip.InnerSolution(
            w=np.asarray(out["x"]).ravel(), success=bool(st.get("success", False)),
            infeasible=status == "Infeasible_Problem_Detected",
            iterations=int(st.get("iter_count", 0)), message=status, derive_s=derive_s)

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
        blk = w[b["layout"].env[t]].reshape(-1, 2 + self.d)
        start = int(sum(b["index"].counts()[:t]))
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
        comp = np.asarray(b["comp"](w)).ravel()
        bal = np.asarray(b["balance"](w)).ravel()
        pen = np.abs(np.minimum(self.full_geometry_distance(w), 0.0)).sum()
        # The per-pair bound on f_n * phi uses the true SDF, as the checker does.
        fn, dist = self.index_activity(*self.unpack(w), b["index"])
        pair = [np.maximum(f, 0) * np.maximum(d, 0) for f, d in zip(fn, dist, strict=True)]
        comp_max = max([float(np.abs(np.asarray(b["comp_vel"](w))).max(initial=0.0)),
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
        ct = [_tangent_basis(n, p.planar) for n in cn]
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
