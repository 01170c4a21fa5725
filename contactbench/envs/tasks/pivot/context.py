"""Pivot-v0 contexts: thesis Tables 7.4 (train / test) and 7.5 (perturbations)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contactbench.envs.context import Normal, Uniform, uniform

TABLE_FRICTION = 1.0


@dataclass(frozen=True)
class PivotContext:
    """One Pivot episode's setup c (Table 7.4), world frame.

    Attributes
    ----------
    object
        ``"peg"``, ``"box"`` or ``"bottle"``.
    block_pose : (7,) block frame: origin at the bottom of the face the object
        is pushed against, +x out of that face (towards the robot), +z up
    block_friction, object_friction
        pybullet lateral friction coefficients of the block and the object
        (pairs multiply; the table has 1.0).
    object_mass
        kg.
    object_offset
        The object's position along the block face (block y), m.
    """

    object: str
    block_pose: np.ndarray
    block_friction: float
    object_friction: float
    object_mass: float
    object_offset: float

    @property
    def variant(self) -> str:
        return self.object

    @property
    def mu_env(self) -> float:
        """The planner's one environment friction: the lower of table and block contacts."""
        return self.object_friction * min(TABLE_FRICTION, self.block_friction)


@dataclass(frozen=True)
class PivotDistributions:
    """Table 7.4 (train / test) and Table 7.5 (narrow / wide), SI units.

    Table 7.4's Pivot rows read as: object friction and mass multipliers
    (its "Peg" rows), block position (world x, y offsets), block rotation
    (only the yaw applies: the block stands on the table) and block
    friction multiplier. Table 7.5's Pivot rows are shifted by one row in the
    thesis (the block position row holds a mass-like N(1, 0.03)); read
    cyclically they are: block position U[[0, 5] x [-1, 1] x 0] mm, block
    rotation N(0, (0, 0, 0.001)), object position along the face
    U[-0.5, 0.5] mm, block friction N(0, 0.03) added, object mass
    multiplier N(1, 0.03) (narrow; wide doubles the ranges as listed).
    """

    object_friction: dict[str, Uniform]
    object_mass: dict[str, Uniform]
    block_position: dict[str, Uniform]
    block_yaw: dict[str, Normal]
    block_friction: dict[str, Uniform]
    psi_block_position: dict[str, Uniform]
    psi_block_yaw: dict[str, Normal]
    psi_object_offset: dict[str, Uniform]
    psi_block_friction: dict[str, Normal]
    psi_object_mass: dict[str, Normal]




MM = 1e-3
DISTRIBUTIONS = PivotDistributions(
    object_friction={"train": uniform((0.9, 1.1)), "test": uniform((0.8, 1.2))},
    object_mass={"train": uniform((0.9, 1.1)), "test": uniform((0.8, 1.2))},
    block_position={"train": uniform((0.0, 0.1), (-0.1, 0.1)),
                    "test": uniform((0.0, 0.2), (-0.2, 0.2))},
    block_yaw={"train": Normal((0.0,), (0.1,)), "test": Normal((0.0,), (0.2,))},
    block_friction={"train": uniform((0.9, 1.1)), "test": uniform((0.8, 1.2))},
    psi_block_position={"narrow": uniform((0.0, 5 * MM), (-1 * MM, 1 * MM)),
                        "wide": uniform((0.0, 10 * MM), (-1 * MM, 1 * MM))},
    psi_block_yaw={"narrow": Normal((0.0,), (0.001,)), "wide": Normal((0.0,), (0.01,))},
    psi_object_offset={"narrow": uniform((-0.5 * MM, 0.5 * MM)),
                       "wide": uniform((-1 * MM, 1 * MM))},
    psi_block_friction={"narrow": Normal((0.0,), (0.03,)), "wide": Normal((0.0,), (0.08,))},
    psi_object_mass={"narrow": Normal((1.0,), (0.03,)), "wide": Normal((1.0,), (0.08,))},
)
