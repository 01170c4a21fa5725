"""The pybullet backend: one headless DIRECT client per scene, deterministic stepping.

Bodies are built from boxes and cylinders where possible, not meshes: Bullet
keeps primitive shapes exact (their margin is inside the shape), so
sub-millimetre clearances are what the dimensions say.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pybullet as pb
import pybullet_data

from contactbench.envs.sim.backend import (
    Body,
    BodyOrLink,
    ContactSummary,
    Link,
    PhysicsConfig,
    Shape,
    StateHandle,
    shapes_mesh,
)

MAX_VISUAL_ARRAY = 16
"""Most shapes one createVisualShapeArray takes (pybullet 3.2.7 segfaults above)."""

DATA_PATH = pybullet_data.getDataPath()
"""pybullet_data's folder (the Panda's URDF and meshes)."""


def _ids(part: BodyOrLink) -> tuple[int, int]:
    return (part.body, part.index) if isinstance(part, Link) else (part, -1)


def _pair(a: BodyOrLink, b: BodyOrLink) -> tuple[int, int, dict[str, int]]:
    """Bodies and link filters of a pair query (a whole body: every link)."""
    (body_a, link_a), (body_b, link_b) = _ids(a), _ids(b)
    kw = {}
    if link_a >= 0:
        kw["linkIndexA"] = link_a
    if link_b >= 0:
        kw["linkIndexB"] = link_b
    return body_a, body_b, kw


class PybulletWorld:
    """A :class:`~contactbench.envs.sim.backend.SimBackend` on one pybullet DIRECT client.

    Each instance owns its client, so a nominal simulation runs beside the
    true one without sharing state.
    """

    def __init__(self, physics: PhysicsConfig | None = None) -> None:
        self.physics = physics or PhysicsConfig()
        self.client = pb.connect(pb.DIRECT)
        pb.setAdditionalSearchPath(DATA_PATH, physicsClientId=self.client)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=self.physics.physics_dt,
            numSolverIterations=self.physics.solver_iterations,
            contactERP=self.physics.contact_erp,
            enableConeFriction=int(self.physics.cone_friction),
            # Deterministic: no random solver order, no multi-threading.
            deterministicOverlappingPairs=1,
            physicsClientId=self.client)
        pb.setGravity(0, 0, -self.physics.gravity, physicsClientId=self.client)
        # pybullet reports base poses of the inertial frame; bodies whose COM is
        # not at their origin keep the offset here so poses are body frames.
        self._com: dict[int, np.ndarray] = {}

    # -- bodies --------------------------------------------------------------------------
    def load_urdf(self, path: str, position: Sequence[float] = (0, 0, 0),
                  quaternion: Sequence[float] = (0, 0, 0, 1), *, fixed: bool = False,
                  inertia_from_file: bool = False) -> Body:
        flags = pb.URDF_USE_INERTIA_FROM_FILE if inertia_from_file else 0
        return Body(pb.loadURDF(path, list(position), list(quaternion), useFixedBase=fixed,
                                flags=flags, physicsClientId=self.client))

    def add_compound(self, shapes: Sequence[Shape], *, mass: float = 0.0,
                     position: Sequence[float] = (0, 0, 0),
                     quaternion: Sequence[float] = (0, 0, 0, 1),
                     rgba: Sequence[float] = (0.7, 0.7, 0.7, 1.0),
                     inertia_shift: Sequence[float] | None = None) -> Body:
        """A rigid body made of primitives; ``mass`` 0 makes it static.

        The body frame is the frame the shapes are given in; Bullet puts the
        inertial frame at ``inertia_shift`` (default: the body origin).
        """
        kinds = {"box": pb.GEOM_BOX, "cylinder": pb.GEOM_CYLINDER}
        types = [kinds[s.kind] for s in shapes]
        half = [[v / 2 for v in s.size] if s.kind == "box" else [0, 0, 0] for s in shapes]
        radii = [s.size[0] if s.kind == "cylinder" else 0.0 for s in shapes]
        lengths = [s.size[1] if s.kind == "cylinder" else 0.0 for s in shapes]
        pos = [list(s.position) for s in shapes]
        quat = [list(s.quaternion) for s in shapes]
        col = pb.createCollisionShapeArray(
            types, radii=radii, halfExtents=half, lengths=lengths, collisionFramePositions=pos,
            collisionFrameOrientations=quat, physicsClientId=self.client)
        if len(shapes) <= MAX_VISUAL_ARRAY:
            vis = pb.createVisualShapeArray(
                types, radii=radii, halfExtents=half, lengths=lengths, visualFramePositions=pos,
                visualFrameOrientations=quat, rgbaColors=[list(rgba)] * len(shapes),
                physicsClientId=self.client)
        else:
            v, f = shapes_mesh(shapes)
            vis = pb.createVisualShape(pb.GEOM_MESH, vertices=v.tolist(),
                                       indices=f.reshape(-1).tolist(), rgbaColor=list(rgba),
                                       physicsClientId=self.client)
        return self._create(mass, col, vis, position, quaternion, inertia_shift)

    def _create(self, mass, col, vis, position, quaternion, inertia_shift) -> Body:
        shift = list(inertia_shift) if inertia_shift is not None else [0, 0, 0]
        body = pb.createMultiBody(mass, col, vis, list(position), list(quaternion),
                                  baseInertialFramePosition=shift, physicsClientId=self.client)
        if inertia_shift is not None:
            self._com[body] = np.asarray(shift, dtype=np.float64)
        return Body(body)

    def add_convex(self, vertices: np.ndarray, faces: np.ndarray, *, mass: float,
                   rgba: Sequence[float] = (0.7, 0.7, 0.7, 1.0),
                   inertia_shift: Sequence[float] | None = None) -> Body:
        """A rigid body whose collision shape is the convex hull of ``vertices`` (N, 3).

        Bullet simulates moving meshes by their convex hull; ``faces`` (F, 3)
        only shape the visual. The hull keeps Bullet's collision margin, so
        it acts about 1 mm larger than its vertices (a lying box hull placed
        touching table and block was pushed 5 mm out, and a zero margin made
        the hull contacts unreliable: measured); prefer primitives where the
        shape is one.
        """
        v = np.asarray(vertices, dtype=np.float64).tolist()
        col = pb.createCollisionShape(pb.GEOM_MESH, vertices=v, physicsClientId=self.client)
        vis = pb.createVisualShape(pb.GEOM_MESH, vertices=v,
                                   indices=np.asarray(faces, dtype=np.int64).reshape(-1).tolist(),
                                   rgbaColor=list(rgba), physicsClientId=self.client)
        return self._create(mass, col, vis, (0, 0, 0), (0, 0, 0, 1), inertia_shift)

    def set_pose(self, body: Body, position: Sequence[float],
                 quaternion: Sequence[float]) -> None:
        """Place the body frame (not the inertial frame) and zero its velocity."""
        pos = np.asarray(position, dtype=np.float64)
        if body in self._com:
            pos = pos + _rotate(quaternion, self._com[body])
        pb.resetBasePositionAndOrientation(body, pos.tolist(), list(quaternion),
                                           physicsClientId=self.client)
        pb.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)

    def pose(self, body: Body) -> np.ndarray:
        """(7,) [x, y, z, qx, qy, qz, qw] of the body frame, world."""
        p, q = pb.getBasePositionAndOrientation(body, physicsClientId=self.client)
        out = np.array((*p, *q), dtype=np.float64)
        if body in self._com:
            out[:3] -= _rotate(q, self._com[body])
        return out

    def velocity(self, body: Body) -> np.ndarray:
        """(6,) linear then angular velocity, world."""
        v, w = pb.getBaseVelocity(body, physicsClientId=self.client)
        return np.array((*v, *w), dtype=np.float64)

    def set_friction(self, part: BodyOrLink, lateral: float,
                     spinning: float | None = None) -> None:
        body, link = _ids(part)
        kw = {} if spinning is None else {"spinningFriction": spinning}
        pb.changeDynamics(body, link, lateralFriction=lateral, physicsClientId=self.client,
                          **kw)

    def set_mass(self, body: Body, mass: float,
                 inertia: Sequence[float] | None = None) -> None:
        """Mass (kg; 0 makes the body static) and principal inertia (3,) about its COM."""
        kw = {} if inertia is None else {"localInertiaDiagonal": tuple(inertia)}
        pb.changeDynamics(body, -1, mass=mass, physicsClientId=self.client, **kw)

    def set_collision(self, a: BodyOrLink, b: BodyOrLink, enable: bool) -> None:
        (body_a, link_a), (body_b, link_b) = _ids(a), _ids(b)
        pb.setCollisionFilterPair(body_a, body_b, link_a, link_b, int(enable),
                                  physicsClientId=self.client)

    # -- articulations -------------------------------------------------------------------
    def joint_states(self, body: Body, joints: Sequence[int]
                     ) -> tuple[np.ndarray, np.ndarray]:
        s = pb.getJointStates(body, joints, physicsClientId=self.client)
        return (np.array([x[0] for x in s], dtype=np.float64),
                np.array([x[1] for x in s], dtype=np.float64))

    def reset_joints(self, body: Body, joints: Sequence[int],
                     positions: Sequence[float]) -> None:
        """Joint positions, zero velocities."""
        for j, v in zip(joints, positions, strict=True):
            pb.resetJointState(body, j, float(v), 0.0, physicsClientId=self.client)

    def release_joint_motors(self, body: Body, joints: Sequence[int]) -> None:
        """Switch off the engine's default joint motors (torque control needs it)."""
        pb.setJointMotorControlArray(body, list(joints), pb.VELOCITY_CONTROL,
                                     forces=[0.0] * len(joints), physicsClientId=self.client)

    def set_joint_torques(self, body: Body, joints: Sequence[int],
                          torques: Sequence[float]) -> None:
        pb.setJointMotorControlArray(body, joints, pb.TORQUE_CONTROL, forces=torques,
                                     physicsClientId=self.client)

    def set_joint_targets(self, body: Body, joints: Sequence[int],
                          positions: Sequence[float], forces: Sequence[float]) -> None:
        """Position motors driving ``joints`` to ``positions`` with at most ``forces``."""
        pb.setJointMotorControlArray(body, list(joints), pb.POSITION_CONTROL,
                                     targetPositions=list(positions), forces=list(forces),
                                     physicsClientId=self.client)

    def link_pose(self, link: Link) -> np.ndarray:
        """(7,) pose of the link frame, world."""
        ls = pb.getLinkState(link.body, link.index, computeForwardKinematics=1,
                             physicsClientId=self.client)
        return np.array((*ls[4], *ls[5]), dtype=np.float64)

    def link_velocity(self, link: Link) -> np.ndarray:
        """(6,) linear and angular velocity of the link frame, world."""
        ls = pb.getLinkState(link.body, link.index, computeLinkVelocity=1,
                             computeForwardKinematics=1, physicsClientId=self.client)
        return np.array((*ls[6], *ls[7]), dtype=np.float64)

    def jacobian(self, link: Link, q: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """Linear and angular Jacobians (3, n_dof) of the link origin at joint positions ``q``."""
        zero = [0.0] * len(q)
        lin, ang = pb.calculateJacobian(link.body, link.index, [0.0, 0.0, 0.0], list(q), zero,
                                        zero, physicsClientId=self.client)
        return np.asarray(lin), np.asarray(ang)

    def mass_matrix(self, body: Body, q: Sequence[float]) -> np.ndarray:
        return np.asarray(pb.calculateMassMatrix(body, list(q), physicsClientId=self.client))

    def inverse_dynamics(self, body: Body, q: Sequence[float]) -> np.ndarray:
        """Joint torques holding ``q`` at rest (gravity), (n_dof,)."""
        zero = [0.0] * len(q)
        return np.asarray(pb.calculateInverseDynamics(body, list(q), zero, zero,
                                                      physicsClientId=self.client))

    def enable_joint_sensor(self, body: Body, joint: int) -> None:
        pb.enableJointForceTorqueSensor(body, joint, 1, physicsClientId=self.client)

    def joint_reaction(self, body: Body, joint: int) -> np.ndarray:
        """(6,) reaction force and torque at a sensed joint, joint frame."""
        return np.asarray(pb.getJointState(body, joint, physicsClientId=self.client)[2],
                          dtype=np.float64)

    # -- queries and time ----------------------------------------------------------------
    def step(self) -> None:
        pb.stepSimulation(physicsClientId=self.client)

    def contacts(self, a: BodyOrLink, b: BodyOrLink) -> ContactSummary:
        """The contact points between ``a`` and ``b`` after the last step."""
        body_a, body_b, kw = _pair(a, b)
        return _summary(pb.getContactPoints(body_a, body_b, physicsClientId=self.client, **kw))

    def closest(self, a: BodyOrLink, b: BodyOrLink, distance: float) -> ContactSummary:
        """Pairs of points closer than ``distance`` (m), also without contact."""
        body_a, body_b, kw = _pair(a, b)
        return _summary(pb.getClosestPoints(body_a, body_b, distance,
                                            physicsClientId=self.client, **kw))

    def save(self) -> StateHandle:
        """In-memory snapshot (includes Bullet's contact cache, so a restore is bit exact)."""
        return StateHandle(pb.saveState(physicsClientId=self.client))

    def restore(self, state: StateHandle) -> None:
        pb.restoreState(stateId=state, physicsClientId=self.client)

    def discard(self, state: StateHandle) -> None:
        pb.removeState(state, physicsClientId=self.client)

    def discard_quietly(self, state: StateHandle) -> None:
        """:meth:`discard`, doing nothing once the client is closed (for finalizers)."""
        if self.client is not None and pb.isConnected(physicsClientId=self.client):
            pb.removeState(state, physicsClientId=self.client)

    def render(self, width: int, height: int, target: Sequence[float],
               distance: float = 0.6, yaw: float = 50.0, pitch: float = -35.0) -> np.ndarray:
        """(height, width, 3) uint8 RGB through TinyRenderer (CPU, headless)."""
        view = pb.computeViewMatrixFromYawPitchRoll(list(target), distance, yaw, pitch, 0, 2,
                                                    physicsClientId=self.client)
        proj = pb.computeProjectionMatrixFOV(50, width / height, 0.01, 5.0,
                                             physicsClientId=self.client)
        img = pb.getCameraImage(width, height, view, proj, renderer=pb.ER_TINY_RENDERER,
                                physicsClientId=self.client)
        rgba = np.asarray(img[2], dtype=np.uint8).reshape(height, width, 4)
        return np.ascontiguousarray(rgba[..., :3])

    def close(self) -> None:
        if self.client is not None and pb.isConnected(self.client):
            pb.disconnect(self.client)
        self.client = None

    def __del__(self) -> None:  # pragma: no cover - interpreter shutdown order varies
        try:
            self.close()
        except Exception:
            pass


def _rotate(q: Sequence[float], v: np.ndarray) -> np.ndarray:
    return np.asarray(pb.getMatrixFromQuaternion(list(q)), dtype=np.float64).reshape(3, 3) @ v


def _summary(cps: Sequence) -> ContactSummary:
    if not cps:
        z = np.zeros((0, 3))
        return ContactSummary(z, z.copy(), z.copy(), np.zeros(0), np.zeros(0), z.copy())
    a = np.array([c[5] for c in cps], dtype=np.float64)
    b = np.array([c[6] for c in cps], dtype=np.float64)
    n = np.array([c[7] for c in cps], dtype=np.float64)
    d = np.array([c[8] for c in cps], dtype=np.float64)
    f = np.array([c[9] for c in cps], dtype=np.float64)
    f1 = np.array([c[10] for c in cps], dtype=np.float64)
    d1 = np.array([c[11] for c in cps], dtype=np.float64)
    f2 = np.array([c[12] for c in cps], dtype=np.float64)
    d2 = np.array([c[13] for c in cps], dtype=np.float64)
    return ContactSummary(a, b, n, f, d, f[:, None] * n + f1[:, None] * d1 + f2[:, None] * d2)


__all__ = ["DATA_PATH", "PybulletWorld"]
