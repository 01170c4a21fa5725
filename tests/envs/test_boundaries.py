"""Boundary values of the env contracts: each test sits between a threshold and its edge.

Insert-v0's 1 mm success tolerance (0.9 mm in, 1.1 mm out), the sign and size of the
tracking reward on a hand-built state, which nominal knots the window features hold,
and the size and spread of Pivot-v0's observed-block perturbation (Table 7.5).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from contactbench.envs import features as F
from contactbench.envs.tasks.insert import InsertEnv
from contactbench.envs.tasks.pivot import PivotEnv
from contactbench.geometry.assets import INDUSTREAL
from tests.envs.helpers import relative_vector

MM = 1e-3


@pytest.fixture(scope="module")
def insert():
    e = InsertEnv(perturbation="none", geometries=("rect_16",))
    e.reset(seed=0)
    yield e
    e.close()


@pytest.fixture(scope="module")
def pivot():
    e = PivotEnv(perturbation="none", objects=("peg",))
    e.reset(seed=0)
    yield e
    e.close()


def _floor_pose(env) -> np.ndarray:
    """The peg on the floor of the true socket (7,), world."""
    floor = INDUSTREAL[env.context.geometry].hole_bottom_z_m
    return F.compose(env.context.socket_pose, F.pose((0, 0, floor), (0, 0, 0)))


# -- Insert-v0 success: the tip within 1 mm of the hole floor, inside the hole --------------
@pytest.mark.parametrize("lift_mm, ok", [(0.0, True), (0.9, True), (1.1, False), (2.0, False)])
def test_insert_success_is_within_one_millimetre_of_the_floor(insert, lift_mm, ok):
    insert.reset(seed=0)
    pose = _floor_pose(insert)
    axis = F.pose_matrix(insert.context.socket_pose)[:3, 2]
    pose[:3] += lift_mm * MM * axis
    insert.world.set_pose(insert.scene.peg, pose[:3], pose[3:])
    ev = insert._evaluate()
    assert ev["tip_height_m"] == pytest.approx(lift_mm * MM, abs=1e-9)
    assert ev["tip_lateral_m"] == pytest.approx(0.0, abs=1e-9)
    assert ev["success"] is ok, (lift_mm, ev["tip_height_m"])


@pytest.mark.parametrize("fraction, ok", [(0.95, True), (1.05, False)])
def test_insert_success_needs_the_tip_inside_the_hole(insert, fraction, ok):
    # rect_16: hole 16.2182 mm wide, so the tip may be 8.1091 mm off the axis.
    insert.reset(seed=0)
    half = insert.dims.hole_size_m / 2
    assert half == pytest.approx(8.1091e-3, abs=1e-9)
    pose = F.compose(_floor_pose(insert), F.pose((fraction * half, 0.0, 0.0), (0, 0, 0)))
    insert.world.set_pose(insert.scene.peg, pose[:3], pose[3:])
    ev = insert._evaluate()
    assert ev["tip_lateral_m"] == pytest.approx(fraction * half, abs=1e-9)
    assert ev["success"] is ok


# -- Rewards of section 7.4.3 on hand-built states -----------------------------------------
def _hand_built(env, k: int, offset) -> dict:
    ev = env._evaluate()
    ev["k_star"] = k
    ev["ee_position"] = env.nominal.ee_poses[k, :3] + np.asarray(offset, dtype=np.float64)
    return ev


@pytest.mark.parametrize("offset, track", [
    ((0.03, 0.04, 0.0), -3.0),     # 5 cm off: -100 * (0.05 - 0.02)
    ((0.0, 0.0, -0.021), -0.1),    # 1 mm past the 2 cm dead band: -100 * 0.001
    ((0.0, 0.019, 0.0), 0.0),      # inside the dead band
])
def test_pivot_tracking_reward_is_minus_100_times_the_excess_over_2_cm(pivot, offset, track):
    pivot.reset(seed=0)
    ev = _hand_built(pivot, 100, offset)
    pivot._last_control = np.full(7, 3.0)  # Pivot's control weight is 0
    reward, terms = pivot._reward(ev)
    assert terms["reward_track"] == pytest.approx(track, abs=1e-9)
    assert terms["reward_track"] <= 0.0
    assert terms["reward_control"] == 0.0
    assert terms["reward_task"] == ev["angle_reward"]
    assert terms["reward_scale"] == 1.0 and terms["drop_step"] is False  # no guard on Pivot
    assert reward == pytest.approx(track + ev["angle_reward"], abs=1e-9)


def test_insert_control_penalty_is_minus_the_torque_square_and_no_tracking(insert):
    insert.reset(seed=0)
    ev = _hand_built(insert, 10, (0.5, 0.0, 0.0))  # far off the nominal: track weight is 0
    ev["penetration_m"] = 0.0
    insert._last_control = np.array([1.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    reward, terms = insert._reward(ev)
    assert terms["reward_control"] == -5.0
    assert terms["reward_track"] == 0.0
    assert reward == pytest.approx(-5.0 + terms["reward_task"], abs=1e-12)


# -- The observation window: knots k*, k* + 1 of the nominal -------------------------------
def _nominal_command(nom, k: int) -> np.ndarray:
    """Table 7.1's nominal command of knot k: its set-point in its nominal ee frame."""
    return relative_vector(nom.ee_poses[k], nom.command_poses[k])


def _progress(env, peg_pose: np.ndarray) -> int:
    """Eq. 7.2 by brute force: the knot whose keypoint cloud is nearest (earliest on ties)."""
    t = F.pose_matrix(peg_pose)
    cur = env.keypoints @ t[:3, :3].T + t[:3, 3]
    clouds = F.transform_points(F.pose_matrix(env.nominal.object_poses), env.keypoints)
    return int(np.argmin(np.linalg.norm(clouds - cur[None], axis=2).sum(axis=1)))


@pytest.mark.parametrize("j", [20, 150])
def test_window_features_hold_knots_k_star_and_the_next(insert, j):
    insert.reset(seed=0)
    nom = insert.nominal
    assert len(nom) == 190
    # The peg exactly where the nominal has it at knot j (the nominal moves there:
    # neighbouring knots are at least 0.3 mm apart), so k* = j.
    peg = nom.object_poses[j]
    insert.world.set_pose(insert.scene.peg, peg[:3], peg[3:])
    assert _progress(insert, peg) == j
    obs, ev = insert._observe()
    assert ev["k_star"] == j
    knots = [j, j + 1]
    want = np.stack([_nominal_command(nom, k) for k in knots])
    np.testing.assert_allclose(obs["nominal_command"], want, atol=2e-6)
    np.testing.assert_array_equal(obs["contact_pc"], nom.contact_points[knots])
    np.testing.assert_array_equal(obs["contact_mask"], nom.contact_mask[knots])
    np.testing.assert_allclose(obs["nominal_wrench"], nom.wrenches[knots].reshape(2, 18),
                               rtol=1e-6, atol=1e-6)
    ee = insert.robot.ee_pose()
    np.testing.assert_allclose(obs["nominal_pose_difference"],
                               np.stack([relative_vector(ee, nom.ee_poses[k]) for k in knots]),
                               atol=2e-6)
    # The first row of the point-cloud difference is knot j's cloud minus the peg's: zero.
    np.testing.assert_allclose(obs["pc_difference"][0], 0.0, atol=1e-6)
    assert np.abs(obs["pc_difference"][1]).max() > 1e-4


def test_the_window_at_reset_and_the_planned_command_at_step_t(insert):
    obs, info = insert.reset(seed=0)
    nom = insert.nominal
    assert info["k_star"] == 0 and info["t"] == 0
    np.testing.assert_allclose(obs["nominal_command"],
                               np.stack([_nominal_command(nom, 0), _nominal_command(nom, 1)]),
                               atol=2e-6)
    np.testing.assert_allclose(obs["planned_command"], _nominal_command(nom, 0), atol=2e-6)
    for _ in range(3):
        obs, _, _, _, info = insert.step(np.zeros(6))
    assert info["t"] == 3
    # The planned command follows time (knot t), the window follows progress (knot k*).
    np.testing.assert_allclose(obs["planned_command"], _nominal_command(nom, 3), atol=2e-6)
    k = info["k_star"]
    assert k == _progress(insert, insert.world.pose(insert.scene.peg))
    np.testing.assert_allclose(obs["nominal_command"],
                               np.stack([_nominal_command(nom, k), _nominal_command(nom, k + 1)]),
                               atol=2e-6)


# -- Pivot-v0's observed block: Table 7.5's position, yaw and friction errors --------------
def _block_errors(level: str, n: int = 600) -> dict[str, np.ndarray]:
    e = PivotEnv(split="train", perturbation=level, objects=("peg",))
    rng = np.random.default_rng(7)
    rows = {"x": [], "y": [], "yaw": [], "friction": [], "mass": [], "offset": []}
    for _ in range(n):
        c = e._sample_context(rng)
        hat = e._perturb(c, rng)
        rel = F.relative(F.pose_matrix(c.block_pose), F.pose_matrix(hat.block_pose))
        rows["x"].append(rel[0, 3])
        rows["y"].append(rel[1, 3])
        rows["yaw"].append(Rotation.from_matrix(rel[:3, :3]).as_euler("xyz")[2])
        rows["friction"].append(hat.block_friction - c.block_friction)
        rows["mass"].append(hat.object_mass / c.object_mass)
        rows["offset"].append(hat.object_offset - c.object_offset)
        assert abs(rel[2, 3]) < 1e-12  # the block stays on the table
    e.close()
    return {k: np.asarray(v) for k, v in rows.items()}


@pytest.mark.parametrize("level, x_max", [("narrow", 5 * MM), ("wide", 10 * MM)])
def test_pivot_observed_block_is_moved_by_table_7_5(level, x_max):
    d = _block_errors(level)
    x, y = d["x"], d["y"]
    # x ~ U[0, x_max] out of the face: never negative, mostly well above zero.
    assert x.min() >= -1e-12 and x.max() <= x_max + 1e-12
    assert np.mean(x > 0.1 * x_max) > 0.85                       # 90% expected
    assert x.max() > 0.95 * x_max
    assert x.mean() == pytest.approx(x_max / 2, rel=0.08)        # 2.5 / 5 mm
    assert x.std() == pytest.approx(x_max / math.sqrt(12), rel=0.1)
    # y ~ U[-1, 1] mm along the face.
    assert np.abs(y).max() <= 1 * MM + 1e-12 and np.abs(y).max() > 0.95 * MM
    assert y.std() == pytest.approx(MM / math.sqrt(3), rel=0.1)  # 0.577 mm
    # yaw ~ N(0, 0.001) narrow, N(0, 0.01) wide.
    sigma = {"narrow": 0.001, "wide": 0.01}[level]
    assert d["yaw"].std() == pytest.approx(sigma, rel=0.1)
    assert abs(d["yaw"].mean()) < 4 * sigma / math.sqrt(len(x))


def test_pivot_observed_friction_mass_and_offset_spread_as_table_7_5():
    d = _block_errors("narrow")
    assert d["friction"].std() == pytest.approx(0.03, rel=0.1)   # N(0, 0.03) added
    assert d["mass"].mean() == pytest.approx(1.0, abs=0.005)      # N(1, 0.03) multiplier
    assert d["mass"].std() == pytest.approx(0.03, rel=0.1)
    off = d["offset"]                                             # U[-0.5, 0.5] mm
    assert np.abs(off).max() <= 0.5 * MM + 1e-12
    assert off.std() == pytest.approx(MM / math.sqrt(12), rel=0.1)


def test_pivot_reset_observes_a_moved_block():
    e = PivotEnv(perturbation="narrow", objects=("peg",))
    e.reset(seed=5)
    c, hat = e.context, e.context_hat
    e.close()
    local = F.relative(F.pose_matrix(c.block_pose), F.pose_matrix(hat.block_pose))[:3, 3]
    assert 0.0 < local[0] <= 5 * MM
    assert np.linalg.norm(local) > 1e-5  # not the true block
