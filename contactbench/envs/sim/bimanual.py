"""A two-arm robot: two Pandas on one torso, each with its own impedance controller.

The arms are :class:`~contactbench.envs.sim.panda.Panda` instances (the
same URDF, controller and named links as the one-arm tasks), mounted side
by side facing +x: ``"left"`` at y = +0.27 m and ``"right"`` at
y = -0.27 m from the robot base, the shoulder spacing of a Punyo-style
upper body, with a static torso column between and behind them. This class
places the arms, names their parts ``"<arm>/<link>"`` and runs their
controllers together; the env dispatches each arm's twist to it
(:attr:`Bimanual.arms`).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from contactbench.envs.sim.backend import Link, Shape, SimBackend
from contactbench.envs.sim.panda import LINKS, ImpedanceGains, Panda

BIMANUAL_LAYOUT: Mapping[str, tuple[float, float, float]] = {
    "left": (0.0, 0.27, 0.0), "right": (0.0, -0.27, 0.0)}
"""Arm bases (m) from the robot base, in the order of the action (left arm first)."""

# Behind the arms' bases and narrower than the 0.2 m gap their base links leave
# (a Panda's base link reaches 0.1 m to either side of its axis, measured).
TORSO_SHAPE = Shape("box", (0.16, 0.16, 0.8), (-0.16, 0.0, 0.4))
TORSO_RGBA = (0.35, 0.35, 0.4, 1.0)


class Bimanual:
    """Several Panda arms on a torso, torque-controlled through one impedance each.

    Parameters
    ----------
    world
        The scene (any :class:`~contactbench.envs.sim.backend.SimBackend`).
    base_position : (3,) world position of the robot base (between the arms).
    gains
        Impedance gains, the same for every arm.
    layout
        Arm name -> (3,) arm base from the robot base, m; two or more arms,
        names without ``/``. The order is the order of the action and of
        :meth:`joint_state`.
    """

    def __init__(self, world: SimBackend, base_position=(0.0, 0.0, 0.0),
                 gains: ImpedanceGains | None = None, *,
                 layout: Mapping[str, tuple[float, float, float]] = BIMANUAL_LAYOUT,
                 data_path: str | None = None) -> None:
        if len(layout) < 2:
            raise ValueError(f"a Bimanual robot has two or more arms; got {list(layout)} "
                             "(for one arm use Panda)")
        bad = [n for n in layout if not n or "/" in n]
        if bad:
            raise ValueError(f"arm names must be non-empty and without '/'; got {bad}")
        base = np.asarray(base_position, dtype=np.float64)
        if base.shape != (3,):
            raise ValueError(f"base_position is (x, y, z); got {base_position!r}")
        self.world = world
        self.names = tuple(layout)
        self.arms: tuple[Panda, ...] = tuple(
            Panda(world, tuple(base + np.asarray(layout[n], dtype=np.float64)), gains,
                  data_path=data_path) for n in self.names)
        self.torso = world.add_compound([TORSO_SHAPE], position=base, rgba=TORSO_RGBA)
        self.dof = sum(arm.dof for arm in self.arms)
        self.max_opening = Panda.max_opening

    def arm(self, name: str) -> Panda:
        """The arm called ``name`` (one of :attr:`names`)."""
        try:
            return self.arms[self.names.index(name)]
        except ValueError:
            raise ValueError(f"the robot has no arm {name!r}; pass one of {self.names}"
                             ) from None

    def link(self, name: str) -> Link:
        """A named part, ``"<arm>/<link>"`` (e.g. ``"left/grasp"``), for the backend's queries."""
        arm, sep, part = name.partition("/")
        if not sep or arm not in self.names or part not in LINKS:
            raise ValueError(f"the robot has no link {name!r}; pass '<arm>/<link>' with the arm "
                             f"in {self.names} and the link in {sorted(LINKS)}")
        return self.arm(arm).link(part)

    # -- state ---------------------------------------------------------------------------
    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions (dof,) and velocities (dof,): each arm's :meth:`Panda.joint_state` in turn."""
        states = [arm.joint_state() for arm in self.arms]
        return (np.concatenate([q for q, _ in states]),
                np.concatenate([qd for _, qd in states]))

    # -- control -------------------------------------------------------------------------
    def update_model(self) -> None:
        """Refresh every arm's torque map for this control step."""
        for arm in self.arms:
            arm.update_model()

    def apply_torques(self) -> np.ndarray:
        """Send every arm's impedance torques for this physics step; tau - g (7 * arms,)."""
        return np.concatenate([arm.apply_torques() for arm in self.arms])

    def hold(self, control_steps: int) -> None:
        """Track every arm's set-point for ``control_steps`` (settling after a reset).

        All arms together: an arm left without torques for a step sags.
        """
        for _ in range(control_steps):
            self.update_model()
            for _ in range(self.world.physics.substeps):
                self.apply_torques()
                self.world.step()


__all__ = ["BIMANUAL_LAYOUT", "TORSO_SHAPE", "Bimanual"]
