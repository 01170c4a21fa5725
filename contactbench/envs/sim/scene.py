"""Scene builders the task families share: the table, and variant bodies parked off-stage.

A family builds every variant's bodies once (so each episode sees the same
bodies in the same order), parks the inactive ones far away and static, and
starts every episode from the snapshot taken after construction: a rollout
then depends on its seed only, not on the episodes before it.
"""

from __future__ import annotations

from collections.abc import Sequence

from contactbench.envs.sim.backend import Body, Link, Shape, SimBackend, StateHandle

TABLE_SHAPE = Shape("box", (1.4, 1.2, 0.05), (0.2, 0.0, -0.025))
"""A 1.4 x 1.2 m table top, surface at z = 0, reaching under the robot base."""
TABLE_RGBA = (0.8, 0.75, 0.65, 1)


def add_table(world: SimBackend, robot_base: Link | Sequence[Link],
              friction: float | None = None) -> Body:
    """The table; the robot's first link, which sits in it, does not collide with it.

    ``robot_base`` is that link, or one per arm (e.g. ``[arm.link("link1") for arm in
    robot.arms]``).
    """
    table = world.add_compound([TABLE_SHAPE], rgba=TABLE_RGBA)
    for link in (robot_base,) if isinstance(robot_base, Link) else robot_base:
        world.set_collision(link, table, False)
    if friction is not None:
        world.set_friction(table, friction)
    return table


def park_position(slot: int, z: float, spacing: float) -> tuple[float, float, float]:
    """Where variant ``slot`` waits, far from the workspace (m)."""
    return (20.0 + spacing * slot, 20.0, z)


class ParkedVariants:
    """The movable bodies of every variant: static while parked, one clean snapshot.

    ``add`` each movable body after building it, ``seal`` once the scene is
    complete, and ``reset`` at the start of every episode (masses are not
    part of a snapshot, so the parked bodies are made static again).
    """

    def __init__(self, world: SimBackend) -> None:
        self.world = world
        self.movable: list[Body] = []
        self.clean: StateHandle | None = None

    def add(self, body: Body) -> Body:
        self.world.set_mass(body, 0.0)
        self.movable.append(body)
        return body

    def seal(self) -> None:
        self.clean = self.world.save()

    def reset(self) -> None:
        if self.clean is None:
            raise RuntimeError("seal() the scene before resetting it")
        self.world.restore(self.clean)
        for b in self.movable:
            self.world.set_mass(b, 0.0)


__all__ = ["TABLE_SHAPE", "ParkedVariants", "add_table", "park_position"]
