"""The simulation seam: what a task may ask of a physics engine.

Tasks and robots talk to a :class:`SimBackend`, never to an engine's own
names or numeric ids. Bodies are opaque :data:`Body` handles returned by the
backend; a robot's parts are :class:`Link` handles it hands out by name.
The interface is per-world (one scene); a batched GPU backend implements it
per sub-scene, with the same calls. pybullet is the reference implementation
(:mod:`contactbench.envs.sim.pybullet`).

Rates (:class:`PhysicsConfig`): physics at 250 Hz, 5 substeps per 50 Hz
control step. A 15.957 mm box peg enters a 16.2182 mm socket (0.13 mm per
side) at 240, 500 and 1000 Hz; at 250 Hz all six IndustReal pairs insert,
the explicit task-space damping stays stable (omega dt < 0.1 for the gains
of :class:`~contactbench.envs.sim.panda.ImpedanceGains`), and half the
physics steps of 500 Hz leave the budget for the throughput benchmark.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NewType, Protocol, runtime_checkable

import numpy as np

Body = NewType("Body", int)
"""An opaque body handle from :meth:`SimBackend.add_compound` and friends."""


@dataclass(frozen=True)
class Link:
    """One link of an articulated body (a robot's finger, its base, ...).

    Robots hand these out by name (e.g. ``robot.link("left_finger")``);
    tasks pass them where a body is expected, never build them.
    """

    body: Body
    index: int


BodyOrLink = Body | Link
StateHandle = NewType("StateHandle", int)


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
    forces : (M, 3) float64, N, on a: normal plus both friction directions
    """

    points_a: np.ndarray
    points_b: np.ndarray
    normals: np.ndarray
    normal_forces: np.ndarray
    distances: np.ndarray
    forces: np.ndarray

    @property
    def penetration(self) -> float:
        """Deepest penetration, m (0 when nothing overlaps)."""
        return float(max(0.0, -self.distances.min())) if len(self.distances) else 0.0


@runtime_checkable
class SimBackend(Protocol):
    """One simulated scene. Poses are (7,) [x, y, z, qx, qy, qz, qw], world frame, SI units.

    Rigid bodies
        :meth:`add_compound` (boxes and cylinders), :meth:`add_convex`
        (a convex hull), :meth:`load_urdf` (articulated);
        :meth:`set_pose`, :meth:`pose`, :meth:`velocity`,
        :meth:`set_friction`, :meth:`set_mass`, :meth:`set_collision`.
    Articulations
        :meth:`joint_states`, :meth:`reset_joints`, :meth:`set_joint_torques`,
        :meth:`set_joint_targets`, :meth:`release_joint_motors`,
        :meth:`link_pose`, :meth:`link_velocity`, :meth:`jacobian`,
        :meth:`mass_matrix`, :meth:`inverse_dynamics`,
        :meth:`enable_joint_sensor`, :meth:`joint_reaction`.
    Queries
        :meth:`contacts` (with per-point force vectors), :meth:`closest`.
    Time and state
        :meth:`step`, :meth:`save`, :meth:`restore`, :meth:`discard`.
    Output
        :meth:`render`.
    """

    physics: PhysicsConfig

    def add_compound(self, shapes: Sequence[Shape], *, mass: float = 0.0,
                     position: Sequence[float] = (0, 0, 0),
                     quaternion: Sequence[float] = (0, 0, 0, 1),
                     rgba: Sequence[float] = (0.7, 0.7, 0.7, 1.0),
                     inertia_shift: Sequence[float] | None = None) -> Body: ...

    def add_convex(self, vertices: np.ndarray, faces: np.ndarray, *, mass: float,
                   rgba: Sequence[float] = (0.7, 0.7, 0.7, 1.0),
                   inertia_shift: Sequence[float] | None = None) -> Body: ...

    def load_urdf(self, path: str, position: Sequence[float] = (0, 0, 0),
                  quaternion: Sequence[float] = (0, 0, 0, 1), *, fixed: bool = False,
                  inertia_from_file: bool = False) -> Body: ...

    def set_pose(self, body: Body, position: Sequence[float],
                 quaternion: Sequence[float]) -> None: ...

    def pose(self, body: Body) -> np.ndarray: ...

    def velocity(self, body: Body) -> np.ndarray: ...

    def set_friction(self, part: BodyOrLink, lateral: float,
                     spinning: float | None = None) -> None: ...

    def set_mass(self, body: Body, mass: float,
                 inertia: Sequence[float] | None = None) -> None: ...

    def set_collision(self, a: BodyOrLink, b: BodyOrLink, enable: bool) -> None: ...

    def joint_states(self, body: Body, joints: Sequence[int]
                     ) -> tuple[np.ndarray, np.ndarray]: ...

    def reset_joints(self, body: Body, joints: Sequence[int],
                     positions: Sequence[float]) -> None: ...

    def release_joint_motors(self, body: Body, joints: Sequence[int]) -> None: ...

    def set_joint_torques(self, body: Body, joints: Sequence[int],
                          torques: Sequence[float]) -> None: ...

    def set_joint_targets(self, body: Body, joints: Sequence[int],
                          positions: Sequence[float], forces: Sequence[float]) -> None: ...

    def link_pose(self, link: Link) -> np.ndarray: ...

    def link_velocity(self, link: Link) -> np.ndarray: ...

    def jacobian(self, link: Link, q: Sequence[float]) -> tuple[np.ndarray, np.ndarray]: ...

    def mass_matrix(self, body: Body, q: Sequence[float]) -> np.ndarray: ...

    def inverse_dynamics(self, body: Body, q: Sequence[float]) -> np.ndarray: ...

    def enable_joint_sensor(self, body: Body, joint: int) -> None: ...

    def joint_reaction(self, body: Body, joint: int) -> np.ndarray: ...

    def contacts(self, a: BodyOrLink, b: BodyOrLink) -> ContactSummary: ...

    def closest(self, a: BodyOrLink, b: BodyOrLink, distance: float) -> ContactSummary: ...

    def step(self) -> None: ...

    def save(self) -> StateHandle: ...

    def restore(self, state: StateHandle) -> None: ...

    def discard(self, state: StateHandle) -> None: ...

    def discard_quietly(self, state: StateHandle) -> None: ...

    def render(self, width: int, height: int, target: Sequence[float], distance: float = 0.6,
               yaw: float = 50.0, pitch: float = -35.0) -> np.ndarray: ...

    def close(self) -> None: ...


__all__ = ["Body", "BodyOrLink", "ContactSummary", "Link", "PhysicsConfig", "Shape",
           "SimBackend", "StateHandle", "shapes_mesh"]
