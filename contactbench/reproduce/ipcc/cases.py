"""The thesis' grasp cases (ch. 3): the sphere sweep of Table 3.2 / Fig. 3.4, and its figures.

The sweep (thesis L677): the 3-finger gripper grasps the 0.063 m sphere from
starts around it in the vertical x-z plane, at palm-to-centre distances
0.06-0.12 m (0.02 m steps) and angles 0-2 pi (pi/12 steps), with LSO and
MVO. That grid has 4 x 24 = 96 starts; the thesis' rates (214/240,
189/240) imply 240 trials, a grid its text does not give, so
``--distances`` and ``--angle-step`` change it.

Start convention (Fig. 3.4: "the CCW rotation angle of the gripper in the
vertical plane, with gravity pointing downwards"): at angle a the palm's
centre lies at u(a) = (cos a, 0, sin a) times (distance + half the palm's
thickness) from the sphere's centre, its normal pointing at the centre, and
its x axis (the side of the single, middle finger) along
(-sin a, 0, cos a). So at 0 deg the gripper approaches from +x with the
middle finger on top; from 90 to 270 deg the middle finger is on the lower
side, and from 0 to 180 deg the gripper is above the sphere. The fingers
start open: proximal joints at their lower limit, the others at 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contactbench.geometry import surface_points
from contactbench.geometry.assets.grasp import make_grasp_sphere
from contactbench.geometry.robots import KinematicTree, LinkSDFs, three_finger_gripper
from contactbench.geometry.robots.kinematics import base_coordinates
from contactbench.geometry.robots.link_sdf import DEFAULT_RESOLUTION_M
from contactbench.geometry.robots.three_finger import open_hand, palm_facing

#: The object's mass in the balance (SIPCC_ICRA2021's default), kg.
SPHERE_MASS_KG = 1.0
#: Robot-object friction (SIPCC_ICRA2021's default).
MU = 0.7
#: Palm-to-centre distances of the sweep (thesis L677), m.
DISTANCES_M = (0.06, 0.08, 0.10, 0.12)
#: Angle step of the sweep (thesis: pi / 12), degrees.
ANGLE_STEP_DEG = 15.0
#: Object cloud spacing (thesis L571), m.
CLOUD_RESOLUTION_M = 1e-3


@dataclass(frozen=True, eq=False)
class GraspScene:
    """A robot and an object to grasp: what every start of a case shares.

    Attributes
    ----------
    name : str
    tree : KinematicTree
    sdfs : LinkSDFs
    points : (N, 3) float64
        The object's surface cloud, world frame.
    mass : kg
    com : (3,) float64
    mu : float
    """

    name: str
    tree: KinematicTree
    sdfs: LinkSDFs
    points: np.ndarray
    mass: float
    com: np.ndarray
    mu: float


def sphere_scene(resolution: float = CLOUD_RESOLUTION_M,
                 sdf_resolution: float = DEFAULT_RESOLUTION_M) -> GraspScene:
    """The 3-finger gripper and the 0.063 m sphere, centred at the origin."""
    mesh = make_grasp_sphere()
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    tree = three_finger_gripper()
    cloud = surface_points(mesh, resolution, seed=0).points
    return GraspScene("sphere", tree, LinkSDFs(tree, sdf_resolution), cloud, SPHERE_MASS_KG,
                      np.zeros(3), MU)


def sphere_start(tree: KinematicTree, distance: float, angle_deg: float) -> np.ndarray:
    """(dof,) the initial guess of one sweep start."""
    q = open_hand(tree)
    q[:6] = base_coordinates(palm_facing(distance, angle_deg))
    return q


def sweep_grid(distances: tuple[float, ...] = DISTANCES_M,
               angle_step_deg: float = ANGLE_STEP_DEG) -> list[tuple[float, float]]:
    """(distance m, angle deg) of every start, distance-major."""
    if not distances or not all(np.isfinite(d) and d > 0 for d in distances):
        raise ValueError(f"distances must be palm-to-centre distances in metres (the "
                         f"thesis: 0.06-0.12); got {distances!r}")
    if not (np.isfinite(angle_step_deg) and 0 < angle_step_deg <= 360):
        raise ValueError(f"angle step must be in (0, 360] degrees (the thesis: 15); got "
                         f"{angle_step_deg!r}")
    n = round(360.0 / angle_step_deg)
    return [(float(d), float(k * 360.0 / n)) for d in distances for k in range(n)]


@dataclass(frozen=True)
class ThesisConvergence:
    """One oracle's row of Table 3.2 (mean, std, median) and its success rate."""

    time_s: tuple[float, float, float]
    penetration_m: tuple[float, float, float]
    comp_gap: tuple[float, float, float]
    balance_residual: tuple[float, float, float]
    success_rate: float


THESIS_TABLE_3_2 = {
    "lso": ThesisConvergence((27.71, 15.52, 23.03), (5.2e-4, 2.8e-4, 5.3e-4),
                             (1.2e-3, 1.7e-3, 5.1e-4), (2.3e-3, 1.2e-3, 9.3e-16), 0.8917),
    "mvo": ThesisConvergence((13.99, 12.53, 11.28), (4.9e-4, 2.8e-4, 5.1e-4),
                             (1.6e-3, 2.1e-3, 8.1e-4), (1.4e-3, 8.1e-4, 7.1e-16), 0.7875),
}
"""Thesis Table 3.2 (L682), one core of a 3.6 GHz Ryzen 7, SNOPT."""
