"""A physics hold test for planned grasps: squeeze, lift, hold, shake (pybullet).

The protocol of BODex's DexGraspBench (``src/task/eval_func``), adapted to
pybullet: refuse grasps that start more than 1 cm deep in the object; close
the fingers ``squeeze_m`` past the planned contacts under position control;
lift the hand 10 cm and hold it; then push the object's centre of mass
with ``10 m`` N along +x, -x, +y, -y, +z, -z, 2 s each. The grasp holds when
the object's pose in the hand frame stays within 5 cm and 15 deg of its pose
at the end of the squeeze throughout (and within those of its planned pose
during the squeeze itself, so an open grasp fails as "dropped during
squeeze").

Disturbances: DexGraspBench re-runs the grasp from scratch for each
direction (``fc_mocap.py`` resets to the pre-grasp before every force). Here
every direction starts from one saved held state (after the hold;
``saveState``/``restoreState`` are bit exact), so each direction's drift is
its own, not the sum of those before it, and the squeeze and lift run once.

Limitations: the object and the hand's links collide as the convex hulls
of their meshes (Bullet's for moving meshes: grasps inside a cavity or a
handle are not tested faithfully), and Bullet's collision margins make the
hulls act about 1 mm larger each (:meth:`PybulletWorld.add_convex`).
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pybullet as pb
import trimesh

from contactbench.envs.sim.backend import PhysicsConfig
from contactbench.envs.sim.bullet import PybulletWorld
from contactbench.geometry.robots import KinematicTree, write_urdf
from contactbench.geometry.transforms import matrix_to_quat, quat_angle, quat_multiply

DIRECTIONS = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0),
              "+z": (0, 0, 1), "-z": (0, 0, -1)}
PHASES = ("penetration", "squeeze", "lift", "hold", "disturb")


@dataclass(frozen=True)
class HoldTestConfig:
    """Settings of :func:`hold_test` (SI units).

    pybullet grasps are known to slip (bullet3 #2035, #3150, #2607: remedies
    given there are a smaller step, more solver iterations, friction anchors).
    Measured on the Panda pinching a 3 cm sphere: 0.1 kg held at 240 to
    2000 Hz with 30 to 100 iterations, and the friction below which the -z
    push pulls it out (mu 0.045 to 0.055; Coulomb: 0.049) was the same at
    each. What did fail was the sphere spinning up about the pinch axis from
    solver noise, for want of torsional friction (``patch_radius_m``). With
    1 kg, 240 and 500 Hz at 100 or 200 iterations agree (the pinch yields 2.6
    to 3.0 mm under the y push: the 1 mm squeeze plus 2 mm of hull margins);
    at 1000 Hz it yields 4.7 mm and turns 7 deg, and at 2000 Hz it fails
    whatever the iterations: smaller steps do not converge to one answer.
    At 240 Hz, 50 iterations left the finger motors unconverged (no yield).
    """

    physics_hz: float = 500.0  # converged for 0.1 and 1 kg pinches (class docstring)
    solver_iterations: int = 100  # 100 and 200 agree at 500 Hz; 50 is short at 240 Hz
    friction_anchor: bool = True  # anchors cut the drift of resting contacts 10x (measured)
    patch_radius_m: float = 5e-3  # torsional friction mu x this (N m per N): a point pinch
    # has none, and a sphere between two pads spins up from solver noise (measured)
    squeeze_m: float = 1e-3  # each contact point 1 mm inwards, as DexGraspNet's squeeze
    finger_force_n: float = 20.0  # motor limit per joint (N or N m): Panda's is 70 N continuous
    base_force_n: float = 1000.0  # the base constraint: far above any grasp's load
    contact_search_m: float = 0.01  # contacts found by pybullet when none are given
    settle_s: float = 0.25  # the squeeze: fingers reach the object within it
    lift_m: float = 0.10  # BODex/DexGraspBench tabletop lift height
    lift_s: float = 1.0  # min-jerk lift: peak 0.06 g, so lifting adds little load
    hold_s: float = 2.0  # long enough for slow creep to show
    disturb_factor: float = 10.0  # N per kg of object (DexGraspBench: 10 x mass)
    disturb_s: float = 2.0  # per direction, as DexGraspBench
    max_displacement_m: float = 0.05  # BODex's success thresholds
    max_rotation_deg: float = 15.0
    max_penetration_m: float = 0.01  # BODex: deeper initial penetration is refused
    sample_hz: float = 100.0  # pose checks per second (early stop, maxima)

    def __post_init__(self) -> None:
        zero_ok = {"squeeze_m", "contact_search_m", "patch_radius_m", "settle_s", "lift_m",
                   "hold_s", "disturb_factor", "max_penetration_m"}
        for name, v in vars(self).items():
            if name != "friction_anchor" and not (np.isfinite(v) and (
                    v >= 0 if name in zero_ok else v > 0)):
                raise ValueError(f"HoldTestConfig.{name} must be a finite number "
                                 f"{'>= 0' if name in zero_ok else '> 0'}; got {v!r}")


@dataclass(frozen=True)
class HoldTestResult:
    """What :func:`hold_test` found.

    Attributes
    ----------
    held : bool
    reason : str
        ``"held"`` or why not, e.g. ``"moved 7.1 cm under +x disturbance"``.
    failed_phase : str or None
        One of :data:`PHASES`, None when held.
    max_displacement_m, max_rotation_deg : float
        Largest drift of the object's pose in the hand frame (from the
        planned pose during the squeeze, from the squeezed pose after).
    disturbance_displacement_m : dict of str to float
        Largest drift per direction tested (``"+x"`` ...), m.
    initial_penetration_m : float
    sim_s, wall_s : float
        Simulated and elapsed seconds.
    """

    held: bool
    reason: str
    failed_phase: str | None
    max_displacement_m: float
    max_rotation_deg: float
    disturbance_displacement_m: dict[str, float] = field(default_factory=dict)
    initial_penetration_m: float = 0.0
    sim_s: float = 0.0
    wall_s: float = 0.0


@dataclass(frozen=True)
class TrackJudgement:
    """:func:`judge_track` of a pose sequence: ``first_bad`` is -1 when all are within."""

    ok: bool
    first_bad: int
    max_displacement_m: float
    max_rotation_deg: float
    displacement_m: np.ndarray
    rotation_deg: np.ndarray


def judge_track(reference: np.ndarray, poses: np.ndarray, max_displacement_m: float,
                max_rotation_deg: float) -> TrackJudgement:
    """Judge poses against a reference: within ``max_displacement_m`` and ``max_rotation_deg``.

    Parameters
    ----------
    reference : (7,) float64
        ``[x, y, z, qx, qy, qz, qw]``, the object in the hand frame.
    poses : (T, 7) float64
        The same, over time.
    max_displacement_m, max_rotation_deg : float
        A pose passes while both drifts stay at or below these.

    Returns
    -------
    TrackJudgement
        Drifts (T,) in m and deg, their maxima (0 for T = 0) and the first
        index over a limit.
    """
    ref = np.asarray(reference, dtype=np.float64)
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 7)
    if ref.shape != (7,) or not (np.all(np.isfinite(ref)) and np.all(np.isfinite(p))):
        raise ValueError("reference must be a finite (7,) pose [x, y, z, qx, qy, qz, qw] and "
                         f"poses finite (T, 7); got shapes {np.shape(reference)}, "
                         f"{np.shape(poses)}")
    disp = np.linalg.norm(p[:, :3] - ref[:3], axis=1)
    inv = ref[3:] * np.array([-1.0, -1.0, -1.0, 1.0])
    rot = (np.degrees(quat_angle(quat_multiply(p[:, 3:], np.broadcast_to(inv, p[:, 3:].shape))))
           if len(p) else np.zeros(0))
    bad = np.flatnonzero((disp > max_displacement_m) | (rot > max_rotation_deg))
    return TrackJudgement(not len(bad), int(bad[0]) if len(bad) else -1,
                          float(disp.max(initial=0.0)), float(rot.max(initial=0.0)), disp, rot)


def _check_inputs(tree, q, mesh, mass, mu, points, links, normals):
    if not isinstance(tree, KinematicTree) or not tree.floating_base:
        raise ValueError("tree must be a KinematicTree with floating_base=True (e.g. "
                         "panda_hand() or three_finger_gripper())")
    qa = np.asarray(q, dtype=np.float64)
    if qa.shape != (tree.dof,) or not np.all(np.isfinite(qa)):
        raise ValueError(f"q must be {tree.dof} finite numbers for {tree.name!r}: [x, y, z, rx, "
                         f"ry, rz] then {tree.joint_names}; got shape {np.shape(q)}")
    if not isinstance(mesh, trimesh.Trimesh) or not mesh.is_watertight or mesh.volume <= 0:
        raise ValueError("object_mesh must be a watertight trimesh.Trimesh with positive volume "
                         "(close it with contactbench.geometry.mesh.as_watertight)")
    for name, v, unit in (("mass", mass, "kg"), ("mu", mu, "friction coefficient")):
        if not (isinstance(v, (int, float, np.number)) and np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0 ({unit}); got {v!r}")
    if points is None or links is None:
        if points is not None or links is not None or normals is not None:
            raise ValueError("pass contact_points with contact_links (one link per point, as "
                             "IpccGrasp.points and .links), contact_normals only with them")
        return qa, None, None, None
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or not len(pts) or not np.all(np.isfinite(pts)):
        raise ValueError(f"contact_points must be finite (M, 3) world points, M >= 1; got "
                         f"shape {np.shape(points)}")
    li = np.array([tree.link_index(x) for x in np.asarray(links).reshape(-1).tolist()])
    if li.shape != (len(pts),):
        raise ValueError(f"contact_links must name one link per contact point ({len(pts)}); "
                         f"got {np.shape(links)}")
    if normals is None:
        return qa, pts, li, None
    nrm = np.asarray(normals, dtype=np.float64)
    norms = np.linalg.norm(nrm, axis=-1) if nrm.shape == pts.shape else np.zeros(1)
    if nrm.shape != pts.shape or not np.all(norms > 1e-9):  # NaN fails too
        raise ValueError(f"contact_normals must be (M, 3) = {pts.shape} non-zero inward "
                         f"normals; got shape {np.shape(normals)}")
    return qa, pts, li, nrm / norms[:, None]


def squeeze_step(tree: KinematicTree, q: np.ndarray, links: np.ndarray, points: np.ndarray,
                 inward: np.ndarray, squeeze_m: float) -> np.ndarray:
    """Joint step moving each contact point ``squeeze_m`` along its inward normal.

    Parameters
    ----------
    tree, q : the hand and its (dof,) configuration
    links : (M,) int, the link of each contact
    points : (M, 3) float64, world contact points, taken as fixed to their link
    inward : (M, 3) float64, unit normals into the object
    squeeze_m : float

    Returns
    -------
    (dof - 6,) float64
        The least-squares (minimum-norm) joint step of ``n_m . J_m dq = squeeze_m``
        through the point Jacobians, base fixed; joints touching no contact stay.
    """
    t = tree.link_transforms(q)[links]
    local = np.einsum("mji,mj->mi", t[:, :3, :3], points - t[:, :3, 3])
    _, jac = tree.point_jacobian(q, links, local)
    a = np.einsum("mi,mij->mj", inward, jac)[:, 6:]
    return np.linalg.lstsq(a, np.full(len(points), squeeze_m), rcond=None)[0]


def _rel_pose(hand: int, obj: int, client: int) -> np.ndarray:
    """(7,) the object's centre-of-mass frame in the hand base's."""
    ph, qh = pb.getBasePositionAndOrientation(hand, physicsClientId=client)
    po, qo = pb.getBasePositionAndOrientation(obj, physicsClientId=client)
    p, r = pb.multiplyTransforms(*pb.invertTransform(ph, qh), po, qo)
    return np.array((*p, *r), dtype=np.float64)


def hold_test(tree: KinematicTree, q: np.ndarray, object_mesh: trimesh.Trimesh, mass: float,
              mu: float, contact_points: np.ndarray | None = None,
              contact_normals: np.ndarray | None = None, *,
              contact_links: np.ndarray | None = None,
              cfg: HoldTestConfig | None = None) -> HoldTestResult:
    """Simulate a planned grasp: squeeze, lift, hold, disturb (module docstring).

    Parameters
    ----------
    tree : KinematicTree
        The hand, on a floating base.
    q : (dof,) float64
        The planned configuration; its base pose is held by a fixed constraint.
    object_mesh : trimesh.Trimesh
        Watertight, world coordinates at the planned pose; collides as its hull.
    mass : float
        kg; the centre of mass and inertia come from the mesh.
    mu : float
        Friction coefficient of hand on object.
    contact_points : (M, 3) float64, optional
        World contact points (e.g. ``IpccGrasp.points``) to squeeze through.
        Without them, pybullet's closest points between each hand link and
        the object within ``cfg.contact_search_m`` are used (one per link).
    contact_normals : (M, 3) float64, optional
        Inward normals (into the object); default: the mesh's at the points.
    contact_links : (M,) int or str
        Each point's link (e.g. ``IpccGrasp.links``); required with the points.
    cfg : HoldTestConfig, optional

    Returns
    -------
    HoldTestResult
    """
    cfg = HoldTestConfig() if cfg is None else cfg
    if not isinstance(cfg, HoldTestConfig):
        raise ValueError(f"cfg must be a HoldTestConfig or None; got {type(cfg).__name__}")
    q, pts, links, nrm = _check_inputs(tree, q, object_mesh, mass, mu, contact_points,
                                       contact_links, contact_normals)
    if pts is not None and nrm is None:  # the mesh's inward normals at the points
        nrm = -object_mesh.face_normals[trimesh.proximity.closest_point(object_mesh, pts)[2]]
    wall = time.perf_counter()
    # PhysicsConfig's contact ERP (0.8) and cone friction; 0.2 measured the same here.
    world = PybulletWorld(PhysicsConfig(physics_hz=cfg.physics_hz, substeps=1,
                                        solver_iterations=cfg.solver_iterations))
    try:
        return _simulate(world, tree, q, object_mesh, float(mass), float(mu), pts, links, nrm,
                         cfg, wall)
    finally:
        world.close()


@dataclass(frozen=True)
class LoadedHand:
    """A :func:`load_hand` body; ``joints``: pybullet's index of each of ``tree.joint_names``,
    ``links``: of each of ``tree.link_names`` (-1 for the root)."""

    body: int
    joints: tuple[int, ...]
    links: tuple[int, ...]


def load_hand(world: PybulletWorld, tree: KinematicTree, q: np.ndarray) -> LoadedHand:
    """Load ``tree`` from its :func:`write_urdf` URDF at configuration ``q`` (dof,).

    The URDF goes to a temporary folder (pybullet reads the meshes at load
    time); its link frames equal :meth:`KinematicTree.link_transforms` of ``q``.
    """
    q = tree.check_q(q)[0][0]
    t = tree.link_transforms(q)
    with tempfile.TemporaryDirectory() as d:
        body = world.load_urdf(str(write_urdf(tree, Path(d) / f"{tree.name}.urdf")),
                               t[0, :3, 3], matrix_to_quat(t[0, :3, :3]))
    info = [pb.getJointInfo(body, j, physicsClientId=world.client)
            for j in range(pb.getNumJoints(body, physicsClientId=world.client))]
    joint = {x[1].decode(): x[0] for x in info}
    link = {x[12].decode(): x[0] for x in info} | {tree.link_names[0]: -1}
    hand = LoadedHand(body, tuple(joint[n] for n in tree.joint_names),
                      tuple(link[n] for n in tree.link_names))
    world.reset_joints(body, hand.joints, q[6:])
    return hand


def _simulate(world, tree, q, mesh, mass, mu, pts, links, nrm, cfg, wall) -> HoldTestResult:
    c = world.client
    loaded = load_hand(world, tree, q)
    hand, joints = loaded.body, list(loaded.joints)
    base_pos, base_orn = pb.getBasePositionAndOrientation(hand, physicsClientId=c)
    cid = pb.createConstraint(hand, -1, -1, -1, pb.JOINT_FIXED, [0, 0, 0], [0, 0, 0], base_pos,
                              childFrameOrientation=base_orn, physicsClientId=c)
    pb.changeConstraint(cid, maxForce=cfg.base_force_n, physicsClientId=c)
    # The object's body frame is its principal inertia frame at the centre of mass.
    m = mesh.copy()
    m.density = mass / m.volume
    rot = np.array(m.principal_inertia_vectors, dtype=np.float64).T
    rot[:, 2] *= np.sign(np.linalg.det(rot))
    hull = m.convex_hull
    obj = world.add_convex((hull.vertices - m.center_mass) @ rot, hull.faces, mass=mass)
    world.set_pose(obj, m.center_mass, matrix_to_quat(rot, atol=1e-6))
    world.set_mass(obj, mass, inertia=np.maximum(m.principal_inertia_components, 1e-12))
    anchor = {"frictionAnchor": int(cfg.friction_anchor)}
    # Bullet combines lateral friction as f_a f_b and spinning as s_a f_b + s_b f_a: a hand
    # of f = 1, s = 0 gives the pair mu and mu * patch_radius_m.
    for link in loaded.links:
        pb.changeDynamics(hand, link, lateralFriction=1.0, spinningFriction=0.0,
                          physicsClientId=c, **anchor)
    pb.changeDynamics(obj, -1, lateralFriction=mu, spinningFriction=mu * cfg.patch_radius_m,
                      physicsClientId=c, **anchor)

    cps = pb.getClosestPoints(hand, obj, cfg.contact_search_m, physicsClientId=c)
    pen = max([0.0] + [-x[8] for x in cps])
    out = {"max_d": 0.0, "max_r": 0.0, "per": {}, "steps": 0}

    def result(phase, reason):
        return HoldTestResult(phase is None, reason, phase, out["max_d"], out["max_r"],
                              out["per"], pen, out["steps"] / cfg.physics_hz,
                              time.perf_counter() - wall)

    if pen > cfg.max_penetration_m:
        return result("penetration", f"initial penetration {pen * 100:.1f} cm")
    if pts is None:  # one contact per link: its closest point to the object
        best: dict[int, tuple] = {}
        for x in sorted(cps, key=lambda x: x[8]):
            best.setdefault(x[3], x)
        links = np.array([loaded.links.index(k) for k in best], dtype=np.int64)
        pts = np.array([x[5] for x in best.values()]).reshape(-1, 3)
        nrm = -np.array([x[7] for x in best.values()]).reshape(-1, 3)
    dq = (squeeze_step(tree, q, links, pts, nrm, cfg.squeeze_m) if len(pts)
          else np.zeros(len(joints)))
    world.set_joint_targets(hand, joints, q[6:] + dq, [cfg.finger_force_n] * len(joints))

    every = max(1, round(cfg.physics_hz / cfg.sample_hz))

    def run(seconds, ref, label, before_step=None):
        """Step ``seconds``; the failure reason, or None while the drift stays within."""
        n = round(seconds * cfg.physics_hz)
        for i in range(n):
            if before_step is not None:
                before_step(i, n)
            world.step()
            out["steps"] += 1
            if (i + 1) % every and i + 1 < n:
                continue
            j = judge_track(ref, _rel_pose(hand, obj, c)[None], cfg.max_displacement_m,
                            cfg.max_rotation_deg)
            out["max_d"] = max(out["max_d"], j.max_displacement_m)
            out["max_r"] = max(out["max_r"], j.max_rotation_deg)
            if label in DIRECTIONS:
                out["per"][label] = max(out["per"].get(label, 0.0), j.max_displacement_m)
            if j.ok:
                continue
            moved = j.max_displacement_m > cfg.max_displacement_m
            what = (f"moved {j.max_displacement_m * 100:.1f} cm" if moved
                    else f"rotated {j.max_rotation_deg:.1f} deg")
            if label in DIRECTIONS:
                return f"{what} under {label} disturbance"
            if moved and not pb.getContactPoints(hand, obj, physicsClientId=c):
                return f"dropped during {label} ({what})"
            return f"{what} during {label}"
        return None

    planned = _rel_pose(hand, obj, c)
    if why := run(cfg.settle_s, planned, "squeeze"):
        return result("squeeze", why)
    ref = _rel_pose(hand, obj, c)

    def lift(i, n):
        s = (i + 1) / n
        z = cfg.lift_m * s ** 3 * (10 - 15 * s + 6 * s * s)  # min-jerk
        pb.changeConstraint(cid, [base_pos[0], base_pos[1], base_pos[2] + z], base_orn,
                            maxForce=cfg.base_force_n, physicsClientId=c)

    for phase, seconds, hook in (("lift", cfg.lift_s, lift), ("hold", cfg.hold_s, None)):
        if why := run(seconds, ref, phase, hook):
            return result(phase, why)
    held = world.save()
    try:
        for label, direction in DIRECTIONS.items():
            world.restore(held)
            force = (cfg.disturb_factor * mass * np.asarray(direction, dtype=np.float64)).tolist()

            def push(i, n, force=force):
                com = pb.getBasePositionAndOrientation(obj, physicsClientId=c)[0]
                pb.applyExternalForce(obj, -1, force, com, pb.WORLD_FRAME, physicsClientId=c)

            if why := run(cfg.disturb_s, ref, label, push):
                return result("disturb", why)
    finally:
        world.discard(held)
    return result(None, "held")


__all__ = ["DIRECTIONS", "PHASES", "HoldTestConfig", "HoldTestResult", "LoadedHand",
           "TrackJudgement", "hold_test", "judge_track", "load_hand", "squeeze_step"]
