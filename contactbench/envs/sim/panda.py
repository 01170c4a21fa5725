"""Franka Panda (pybullet_data) with a task-space impedance controller.

The controller (thesis section 7.3.2, "tracked by a task-space impedance
controller") renders a spring-damper at the grasp frame between the fingers:

    F = K e + D (v_d - v),   tau = J^T F + g(q) + N^T tau_null,

with e the pose error to the target (position, then 2 sign(w) vec(q_t q^-1)
for the rotation), v = J qdot, D = 2 zeta sqrt(K diag(Lambda)) per axis
(Lambda the operational-space inertia), and a null-space pull to the home
posture. J, Lambda and g are refreshed once per control step; e and v every
physics step.
"""

from __future__ import annotations

import hashlib
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from contactbench.envs.sim.backend import Link, SimBackend
from contactbench.geometry.transforms import quat_matrix
from contactbench.paths import home

ARM_JOINTS = (0, 1, 2, 3, 4, 5, 6)
FINGER_JOINTS = (9, 10)
HAND_JOINT = 8  # fixed joint link8 -> hand: the wrist force/torque sensor
EE_LINK = 11  # panda_grasptarget: between the fingertips
LINKS = {"link1": 0, "hand": HAND_JOINT, "left_finger": 9, "right_finger": 10, "grasp": EE_LINK}
"""The parts a task may name (``Panda.link``)."""
HOME_Q = (0.0, -0.2, 0.0, -2.3, 0.0, 2.1, 0.785)
Q_LOWER = (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973)
Q_UPPER = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973)
TORQUE_LIMITS = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])


# Finger collision pads, finger-link frame: 18 mm wide, 8 mm thick, the last
# 20 mm of the finger (z 0.035-0.055; the tip is at 0.056), inner face 1.1 mm
# inside the link origin, where pybullet_data's finger hull touches a grasped
# part (measured). A box pad against a box or cylinder costs a third of the
# hull's convex-convex contact per physics step (272 -> 96 us with a grasped
# peg, measured) and gives a flat, known grasp surface.
PAD_SIZE = (0.018, 0.008, 0.020)
PAD_CENTRE_Z = 0.045
PAD_INSET = 0.0011
FINGER_Z, EE_Z = 0.0584, 0.105  # finger joints and grasp frame along the hand's z (URDF)
PAD_TIP = FINGER_Z + PAD_CENTRE_Z + PAD_SIZE[2] / 2 - EE_Z
"""Pad tips beyond the grasp frame along its z, m (8.4 mm)."""


def _pad_collision(sign: int) -> str:
    y = sign * (PAD_SIZE[1] / 2 - PAD_INSET)
    sx, sy, sz = PAD_SIZE
    return (f'<collision><origin rpy="0 0 0" xyz="0 {y:.6f} {PAD_CENTRE_Z}"/>'
            f'<geometry><box size="{sx} {sy} {sz}"/></geometry></collision>')


def panda_urdf(data_path: str) -> str:
    """pybullet_data's Panda with box finger pads (written once to the cache)."""
    src = Path(data_path) / "franka_panda" / "panda.urdf"
    text = src.read_text()
    text = text.replace("package://meshes/", str(src.parent / "meshes") + "/")
    for link, sign in (("panda_leftfinger", 1), ("panda_rightfinger", -1)):
        pattern = rf'(<link name="{link}">.*?)<collision>.*?</collision>'
        text = re.sub(pattern, lambda m, s=sign: m.group(1) + _pad_collision(s), text,
                      count=1, flags=re.S)
    digest = hashlib.sha1(text.encode()).hexdigest()[:12]
    out = home() / "urdf" / f"panda_pads_{digest}.urdf"
    if not out.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        tmp.replace(out)  # atomic: parallel envs may write at once
    return str(out)


@dataclass(frozen=True)
class ImpedanceGains:
    """Task-space stiffness and damping.

    Attributes
    ----------
    stiffness : (6,) N/m for x, y, z, then N m/rad for the three rotations.
        IndustReal's task-space gains (1000 N/m, 50 N m/rad), which the
        thesis' Insert task inherits.
    damping_ratio
        zeta; 1 is critical damping of each axis' own inertia.
    null_stiffness, null_damping
        Joint-space pull towards the home posture, N m/rad and N m s/rad.
    """

    stiffness: tuple[float, ...] = (1000.0, 1000.0, 1000.0, 50.0, 50.0, 50.0)
    damping_ratio: float = 1.0
    null_stiffness: float = 10.0
    null_damping: float = 1.0

    def __post_init__(self) -> None:
        if len(self.stiffness) != 6 or min(self.stiffness) <= 0 or self.damping_ratio < 0:
            raise ValueError("stiffness must be 6 positive numbers and damping_ratio >= 0; "
                             f"got {self.stiffness!r}, {self.damping_ratio!r}")


def wrench_in_frame(forces: np.ndarray, points: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Total wrench (6,) of point forces, in ``frame`` (7,) and about its origin.

    Parameters
    ----------
    forces, points : (M, 3) world forces and where they act
    frame : (7,) pose
    """
    r = quat_matrix(frame[3:])
    f = forces.sum(axis=0) if len(forces) else np.zeros(3)
    tau = np.cross(points - frame[:3], forces).sum(axis=0) if len(forces) else np.zeros(3)
    return np.r_[r.T @ f, r.T @ tau]


@njit(cache=True)
def _torque_map(lin, ang, mass, target_twist, stiffness, posture, zeta, null_k, null_d):
    """(A, C, N_k, b) of tau - g = A e - C qd - N_k q + b for one control step."""
    jac = np.empty((6, 7))
    jac[:3] = lin[:, :7]
    jac[3:] = ang[:, :7]
    minv = np.linalg.inv(np.ascontiguousarray(mass[:7, :7]))
    lam = np.linalg.inv(jac @ minv @ jac.T + 1e-6 * np.eye(6))
    damping = np.empty(6)
    for i in range(6):
        damping[i] = 2.0 * zeta * np.sqrt(stiffness[i] * max(lam[i, i], 1e-4))
    null_t = np.eye(7) - jac.T @ (lam @ jac @ minv)  # dynamically consistent N^T
    jt_d = jac.T * damping
    n_k = null_k * null_t
    return (np.ascontiguousarray(jac.T * stiffness), jt_d @ jac + null_d * null_t, n_k,
            jt_d @ target_twist + n_k @ posture)


@njit(cache=True)
def _torques(a, c, n_k, b, limits, q, qd, ee_pos, ee_quat, target_pos, target_quat):
    """tau - g (7,), clipped to the limits, for one physics step."""
    x, y, z, w = ee_quat[0], ee_quat[1], ee_quat[2], ee_quat[3]
    tx, ty, tz, tw = target_quat[0], target_quat[1], target_quat[2], target_quat[3]
    # Rotation error from q_t q^-1: 2 sign(w) vec, exact to second order in
    # the angle, which stays small under impedance.
    ex = tw * -x + tx * w + ty * -z - tz * -y
    ey = tw * -y - tx * -z + ty * w + tz * -x
    ez = tw * -z + tx * -y - ty * -x + tz * w
    ew = tw * w + tx * x + ty * y + tz * z
    sgn = 2.0 if ew >= 0 else -2.0
    err = np.empty(6)
    for i in range(3):
        err[i] = target_pos[i] - ee_pos[i]
    err[3], err[4], err[5] = sgn * ex, sgn * ey, sgn * ez
    tau = a @ err - c @ qd - n_k @ q + b
    for i in range(7):
        tau[i] = min(max(tau[i], -limits[i]), limits[i])
    return tau


class Panda:
    """A fixed-base Panda in a simulated scene, torque-controlled through impedance.

    Parameters
    ----------
    world
        The scene (any :class:`~contactbench.envs.sim.backend.SimBackend`).
    base_position : (3,) world position of the robot base.
    gains
        Impedance gains.
    """

    dof = len(ARM_JOINTS) + len(FINGER_JOINTS)
    max_opening = 0.08  # m between the fingers (0.04 per finger joint, URDF)

    def __init__(self, world: SimBackend, base_position=(0.0, 0.0, 0.0),
                 gains: ImpedanceGains | None = None, *, data_path: str | None = None) -> None:
        from contactbench.envs.sim.bullet import DATA_PATH

        self.world = world
        self.gains = gains or ImpedanceGains()
        self.body = world.load_urdf(panda_urdf(data_path or DATA_PATH), base_position,
                                    fixed=True, inertia_from_file=True)
        self._ee = Link(self.body, EE_LINK)
        self.stiffness = np.asarray(self.gains.stiffness, dtype=np.float64)
        self.home = np.asarray(HOME_Q, dtype=np.float64)
        self.posture = self.home.copy()
        world.enable_joint_sensor(self.body, HAND_JOINT)
        for name in ("left_finger", "right_finger"):
            world.set_friction(self.link(name), 1.0, spinning=0.001)
        self._arm = list(ARM_JOINTS)
        self._all_joints = list(ARM_JOINTS + FINGER_JOINTS)
        self._target_pos = np.zeros(3)
        self._target_quat = np.array([0.0, 0.0, 0.0, 1.0])
        self._target_twist = np.zeros(6)
        self._a = np.zeros((7, 6))
        self._c = np.zeros((7, 7))
        self._n_k = np.zeros((7, 7))
        self._b = np.zeros(7)
        self._gravity = np.zeros(7)
        self._finger_q = np.zeros(2)
        self.finger_force = 40.0
        self.finger_target = 0.0
        self.last_torque = np.zeros(7)

    @property
    def arms(self) -> tuple[Panda]:
        """The arms an env dispatches twists to: this one.

        Two arms: :class:`~contactbench.envs.sim.bimanual.Bimanual`.
        """
        return (self,)

    def link(self, name: str) -> Link:
        """A named part (:data:`LINKS`) for the backend's queries."""
        try:
            return Link(self.body, LINKS[name])
        except KeyError:
            raise ValueError(f"the Panda has no link {name!r}; pass one of {sorted(LINKS)}"
                             ) from None

    # -- state ---------------------------------------------------------------------------
    def reset(self, q: np.ndarray, finger_width: float) -> None:
        """Joint positions (7,), gripper opening (m, both fingers), zero velocity.

        ``q`` also becomes the null-space posture: pulling towards the home
        posture from a far-off start (a fingertip at table height) leaked
        through the projector into a 1 cm task-space error (measured).
        """
        w = self.world
        w.reset_joints(self.body, ARM_JOINTS, q)
        w.reset_joints(self.body, FINGER_JOINTS, [finger_width / 2] * len(FINGER_JOINTS))
        w.release_joint_motors(self.body, ARM_JOINTS)
        self.finger_target = finger_width / 2
        self.last_torque = np.zeros(7)
        self.posture = np.asarray(q, dtype=np.float64).copy()

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions (9,) and velocities (9,): 7 arm joints, then the two fingers."""
        return self.world.joint_states(self.body, self._all_joints)

    def ee_pose(self) -> np.ndarray:
        """(7,) grasp-frame pose, world."""
        return self.world.link_pose(self._ee)

    def ee_twist(self) -> np.ndarray:
        """(6,) grasp-frame linear and angular velocity, world."""
        return self.world.link_velocity(self._ee)

    def ik(self, pose: np.ndarray, rest: np.ndarray | None = None, *,
           iterations: int = 200, tol: float = 1e-6) -> np.ndarray:
        """Arm joint positions (7,) placing the grasp frame at ``pose`` (7,).

        Damped least squares on pybullet's exact Jacobian, from ``rest``
        (default home) with a null-space pull back towards it, until the
        grasp frame is within ``tol`` (m and rad). pybullet's own IK stopped
        1 mm to 3 cm away for poses near the table (measured). The arm is left
        at the answer: use it to set up, not mid-episode.
        """
        rest = self.home if rest is None else np.asarray(rest, dtype=np.float64)
        target = np.asarray(pose, dtype=np.float64)
        t_rot = quat_matrix(target[3:])
        q = rest.copy()
        lo, hi = np.asarray(Q_LOWER), np.asarray(Q_UPPER)
        for _ in range(iterations):
            self.world.reset_joints(self.body, ARM_JOINTS, q)
            ee = self.ee_pose()
            rot = quat_matrix(ee[3:])
            d = t_rot @ rot.T
            w = d[[2, 0, 1], [1, 2, 0]] - d[[1, 2, 0], [2, 0, 1]]
            err = np.r_[target[:3] - ee[:3], 0.5 * w]
            if np.linalg.norm(err) < tol:
                break
            ql = [*q.tolist(), *self.finger_positions()]
            lin, ang = self.world.jacobian(self._ee, ql)
            jac = np.vstack((lin[:, :7], ang[:, :7]))
            pinv = jac.T @ np.linalg.inv(jac @ jac.T + 1e-6 * np.eye(6))
            dq = pinv @ err + (np.eye(7) - pinv @ jac) @ (0.1 * (rest - q))
            q = np.clip(q + dq, lo, hi)
        return q

    def finger_positions(self) -> list[float]:
        return self.world.joint_states(self.body, FINGER_JOINTS)[0].tolist()

    # -- control -------------------------------------------------------------------------
    def set_target(self, pose: np.ndarray, twist: np.ndarray | None = None) -> None:
        """Impedance set-point: (7,) grasp-frame pose and (6,) its world twist.

        The twist feeds the damper forward (F = K e + D (v_d - v)); without
        it a 0.1 m/s target lags by about 2 cm at these gains (measured).
        """
        self._target_pos = np.asarray(pose[:3], dtype=np.float64)
        self._target_quat = np.array(pose[3:], dtype=np.float64)
        self._target_twist = np.zeros(6) if twist is None else np.asarray(twist, np.float64)

    def update_model(self) -> None:
        """Refresh J, Lambda, g(q) and the torque map for this control step.

        Within a control step the torque is affine in the per-physics-step
        measurements: tau = A e - C qd - N_k q + b, with e the pose error.
        Folding J, K, D and the null-space projector into A, C, N_k and b
        here (compiled, :func:`_torque_map`) leaves three small mat-vecs per
        physics step.
        """
        q, _ = self.joint_state()
        ql = q.tolist()
        w = self.world
        lin, ang = w.jacobian(self._ee, ql)
        mass = w.mass_matrix(self.body, ql)
        self._gravity = w.inverse_dynamics(self.body, ql)[:7]
        g = self.gains
        self._a, self._c, self._n_k, self._b = _torque_map(
            lin, ang, mass, self._target_twist, self.stiffness,
            self.posture, g.damping_ratio, g.null_stiffness, g.null_damping)

    def apply_torques(self) -> np.ndarray:
        """Send the impedance torques for this physics step; returns tau - g (7,)."""
        w = self.world
        q, qd = w.joint_states(self.body, self._arm)
        ee = w.link_pose(self._ee)
        tau = _torques(self._a, self._c, self._n_k, self._b, TORQUE_LIMITS, q, qd, ee[:3],
                       ee[3:], self._target_pos, self._target_quat)
        w.set_joint_torques(self.body, self._arm, (tau + self._gravity).tolist())
        self.last_torque = tau
        return tau

    def hold(self, control_steps: int) -> None:
        """Track the current set-point for ``control_steps`` (settling after a reset)."""
        for _ in range(control_steps):
            self.update_model()
            for _ in range(self.world.physics.substeps):
                self.apply_torques()
                self.world.step()

    def command_gripper(self, width: float, force: float | None = None) -> None:
        """Position-controlled fingers closing to ``width`` (m) with at most ``force`` N each."""
        self.finger_target = width / 2
        if force is not None:
            self.finger_force = force
        self.world.set_joint_targets(self.body, FINGER_JOINTS, [self.finger_target] * 2,
                                     [self.finger_force] * 2)

    # -- sensing -------------------------------------------------------------------------
    def wrist_wrench(self) -> np.ndarray:
        """(6,) reaction force and torque at the hand joint (the wrist sensor), joint frame."""
        return self.world.joint_reaction(self.body, HAND_JOINT)

    def finger_wrench(self, finger: str, other, ee: np.ndarray) -> np.ndarray:
        """(6,) force and torque that body ``other`` exerts on a finger (``"left_finger"``, ...).

        Expressed in the grasp frame ``ee`` (7,), torque about its origin.
        """
        c = self.world.contacts(self.link(finger), other)
        return wrench_in_frame(c.forces, c.points_a, ee)


__all__ = ["HOME_Q", "LINKS", "ImpedanceGains", "Panda", "wrench_in_frame"]
