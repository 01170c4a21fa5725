"""The symbolic MPCC of eqs. 4.8a-d for a given number of index-point slots, built once.

P(Y^k) changes between outer iterations only in its numbers: the index
points, their SDF values and normals at the current iterate (the first-order
SDF model), the relaxation tau and the proximal centre. :class:`MpccStructure`
takes all of them as parameters of one CasADi graph with ``slots`` index-point
slots per knot, and derives its gradient, constraint Jacobian and Lagrangian
Hessian once; every P(Y^k) whose knots hold at most ``slots`` points is that
structure with other parameters. Unused slots get zero forces (fixed by their
bounds) and unbounded constraints, so they change neither the wrench nor the
feasible set.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from contactbench.planners import casadi_nlp
from contactbench.planners.stocs.problem import GRAVITY, StocsConfig, StocsProblem

# Per slot: y (3, object frame), pw0 (3) and phi0 (1) the point's world position
# and SDF value at the iterate, n0 (3) the normal there, t1 and t2 (3 each) the
# tangent basis of its friction pyramid.
SLOT_PARAMS = 16
# Padded slots: phi = 1 > 0 everywhere, no normal, no tangents.
PAD_SLOT = np.r_[np.zeros(6), 1.0, np.zeros(9)]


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


def tangent_basis(n: np.ndarray, planar: bool, axis: int | None = None,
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


def transported_tangents(n: np.ndarray, previous: np.ndarray | None
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Tangents of unit ``n`` that keep the direction of an index point's ``previous`` t1.

    The edge forces of a polyhedral cone are coefficients in (t1, t2), and
    the exchange warm-starts them from the last iterate. :func:`tangent_basis`
    picks its axis by the smallest component of n, which on a floor is a tie
    between the gradient's rounding-level x and y (1e-14), so the basis can
    turn by 90 deg between two linearisations at the same pose, and the
    warm-started forces no longer balance (0.6-10 N on a suite pivot,
    measured). Here ``previous`` is projected onto the new tangent plane; a
    new point (None), or one whose old t1 lies within 24 deg of the new
    normal (projection shorter than 0.4), takes the axis least aligned
    with n rounded to 1e-9 (a tie goes to the first axis whatever the
    rounding). ``StocsConfig.keep_tangents``
    selects this rule.

    Parameters
    ----------
    n : (3,) unit normal
    previous : (3,) the point's t1 at the last linearisation, or None

    Returns
    -------
    t1, t2 : (3,) each, with t2 = n x t1
    """
    if previous is not None:
        t1 = previous - n * float(previous @ n)
        norm = float(np.linalg.norm(t1))
        if norm > 0.4:
            t1 = t1 / norm
            return t1, np.cross(n, t1)
    return tangent_basis(n, False, int(np.argmin(np.round(np.abs(n), 9))))


def cone_edges(d: int, planar: bool) -> np.ndarray:
    """(d, 2) coefficients of the edges on the tangent basis (t1, t2)."""
    if planar:
        return np.array([[1.0, 0.0], [-1.0, 0.0]])
    ang = 2 * np.pi * np.arange(d) / d
    return np.stack([np.cos(ang), np.sin(ang)], axis=1)


def slot_bucket(needed: int) -> int:
    """Slots per knot for ``needed`` index points: 4, 6, 8, 12, 16, 24, 32, ...

    Powers of two and 1.5 times them: an index set growing over the outer
    iterations reuses a structure (a few builds per run), and unused slots
    stay under a third of the total.
    """
    s = 4
    while s < needed:
        s = s * 3 // 2 if s & (s - 1) == 0 else s * 4 // 3
    return s


@dataclass
class Layout:
    """Where each group of variables sits in the NLP vector w."""

    pose: slice  # all knot variables
    mnp: slice
    env: list[slice]  # per knot: (slots, 2 + d) block
    size: int


class MpccStructure:
    """P(Y) of eqs. 4.8a-d with ``slots`` index-point slots per knot, derived once.

    Attributes
    ----------
    layout
        Variable layout; every knot has ``slots`` rows of 2 + d force
        variables (f_n, d edge forces, gamma).
    n_params
        Length of the parameter vector: ``SLOT_PARAMS`` per slot (knot-major),
        then the proximal centre (the knot variables) if the config has one.
    g_slot
        (n_g,) int: the global slot (t * slots + i) each constraint belongs to,
        -1 for the others; ``lbg_used`` / ``ubg_used`` are its bounds when the
        slot holds a point (NaN marks tau), ``lbg_free`` / ``ubg_free`` when not.
    comp_rows, comp_vel_rows
        Constraint rows of the f_n * phi pairs and of the sliding pairs.
    derive_s
        Seconds spent deriving gradient, Jacobian and Hessian.
    """

    def __init__(self, problem: StocsProblem, cfg: StocsConfig, slots: int) -> None:
        p = problem
        self.slots = slots
        d, K, N = p.friction_edges, len(p.contact.points), p.knots
        n_pose = 6 if p.planar else 13
        edges = cone_edges(d, p.planar)
        n_knot, n_mnp = N * n_pose, N * K * (1 + d)
        blk = slots * (2 + d)
        off = n_knot + n_mnp
        env = [slice(off + t * blk, off + (t + 1) * blk) for t in range(N)]
        self.layout = Layout(slice(0, n_knot), slice(n_knot, off), env, off + N * blk)
        prox = cfg.proximal_weight > 0
        self.n_params = N * slots * SLOT_PARAMS + (n_knot if prox else 0)
        w = ca.SX.sym("w", self.layout.size)
        par = ca.SX.sym("p", self.n_params)
        g, lo_used, hi_used, lo_free, hi_free, slot_of = [], [], [], [], [], []
        comp_rows, comp_vel_rows, bal_rows = [], [], []
        n_rows = 0

        def add(expr, lo, hi, slot=-1, free=(-np.inf, np.inf), kind=None):
            nonlocal n_rows
            n = expr.numel()
            rows = list(range(n_rows, n_rows + n))
            g.append(expr)
            lo_used.append(np.full(n, lo))
            hi_used.append(np.full(n, hi))
            lo_free.append(np.full(n, free[0] if slot >= 0 else lo))
            hi_free.append(np.full(n, free[1] if slot >= 0 else hi))
            slot_of.append(np.full(n, slot))
            n_rows += n
            if kind is not None:
                kind.extend(rows)

        kvs = [w[t * n_pose:(t + 1) * n_pose] for t in range(N)]
        mnp = ca.reshape(w[self.layout.mnp], (1 + d) * K, N)
        grav = ca.DM([0.0, 0.0, -GRAVITY * p.mass])
        cn = p.contact.normals
        ct = [tangent_basis(n, p.planar) for n in cn]
        inertia = ca.DM(p.inertia)
        tau = np.nan  # filled in per P(Y^k) (see the class docstring)
        for t in range(N):
            rot, pos, vel, om = self.knot(kvs[t], p.planar)
            com_w = rot @ ca.DM(p.com) + pos
            force = ca.SX(grav)
            torque = ca.SX.zeros(3)
            for j in range(K):
                fk = mnp[j * (1 + d):(j + 1) * (1 + d), t]
                dirs = [cn[j]] + [a * ct[j][0] + b * ct[j][1] for a, b in edges]
                f_w = rot @ sum(fk[i] * ca.DM(dirs[i]) for i in range(1 + d))
                add(p.mu_mnp * fk[0] - ca.sum1(fk[1:]), 0.0, ca.inf)  # eq. 4.5 cone
                force += f_w
                torque += ca.cross(rot @ ca.DM(p.contact.points[j]) + pos - com_w, f_w)
            zb = ca.reshape(w[self.layout.env[t]], 2 + d, slots)
            for i in range(slots):
                s = t * slots + i
                q = par[s * SLOT_PARAMS:(s + 1) * SLOT_PARAMS]
                y, pw0, phi0, nrm, t1, t2 = q[0:3], q[3:6], q[6], q[7:10], q[10:13], q[13:16]
                fn, fe, gam = zb[0, i], zb[1:1 + d, i], zb[1 + d, i]
                ry = rot @ y
                pw = ry + pos
                # First-order SDF model at the iterate; the merit and the
                # checker use the true SDF (see the package docstring).
                phi = phi0 + ca.dot(nrm, pw - pw0)
                tdirs = [a * t1 + b * t2 for a, b in edges]
                f_w = fn * nrm + sum(fe[j] * tdirs[j] for j in range(d))
                force += f_w
                torque += ca.cross(pw - com_w, f_w)
                add(phi, 0.0, ca.inf, s)  # eq. 4.3, phi >= 0
                add(fn * phi, -ca.inf, tau, s, kind=comp_rows)  # eq. 4.3, relaxed
                psi = p.mu_env * fn - ca.sum1(fe)
                add(psi, 0.0, ca.inf, s)  # eq. 4.4
                vp = vel + ca.cross(om, ry)
                vt = vp - nrm * ca.dot(nrm, vp)
                for j in range(d):
                    slip = gam + ca.dot(vt, tdirs[j])
                    add(slip, 0.0, ca.inf, s)  # eq. 4.7e
                    add(slip * fe[j], -ca.inf, tau, s, kind=comp_vel_rows)
                add(psi * gam, -ca.inf, tau, s, kind=comp_vel_rows)
            # Balance, eq. 4.6; quasi-dynamic: net wrench = M v_t / dt (v_0 = 0).
            if p.dynamics == "quasi_dynamic":
                force -= p.mass * vel / p.dt
                torque -= rot @ inertia @ rot.T @ om / p.dt
            res = ca.vertcat(force[0], force[2], torque[1]) if p.planar else ca.vertcat(
                force, torque)
            add(res, 0.0, 0.0, kind=bal_rows)
            if t > 0:
                _, pos0, _, _ = self.knot(kvs[t - 1], p.planar)
                add(pos - pos0 - vel * p.dt, 0.0, 0.0)  # eq. 4.7d
                if p.planar:
                    add(kvs[t][2] - kvs[t - 1][2] - kvs[t][3] * p.dt, 0.0, 0.0)
                else:
                    add(kvs[t][3:7] - _quat_mul_sx(_exp_quat_sx(om * p.dt), kvs[t - 1][3:7]),
                        0.0, 0.0)
            elif not p.planar:
                add(ca.sumsqr(kvs[t][3:7]) - 1, 0.0, 0.0)
        gv = ca.vertcat(*g)
        # Regularised feasibility problem; see StocsConfig.force_weight.
        kmat = ca.reshape(w[self.layout.pose], n_pose, N)
        vel_rows = [4, 5, 3] if p.planar else list(range(7, 13))
        obj = (cfg.force_weight * ca.sumsqr(w[self.layout.mnp.start:])
               + cfg.velocity_weight * ca.sumsqr(kmat[vel_rows, :]))
        if prox:
            centre = par[N * slots * SLOT_PARAMS:]
            obj += cfg.proximal_weight * ca.sumsqr(w[self.layout.pose] - centre)
        self.lbg_used, self.ubg_used = np.concatenate(lo_used), np.concatenate(hi_used)
        self.lbg_free, self.ubg_free = np.concatenate(lo_free), np.concatenate(hi_free)
        self.g_slot = np.concatenate(slot_of).astype(np.int64)
        self.comp_rows = np.asarray(comp_rows, dtype=np.int64)
        self.comp_vel_rows = np.asarray(comp_vel_rows, dtype=np.int64)
        self.balance_rows = np.asarray(bal_rows, dtype=np.int64)
        self.oracle = ca.Function("stocs_nlp", [w, par], [obj, gv], ["x", "p"], ["f", "g"])
        self.f = ca.Function("f", [w, par], [obj])
        self.g = ca.Function("g", [w, par], [gv])
        self.derived, self.derive_s = casadi_nlp.derive(obj, gv, w, par)

    @staticmethod
    def knot(kv, planar: bool):
        """Symbolic R, p, v, omega (world) of one knot's variables."""
        if planar:
            x, z, th, om, vx, vz = (kv[i] for i in range(6))
            c, s = ca.cos(th), ca.sin(th)
            # Rotation by theta about -y (see transforms.xz_to_se3).
            rot = ca.vertcat(ca.horzcat(c, 0, -s), ca.horzcat(0, 1, 0), ca.horzcat(s, 0, c))
            return rot, ca.vertcat(x, 0, z), ca.vertcat(vx, 0, vz), ca.vertcat(0, -om, 0)
        rot = _quat_matrix_sx(kv[3:7])
        return rot, kv[0:3], kv[10:13], kv[7:10]

    def solver(self, options: dict) -> ca.Function:
        """An IPOPT solver on this structure (cheap: the derivatives are reused)."""
        return ca.nlpsol("stocs", "ipopt", self.oracle, {**options, **self.derived})
