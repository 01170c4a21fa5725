"""Insert-v0 scene: IndustReal peg / socket bodies built from primitives, the grasp, contacts."""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import cache

import numpy as np
from scipy.spatial.transform import Rotation

from contactbench.envs import features as F
from contactbench.envs.nominal import CONTACT_DISTANCE_M
from contactbench.envs.sim.backend import Body, Shape, SimBackend
from contactbench.envs.sim.panda import Panda
from contactbench.envs.sim.scene import ParkedVariants, add_table, park_position
from contactbench.envs.tasks.insert.context import InsertContext
from contactbench.geometry.assets import INDUSTREAL, PegHoleDims, make_peg
from contactbench.geometry.pointcloud import farthest_point_sampling, surface_points
from contactbench.geometry.primitives import box_sdf, cylinder_sdf

DENSITY = 8000.0  # kg/m^3 (IndustReal)
PEG_FRICTION, SOCKET_FRICTION = 1.0, 0.5  # IndustReal; pybullet multiplies the pair
SOCKET_WALL = 0.010
ROUND_SEGMENTS = 32
PARK_SPACING = 2.0  # m between parked pairs
# Peg tip 40 mm below the grasp frame: 21 mm of the peg sits between the
# fingers and the fingertips stay 6 mm above the socket at full depth.
GRASP_DEPTH = 0.040
START_HEIGHT = 0.010  # peg tip above the socket top before the Table 7.4 offset
FINGER_INSET = 0.0022  # joint opening minus the gap between the finger pads (measured)
GRIP_FORCE = 40.0  # N per finger: 40 N of friction grip on a 0.1 kg peg


def socket_shapes(d: PegHoleDims, wall: float = SOCKET_WALL) -> list[Shape]:
    """Primitives of a socket: a floor slab and walls (4 boxes, or a ring of 32)."""
    side = d.hole_size_m + 2 * wall
    floor = d.hole_bottom_z_m
    shapes = [Shape("box", (side, side, floor), (0.0, 0.0, floor / 2))]
    zc = floor + d.hole_depth_m / 2
    r = d.hole_size_m / 2
    if d.kind == "rect":
        for s in (1, -1):
            shapes.append(Shape("box", (wall, side, d.hole_depth_m), (s * (r + wall / 2), 0, zc)))
            shapes.append(Shape("box", (2 * r, wall, d.hole_depth_m), (0, s * (r + wall / 2), zc)))
        return shapes
    # The ring's inner faces are tangent to the hole circle: the peg meets flat
    # faces exactly at the hole radius, as the clearance table says.
    n = ROUND_SEGMENTS
    width = 2 * (r + wall) * math.tan(math.pi / n) + 1e-4
    for i in range(n):
        a = 2 * math.pi * i / n
        c = r + wall / 2
        q = Rotation.from_euler("z", a).as_quat()
        shapes.append(Shape("box", (wall, width, d.hole_depth_m),
                            (c * math.cos(a), c * math.sin(a), zc), tuple(q)))
    return shapes


def peg_shape(d: PegHoleDims) -> Shape:
    if d.kind == "rect":
        return Shape("box", (d.peg_size_m, d.peg_size_m, d.peg_length_m),
                     (0.0, 0.0, d.peg_length_m / 2))
    return Shape("cylinder", (d.peg_size_m / 2, d.peg_length_m), (0.0, 0.0, d.peg_length_m / 2))


def peg_volume(d: PegHoleDims) -> float:
    area = d.peg_size_m**2 if d.kind == "rect" else math.pi * (d.peg_size_m / 2) ** 2
    return area * d.peg_length_m


@cache
def peg_samples(geometry: str, n: int) -> np.ndarray:
    """(n, 3) evenly spread surface points of a peg (peg frame), deterministic."""
    mesh = make_peg(*_split_key(geometry))
    cloud = surface_points(mesh, 0.0015, seed=0)
    idx = farthest_point_sampling(cloud.points, min(n, len(cloud)))
    return cloud.points[idx]


def _split_key(geometry: str) -> tuple[str, int]:
    kind, size = geometry.split("_")
    return kind, int(size)


def peg_sdf(d: PegHoleDims, points: np.ndarray) -> np.ndarray:
    """Exact SDF of the peg (peg frame: tip at the origin, +z along the peg)."""
    p = points - np.array([0.0, 0.0, d.peg_length_m / 2])
    if d.kind == "rect":
        return box_sdf(p, (d.peg_size_m, d.peg_size_m, d.peg_length_m))
    return cylinder_sdf(p, d.peg_size_m / 2, d.peg_length_m)


def peg_inertia(d: PegHoleDims, mass: float) -> tuple[float, float, float]:
    """Principal inertia (3,) about the peg's centre of mass, kg m^2."""
    length = d.peg_length_m
    if d.kind == "rect":
        w = d.peg_size_m
        side = mass * (w * w + length * length) / 12
        return (side, side, mass * 2 * w * w / 12)
    r = d.peg_size_m / 2
    side = mass * (3 * r * r + length * length) / 12
    return (side, side, mass * r * r / 2)


class InsertScene:
    """Table, robot, and every selected peg/socket pair in a :class:`World`.

    All pairs are built once, in a fixed order, and the inactive ones are
    parked far away with zero mass (static). Every episode starts from the
    snapshot taken after construction, so a rollout depends on its seed
    only, not on the episodes before it (bodies and contact caches are the
    same each time).
    """

    def __init__(self, world: SimBackend, robot: Panda, geometries: Sequence[str]) -> None:
        self.world, self.robot = world, robot
        self.table = add_table(world, robot.link("link1"))
        self.pool = ParkedVariants(world)
        self.pairs: dict[str, tuple[Body, Body]] = {}
        for i, g in enumerate(geometries):
            d = INDUSTREAL[g]
            socket = world.add_compound(socket_shapes(d), rgba=(0.3, 0.5, 0.8, 1),
                                        position=park_position(i, 0.0, PARK_SPACING))
            peg = world.add_compound([peg_shape(d)], mass=DENSITY * peg_volume(d),
                                     rgba=(0.9, 0.4, 0.2, 1),
                                     position=park_position(i, 0.5, PARK_SPACING),
                                     inertia_shift=(0.0, 0.0, d.peg_length_m / 2))
            world.set_collision(socket, self.table, False)
            self.pairs[g] = (self.pool.add(peg), socket)
        self.pool.seal()
        self.geometry: str | None = None
        self.peg = self.socket = -1

    def place(self, ctx: InsertContext, ee_start: np.ndarray) -> None:
        """Reset to the clean snapshot, then set up ``ctx`` and close the grip."""
        w = self.world
        self.pool.reset()
        self.geometry = ctx.geometry
        self.peg, self.socket = self.pairs[ctx.geometry]
        d = self.dims = INDUSTREAL[ctx.geometry]
        w.set_pose(self.socket, ctx.socket_pose[:3], ctx.socket_pose[3:])
        w.set_friction(self.socket, ctx.socket_friction)
        w.set_friction(self.peg, ctx.peg_friction)
        w.set_mass(self.peg, ctx.peg_mass, peg_inertia(d, ctx.peg_mass))
        q = self.robot.ik(ee_start)
        # Fingers start touching the peg so the grip holds from the first step.
        self.robot.reset(q, d.peg_size_m + FINGER_INSET)
        peg = F.compose(ee_start, ctx.peg_in_hand)
        w.set_pose(self.peg, peg[:3], peg[3:])
        self.robot.set_target(ee_start)
        # Squeeze 2 mm past the peg so the position motors hold GRIP_FORCE.
        self.robot.command_gripper(d.peg_size_m + FINGER_INSET - 0.002, GRIP_FORCE)
        self.robot.hold(3)

    def contact_cloud(self) -> np.ndarray:
        """(M, 3) world points on the peg and what touches it within 1 mm."""
        pts = []
        for other in (self.socket, self.table, self.robot.link("left_finger"),
                      self.robot.link("right_finger")):
            c = self.world.closest(self.peg, other, CONTACT_DISTANCE_M)
            pts.extend((c.points_a, c.points_b))
        return np.concatenate(pts, axis=0) if pts else np.zeros((0, 3))

    def wrenches(self, ee: np.ndarray) -> np.ndarray:
        """(3, 6): right finger, left finger, wrist, in the grasp frame ``ee``.

        The wrist row is the load the peg puts on the hand (the fingers' sum),
        i.e. a wrist sensor's reading less the hand's own weight.
        """
        out = np.zeros((3, 6))
        for i, finger in enumerate(("right_finger", "left_finger")):
            out[i] = self.robot.finger_wrench(finger, self.peg, ee)
        out[2] = out[0] + out[1]
        return out
