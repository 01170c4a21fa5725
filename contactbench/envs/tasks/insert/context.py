"""Insert-v0 contexts: thesis Tables 7.4 (train / test) and 7.5 (perturbations)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contactbench.envs.context import Normal, Uniform, uniform


@dataclass(frozen=True)
class InsertContext:
    """One Insert episode's setup c (Table 7.4), world frame.

    Attributes
    ----------
    geometry
        IndustReal peg/socket key, e.g. ``"rect_16"``.
    socket_pose : (7,) socket frame (origin at its bottom centre, +z up the hole)
    socket_friction, peg_friction
        Lateral friction coefficients.
    peg_start : (7,) initial peg pose in the socket frame (tip origin, +z along the peg)
    peg_in_hand : (7,) peg pose in the grasp frame
    peg_mass
        kg.
    """

    geometry: str
    socket_pose: np.ndarray
    socket_friction: float
    peg_friction: float
    peg_start: np.ndarray
    peg_in_hand: np.ndarray
    peg_mass: float

    @property
    def variant(self) -> str:
        return self.geometry


@dataclass(frozen=True)
class InsertDistributions:
    """Table 7.4 (train / test) and Table 7.5 (narrow / wide), SI units.

    Table 7.4's socket position for training lists two intervals; we read
    them as x in [-0.10, 0.10] and y in [0.00, 0.05] with z = 0, relative to
    the workspace centre 0.55 m in front of the robot. Peg position is the
    initial tip offset above the pre-insertion point, added to a 10 mm
    clearance. The peg's perturbation is its observed pose in the hand: the
    robot knows its own pose, so an error in the peg's observed position is
    an in-hand error. Rotations are moment vectors; friction perturbations
    add, the multipliers of Table 7.4 scale IndustReal's 0.5 and 1.0.
    """

    socket_position: dict[str, Uniform]
    socket_rotation: dict[str, Normal]
    socket_friction: dict[str, Uniform]
    peg_position: dict[str, Uniform]
    peg_rotation: dict[str, Normal]
    peg_friction: dict[str, Uniform]
    psi_position: dict[str, Uniform]
    psi_rotation: dict[str, Normal]
    psi_friction: dict[str, Normal]




def _n(std, dim=3):
    return Normal((0.0,) * dim, (std,) * dim)


MM = 1e-3
DISTRIBUTIONS = InsertDistributions(
    socket_position={"train": uniform((-0.10, 0.10), (0.00, 0.05), (0.0, 0.0)),
                     "test": uniform((-0.10, 0.20), (-0.20, 0.20), (0.00, 0.10))},
    socket_rotation={"train": _n(0.05), "test": _n(0.10)},
    socket_friction={"train": uniform((0.8, 1.2)), "test": uniform((0.6, 1.4))},
    peg_position={"train": uniform((-0.01, 0.01), (-0.01, 0.01), (0.00, 0.01)),
                  "test": uniform((-0.05, 0.05), (-0.05, 0.05), (0.00, 0.05))},
    peg_rotation={"train": _n(0.05), "test": _n(0.10)},
    peg_friction={"train": uniform((0.9, 1.1)), "test": uniform((0.8, 1.2))},
    psi_position={"narrow": uniform((-0.5 * MM, 0.5 * MM), (-0.5 * MM, 0.5 * MM), (0.0, 0.5 * MM)),
                  "wide": uniform((-1.0 * MM, 1.0 * MM), (-1.0 * MM, 1.0 * MM), (0.0, 1.0 * MM))},
    psi_rotation={"narrow": _n(0.001), "wide": _n(0.01)},
    psi_friction={"narrow": _n(0.03, 1), "wide": _n(0.08, 1)},
)
WORKSPACE_CENTRE = np.array([0.0, 0.0, 0.0])
