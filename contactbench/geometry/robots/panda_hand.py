"""The Franka Panda parallel-jaw hand of ``pybullet_data/franka_panda/panda.urdf``.

The subtree of ``panda.urdf`` below ``panda_hand``: the hand, the two
fingers on their prismatic joints (0 to 0.04 m each, opening along the
hand's +y / -y) and the ``panda_grasptarget`` frame (no geometry, 0.105 m
along the hand's +z, between the finger pads), on a 6-DoF floating base at
the hand frame: ``q = [x, y, z, rx, ry, rz, finger_1, finger_2]``, 8 DoF.

The URDF couples the second finger to the first with ``<mimic>``; here each
finger keeps its own coordinate (pybullet ignores the tag too), so the
planner may place the fingers asymmetrically and a simulator that wants
the coupling adds a gear constraint.

Collision meshes: ``meshes/collision/hand.obj`` and ``finger.obj`` are
closed surfaces stored with duplicated vertices at every face (596 and 90
open edges as loaded); the ``"merge"`` repair stage of
:func:`~contactbench.geometry.mesh.as_watertight` (merging duplicate
vertices) closes them without changing any vertex
(``Link.mesh.metadata["repair"] == "merge"``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from contactbench.geometry.robots.kinematics import KinematicTree
from contactbench.geometry.robots.urdf import tree_from_urdf
from contactbench.geometry.transforms import matrix_to_rotvec, rotvec_to_matrix

PANDA_URDF = "franka_panda/panda.urdf"
HAND_LINK = "panda_hand"
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
FINGER_LINKS = ("panda_leftfinger", "panda_rightfinger")
TCP_LINK = "panda_grasptarget"
#: Largest opening of each finger (m), the URDF's limit.
FINGER_TRAVEL_M = 0.04


def panda_urdf_path() -> Path:
    """Path of ``panda.urdf`` in the installed ``pybullet_data``."""
    try:
        import pybullet_data
    except ImportError as e:  # pragma: no cover - pybullet is a core dependency
        raise ValueError("the Panda hand is read from pybullet_data; pip install pybullet") from e
    path = Path(pybullet_data.getDataPath()) / PANDA_URDF
    if not path.is_file():
        raise ValueError(f"{str(path)!r} is missing from this pybullet_data; reinstall pybullet")
    return path


def panda_hand() -> KinematicTree:
    """The Panda hand as an 8-DoF :class:`KinematicTree` (module docstring).

    Returns
    -------
    KinematicTree
        Links ``panda_hand``, ``panda_leftfinger``, ``panda_rightfinger``
        (with their collision meshes) and ``panda_grasptarget`` (no mesh).
    """
    return tree_from_urdf(panda_urdf_path(), root=HAND_LINK, floating_base=True,
                          name="panda_hand")


def hand_down_at(tree: KinematicTree, target: np.ndarray, finger: float,
                 yaw: float = 0.0) -> np.ndarray:
    """(8,) the hand pointing down (-z), its grasp target at ``target``, fingers at ``finger``.

    Parameters
    ----------
    tree : KinematicTree
        :func:`panda_hand`.
    target : (3,) float64
        World position of ``panda_grasptarget``, m.
    finger : float
        Each finger's travel, m (0 closed, ``FINGER_TRAVEL_M`` open).
    yaw : float
        Turn of the hand about world z, rad (0: fingers close along y).
    """
    q = tree.neutral().copy()
    q[3:6] = matrix_to_rotvec(rotvec_to_matrix(np.array([0.0, 0.0, yaw]))
                              @ rotvec_to_matrix(np.array([np.pi, 0.0, 0.0])))
    for joint in FINGER_JOINTS:
        q[tree.coordinate_index(joint)] = finger
    q[:3] = 0.0
    q[:3] = np.asarray(target, dtype=np.float64) - tree.link_transforms(q)[
        tree.link_index(TCP_LINK), :3, 3]
    return q


__all__ = [
    "FINGER_JOINTS",
    "FINGER_LINKS",
    "FINGER_TRAVEL_M",
    "HAND_LINK",
    "PANDA_URDF",
    "TCP_LINK",
    "hand_down_at",
    "panda_hand",
    "panda_urdf_path",
]
