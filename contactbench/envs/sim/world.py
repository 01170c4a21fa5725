"""A headless pybullet world: one physics client, primitive-built bodies, contacts, state.

Rates (:class:`PhysicsConfig`): physics at 250 Hz, 5 substeps per 50 Hz
control step. REFERENCE.md measured a 15.957 mm box peg entering a
16.2182 mm socket (0.13 mm per side) at 240, 500 and 1000 Hz; at 250 Hz all
six IndustReal pairs insert here, the explicit task-space damping stays
stable (omega dt < 0.1 for the gains of
:class:`~contactbench.envs.sim.panda.ImpedanceGains`), and half the physics
steps of 500 Hz leave the budget for the 660 steps/s floor of the
throughput benchmark.
Bodies are built from boxes and cylinders, not meshes: Bullet keeps primitive
shapes exact (their margin is inside the shape), so sub-millimetre clearances
are what the dimensions say.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pybullet as pb
import pybullet_data


@dataclass(frozen=True)
class PhysicsConfig:
    """Simulation rates and solver settings.

    Attributes
    ----------
    physics_hz
        Physics steps per second (250).
    substeps
        Physics steps per control step (5: control at 50 Hz).
    solver_iterations
        Bullet's constraint-solver iterations (pybullet default 50). 20 let
        the 8 mm pegs sink 1.3-1.7 mm into the floor at 250 Hz; 30 kept them
        under 0.7 mm, and costs 40% less per step than 50 (measured).
    contact_erp
        Fraction of a contact's penetration removed per step. pybullet's 0.2
        let a peg pressed by the impedance (up to 30 N when jammed) sink
        1.1-1.5 mm into a socket rim or floor and squeeze past 0.5 mm
        misalignments that jam a rigid peg; 0.8 keeps penetration under
        0.5 mm over 30 Insert episodes, so jams stay jams (measured).
    cone_friction
        Bullet's implicit friction cone (pybullet's default) or, False, its
        two-direction approximation, the first along the sliding velocity
        (PhysX, under the thesis' Isaac Gym, also applies friction along two
        directions). Tasks choose (``NominalTaskEnv.default_physics``).
    gravity
        m/s^2 along -z.
    """

    physics_hz: float = 250.0
    substeps: int = 5
    solver_iterations: int = 30
    contact_erp: float = 0.8
    cone_friction: bool = True
    gravity: float = 9.81

    def __post_init__(self) -> None:
        if not (self.physics_hz > 0 and self.substeps >= 1 and self.solver_iterations >= 1):
            raise ValueError("physics_hz must be > 0, substeps >= 1 and solver_iterations >= 1; "
                             f"got {self.physics_hz}, {self.substeps}, {self.solver_iterations}")

    @property
    def physics_dt(self) -> float:
        return 1.0 / self.physics_hz

    @property
    def control_dt(self) -> float:
        return self.substeps / self.physics_hz


@dataclass(frozen=True)
class Shape:
    """One primitive of a compound body.

    Attributes
    ----------
    kind
        ``"box"`` (``size`` = full extents (3,)) or ``"cylinder"``
        (``size`` = (radius, height)); axis +z.
    size
        Dimensions, m.
    position : (3,) float64, body frame
    quaternion : (4,) float64, [x, y, z, w], body frame
    """

    kind: str
    size: tuple[float, ...]
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quaternion: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        want = {"box": 3, "cylinder": 2}
        if self.kind not in want:
            raise ValueError(f"shape kind must be 'box' or 'cylinder'; got {self.kind!r}")
        if len(self.size) != want[self.kind] or min(self.size) <= 0:
            raise ValueError(f"a {self.kind} needs {want[self.kind]} positive sizes; "
                             f"got {self.size!r}")


MAX_VISUAL_ARRAY = 16
"""Most shapes one createVisualShapeArray takes (pybullet 3.2.7 segfaults above)."""


def shapes_mesh(shapes: Sequence[Shape], sections: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """One triangle mesh of a compound's primitives (for its visual), body frame.

    Returns
    -------
    vertices : (V, 3) float64
    faces : (F, 3) int64
    """
    import trimesh
    from scipy.spatial.transform import Rotation

    parts = []
    for sh in shapes:
        if sh.kind == "box":
            m = trimesh.creation.box(extents=sh.size)
        else:
            m = trimesh.creation.cylinder(radius=sh.size[0], height=sh.size[1],
                                          sections=sections)
        t = np.eye(4)
        t[:3, :3] = Rotation.from_quat(sh.quaternion).as_matrix()
        t[:3, 3] = sh.position
        m.apply_transform(t)
        parts.append(m)
    mesh = trimesh.util.concatenate(parts)
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)


@dataclass(frozen=True)
class ContactSummary:
    """Contacts between two bodies at one instant.

    Attributes
    ----------
    points_a, points_b : (M, 3) float64, world frame
    normals : (M, 3) float64, from b to a
    normal_forces : (M,) float64, N
    distances : (M,) float64, m; negative is penetration
    """

    points_a: np.ndarray
    points_b: np.ndarray
    normals: np.ndarray
    normal_forces: np.ndarray
    distances: np.ndarray

    @property
    def penetration(self) -> float:
        """Deepest penetration, m (0 when nothing overlaps)."""
        return float(max(0.0, -self.distances.min())) if len(self.distances) else 0.0


class World:
    """One pybullet DIRECT client with deterministic stepping.

    Each instance owns its client, so a nominal simulation runs beside the
    true one without sharing state.
    """

    def __init__(self, physics: PhysicsConfig | None = None) -> None:
        self.physics = physics or PhysicsConfig()
        self.client = pb.connect(pb.DIRECT)
        self.data_path = pybullet_data.getDataPath()
        pb.setAdditionalSearchPath(self.data_path, physicsClientId=self.client)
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
    def load_urdf(self, name: str, position: Sequence[float] = (0, 0, 0),
                  quaternion: Sequence[float] = (0, 0, 0, 1), *, fixed: bool = False,
                  flags: int = 0) -> int:
        return pb.loadURDF(name, list(position), list(quaternion), useFixedBase=fixed,
                           flags=flags, physicsClientId=self.client)

    def add_compound(self, shapes: Sequence[Shape], *, mass: float = 0.0,
                     position: Sequence[float] = (0, 0, 0),
                     quaternion: Sequence[float] = (0, 0, 0, 1),
                     rgba: Sequence[float] = (0.7, 0.7, 0.7, 1.0),
                     inertia_shift: Sequence[float] | None = None) -> int:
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

    def _create(self, mass, col, vis, position, quaternion, inertia_shift) -> int:
        shift = list(inertia_shift) if inertia_shift is not None else [0, 0, 0]
        body = pb.createMultiBody(mass, col, vis, list(position), list(quaternion),
                                  baseInertialFramePosition=shift, physicsClientId=self.client)
        if inertia_shift is not None:
            self._com[body] = np.asarray(shift, dtype=np.float64)
        return body

    def add_convex(self, vertices: np.ndarray, faces: np.ndarray, *, mass: float,
                   rgba: Sequence[float] = (0.7, 0.7, 0.7, 1.0),
                   inertia_shift: Sequence[float] | None = None) -> int:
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

    def set_pose(self, body: int, position: Sequence[float],
                 quaternion: Sequence[float]) -> None:
        """Place the body frame (not the inertial frame) and zero its velocity."""
        pos = np.asarray(position, dtype=np.float64)
        if body in self._com:
            pos = pos + _rotate(quaternion, self._com[body])
        pb.resetBasePositionAndOrientation(body, pos.tolist(), list(quaternion),
                                           physicsClientId=self.client)
        pb.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)

    def pose(self, body: int) -> np.ndarray:
        """(7,) [x, y, z, qx, qy, qz, qw] of the body frame, world."""
        p, q = pb.getBasePositionAndOrientation(body, physicsClientId=self.client)
        out = np.array((*p, *q), dtype=np.float64)
        if body in self._com:
            out[:3] -= _rotate(q, self._com[body])
        return out

    def velocity(self, body: int) -> np.ndarray:
        """(6,) linear then angular velocity, world."""
        v, w = pb.getBaseVelocity(body, physicsClientId=self.client)
        return np.array((*v, *w), dtype=np.float64)

    def set_dynamics(self, body: int, link: int = -1, **kwargs: float) -> None:
        pb.changeDynamics(body, link, physicsClientId=self.client, **kwargs)

    def set_collision(self, body_a: int, link_a: int, body_b: int, link_b: int,
                      enable: bool) -> None:
        pb.setCollisionFilterPair(body_a, body_b, link_a, link_b, int(enable),
                                  physicsClientId=self.client)

    # -- stepping and queries --------------------------------------------------------------
    def step(self) -> None:
        pb.stepSimulation(physicsClientId=self.client)

    def contacts(self, body_a: int, body_b: int, link_a: int | None = None,
                 link_b: int | None = None) -> ContactSummary:
        kw = {}
        if link_a is not None:
            kw["linkIndexA"] = link_a
        if link_b is not None:
            kw["linkIndexB"] = link_b
        cps = pb.getContactPoints(body_a, body_b, physicsClientId=self.client, **kw)
        return _summary(cps)

    def closest(self, body_a: int, body_b: int, distance: float,
                link_a: int | None = None, link_b: int | None = None) -> ContactSummary:
        """Pairs of points closer than ``distance`` (m), also without contact."""
        kw = {}
        if link_a is not None:
            kw["linkIndexA"] = link_a
        if link_b is not None:
            kw["linkIndexB"] = link_b
        cps = pb.getClosestPoints(body_a, body_b, distance, physicsClientId=self.client, **kw)
        return _summary(cps)

    def save(self) -> int:
        """In-memory snapshot (includes Bullet's contact cache, so a restore is bit exact)."""
        return pb.saveState(physicsClientId=self.client)

    def restore(self, state_id: int) -> None:
        pb.restoreState(stateId=state_id, physicsClientId=self.client)

    def discard(self, state_id: int) -> None:
        pb.removeState(state_id, physicsClientId=self.client)

    def discard_quietly(self, state_id: int) -> None:
        """:meth:`discard`, doing nothing once the client is closed (for finalizers)."""
        if self.client is not None and pb.isConnected(physicsClientId=self.client):
            pb.removeState(state_id, physicsClientId=self.client)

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
    m = np.asarray(pb.getMatrixFromQuaternion(list(q)), dtype=np.float64).reshape(3, 3)
    return m @ v


def _summary(cps: Sequence) -> ContactSummary:
    if not cps:
        z = np.zeros((0, 3))
        return ContactSummary(z, z.copy(), z.copy(), np.zeros(0), np.zeros(0))
    a = np.array([c[5] for c in cps], dtype=np.float64)
    b = np.array([c[6] for c in cps], dtype=np.float64)
    n = np.array([c[7] for c in cps], dtype=np.float64)
    d = np.array([c[8] for c in cps], dtype=np.float64)
    f = np.array([c[9] for c in cps], dtype=np.float64)
    return ContactSummary(a, b, n, f, d)


__all__ = ["ContactSummary", "PhysicsConfig", "Shape", "World"]
