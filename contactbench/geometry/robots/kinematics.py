"""Kinematic trees: joints, links, forward kinematics and exact point Jacobians.

A :class:`KinematicTree` is rooted at link 0. Each other link hangs from
exactly one :class:`Joint` whose ``origin`` is the parent-link-to-joint
transform (URDF's ``<origin>``); the child link frame is the joint frame
after the joint's motion, as in URDF and pybullet:

``T_child = T_parent @ origin @ motion(q_j)``, with ``motion`` a rotation by
``q_j`` about ``axis`` (revolute), a translation by ``q_j * axis``
(prismatic) or the identity (fixed).

Configuration ``q``: with ``floating_base`` the first 6 coordinates are the
root link's world pose ``[x, y, z, rx, ry, rz]`` (position, then rotation
vector: axis times angle, rad), then one coordinate per non-fixed joint in
the order of :attr:`KinematicTree.joints` (:attr:`KinematicTree.joint_names`).
Without a floating base the root link is the world frame. The thesis'
grasp planner moves the gripper's base with its joints ("the base joint of
the gripper can provide arbitrary large force and torque", ch. 3, L567;
Table 3.1, L656, counts the 18 DoF of the 3-finger gripper with its base),
which is why the base is part of ``q``.

Units: metres and radians. Arrays are float64.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import trimesh

from contactbench.geometry.transforms import matrix_to_rotvec, rotvec_to_matrix

JointKind = Literal["revolute", "prismatic", "fixed"]
JOINT_KINDS = ("revolute", "prismatic", "fixed")
BASE_NAMES = ("base_x", "base_y", "base_z", "base_rx", "base_ry", "base_rz")

# Rigid-transform and unit-axis checks: loose enough for values parsed from text.
_RIGID_TOL = 1e-9


def _skew(v: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) cross-product matrices, ``_skew(a) @ b == a x b``."""
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1),
                     np.stack([-y, x, z], -1)], -2)


def _left_jacobian(r: np.ndarray) -> np.ndarray:
    """SO(3) left Jacobian (3, 3) of a rotation vector ``r`` (3,).

    ``d(exp([r]x)) exp([r]x)^T = [J_l(r) dr]x``: it maps a change of the
    rotation vector to the world-frame angular change.
    """
    theta2 = float(r @ r)
    k = _skew(r)
    if theta2 < 1e-10:
        # Taylor series: the closed form loses all digits near theta = 0.
        a = 0.5 - theta2 / 24.0
        b = 1.0 / 6.0 - theta2 / 120.0
    else:
        theta = np.sqrt(theta2)
        a = (1.0 - np.cos(theta)) / theta2
        b = (theta - np.sin(theta)) / (theta2 * theta)
    return np.eye(3) + a * k + b * (k @ k)


def base_coordinates(transform: np.ndarray) -> np.ndarray:
    """The 6 floating-base coordinates ``[x, y, z, rx, ry, rz]`` of a (4, 4) world transform."""
    t = np.asarray(transform, dtype=np.float64)
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise ValueError(f"transform must be a finite (4, 4) homogeneous matrix; "
                         f"got shape {np.shape(transform)}")
    return np.concatenate([t[:3, 3], matrix_to_rotvec(t[:3, :3])])


def base_transform(coordinates: np.ndarray) -> np.ndarray:
    """The (4, 4) world transform of 6 base coordinates (inverse of :func:`base_coordinates`)."""
    c = np.asarray(coordinates, dtype=np.float64)
    if c.shape != (6,) or not np.all(np.isfinite(c)):
        raise ValueError(f"coordinates must be 6 finite numbers [x, y, z, rx, ry, rz]; "
                         f"got shape {np.shape(coordinates)}")
    t = np.eye(4)
    t[:3, :3] = rotvec_to_matrix(c[3:])
    t[:3, 3] = c[:3]
    return t


@dataclass(frozen=True, eq=False)
class Joint:
    """One joint: how ``child`` moves relative to ``parent``.

    Attributes
    ----------
    name : str
    kind : {"revolute", "prismatic", "fixed"}
    parent, child : int
        Link indices in the tree.
    origin : (4, 4) float64
        Parent link frame to joint frame (before the joint's motion).
    axis : (3,) float64
        Unit axis in the joint frame (ignored for ``"fixed"``).
    lower, upper : float
        Limits, rad or m (``+-inf`` for an unbounded revolute joint).
    """

    name: str
    kind: JointKind
    parent: int
    child: int
    origin: np.ndarray = field(default_factory=lambda: np.eye(4))
    axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    lower: float = 0.0
    upper: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in JOINT_KINDS:
            raise ValueError(f"joint {self.name!r}: kind must be one of {JOINT_KINDS}; "
                             f"got {self.kind!r}")
        o = np.array(self.origin, dtype=np.float64)
        if o.shape != (4, 4) or not np.all(np.isfinite(o)):
            raise ValueError(f"joint {self.name!r}: origin must be a finite (4, 4) homogeneous "
                             f"transform; got shape {np.shape(self.origin)}")
        r = o[:3, :3]
        if (np.abs(o[3] - [0, 0, 0, 1]).max() > 0 or np.abs(r @ r.T - np.eye(3)).max() > 1e-6
                or np.linalg.det(r) < 0):
            raise ValueError(f"joint {self.name!r}: origin must be a rigid transform (rotation "
                             "block orthonormal with det +1, last row [0, 0, 0, 1])")
        a = np.array(self.axis, dtype=np.float64).reshape(-1)
        if a.shape != (3,) or not np.all(np.isfinite(a)):
            raise ValueError(f"joint {self.name!r}: axis must be 3 finite numbers; "
                             f"got {self.axis!r}")
        if self.kind != "fixed" and abs(np.linalg.norm(a) - 1.0) > _RIGID_TOL:
            raise ValueError(f"joint {self.name!r}: axis must be a unit vector (pass "
                             f"axis / np.linalg.norm(axis)); got norm {np.linalg.norm(a):.6g}")
        lo, hi = float(self.lower), float(self.upper)
        if np.isnan(lo) or np.isnan(hi) or lo > hi:
            raise ValueError(f"joint {self.name!r}: need lower <= upper (not NaN); "
                             f"got lower={self.lower!r}, upper={self.upper!r}")
        for name in ("parent", "child"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or v < 0:
                raise ValueError(f"joint {self.name!r}: {name} must be a link index >= 0; "
                                 f"got {v!r}")
        o.setflags(write=False)
        a.setflags(write=False)
        object.__setattr__(self, "origin", o)
        object.__setattr__(self, "axis", a)
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        object.__setattr__(self, "parent", int(self.parent))
        object.__setattr__(self, "child", int(self.child))


@dataclass(frozen=True, eq=False)
class Link:
    """One rigid link.

    Attributes
    ----------
    name : str
    mesh : trimesh.Trimesh or None
        Collision geometry in the link frame (m), closed; None for a frame
        without geometry (a tool centre point).
    """

    name: str
    mesh: trimesh.Trimesh | None = None

    def __post_init__(self) -> None:
        if self.mesh is not None and not isinstance(self.mesh, trimesh.Trimesh):
            raise ValueError(f"link {self.name!r}: mesh must be a trimesh.Trimesh or None; "
                             f"got {type(self.mesh).__name__}")


@dataclass(frozen=True, eq=False)
class KinematicTree:
    """A tree of links and joints rooted at link 0, optionally on a 6-DoF floating base.

    Attributes
    ----------
    links : tuple of Link
    joints : tuple of Joint
        One per non-root link; any order (parents need not come first).
    floating_base : bool
        Whether ``q`` starts with the root link's world pose (see module docstring).
    name : str
    """

    links: tuple[Link, ...]
    joints: tuple[Joint, ...]
    floating_base: bool = True
    name: str = "robot"

    def __post_init__(self) -> None:
        links, joints = tuple(self.links), tuple(self.joints)
        object.__setattr__(self, "links", links)
        object.__setattr__(self, "joints", joints)
        if not links:
            raise ValueError("a kinematic tree needs at least one link (the root, link 0)")
        n = len(links)
        for kind, items in (("link", links), ("joint", joints)):
            names = [x.name for x in items]
            dup = sorted({x for x in names if names.count(x) > 1})
            if dup:
                raise ValueError(f"{kind} names must be unique; repeated: {dup}")
        parent_joint = [-1] * n
        for j, jt in enumerate(joints):
            if jt.parent >= n or jt.child >= n:
                raise ValueError(f"joint {jt.name!r} connects links {jt.parent} -> {jt.child} "
                                 f"but the tree has {n} links (indices 0..{n - 1})")
            if jt.child == 0:
                raise ValueError(f"joint {jt.name!r} has the root link {links[0].name!r} as "
                                 "its child; link 0 is the root and has no parent joint")
            if parent_joint[jt.child] >= 0:
                other = joints[parent_joint[jt.child]].name
                raise ValueError(f"link {links[jt.child].name!r} has two parent joints "
                                 f"({other!r} and {jt.name!r}); each link hangs from exactly "
                                 "one joint (closed loops are not supported)")
            parent_joint[jt.child] = j
        # Breadth-first from the root: links never reached sit on a cycle or are detached.
        children: list[list[int]] = [[] for _ in range(n)]
        for j, jt in enumerate(joints):
            children[jt.parent].append(j)
        order: list[int] = []
        frontier = [0]
        seen = {0}
        while frontier:
            nxt = []
            for link in frontier:
                for j in children[link]:
                    order.append(j)
                    seen.add(joints[j].child)
                    nxt.append(joints[j].child)
            frontier = nxt
        lost = [links[i].name for i in range(n) if i not in seen]
        if lost:
            raise ValueError(f"links {lost} are not connected to the root link "
                             f"{links[0].name!r} (a cycle of joints or a missing joint); give "
                             "every link except link 0 one parent joint on a path from the root")
        nb = 6 if self.floating_base else 0
        coord, dof = [], nb
        for jt in joints:
            coord.append(dof if jt.kind != "fixed" else -1)
            dof += jt.kind != "fixed"
        # moves[l, c]: coordinate c moves link l (base coordinates move every link).
        moves = np.zeros((n, dof), dtype=bool)
        moves[:, :nb] = True
        for j in order:
            jt = joints[j]
            moves[jt.child] = moves[jt.parent]
            if coord[j] >= 0:
                moves[jt.child, coord[j]] = True
        lo = np.full(dof, -np.inf)
        hi = np.full(dof, np.inf)
        for j, jt in enumerate(joints):
            if coord[j] >= 0:
                lo[coord[j]], hi[coord[j]] = jt.lower, jt.upper
        for arr in (lo, hi, moves):
            arr.setflags(write=False)
        object.__setattr__(self, "_order", tuple(order))
        object.__setattr__(self, "_coord", tuple(coord))
        object.__setattr__(self, "_moves", moves)
        object.__setattr__(self, "_lower", lo)
        object.__setattr__(self, "_upper", hi)
        object.__setattr__(self, "_names", {lk.name: i for i, lk in enumerate(links)})

    # -- sizes and names -------------------------------------------------------
    @property
    def dof(self) -> int:
        """Length of ``q``: 6 base coordinates (if floating) plus one per non-fixed joint."""
        return len(self._lower)

    @property
    def n_links(self) -> int:
        return len(self.links)

    @property
    def q_lower(self) -> np.ndarray:
        """(dof,) lower limits; ``-inf`` for the base coordinates."""
        return self._lower.copy()

    @property
    def q_upper(self) -> np.ndarray:
        """(dof,) upper limits; ``+inf`` for the base coordinates."""
        return self._upper.copy()

    @property
    def joint_names(self) -> list[str]:
        """Names of the non-fixed joints, in the order of their coordinates in ``q``."""
        return [jt.name for jt, c in zip(self.joints, self._coord, strict=True) if c >= 0]

    @property
    def coordinate_names(self) -> list[str]:
        """Names of all ``dof`` coordinates: the base's (:data:`BASE_NAMES`), then the joints'."""
        return [*(BASE_NAMES if self.floating_base else ()), *self.joint_names]

    @property
    def link_names(self) -> list[str]:
        return [lk.name for lk in self.links]

    def link_index(self, link: int | str) -> int:
        """Index of a link given by name or index."""
        if isinstance(link, str):
            if link not in self._names:
                raise ValueError(f"unknown link {link!r} in {self.name!r}; pass one of "
                                 f"{self.link_names} or an index 0..{self.n_links - 1}")
            return self._names[link]
        if isinstance(link, (int, np.integer)) and not isinstance(link, bool):
            if not 0 <= link < self.n_links:
                raise ValueError(f"link index {link} out of range; pass 0..{self.n_links - 1} "
                                 f"or one of {self.link_names}")
            return int(link)
        raise ValueError(f"link must be a name or an index; got {type(link).__name__}")

    def coordinate_index(self, name: str) -> int:
        """Index in ``q`` of a coordinate (a joint name or one of :data:`BASE_NAMES`)."""
        names = self.coordinate_names
        if name not in names:
            raise ValueError(f"unknown coordinate {name!r}; pass one of {names}")
        return names.index(name)

    def moved_by(self, link: int | str) -> np.ndarray:
        """(dof,) bool: which coordinates move ``link``."""
        return self._moves[self.link_index(link)].copy()

    # -- configurations ----------------------------------------------------------
    def check_q(self, q: np.ndarray) -> tuple[np.ndarray, bool]:
        """Validate ``q`` (dof,) or (B, dof); return it as (B, dof) float64 and if it was 1-D."""
        arr = np.asarray(q, dtype=np.float64)
        single = arr.ndim == 1
        if arr.ndim not in (1, 2) or arr.shape[-1] != self.dof:
            layout = ("6 base coordinates [x, y, z, rx, ry, rz] then the joints "
                      if self.floating_base else "the joints ")
            raise ValueError(f"q must have shape ({self.dof},) or (B, {self.dof}) for "
                             f"{self.name!r}: {layout}{self.joint_names}; got shape "
                             f"{np.shape(q)}")
        if not np.all(np.isfinite(arr)):
            raise ValueError("q contains NaN or inf; pass finite coordinates")
        return (arr[None] if single else arr), single

    def neutral(self) -> np.ndarray:
        """(dof,) a configuration inside the limits: base at the origin, joints at mid-range
        (at 0 where 0 is inside an unbounded range)."""
        lo, hi = self._lower, self._upper
        fin = np.isfinite(lo) & np.isfinite(hi)
        mid = np.zeros(self.dof)
        mid[fin] = 0.5 * (lo[fin] + hi[fin])
        return np.clip(mid, lo, hi)

    def clip(self, q: np.ndarray) -> np.ndarray:
        """``q`` (dof,) or (B, dof) clipped to the joint limits (the base is unbounded)."""
        qb, single = self.check_q(q)
        out = np.clip(qb, self._lower, self._upper)
        return out[0] if single else out

    def within_limits(self, q: np.ndarray, tol: float = 0.0) -> np.ndarray | bool:
        """Whether every coordinate is within its limits (+- ``tol``); bool or (B,) bool."""
        qb, single = self.check_q(q)
        ok = np.all((qb >= self._lower - tol) & (qb <= self._upper + tol), axis=-1)
        return bool(ok[0]) if single else ok

    # -- forward kinematics ------------------------------------------------------------
    def _forward(self, qb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Link transforms (B, n_links, 4, 4) and joint frames before motion (B, n_joints, 4, 4)."""
        b = qb.shape[0]
        links = np.empty((b, self.n_links, 4, 4))
        frames = np.empty((b, len(self.joints), 4, 4))
        if self.floating_base:
            links[:, 0] = np.eye(4)
            links[:, 0, :3, :3] = rotvec_to_matrix(qb[:, 3:6])
            links[:, 0, :3, 3] = qb[:, :3]
        else:
            links[:, 0] = np.eye(4)
        for j in self._order:
            jt = self.joints[j]
            f = links[:, jt.parent] @ jt.origin
            frames[:, j] = f
            c = self._coord[j]
            t = f.copy()
            if jt.kind == "revolute":
                k = _skew(jt.axis)
                th = qb[:, c][:, None, None]
                rot = np.eye(3) + np.sin(th) * k + (1.0 - np.cos(th)) * (k @ k)
                t[:, :3, :3] = f[:, :3, :3] @ rot
            elif jt.kind == "prismatic":
                t[:, :3, 3] += (f[:, :3, :3] @ jt.axis) * qb[:, c][:, None]
            links[:, jt.child] = t
        return links, frames

    def link_transforms(self, q: np.ndarray) -> np.ndarray:
        """World transforms of every link.

        Parameters
        ----------
        q : (dof,) or (B, dof) float64

        Returns
        -------
        (n_links, 4, 4) or (B, n_links, 4, 4) float64
            ``T[l]`` maps link-``l`` coordinates to world coordinates.
        """
        qb, single = self.check_q(q)
        links = self._forward(qb)[0]
        return links[0] if single else links

    def link_transform(self, q: np.ndarray, link: int | str) -> np.ndarray:
        """(4, 4) or (B, 4, 4) world transform of one link."""
        return self.link_transforms(q)[..., self.link_index(link), :, :]

    def _link_array(self, link, m: int) -> np.ndarray:
        if isinstance(link, (str, int, np.integer)):
            return np.full(m, self.link_index(link), dtype=np.int64)
        arr = np.asarray(link)
        if arr.shape != (m,) or not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(f"link must be a name, an index, or an (M,) = ({m},) integer array "
                             f"of link indices (one per point); got {type(link).__name__} "
                             f"with shape {np.shape(link)}")
        if m and (arr.min() < 0 or arr.max() >= self.n_links):
            raise ValueError(f"link indices must be in 0..{self.n_links - 1}; got "
                             f"{arr.min()}..{arr.max()}")
        return arr.astype(np.int64)

    def point_jacobian(self, q: np.ndarray, link: int | str | np.ndarray,
                       points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World positions of link-fixed points and their exact Jacobian w.r.t. ``q``.

        Parameters
        ----------
        q : (dof,) float64
        link : str, int or (M,) int
            The link the points are fixed to: one for all, or one per point.
        points : (M, 3) float64
            Point coordinates in their link's frame.

        Returns
        -------
        positions : (M, 3) float64
            World coordinates.
        jacobian : (M, 3, dof) float64
            ``d positions[m] / d q``. Revolute: ``a x (p - o)`` with ``a`` and
            ``o`` the joint's world axis and origin; prismatic: ``a``; base
            position: identity; base rotation vector: ``-[p - t]x J_l(r)``
            (:func:`_left_jacobian`), exact at any angle.
        """
        qb, single = self.check_q(q)
        if not single:
            raise ValueError(f"point_jacobian takes one configuration q of shape ({self.dof},); "
                             f"got shape {np.shape(q)} (loop over a batch)")
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or not np.all(np.isfinite(pts)):
            raise ValueError(f"points must be a finite (M, 3) array in the link frame; "
                             f"got shape {np.shape(points)}")
        m = len(pts)
        li = self._link_array(link, m)
        links, frames = self._forward(qb)
        links, frames = links[0], frames[0]
        tl = links[li]
        pos = np.einsum("mij,mj->mi", tl[:, :3, :3], pts) + tl[:, :3, 3]
        jac = np.zeros((m, 3, self.dof))
        if self.floating_base:
            jac[:, :, :3] = np.eye(3)
            jl = _left_jacobian(qb[0, 3:6])
            jac[:, :, 3:6] = -_skew(pos - qb[0, :3]) @ jl
        for j, jt in enumerate(self.joints):
            c = self._coord[j]
            if c < 0:
                continue
            mask = self._moves[li, c]
            if not mask.any():
                continue
            a = frames[j, :3, :3] @ jt.axis
            if jt.kind == "revolute":
                col = np.cross(a, pos[mask] - frames[j, :3, 3])
            else:
                col = np.broadcast_to(a, (int(mask.sum()), 3))
            jac[mask, :, c] = col
        return pos, jac


__all__ = [
    "BASE_NAMES",
    "JOINT_KINDS",
    "Joint",
    "JointKind",
    "KinematicTree",
    "Link",
    "base_coordinates",
    "base_transform",
]
