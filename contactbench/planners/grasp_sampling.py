"""Antipodal grasp sampling scored by Ferrari-Canny: the GraspIt!-like baseline for parallel jaws.

The reference the grasp benchmark compares IPCC against. :func:`plan` (1) draws
contacts p1 on the cloud and takes as p2 the first cloud point where the line
p1 - t n1 leaves the object, keeping pairs inside both friction cones
(atan(mu)) that fit the gripper; (2) turns the hand about each grasp axis
(closing axis p1 -> p2, ``panda_grasptarget`` at the midpoint, fingers open by
width / 2 + clearance), rejects poses where the cloud penetrates the hand,
closes each finger by conservative advancement on its SDF until it touches;
(3) scores the grasps by the Ferrari-Canny epsilon (L1, "q1") of their
contacts and returns the best as an IPCC-style
:class:`~contactbench.planners.ipcc.IpccGrasp` (world forces the robot
applies, balancing the weight, in IPCC's friction pyramid about the link's
SDF normal). Collisions are screened on a 4 mm voxel subset of the cloud for
all poses at once (:class:`_Cloud`); the best epsilon is exact among the
sampled grasps, by branch and bound (:func:`_best`).

References
----------
C. Ferrari and J. Canny, "Planning optimal grasps", ICRA 1992, pp. 2290-2295.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls
from scipy.spatial import ConvexHull, QhullError, cKDTree

from contactbench.geometry.pointcloud import farthest_point_sampling
from contactbench.geometry.robots import KinematicTree, LinkSDFs
from contactbench.geometry.robots.panda_hand import FINGER_JOINTS, TCP_LINK
from contactbench.geometry.sdf import SDFGrid
from contactbench.geometry.transforms import matrix_to_rotvec, rotvec_to_matrix
from contactbench.planners.ipcc.nlp import tangents
from contactbench.planners.ipcc.problem import GRAVITY, IpccGrasp
from contactbench.planners.result import PlanResult, PlanStatus

__all__ = ["SamplingConfig", "SamplingProblem", "contact_wrenches", "ferrari_canny", "plan"]

_SCREEN_VOXEL = 4e-3  # m, the screen subset's voxel
_TOUCH = 1e-4  # m: a finger has touched when its distance is below this
_EPS_ZERO = 1e-10  # epsilon below this is qhull round-off, reported as 0
_AXES = np.hstack([np.eye(6), -np.eye(6)])  # first directions of the epsilon bound


@dataclass(frozen=True)
class SamplingConfig:
    """Sampler settings; each default and its reason.

    Attributes
    ----------
    samples : first contacts drawn (64: x 8 angles ~500 poses, ~1-2 s on a 50k cloud)
    approach_angles : hand turns per grasp axis (8: 45 deg apart, one side is usually clear)
    mu, edges : friction and pyramid edges (0.7, 6: IPCC's, one friction for both planners)
    max_width : widest pair, m (0.07: the Panda's 0.08 m stroke less 2 x clearance)
    clearance : finger opening past the contact, m (5 mm: cloud noise, normal error)
    penetration_tol : deepest cloud point in the hand, m (0.5 mm: above SDF interpolation)
    penetration_sum : summed penetration of the cloud, m (1 mm: IPCC's check's rule)
    contact_distance : contacts are cloud points this near the hand, m (1 mm: thesis cloud)
    contacts_per_link : farthest-point subset scored per link (4: spans the pad's patch)
    seed : of the ``numpy.random.Generator`` (0)
    """

    samples: int = 64
    approach_angles: int = 8
    mu: float = 0.7
    edges: int = 6
    max_width: float = 0.07
    clearance: float = 5e-3
    penetration_tol: float = 5e-4
    penetration_sum: float = 1e-3
    contact_distance: float = 1e-3
    contacts_per_link: int = 4
    seed: int = 0

    def __post_init__(self) -> None:
        for name, v in vars(self).items():
            least = {"edges": 3, "seed": 0}.get(name, 1)
            if isinstance(getattr(SamplingConfig, name), int) and (
                    isinstance(v, bool) or not isinstance(v, int | np.integer) or v < least):
                raise ValueError(f"{name} must be an integer >= {least}; got {v!r}")
            if isinstance(getattr(SamplingConfig, name), float) and not (
                    isinstance(v, int | float) and np.isfinite(v) and v >= 0
                    and (v > 0 or name != "max_width")):
                raise ValueError(f"{name} must be a finite number >= 0 (max_width > 0); "
                                 f"got {v!r}")


@dataclass(frozen=True)
class SamplingProblem:
    """An object to grasp with a parallel-jaw hand.

    Attributes
    ----------
    points : (N, 3) float64, world surface cloud, m (N >= 4)
    normals : (N, 3) float64, outward normals (normalised here)
    robot : KinematicTree on a floating base with joints ``panda_finger_joint1/2`` and
        link ``panda_grasptarget``: :func:`~contactbench.geometry.robots.panda_hand`
    link_sdfs : LinkSDFs built from ``robot``
    mass : kg; com : (3,) world centre of mass, m
    """

    points: np.ndarray
    normals: np.ndarray
    robot: KinematicTree
    link_sdfs: LinkSDFs
    mass: float
    com: np.ndarray

    def __post_init__(self) -> None:
        p = np.asarray(self.points, dtype=np.float64)
        n = np.asarray(self.normals, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3 or len(p) < 4 or not np.isfinite(p).all():
            raise ValueError(f"points must be a finite (N, 3) array with N >= 4; got shape "
                             f"{np.shape(self.points)}")
        norm = np.linalg.norm(n, axis=-1) if n.shape == p.shape else None
        if norm is None or not np.isfinite(n).all() or np.any(norm < 1e-9):
            raise ValueError(f"normals must be finite, non-zero outward normals of shape "
                             f"{p.shape} like points; got shape {np.shape(self.normals)}")
        com = np.asarray(self.com, dtype=np.float64).reshape(-1)
        if com.shape != (3,) or not np.isfinite(com).all():
            raise ValueError(f"com must be a finite (3,) point; got {self.com!r}")
        if not (isinstance(self.mass, int | float | np.number) and np.isfinite(self.mass)
                and self.mass > 0):
            raise ValueError(f"mass must be a positive number of kg; got {self.mass!r}")
        if not (isinstance(self.robot, KinematicTree) and isinstance(self.link_sdfs, LinkSDFs)
                and self.link_sdfs.tree is self.robot):
            raise ValueError("pass robot=panda_hand() and link_sdfs=LinkSDFs(robot, ...) built "
                             "from that same tree")
        names = self.robot.coordinate_names
        if not (self.robot.floating_base and all(j in names for j in FINGER_JOINTS)
                and TCP_LINK in self.robot.link_names):
            raise ValueError(f"robot must be a floating-base parallel-jaw hand with joints "
                             f"{FINGER_JOINTS} and link {TCP_LINK!r} (pass panda_hand()); "
                             f"got coordinates {names}")
        object.__setattr__(self, "points", p)
        object.__setattr__(self, "normals", n / norm[:, None])
        object.__setattr__(self, "com", com)


def contact_wrenches(points: np.ndarray, normals: np.ndarray, com: np.ndarray, length: float,
                     mu: float = 0.7, edges: int = 6, torsion: float = 0.0) -> np.ndarray:
    """Primitive contact wrenches: the edges of each linearised friction cone.

    Parameters
    ----------
    points : (M, 3) contacts; normals : (M, 3) outward object normals (forces push along
        -normal)
    com : (3,) torques are about it; length : m, torques are divided by it
    mu, edges : friction coefficient and pyramid edges (IPCC's inscribed pyramid)
    torsion : soft-finger torsional friction, m: a contact may also apply a moment
        +-torsion * f_n about its normal (0: point contacts with friction)

    Returns
    -------
    (M, E, 6) float64
        ``[f, (p - com) x f / length]``, each with unit normal force (E = edges, + 2 with
        torsion).
    """
    p, n = np.asarray(points, dtype=np.float64), np.asarray(normals, dtype=np.float64)
    if (p.ndim != 2 or p.shape[1] != 3 or n.shape != p.shape or not np.isfinite([p, n]).all()
            or np.any(np.linalg.norm(n, axis=1) < 1e-12)):
        raise ValueError(f"points and normals (non-zero) must be finite (M, 3) arrays of one "
                         f"shape; got {np.shape(points)} and {np.shape(normals)}")
    if not (length > 0 and mu >= 0 and torsion >= 0 and edges >= 3):
        raise ValueError("need length > 0, mu >= 0, torsion >= 0 and edges >= 3")
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    f = -n[:, None] + mu * tangents(-n, int(edges))  # (M, E, 3)
    arm = p - np.asarray(com, dtype=np.float64)
    tau = np.cross(arm[:, None], f)
    if torsion > 0:
        f = np.concatenate([f, np.repeat(-n[:, None], 2, axis=1)], axis=1)
        spin = torsion * np.stack([n, -n], axis=1)
        tau = np.concatenate([tau, np.cross(arm, -n)[:, None] + spin], axis=1)
    return np.concatenate([f, tau / length], axis=-1)


def ferrari_canny(points: np.ndarray, normals: np.ndarray, com: np.ndarray, length: float,
                  mu: float = 0.7, edges: int = 6, torsion: float = 0.0) -> float:
    """Ferrari-Canny epsilon (L1, "q1") of contacts (Ferrari & Canny 1992).

    The radius of the largest origin-centred ball in the convex hull of
    :func:`contact_wrenches` (parameters as there; unit total normal force), from
    the hull's facet offsets (``scipy.spatial.ConvexHull``); 0 when the origin is
    not strictly inside (no force closure): two frictionless contacts, or two point
    contacts, which cannot resist a spin about the line through them.

    Returns
    -------
    float >= 0, force per unit normal force (torques divided by ``length``)
    """
    return _epsilon(contact_wrenches(points, normals, com, length, mu, edges, torsion))[0]


def _epsilon(w: np.ndarray, weak: int = 16) -> tuple[float, np.ndarray]:
    """Epsilon of wrenches (..., 6) and the unit normals (6, <= weak) of the nearest facets."""
    w = w.reshape(-1, 6)
    if len(w) < 7 or np.linalg.matrix_rank(w - w.mean(axis=0), tol=1e-9) < 6:
        return 0.0, np.zeros((6, 0))
    try:  # joggled input: no facet merging, 1.5x faster; epsilon to ~1e-10
        eq = ConvexHull(np.array(w), qhull_options="QJ").equations
    except QhullError:
        return 0.0, np.zeros((6, 0))
    near = np.argpartition(-eq[:, -1], min(weak, len(eq) - 1))[:weak]
    near = near[np.argsort(-eq[near, -1])]
    eps = float(-eq[near[0], -1])
    return (eps if eps > _EPS_ZERO else 0.0), eq[near, :6].T


def _balance(w: np.ndarray, gaps: np.ndarray, length: float, mass: float,
             ) -> tuple[np.ndarray, float]:
    """Forces (M, 3) at the contacts of wrenches w (M, E, 6) holding the weight, and the
    wrench residual (N, N m): edge weights >= 0 by NNLS, the balance rows weighted 1e4 and
    a Tikhonov term 1 + gap / 0.1 mm per contact (gaps (M,)): the least-norm split, spread
    over the pyramid's edges (inside the cone) and carried by the nearest contacts (IPCC's
    complementarity)."""
    g = w.reshape(-1, 6).T
    b = np.array([0.0, 0.0, mass * GRAVITY, 0.0, 0.0, 0.0])
    reg = np.repeat(1.0 + np.maximum(gaps, 0.0) / 1e-4, w.shape[1])
    lam = nnls(np.vstack([1e4 * g, np.diag(reg)]), np.r_[1e4 * b, np.zeros(len(reg))])[0]
    r = g @ lam - b
    r[3:] *= length
    return np.einsum("me,mek->mk", lam.reshape(w.shape[:2]), w[..., :3]), float(np.abs(r).max())


class _Hand:
    """The parallel-jaw layout read from the tree: finger coordinates and axes, TCP, boxes."""

    def __init__(self, tree: KinematicTree, sdfs: LinkSDFs) -> None:
        joints = {j.name: j for j in tree.joints}
        self.coord = [tree.coordinate_index(j) for j in FINGER_JOINTS]
        self.fingers = [joints[j].child for j in FINGER_JOINTS]
        if any(k not in sdfs.links for k in self.fingers):
            raise ValueError("the finger links need collision meshes (an SDF each)")
        self.axis = [joints[j].axis for j in FINGER_JOINTS]  # opening, finger frame
        self.lower, self.upper = tree.q_lower[self.coord], tree.q_upper[self.coord]
        q0 = tree.neutral()
        q0[:6] = 0.0
        t0 = tree.link_transforms(q0)
        a = [t0[k, :3, :3] @ ax for k, ax in zip(self.fingers, self.axis, strict=True)]
        if a[0] @ a[1] > -0.999:
            raise ValueError(f"{FINGER_JOINTS} must open in opposite directions (a "
                             "parallel-jaw hand such as panda_hand())")
        self.tcp = t0[tree.link_index(TCP_LINK), :3, 3]
        app = self.tcp - (self.tcp @ a[0]) * a[0]
        app /= np.linalg.norm(app)
        self.basis = np.column_stack([a[0], app, np.cross(a[0], app)])  # hand frame
        self.links, self.grids = list(sdfs.links), list(sdfs.grids)
        self.lo = [tree.links[k].mesh.bounds[0] for k in self.links]
        self.hi = [tree.links[k].mesh.bounds[1] for k in self.links]
        self.slot = [self.links.index(k) for k in self.fingers]  # row of each finger


class _Cloud:
    """The cloud and its screen subset (one point per voxel): every cloud point lies within
    ``r_c`` of its screen point, so (the SDF being 1-Lipschitz) a screen point farther than
    r_c + x from a link vouches that its members are farther than x."""

    def __init__(self, p: np.ndarray) -> None:
        self.p = p
        self.screen = p[np.unique(np.floor(p / _SCREEN_VOXEL), axis=0, return_index=True)[1]]
        r, own = cKDTree(self.screen).query(p)
        self.r_c = float(r.max()) + 1e-9
        self._order = np.argsort(own, kind="stable")
        self._starts = np.searchsorted(own[self._order], np.arange(len(self.screen) + 1))

    def members(self, s: np.ndarray) -> np.ndarray:
        """Cloud indices of the members of the screen points ``s`` (int array)."""
        lo, cnt = self._starts[s], self._starts[s + 1] - self._starts[s]
        return self._order[np.repeat(lo - np.cumsum(cnt) + cnt, cnt) + np.arange(cnt.sum())]


def _local(t: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Points (M, 3) in frames t (..., 4, 4): (..., M, 3)."""
    r = t[..., :3, :3]
    return pts @ r - (t[..., None, :3, 3] @ r)


def _values(hand: _Hand, loc: np.ndarray, pad: float) -> np.ndarray:
    """(..., L, M) signed distances of points in each link's frame (..., L, M, 3); +inf
    outside the link's box padded by ``pad`` (farther: neither contact nor penetration)."""
    d = np.full(loc.shape[:-1], np.inf)
    for s, g in enumerate(hand.grids):
        x = loc[..., s, :, :]
        box = np.all((x > hand.lo[s] - pad) & (x < hand.hi[s] + pad), axis=-1)
        d[..., s, :][box] = g.value(x[box])
    return d


def _advance(grid: SDFGrid, loc: np.ndarray, axis: np.ndarray, delta: float, travel: float,
             offset: float) -> float:
    """Close a finger from ``delta`` until its distance to points (M, 3) less ``offset`` is
    below _TOUCH, or by ``travel``; each step, a lower bound on the distance, is safe."""
    for _ in range(60):
        gap = grid.value(loc + delta * axis).min() - offset
        if gap <= _TOUCH or delta >= travel:
            break
        delta = min(delta + gap, travel)
    return delta


def _pairs(p: np.ndarray, n: np.ndarray, kd: cKDTree, idx: np.ndarray, h: float, mu: float,
           max_width: float) -> tuple[np.ndarray, np.ndarray]:
    """Antipodal partners along -n1 of the points ``idx``: (A,) first, (A,) second indices."""
    t = np.arange(h, max_width + h, h / 2)
    ray = p[idx, None] - t[None, :, None] * n[idx, None]  # (S, T, 3)
    d, j = kd.query(ray.reshape(-1, 3), distance_upper_bound=h)
    d, j = d.reshape(ray.shape[:2]), np.minimum(j, len(p) - 1).reshape(ray.shape[:2])
    leave = np.isfinite(d) & (np.einsum("stk,sk->st", n[j], n[idx]) < 0)
    hit = leave.any(axis=1)
    i1, i2 = idx[hit], j[hit, np.argmax(leave[hit], axis=1)]
    width = np.linalg.norm(p[i2] - p[i1], axis=1)
    u = (p[i2] - p[i1]) / np.maximum(width, 1e-12)[:, None]
    c = np.cos(np.arctan(mu)) - 1e-12
    ok = ((np.einsum("ij,ij->i", u, -n[i1]) >= c) & (np.einsum("ij,ij->i", u, n[i2]) >= c)
          & (width <= max_width) & (width > 0))
    return i1[ok], i2[ok]


def _poses(hand: _Hand, tree: KinematicTree, a: np.ndarray, b: np.ndarray, k: int,
           clearance: float, rng: np.random.Generator) -> np.ndarray:
    """(A * k, dof) open hands: finger 1 opening towards b along a -> b, TCP at the middle."""
    width = np.linalg.norm(b - a, axis=1)
    u = (b - a) / width[:, None]
    e1 = np.cross(u, np.eye(3)[np.argmin(np.abs(u), axis=1)])
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(u, e1)
    th = (2 * np.pi / k) * (np.arange(k)[None] + rng.random((len(u), 1)))
    z = np.cos(th)[..., None] * e1[:, None] + np.sin(th)[..., None] * e2[:, None]
    uu = np.broadcast_to(u[:, None], z.shape)
    rot = np.stack([uu, z, np.cross(uu, z)], axis=-1) @ hand.basis.T  # (A, k, 3, 3)
    q = np.tile(tree.neutral(), (len(u) * k, 1))
    q[:, :3] = np.repeat(0.5 * (a + b), k, axis=0) - (rot @ hand.tcp).reshape(-1, 3)
    q[:, 3:6] = matrix_to_rotvec(rot.reshape(-1, 3, 3))
    q[:, hand.coord] = np.minimum(np.repeat(width, k)[:, None] / 2 + clearance, hand.upper)
    return q


def _screen(hand: _Hand, cl: _Cloud, q: np.ndarray, t: np.ndarray, far: float,
            ) -> tuple[np.ndarray, np.ndarray]:
    """For poses q (P, dof), link frames t (P, L, 4, 4): screen distances (P, L, S) capped at
    ``far``, and reach (P, 2, S): screen points in each finger's box swept over its travel."""
    loc = _local(t, cl.screen)  # (P, L, S, 3)
    reach = []
    for f, s in enumerate(hand.slot):
        sweep = -(q[:, hand.coord[f]] - hand.lower[f])[:, None] * hand.axis[f]
        lo = hand.lo[s] - far + np.minimum(sweep, 0)[:, None]
        hi = hand.hi[s] + far + np.maximum(sweep, 0)[:, None]
        reach.append(np.all((loc[:, s] > lo) & (loc[:, s] < hi), axis=-1))
    return np.minimum(_values(hand, loc, far), far), np.stack(reach, axis=1)


def _grasp(hand: _Hand, cl: _Cloud, q: np.ndarray, t: np.ndarray, d_s: np.ndarray,
           reach: np.ndarray, cfg: SamplingConfig) -> tuple | None:
    """Check the open pose q (frames t (L, 4, 4); d_s, reach of :func:`_screen`) and
    close its fingers: (q, contact indices (C,), robot normals (C, 3), links (C,), gaps (C,)),
    or None if the cloud penetrates the hand (:func:`_penetrates`) or a finger touches
    nothing."""
    cd, r_c = cfg.contact_distance, cl.r_c
    near = cl.members(np.flatnonzero((d_s < r_c + cd).any(axis=0)))
    if len(near) and _penetrates(_values(hand, _local(t, cl.p[near]), cd).min(axis=0), cfg):
        return None
    q, shift, idx = q.copy(), np.zeros((len(hand.links), 3)), [near]
    for f, s in enumerate(hand.slot):
        grid, ax, travel = hand.grids[s], hand.axis[f], q[hand.coord[f]] - hand.lower[f]
        scr = _local(t[s], cl.screen[reach[f]])
        if len(scr) == 0:
            return None
        d0 = _advance(grid, scr, ax, 0.0, travel, r_c)  # no cloud point touched before d0
        d1 = _advance(grid, scr, ax, d0, travel, 0.0)  # a screen point touched by d1
        keep = grid.value(scr + d0 * ax) <= d1 - d0 + cd + r_c  # the rest stays out of reach
        mine = cl.members(np.flatnonzero(reach[f])[keep])
        if len(mine) == 0:
            return None
        delta = _advance(grid, _local(t[s], cl.p[mine]), ax, d0, min(travel, d1 + cd), 0.0)
        shift[s], idx = delta * ax, [*idx, mine]
        q[hand.coord[f]] -= delta
    union = np.zeros(len(cl.p), dtype=bool)
    union[np.concatenate(idx)] = True
    pts = np.flatnonzero(union)
    loc = _local(t, cl.p[pts]) + shift[:, None]
    d = _values(hand, loc, cd)
    link = np.argmin(d, axis=0)
    dist = d[link, np.arange(len(pts))]
    touching = np.unique(link[dist <= cd])
    if _penetrates(dist, cfg) or not all(s in touching for s in hand.slot):
        return None
    sel, normals = [], []
    for s in touching:  # each link's contacts: a farthest-point subset from the closest
        m = np.flatnonzero((link == s) & (dist <= cd))
        m = m[farthest_point_sampling(cl.p[pts[m]], min(cfg.contacts_per_link, len(m)),
                                      start=int(np.argmin(dist[m])))]
        g = hand.grids[s].query(loc[s, m])[1] @ t[s, :3, :3].T
        sel.append(m)
        normals.append(g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12))
    m = np.concatenate(sel)
    return q, pts[m], np.concatenate(normals), np.asarray(hand.links)[link[m]], dist[m]


def _penetrates(d: np.ndarray, cfg: SamplingConfig) -> bool:
    """Whether signed distances (M,) break penetration_tol or penetration_sum."""
    return bool(d.min() < -cfg.penetration_tol
                or np.maximum(-d, 0.0).sum() > cfg.penetration_sum)


def _best(hand: _Hand, p: np.ndarray, found: list, wrenches: list) -> tuple[int, float, int]:
    """The grasp of largest epsilon: (index, epsilon, hulls computed).

    Branch and bound: eps <= max_i w_i . u for every unit u, so grasps go in bound order
    and one whose bound cannot beat the best is skipped; u: the +-axes, the spin
    about the grasp axis, then the nearest facet normals of the latest hulls (carried in
    each grasp's hand frame), which make the bound tight.
    """
    rot = rotvec_to_matrix(np.array([g[0][3:6] for g in found]))
    w6 = [w.reshape(-1, 6) for w in wrenches]
    bound = np.empty(len(found))
    for j, ((_, c, _, lk, _), w) in enumerate(zip(found, w6, strict=True)):
        ax = p[c[lk == hand.fingers[0]]].mean(axis=0) - p[c[lk == hand.fingers[1]]].mean(axis=0)
        spin = np.zeros((6, 2))
        spin[3:] = np.stack([ax, -ax], axis=1) / max(np.linalg.norm(ax), 1e-12)
        bound[j] = (w @ np.hstack([_AXES, spin])).max(axis=0).min()
    best, best_eps, hulls, learned = int(np.argmax(bound)), 0.0, 0, np.zeros((2, 3, 0))
    pending = np.argsort(-bound, kind="stable")
    while len(pending) and bound[pending[0]] > best_eps:
        j, pending = pending[0], pending[1:]
        hulls += 1
        eps, weak = _epsilon(w6[j])
        learned = np.concatenate([rot[j].T @ weak.reshape(2, 3, -1), learned], -1)[..., :192]
        if eps > best_eps:
            best, best_eps = int(j), eps
        if hulls % 4 == 0:  # tighten the pending bounds with the facets learned, re-sort
            for i in pending:
                u = (rot[i] @ learned).reshape(6, -1)
                bound[i] = min(bound[i], (w6[i] @ u).max(axis=0).min())
            pending = pending[np.argsort(-bound[pending], kind="stable")]
    return best, best_eps, hulls


def plan(problem: SamplingProblem, cfg: SamplingConfig | None = None) -> PlanResult[IpccGrasp]:
    """Sample antipodal grasps, keep the collision-free ones, return the best by epsilon.

    Returns
    -------
    PlanResult[IpccGrasp]
        SUCCESS when the best grasp is in force closure (epsilon > 0); INFEASIBLE when no
        antipodal pair fits the gripper; NOT_CONVERGED otherwise (with the best
        collision-free grasp, if any). ``stats``: ``samples``, ``antipodal_pairs``,
        ``poses``, ``collision_free``, ``hulls`` (epsilons computed), ``best_epsilon``
        (torques divided by ``char_length_m``, the cloud's largest distance from the
        COM), ``gravity_residual`` (N, N m), ``contacts``, ``cloud_spacing_m``, ``time_s``.
    """
    cfg = cfg or SamplingConfig()
    if not isinstance(problem, SamplingProblem) or not isinstance(cfg, SamplingConfig):
        raise ValueError("pass a SamplingProblem and optionally a SamplingConfig")
    t_start = time.perf_counter()
    pr, tree, p, n = problem, problem.robot, problem.points, problem.normals
    hand = _Hand(tree, pr.link_sdfs)
    length = float(np.linalg.norm(p - pr.com, axis=1).max())
    rng = np.random.default_rng(cfg.seed)
    kd = cKDTree(p)
    sub = p[rng.choice(len(p), min(len(p), 2000), replace=False)]
    h = max(float(np.median(kd.query(sub, k=2)[0][:, 1])), 1e-4)  # spacing; duplicates: 0
    max_w = min(cfg.max_width, float(hand.upper.sum()))
    first = rng.choice(len(p), cfg.samples, replace=len(p) < cfg.samples)
    i1, i2 = _pairs(p, n, kd, first, h, cfg.mu, max_w)
    stats: dict = {"samples": cfg.samples, "antipodal_pairs": len(i1), "poses": 0,
                   "collision_free": 0, "hulls": 0, "best_epsilon": 0.0,
                   "char_length_m": length, "cloud_spacing_m": h}

    def done(status: PlanStatus, grasp: IpccGrasp | None, msg: str) -> PlanResult[IpccGrasp]:
        stats["time_s"] = time.perf_counter() - t_start
        return PlanResult(status, grasp, stats, [msg])

    if len(i1) == 0:
        return done(PlanStatus.INFEASIBLE, None,
                    f"no antipodal pair within the friction cone (mu={cfg.mu:g}) narrower "
                    f"than {max_w:g} m among {cfg.samples} samples: the object is too wide "
                    "for the gripper, or its normals do not point outward")
    cl = _Cloud(p)
    q = _poses(hand, tree, p[i1], p[i2], cfg.approach_angles, cfg.clearance, rng)
    stats["poses"] = len(q)
    found = []
    for c0 in range(0, len(q), 64):  # chunks bound the (P, L, S, 3) arrays
        qs = q[c0:c0 + 64]
        t = tree.link_transforms(qs)[:, hand.links]  # (P, L, 4, 4)
        d_s, reach = _screen(hand, cl, qs, t, cl.r_c + cfg.contact_distance)
        for i in np.flatnonzero(d_s.min(axis=(1, 2)) >= -cfg.penetration_tol):
            g = _grasp(hand, cl, qs[i], t[i], d_s[i], reach[i], cfg)
            if g is not None:
                found.append(g)
    stats["collision_free"] = len(found)
    if not found:
        return done(PlanStatus.NOT_CONVERGED, None,
                    f"none of {len(q)} hand poses on {len(i1)} antipodal pairs is free of "
                    f"penetration (> {cfg.penetration_tol:g} m at a point or "
                    f"{cfg.penetration_sum:g} m summed) with both fingers touching")
    wrenches = [contact_wrenches(p[c], -nr, pr.com, length, cfg.mu, cfg.edges)
                for _, c, nr, _, _ in found]
    best, eps, stats["hulls"] = _best(hand, p, found, wrenches)
    qb, cb, _, lb, gaps = found[best]
    forces, residual = _balance(wrenches[best], gaps, length, pr.mass)
    grasp = IpccGrasp(q=qb, points=p[cb], forces=forces, links=lb)
    stats.update(best_epsilon=eps, gravity_residual=residual, contacts=len(cb))
    if eps > 0:
        return done(PlanStatus.SUCCESS, grasp,
                    f"epsilon {eps:.3g} from {len(found)} collision-free grasps")
    return done(PlanStatus.NOT_CONVERGED, grasp,
                f"{len(found)} collision-free grasps, none in force closure (epsilon 0)")
