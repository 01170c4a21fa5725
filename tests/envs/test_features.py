"""PCIP features (eq. 7.2, Table 7.1) on known trajectories."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from contactbench.envs import features as F
from contactbench.envs.base import FEATURE_PRESETS, integrate, resolve_features, twist_between


def _poses(n, seed=0):
    rng = np.random.default_rng(seed)
    return np.c_[rng.normal(size=(n, 3)), Rotation.random(n, random_state=seed).as_quat()]


def test_pose_matrix_and_vectorize_match_scipy():
    p = _poses(20)
    t = F.pose_matrix(p)
    assert np.allclose(t[:, :3, :3], Rotation.from_quat(p[:, 3:]).as_matrix())
    assert np.allclose(t[:, :3, 3], p[:, :3])
    v = F.vectorize(t)
    assert np.allclose(Rotation.from_rotvec(v[:, :3]).as_matrix(), t[:, :3, :3])
    assert np.allclose(np.linalg.norm(v[:, :3], axis=1), Rotation.from_quat(p[:, 3:]).magnitude())
    # near pi the axis comes from the symmetric part
    r = Rotation.from_rotvec([0.0, np.pi - 1e-9, 0.0]).as_matrix()
    assert np.allclose(np.abs(F.rotvec(r)), [0.0, np.pi, 0.0], atol=1e-6)
    assert np.allclose(F.relative(t, t), np.eye(4))


def test_progress_point_finds_the_closest_knot():
    keypoints = np.random.default_rng(1).normal(size=(64, 3)) * 0.02
    # A nominal sliding along x and turning about z.
    k = 50
    poses = np.c_[np.linspace(0, 0.5, k), np.zeros((k, 2)),
                  Rotation.from_euler("z", np.linspace(0, 1.5, k)[:, None]).as_quat()]
    clouds = np.ascontiguousarray(F.transform_points(F.pose_matrix(poses), keypoints))
    for j in (0, 17, 49):
        assert F.progress_point(F.pose_matrix(poses[j]), clouds, keypoints) == j
    # Between knots 20 and 21, nearer 21.
    mid = poses[20].copy()
    mid[0] = 0.3 * poses[20, 0] + 0.7 * poses[21, 0]
    mid[3:] = poses[21, 3:]
    assert F.progress_point(F.pose_matrix(mid), clouds, keypoints) == 21
    # Equal distances: the earliest knot wins.
    twice = np.ascontiguousarray(np.concatenate([clouds[:1], clouds[:1]]))
    assert F.progress_point(F.pose_matrix(poses[0]), twice, keypoints) == 0


def test_window_and_padding():
    assert F.window(0, 10).tolist() == [0, 1]
    assert F.window(9, 10).tolist() == [9, 9]
    assert F.window(5, 10, 2, 1).tolist() == [3, 4, 5, 6]
    pts = np.arange(30, dtype=float).reshape(10, 3)
    padded, mask = F.pad_points(pts, 16)
    assert padded.shape == (16, 3) and mask.sum() == 10 and np.all(padded[10:] == 0)
    small, m2 = F.pad_points(pts, 4)
    assert m2.sum() == 4 and small[0].tolist() == [0, 1, 2] and small[-1].tolist() == [27, 28, 29]


def test_integrate_and_twist_between_are_inverse():
    a, b = _poses(2, seed=3)
    b[:3] = a[:3] + np.array([0.01, -0.02, 0.005])
    b[3:] = (Rotation.from_rotvec([0.02, -0.01, 0.03]) * Rotation.from_quat(a[3:])).as_quat()
    tw = twist_between(a, b, 0.02)
    c = integrate(a, tw, 0.02)
    assert np.allclose(c[:3], b[:3], atol=1e-12)
    assert (Rotation.from_quat(c[3:]).inv() * Rotation.from_quat(b[3:])).magnitude() < 1e-9


def test_feature_presets_follow_table_7_3():
    pcip = set(resolve_features("pcip"))
    rl = set(resolve_features("rl"))
    rrl = set(resolve_features("rrl"))
    assert rl == {"robot_config", "manipuland_pose", "manipuland_goal", "critic"}
    assert rrl == rl | {"planned_command"}
    assert pcip - set(resolve_features("pcip_np")) == {
        "nominal_command", "nominal_pose_difference", "pc_difference"}
    assert pcip - set(resolve_features("pcip_nc")) == {"contact_pc", "contact_mask"}
    assert pcip - set(resolve_features("pcip_nw")) == {"nominal_wrench", "command_residual"}
    assert set(FEATURE_PRESETS) == {"pcip", "rl", "rrl", "pcip_np", "pcip_nc", "pcip_nw"}
    with pytest.raises(ValueError, match="preset"):
        resolve_features("everything")
    with pytest.raises(ValueError, match="unknown feature groups"):
        resolve_features(["standard", "vision"])
