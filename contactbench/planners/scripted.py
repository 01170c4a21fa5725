"""The scripted insertion controller of thesis section 7.4.1.

"It moves to a pre-insertion pose above the socket, waits for the arm to
stop, then inserts straight down." The controller is a small state machine
that turns the observed context into set-point twists; it never touches a
simulator. The Insert env runs it in a separate nominal simulation of the
observed context to record the nominal trajectory.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from contactbench.geometry.transforms import matrix_pose


@dataclass(frozen=True)
class InsertionScript:
    """Timing and geometry of the scripted insertion.

    Attributes
    ----------
    pre_insert_height
        Peg tip above the socket top at the pre-insertion pose, m.
    approach_speed, approach_angular_speed
        Peak set-point speeds of the minimum-jerk approach, m/s and rad/s.
    stop_speed
        The arm counts as stopped below this end-effector speed, m/s.
    align_tolerance
        While waiting, the set-point is nudged until the peg tip is within
        this distance of the socket axis point, m. The impedance's static
        error under the peg's weight is about 1 mm (1 N at 1000 N/m), more
        than every IndustReal clearance, so the script corrects for it, as
        any working insertion script must.
    align_gain
        Fraction of the peg's pose error corrected per control step.
    max_wait_s
        Longest wait for the arm to stop, s.
    insert_speed
        Set-point speed straight down the socket axis, m/s.
    overshoot
        The set-point goes this far below the hole floor so the impedance
        presses the peg onto it (2 N at 1000 N/m; 5 N pushed the 8 mm pegs
        0.75 mm into the floor at 250 Hz, measured), m.
    hold_s
        Hold at the end, s.
    """

    pre_insert_height: float = 0.005
    approach_speed: float = 0.05
    approach_angular_speed: float = 0.5
    stop_speed: float = 3e-4
    align_tolerance: float = 2e-5
    align_gain: float = 1.0
    max_wait_s: float = 2.0
    insert_speed: float = 0.02
    overshoot: float = 0.002
    hold_s: float = 0.2

    def __post_init__(self) -> None:
        vals = (self.approach_speed, self.approach_angular_speed, self.stop_speed,
                self.insert_speed)
        if min(vals) <= 0 or min(self.pre_insert_height, self.max_wait_s, self.overshoot,
                                 self.hold_s) < 0:
            raise ValueError("speeds must be > 0 and heights / times >= 0")


class Phase(Enum):
    APPROACH = "approach"
    WAIT = "wait"
    INSERT = "insert"
    HOLD = "hold"
    DONE = "done"


def min_jerk(s: float) -> float:
    """Minimum-jerk progress h(s) = 10 s^3 - 15 s^4 + 6 s^5 for s clipped to [0, 1]."""
    s = min(max(s, 0.0), 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def _pose_matrix(p: np.ndarray) -> np.ndarray:
    # scipy's matrix (it normalises q), not transforms.pose_matrix: the two differ in the
    # last bits, and Insert rollouts must replay their recordings bit for bit.
    t = np.eye(4)
    t[:3, :3] = Rotation.from_quat(p[3:]).as_matrix()
    t[:3, 3] = p[:3]
    return t


def pre_insertion_pose(socket_pose: np.ndarray, peg_in_hand: np.ndarray, hole_top: float,
                       height: float, peg_pose: np.ndarray, symmetry: int
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Grasp-frame pose (7,) that puts the peg on the socket axis, ``height`` above its top.

    Parameters
    ----------
    socket_pose : (7,) socket frame (origin at its bottom, +z up the hole), world
    peg_in_hand : (7,) peg frame (origin at its tip, +z along the peg) in the grasp frame
    hole_top
        Height of the socket top in its frame, m.
    height
        Tip clearance above the top, m.
    peg_pose : (7,) current peg pose, world: its spin about the axis is kept,
        rounded to the nearest of ``symmetry`` equivalent spins (4 for a
        square peg; 0 keeps the spin of a round one).

    Returns
    -------
    ee : (7,) grasp-frame pose, world
    peg : (7,) the peg pose it aims at, world
    """
    ts = _pose_matrix(socket_pose)
    rel = np.linalg.inv(ts) @ _pose_matrix(peg_pose)
    spin = float(np.arctan2(rel[1, 0], rel[0, 0]))
    if symmetry:
        step = 2 * np.pi / symmetry
        spin = step * round(spin / step)
    target = np.eye(4)
    target[:3, :3] = Rotation.from_euler("z", spin).as_matrix()
    target[2, 3] = hole_top + height
    peg = ts @ target
    return matrix_pose(peg @ np.linalg.inv(_pose_matrix(peg_in_hand))), matrix_pose(peg)


class ScriptedInsertion:
    """State machine producing one set-point twist per control step.

    Parameters
    ----------
    script
        Timing.
    start : (7,) initial set-point (the grasp frame at reset), world
    pre_insert : (7,) grasp-frame pre-insertion pose, world (see
        :func:`pre_insertion_pose`)
    peg_target : (7,) the peg pose that ``pre_insert`` aims at, world
    axis : (3,) unit socket axis (+z of the socket), world
    depth
        Distance from the pre-insertion set-point down to the hole floor, m.
    dt
        Control period, s.
    """

    def __init__(self, script: InsertionScript, start: np.ndarray, pre_insert: np.ndarray,
                 peg_target: np.ndarray, axis: np.ndarray, depth: float, dt: float) -> None:
        self.script, self.dt = script, dt
        self.peg_target = _pose_matrix(np.asarray(peg_target, float))
        self.start, self.pre_insert = np.asarray(start, float), np.asarray(pre_insert, float)
        self.axis = np.asarray(axis, float) / np.linalg.norm(axis)
        dist = float(np.linalg.norm(self.pre_insert[:3] - self.start[:3]))
        angle = float((Rotation.from_quat(self.pre_insert[3:])
                       * Rotation.from_quat(self.start[3:]).inv()).magnitude())
        # A minimum-jerk profile peaks at 1.875x its mean speed.
        duration = 1.875 * max(dist / script.approach_speed,
                               angle / script.approach_angular_speed, 2 * dt)
        self.n_approach = int(np.ceil(duration / dt))
        self._slerp = Slerp([0.0, 1.0], Rotation.from_quat([self.start[3:], self.pre_insert[3:]]))
        self.n_insert = int(np.ceil((depth + script.overshoot) / (script.insert_speed * dt)))
        self.insert_length = depth + script.overshoot
        self.n_wait_max = round(script.max_wait_s / dt)
        self.n_hold = round(script.hold_s / dt)
        self.phase = Phase.APPROACH
        self._k = 0

    def _waypoint(self, s: float) -> np.ndarray:
        h = min_jerk(s)
        pos = self.start[:3] + h * (self.pre_insert[:3] - self.start[:3])
        return np.r_[pos, self._slerp([h]).as_quat()[0]]

    def _align(self, peg_pose: np.ndarray) -> float:
        """Nudge the pre-insertion set-point by part of the peg's pose error; returns the error."""
        err = self.peg_target @ np.linalg.inv(_pose_matrix(peg_pose))
        rot = Rotation.from_matrix(err[:3, :3]).as_rotvec() * self.script.align_gain
        tip = peg_pose[:3]
        step = np.eye(4)
        step[:3, :3] = Rotation.from_rotvec(rot).as_matrix()
        # Rotate about the peg tip, then translate by the tip's remaining error.
        step[:3, 3] = tip - step[:3, :3] @ tip + self.script.align_gain * (
            self.peg_target[:3, 3] - tip)
        self.pre_insert = matrix_pose(step @ _pose_matrix(self.pre_insert))
        return float(np.linalg.norm(self.peg_target[:3, 3] - tip))

    def target(self, ee_speed: float, peg_pose: np.ndarray) -> np.ndarray | None:
        """Next set-point pose (7,), or None when the script has finished.

        Parameters
        ----------
        ee_speed
            Current end-effector speed, m/s (ends the wait phase).
        peg_pose : (7,) current peg pose, world (aligns it while waiting)
        """
        k = self._k
        self._k += 1
        if self.phase is Phase.APPROACH:
            if k + 1 >= self.n_approach:
                self.phase, self._k = Phase.WAIT, 0
            return self._waypoint((k + 1) / self.n_approach)
        if self.phase is Phase.WAIT:
            # Correct only once the arm has stopped: correcting a moving arm
            # feeds its lag back and oscillates (measured at 0.3 per step).
            if ee_speed < self.script.stop_speed:
                error = self._align(np.asarray(peg_pose, float))
                if error < self.script.align_tolerance:
                    self.phase, self._k = Phase.INSERT, 0
            if k >= self.n_wait_max:
                self.phase, self._k = Phase.INSERT, 0
            return self.pre_insert.copy()
        if self.phase is Phase.INSERT:
            s = min((k + 1) / self.n_insert, 1.0)
            if k + 1 >= self.n_insert:
                self.phase, self._k = Phase.HOLD, 0
            out = self.pre_insert.copy()
            out[:3] -= self.axis * (s * self.insert_length)
            return out
        if self.phase is Phase.HOLD:
            if k + 1 >= self.n_hold:
                self.phase = Phase.DONE
            out = self.pre_insert.copy()
            out[:3] -= self.axis * self.insert_length
            return out
        return None


__all__ = ["InsertionScript", "Phase", "ScriptedInsertion", "min_jerk", "pre_insertion_pose"]
