"""The procedural 3-finger gripper: layout, sizes, limits and parameters."""

from __future__ import annotations

import numpy as np
import pytest

from contactbench.geometry.robots import ThreeFingerParams, fingertip_points, three_finger_gripper
from contactbench.geometry.robots.three_finger import FINGERS, JOINT_LIMITS, PALM_LIMITS


def test_layout():
    g = three_finger_gripper()
    assert (g.dof, g.n_links, len(g.joint_names)) == (18, 13, 12)
    assert g.joint_names[:4] == ["palm_finger_1_joint", "finger_1_joint_1", "finger_1_joint_2",
                                 "finger_1_joint_3"]
    np.testing.assert_allclose(g.links[0].mesh.extents, [0.12, 0.12, 0.05])
    assert all(lk.mesh.is_watertight and lk.mesh.volume > 0 for lk in g.links)
    for f in FINGERS:
        lo = [g.q_lower[g.coordinate_index(f"{f}_joint_{k}")] for k in (1, 2, 3)]
        hi = [g.q_upper[g.coordinate_index(f"{f}_joint_{k}")] for k in (1, 2, 3)]
        assert list(zip(lo, hi, strict=True)) == list(JOINT_LIMITS)
        j = g.coordinate_index(f"palm_{f}_joint")
        assert (g.q_lower[j], g.q_upper[j]) == PALM_LIMITS


def test_fingers_curl_towards_the_palm_centre():
    g = three_finger_gripper()
    tips = fingertip_points()
    q = g.neutral()
    q[6:] = g.clip(np.r_[np.zeros(6), np.zeros(12)])[6:]  # as straight as the limits allow
    straight = g.link_transforms(q)
    curled_q = q.copy()
    for f in FINGERS:
        curled_q[g.coordinate_index(f"{f}_joint_1")] = 0.3
    curled = g.link_transforms(curled_q)
    for f in FINGERS:
        k = g.link_index(f"{f}_link_3")
        a = (straight[k] @ np.r_[tips[f], 1.0])[:3]
        b = (curled[k] @ np.r_[tips[f], 1.0])[:3]
        # Straight: about 0.025 + 0.015 + 0.05 + 0.04 + 0.03 + 0.01 m above the palm centre.
        assert a[2] == pytest.approx(0.17, abs=0.01)
        # Fingers 1 and 2 sit at -x and curl towards +x; the middle finger the other way.
        toward = -1.0 if f == "finger_middle" else 1.0
        assert toward * (b[0] - a[0]) > 0.03
        assert b[1] == pytest.approx(a[1], abs=1e-3)  # in the finger's curl plane
        assert np.hypot(b[0], b[1]) < np.hypot(a[0], a[1])  # nearer the palm axis


def test_params():
    g = three_finger_gripper(ThreeFingerParams(middle_palm_joint=False))
    assert g.dof == 17 and "palm_finger_middle_joint" not in g.joint_names
    big = three_finger_gripper(ThreeFingerParams(phalanx_lengths=(0.06, 0.05, 0.04)))
    assert big.links[g.link_index("finger_1_link_1")].mesh.extents[2] == pytest.approx(0.08)
    with pytest.raises(ValueError, match="positive lengths"):
        ThreeFingerParams(radius=-0.01)
    with pytest.raises(ValueError, match="knuckle_height"):
        ThreeFingerParams(knuckle_height=0.005)
    with pytest.raises(ValueError, match="fit on the palm"):
        ThreeFingerParams(finger_offset=0.055)
