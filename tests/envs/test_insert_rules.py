"""Insert-v0's task rules against values worked out by hand (fast: one env, one reset).

Table 7.4's context draws and Table 7.5's perturbation are checked with a scripted
random generator that records the bounds it is asked for and returns chosen values, so
every field of the drawn context is a hand computation; the success test sits on its
two tolerances (exactly on, one float past); the SDF reward of eq. 7.5 is evaluated
on hand-placed sample points; the scripted nominal's bookkeeping is checked knot by knot
and against its own physics at the first knot.
"""

from __future__ import annotations

import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from contactbench.envs import features as F
from contactbench.envs.base import integrate
from contactbench.envs.nominal import to_jsonable
from contactbench.envs.tasks.insert import InsertContext, InsertEnv
from contactbench.planners.scripted import InsertionScript

MM = 1e-3
IDENTITY_Q = (0.0, 0.0, 0.0, 1.0)
FLIP_X = (1.0, 0.0, 0.0, 0.0)  # rotation by pi about x, (x, y, z, w)
# rect_12 (IndustReal): peg 11.957 mm square, 50 mm long; hole 12.1778 mm, 28 mm high,
# 23 mm deep, so its floor is 5 mm above the socket origin.
RECT12_PEG, RECT12_HOLE, PEG_LENGTH, HOLE_FLOOR = 0.011957, 0.0121778, 0.05, 0.005


class ScriptedRng:
    """Stands in for a numpy Generator: records each draw's parameters, returns set values."""

    def __init__(self, *values):
        self.values = [np.asarray(v, dtype=np.float64) for v in values]
        self.calls: list[tuple] = []

    def _next(self):
        return self.values.pop(0)

    def integers(self, n):
        self.calls.append(("integers", n))
        return int(self._next())

    def uniform(self, low, high):
        self.calls.append(("uniform", tuple(np.atleast_1d(low)), tuple(np.atleast_1d(high))))
        return self._next()

    def normal(self, mean, std):
        self.calls.append(("normal", tuple(np.atleast_1d(mean)), tuple(np.atleast_1d(std))))
        return self._next()


def quat(rotvec) -> np.ndarray:
    return Rotation.from_rotvec(rotvec).as_quat()


def same_rotation(q1, q2, atol=1e-12) -> bool:
    return abs(abs(float(np.dot(q1, q2))) - 1.0) < atol


@pytest.fixture(scope="module")
def env():
    e = InsertEnv(perturbation="narrow", geometries=("rect_12", "round_8"))
    e.reset(seed=0)
    # What the reset left, before any test re-places the scene.
    e.after_reset = SimpleNamespace(context=e.context, context_hat=e.context_hat,
                                    ee0=e._ee0.copy(), nominal=e.nominal,
                                    keypoints=e.keypoints.copy())
    yield e
    e.close()


def _ctx(**kw) -> InsertContext:
    """A hand-built rect_12 context: socket at (0.1, 0.2, 0) turned 90 deg about z."""
    base = dict(geometry="rect_12",
                socket_pose=np.r_[0.1, 0.2, 0.0, quat((0, 0, math.pi / 2))],
                socket_friction=0.5, peg_friction=1.0,
                peg_start=np.r_[0.001, 0.0, 0.044, IDENTITY_Q],
                peg_in_hand=np.r_[0.0, 0.0, 0.04, FLIP_X], peg_mass=0.05)
    base.update(kw)
    return InsertContext(**base)


# -- construction ---------------------------------------------------------------------------
def test_bad_geometries_are_rejected_with_the_allowed_list():
    allowed = "('round_8', 'round_12', 'round_16', 'rect_8', 'rect_12', 'rect_16')"
    for bad in ([], ("rect_12", "hex_8"), "hex_8"):
        with pytest.raises(ValueError) as err:
            InsertEnv(geometries=bad)
        assert str(err.value) == (f"geometries must be a non-empty subset of {allowed}; got "
                                  f"{bad!r}")


def test_one_geometry_as_a_string_and_a_custom_script():
    script = InsertionScript(pre_insert_height=0.007)
    e = InsertEnv(geometries="rect_12", script=script)
    try:
        assert e.geometries == ("rect_12",)
        assert e.script is script
    finally:
        e.close()


def test_default_script_and_the_separate_nominal_scene(env):
    assert env.script == InsertionScript()
    assert env.geometries == ("rect_12", "round_8")
    scene = env._nominal_scene()
    assert scene is env._nominal_scene()  # built once
    assert scene.world is not env.world and scene.robot is not env.robot
    assert scene.world.physics == env.physics
    # The same base as the env's robot: (-0.55, 0, 0) (the URDF's base link is 5 cm up).
    np.testing.assert_allclose(scene.world.pose(scene.robot.body)[:3], (-0.55, 0.0, 0.05),
                               atol=1e-12)
    np.testing.assert_allclose(env.world.pose(env.robot.body)[:3], (-0.55, 0.0, 0.05),
                               atol=1e-12)
    assert sorted(scene.pairs) == ["rect_12", "round_8"]


# -- Table 7.4: the context -----------------------------------------------------------------
def test_train_context_is_table_7_4_drawn_in_order(env):
    rng = ScriptedRng(0,                        # geometry index: rect_12
                      (0.03, 0.02, 0.0),        # socket position
                      (0.01, -0.02, 0.03),      # socket rotation vector
                      (0.004, -0.003, 0.006),   # peg tip offset
                      (0.02, 0.0, -0.01),       # peg rotation vector
                      (1.1,), (0.95,))          # friction multipliers
    c = env._sample_context(rng)
    assert rng.calls == [
        ("integers", 2),
        ("uniform", (-0.10, 0.00, 0.0), (0.10, 0.05, 0.0)),
        ("normal", (0.0, 0.0, 0.0), (0.05, 0.05, 0.05)),
        ("uniform", (-0.01, -0.01, 0.0), (0.01, 0.01, 0.01)),
        ("normal", (0.0, 0.0, 0.0), (0.05, 0.05, 0.05)),
        ("uniform", (0.8,), (1.2,)),
        ("uniform", (0.9,), (1.1,)),
    ]
    assert c.geometry == "rect_12"
    np.testing.assert_allclose(c.socket_pose, np.r_[0.03, 0.02, 0.0, quat((0.01, -0.02, 0.03))],
                               atol=1e-15)
    # The tip 28 mm (socket top) + 10 mm above the socket frame, plus the offset: 0.044.
    np.testing.assert_allclose(c.peg_start, np.r_[0.004, -0.003, 0.044, quat((0.02, 0, -0.01))],
                               atol=1e-15)
    assert c.socket_friction == pytest.approx(0.5 * 1.1, abs=1e-15)   # IndustReal's 0.5
    assert c.peg_friction == pytest.approx(1.0 * 0.95, abs=1e-15)     # IndustReal's 1.0
    # Grasped 40 mm above the tip, pointing down.
    np.testing.assert_allclose(c.peg_in_hand[:3], (0.0, 0.0, 0.04), atol=1e-15)
    assert same_rotation(c.peg_in_hand[3:], FLIP_X)
    # 8000 kg/m^3 * 11.957 mm * 11.957 mm * 50 mm = 0.05719 kg.
    assert c.peg_mass == pytest.approx(8000 * 0.011957**2 * 0.05, rel=1e-12)
    assert c.peg_mass == pytest.approx(0.0571879, abs=1e-7)


def test_second_geometry_is_drawn_by_the_index(env):
    c = env._sample_context(ScriptedRng(1, (0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0),
                                        (1.0,), (1.0,)))
    assert c.geometry == "round_8"
    # pi * (7.986 mm / 2)^2 * 50 mm * 8000 kg/m^3 = 0.02004 kg
    assert c.peg_mass == pytest.approx(8000 * math.pi * 0.003993**2 * 0.05, rel=1e-12)


def test_test_split_rejects_draws_inside_the_training_support(env, monkeypatch):
    monkeypatch.setattr(env, "split", "test")
    inside, outside = (0.0, 0.02, 0.0), (0.15, -0.1, 0.05)
    rng = ScriptedRng(0, inside, outside,
                      (0.01, 0.0, 0.0), (0.2, 0.0, 0.0),       # |0.01| <= 0.05: rejected
                      (0.0, 0.0, 0.005), (0.04, 0.0, 0.0),     # peg offset: inside, outside
                      (0.0, 0.0, 0.0), (0.0, -0.15, 0.0),      # peg rotation
                      (1.0,), (1.3,), (1.0,), (1.15,))         # frictions
    c = env._sample_context(rng)
    test_bounds = [call for call in rng.calls if call[0] == "uniform"]
    assert test_bounds[0] == ("uniform", (-0.10, -0.20, 0.0), (0.20, 0.20, 0.10))
    assert test_bounds[2] == ("uniform", (-0.05, -0.05, 0.0), (0.05, 0.05, 0.05))
    assert test_bounds[4] == ("uniform", (0.6,), (1.4,))
    assert test_bounds[6] == ("uniform", (0.8,), (1.2,))
    assert ("normal", (0.0, 0.0, 0.0), (0.1, 0.1, 0.1)) in rng.calls
    np.testing.assert_allclose(c.socket_pose, np.r_[outside, quat((0.2, 0, 0))], atol=1e-15)
    np.testing.assert_allclose(c.peg_start, np.r_[0.04, 0.0, 0.038, quat((0, -0.15, 0))],
                               atol=1e-15)
    assert c.socket_friction == pytest.approx(0.65, abs=1e-15)  # 0.5 * 1.3
    assert c.peg_friction == pytest.approx(1.15, abs=1e-15)


def test_seeded_train_contexts_stay_inside_table_7_4(env):
    rng = np.random.default_rng(4)
    rows = [env._sample_context(rng) for _ in range(300)]
    sock = np.array([c.socket_pose[:3] for c in rows])
    off = np.array([c.peg_start[:3] for c in rows]) - (0.0, 0.0, 0.038)
    fs = np.array([c.socket_friction for c in rows])
    fp = np.array([c.peg_friction for c in rows])
    # x in [-0.10, 0.10], y in [0, 0.05], z = 0; the tip offset in [-10, 10]^2 x [0, 10] mm.
    assert np.all(sock.min(0) >= (-0.10, 0.0, 0.0)) and np.all(sock.max(0) <= (0.10, 0.05, 0.0))
    assert sock[:, 0].min() < -0.099 and sock[:, 0].max() > 0.099 and sock[:, 1].max() > 0.049
    assert np.all(off.min(0) >= -0.01 - 1e-15) and np.all(off.max(0) <= 0.01 + 1e-15)
    assert off[:, 2].min() >= -1e-15 and off[:, 2].max() > 0.0095
    # 0.5 * U[0.8, 1.2] and 1.0 * U[0.9, 1.1].
    assert 0.40 <= fs.min() < 0.402 and 0.598 < fs.max() <= 0.60
    assert 0.90 <= fp.min() < 0.902 and 1.098 < fp.max() <= 1.10
    assert {c.geometry for c in rows} == {"rect_12", "round_8"}


def _curriculum_rng(depth):
    return ScriptedRng(0, (0.03, 0.02, 0.0), (0, 0, 0), (0.004, -0.003, 0.006), (0.02, 0, 0),
                       depth, (1.0,), (1.0,))


@pytest.mark.parametrize("level, depth, start", [
    (0.02, 0.015, (0.0, 0.0, 0.013)),   # 15 mm down into the 28 mm hole, on its axis
    (0.02, 1e-9, (0.0, 0.0, 0.028 - 1e-9)),
    (0.02, 0.0, None),                  # not below the socket top: the drawn start
    (0.02, -0.004, None),
])
def test_curriculum_starts_the_peg_in_the_hole(env, monkeypatch, level, depth, start):
    monkeypatch.setattr(env, "curriculum_level", level)
    rng = _curriculum_rng(depth)
    c = env._sample_context(rng)
    assert rng.calls[5] == ("uniform", (-0.01,), (level,))
    if start is None:
        np.testing.assert_allclose(c.peg_start, np.r_[0.004, -0.003, 0.044, quat((0.02, 0, 0))],
                                   atol=1e-15)
    else:
        np.testing.assert_allclose(c.peg_start, np.r_[start, IDENTITY_Q], atol=1e-15)
    assert c.peg_friction == 1.0 and c.socket_friction == 0.5  # drawn after the depth


def test_curriculum_level_below_its_floor_draws_the_floor(env, monkeypatch):
    monkeypatch.setattr(env, "curriculum_level", -0.05)
    rng = _curriculum_rng(-0.01)
    env._sample_context(rng)
    assert rng.calls[5] == ("uniform", (-0.01,), (-0.01,))  # U[low, max(level, low)]


# -- Table 7.5: the observed context --------------------------------------------------------
def test_narrow_perturbation_composes_in_the_socket_and_hand_frames(env):
    ctx = _ctx()
    rng = ScriptedRng((0.0004, -0.0003, 0.0002), (0.0, 0.0, 0.001),   # socket error
                      (0.0001, 0.0002, 0.0003), (0.0, 0.0, 0.0),      # in-hand error
                      (-0.02,), (0.05,))                              # friction errors
    hat = env._perturb(ctx, rng)
    h = 0.5 * MM
    assert rng.calls == [("uniform", (-h, -h, 0.0), (h, h, h)),
                         ("normal", (0.0, 0.0, 0.0), (0.001, 0.001, 0.001)),
                         ("uniform", (-h, -h, 0.0), (h, h, h)),
                         ("normal", (0.0, 0.0, 0.0), (0.001, 0.001, 0.001)),
                         ("normal", (0.0,), (0.03,)), ("normal", (0.0,), (0.03,))]
    # Socket turned 90 deg about z: its (0.4, -0.3) mm error is (0.3, 0.4) mm in the world.
    np.testing.assert_allclose(hat.socket_pose[:3], (0.1003, 0.2004, 0.0002), atol=1e-15)
    assert same_rotation(hat.socket_pose[3:], quat((0, 0, math.pi / 2 + 0.001)))
    # The hand frame is flipped about x: (0.1, 0.2, 0.3) mm -> (0.1, -0.2, -0.3) mm.
    np.testing.assert_allclose(hat.peg_in_hand[:3], (0.0001, -0.0002, 0.0397), atol=1e-15)
    assert same_rotation(hat.peg_in_hand[3:], FLIP_X)
    assert hat.socket_friction == pytest.approx(0.48, abs=1e-15)   # 0.5 - 0.02
    assert hat.peg_friction == pytest.approx(1.05, abs=1e-15)      # 1.0 + 0.05
    # The rest is the true context: the robot knows its own pose.
    assert hat.geometry == ctx.geometry and hat.peg_mass == ctx.peg_mass
    assert hat.peg_start is ctx.peg_start


def test_wide_perturbation_reads_the_wide_column(env, monkeypatch):
    monkeypatch.setattr(env, "perturbation", "wide")
    rng = ScriptedRng((0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0), (0.0,), (0.0,))
    env._perturb(_ctx(), rng)
    assert rng.calls == [("uniform", (-MM, -MM, 0.0), (MM, MM, MM)),
                         ("normal", (0.0, 0.0, 0.0), (0.01, 0.01, 0.01)),
                         ("uniform", (-MM, -MM, 0.0), (MM, MM, MM)),
                         ("normal", (0.0, 0.0, 0.0), (0.01, 0.01, 0.01)),
                         ("normal", (0.0,), (0.08,)), ("normal", (0.0,), (0.08,))]


@pytest.mark.parametrize("noise, friction", [(-0.0101, 0.0), (-0.0099, 0.0001)])
def test_perturbed_friction_is_clamped_at_zero(env, noise, friction):
    ctx = _ctx(socket_friction=0.01, peg_friction=0.01)
    hat = env._perturb(ctx, ScriptedRng((0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0),
                                        (noise,), (noise,)))
    assert hat.socket_friction == pytest.approx(friction, abs=1e-15)
    assert hat.peg_friction == pytest.approx(friction, abs=1e-15)


@pytest.mark.parametrize("level, bound", [("narrow", 0.5 * MM), ("wide", 1.0 * MM)])
def test_seeded_socket_error_stays_within_table_7_5(env, monkeypatch, level, bound):
    monkeypatch.setattr(env, "perturbation", level)
    rng = np.random.default_rng(9)
    ctx = _ctx()
    tc = F.pose_matrix(ctx.socket_pose)
    errs = np.array([F.relative(tc, F.pose_matrix(env._perturb(ctx, rng).socket_pose))[:3, 3]
                     for _ in range(400)])
    # Within the bound, and up to it: the largest of 400 lateral errors is over 0.99 of it.
    assert np.abs(errs[:, :2]).max() <= bound + 1e-15
    assert np.abs(errs[:, :2]).max() > 0.99 * bound
    assert errs[:, 2].min() >= -1e-15 and 0.99 * bound < errs[:, 2].max() <= bound + 1e-15


# -- the episode ----------------------------------------------------------------------------
def test_ee_start_holds_the_peg_at_its_start(env):
    # Peg tip at socket + Rz(90) (1, 0, 44) mm = (0.1, 0.201, 0.044); the grasp 40 mm above
    # it along the peg, pointing down.
    ee = env._ee_start(_ctx())
    np.testing.assert_allclose(ee[:3], (0.1, 0.201, 0.084), atol=1e-15)
    rot = Rotation.from_rotvec((0, 0, math.pi / 2)) * Rotation.from_quat(FLIP_X)
    assert same_rotation(ee[3:], rot.as_quat())


def test_initialize_episode_places_the_true_context(env):
    ctx = _ctx()
    hat = replace(ctx, socket_pose=np.r_[0.105, 0.2, 0.0, ctx.socket_pose[3:]],
                  peg_in_hand=np.r_[0.001, 0.0, 0.04, FLIP_X])
    setup = env._initialize_episode(ctx, hat)
    np.testing.assert_allclose(setup.initial_command[:3], (0.1, 0.201, 0.084), atol=1e-15)
    np.testing.assert_array_equal(env._ee0, setup.initial_command)
    assert env.dims.hole_size_m == RECT12_HOLE and env.dims.peg_size_m == RECT12_PEG
    assert setup.keypoints.shape == (64, 3)
    # Keypoints: on the peg's surface (tip at 0, 50 mm long, 5.98 mm half width).
    assert np.all(np.abs(setup.keypoints[:, :2]).max(axis=1) <= RECT12_PEG / 2 + 1e-9)
    assert setup.keypoints[:, 2].min() >= -1e-9 and setup.keypoints[:, 2].max() <= 0.05 + 1e-9
    assert env._sdf_points.shape == (1000, 3)
    # The camera looks 3 cm above the socket origin.
    np.testing.assert_allclose(setup.camera_target, (0.1, 0.2, 0.03), atol=1e-15)
    np.testing.assert_allclose(env._socket_inv @ F.pose_matrix(ctx.socket_pose), np.eye(4),
                               atol=1e-15)
    # The peg sits where the true context puts it, the socket at the true pose.
    w = env.world
    np.testing.assert_allclose(w.pose(env.scene.socket)[:3], (0.1, 0.2, 0.0), atol=1e-9)
    assert env.scene.geometry == "rect_12"


# -- success --------------------------------------------------------------------------------
@pytest.fixture()
def at_origin(env, monkeypatch):
    """The scene placed for a socket at the world origin; a function that fakes the peg pose."""
    socket = np.r_[0.0, 0.0, 0.0, IDENTITY_Q]
    ctx = _ctx(socket_pose=socket, peg_start=np.r_[0.0, 0.0, 0.044, IDENTITY_Q])
    env._initialize_episode(ctx, ctx)
    monkeypatch.setattr(env, "context", ctx)
    real = env.world.pose

    def put(pos, q=IDENTITY_Q):
        pose = np.r_[pos, q]
        monkeypatch.setattr(env.world, "pose",
                            lambda body: pose.copy() if body == env.scene.peg else real(body))
    return put


def _exactly_above_floor(h: float) -> float:
    """z with z - floor == h in floating point."""
    z = HOLE_FLOOR + h
    for _ in range(8):
        d = (z - env_floor()) - h
        if d == 0:
            return z
        z = np.nextafter(z, -np.inf if d > 0 else np.inf)
    raise AssertionError(h)


def env_floor() -> float:
    from contactbench.geometry.assets import INDUSTREAL

    return INDUSTREAL["rect_12"].hole_bottom_z_m


def test_success_on_the_height_tolerance(env, at_origin):
    z = _exactly_above_floor(1e-3)
    at_origin((0.0, 0.0, z))
    ev = env._evaluate()
    assert ev["tip_height_m"] == 1e-3 and ev["tip_lateral_m"] == 0.0 and ev["success"] is True
    at_origin((0.0, 0.0, np.nextafter(z, 1.0)))
    ev = env._evaluate()
    assert ev["tip_height_m"] > 1e-3 and ev["tip_lateral_m"] == 0.0
    assert ev["success"] is False  # the height alone fails
    at_origin((0.0, 0.0, 0.0))     # 5 mm below the floor (through it): still home
    ev = env._evaluate()
    assert ev["tip_height_m"] == pytest.approx(-0.005, abs=1e-15) and ev["success"] is True


def test_success_on_the_lateral_tolerance(env, at_origin):
    half = RECT12_HOLE / 2  # 6.0889 mm
    at_origin((half, 0.0, HOLE_FLOOR))
    ev = env._evaluate()
    assert ev["tip_lateral_m"] == half and ev["success"] is True
    at_origin((0.0, np.nextafter(half, 1.0), HOLE_FLOOR))
    ev = env._evaluate()
    assert ev["tip_lateral_m"] > half and ev["tip_height_m"] <= 1e-3
    assert ev["success"] is False  # the lateral offset alone fails
    # 3-4-5: (3.6, 4.8) mm off the axis is 6.0 mm, inside 6.0889 mm.
    at_origin((0.0036, -0.0048, HOLE_FLOOR + 0.0009))
    ev = env._evaluate()
    assert ev["tip_lateral_m"] == pytest.approx(0.006, abs=1e-15) and ev["success"] is True
    at_origin((0.0037, -0.0049, HOLE_FLOOR + 0.0009))  # 6.14 mm: outside
    assert env._evaluate()["success"] is False


@pytest.mark.parametrize("lift_mm, lateral_mm, ok", [
    (0.99, 0.0, True), (1.01, 0.0, False), (0.0, 6.08, True), (0.0, 6.10, False)])
def test_success_in_a_tilted_socket(env, lift_mm, lateral_mm, ok):
    # Real poses through the physics world, in a socket tilted by 0.3 rad about x.
    socket = np.r_[0.02, 0.01, 0.0, quat((0.3, 0.0, 0.0))]
    ctx = _ctx(socket_pose=socket)
    env._initialize_episode(ctx, ctx)
    peg = F.compose(socket, np.r_[0.0, lateral_mm * MM, HOLE_FLOOR + lift_mm * MM, IDENTITY_Q])
    env.world.set_pose(env.scene.peg, peg[:3], peg[3:])
    env.context = ctx
    ev = env._evaluate()
    assert ev["tip_height_m"] == pytest.approx(lift_mm * MM, abs=1e-9)
    assert ev["tip_lateral_m"] == pytest.approx(lateral_mm * MM, abs=1e-9)
    assert ev["success"] is ok
    assert ev["geometry"] == "rect_12"
    np.testing.assert_allclose(ev["_peg"], F.pose_matrix(env.world.pose(env.scene.peg)),
                               atol=1e-15)
    np.testing.assert_allclose(env._manipuland_pose()[:3], peg[:3], atol=1e-9)


def test_penetration_is_the_peg_socket_contact(env, at_origin, monkeypatch):
    at_origin((0.0, 0.0, HOLE_FLOOR))
    asked = []

    def contacts(a, b):
        asked.append((a, b))
        return SimpleNamespace(penetration=0.00042)
    monkeypatch.setattr(env.world, "contacts", contacts)
    assert env._evaluate()["penetration_m"] == 0.00042
    assert asked == [(env.scene.peg, env.scene.socket)]


# -- eq. 7.5: the SDF reward ----------------------------------------------------------------
@pytest.fixture()
def goal_at(env):
    """_prepare_nominal with the goal peg at (0.1, 0.2, 0.005), unrotated."""
    nom = replace(env.after_reset.nominal, goal=np.r_[0.1, 0.2, 0.005, IDENTITY_Q])
    env.keypoints = env.after_reset.keypoints
    env._initialize_episode(_ctx(), _ctx())  # dims: rect_12
    env._prepare_nominal(nom)
    return F.pose_matrix(nom.goal)


def test_prepare_nominal_frames_the_goal_peg(env, goal_at):
    # The primitive is centred: (0.1, 0.2, 0.005) + 25 mm up the peg is its origin.
    want = np.eye(4)
    want[:3, 3] = (-0.1, -0.2, -0.030)
    np.testing.assert_allclose(env._sdf_frame, want, atol=1e-15)
    assert env._sdf_shape == ("box", (RECT12_PEG, RECT12_PEG, PEG_LENGTH))
    np.testing.assert_allclose(env._goal_t, goal_at, atol=0)


@pytest.mark.parametrize("points, shift, mean", [
    ([(0.0, 0.0, 0.052)], (0, 0, 0), 0.002),                        # 2 mm over the top
    ([(0.0, 0.0, 0.02)], (0, 0, 0), 0.0),                           # inside: 0
    ([(0.0, 0.0, 0.052), (0.0, 0.0, 0.02)], (0, 0, 0), 0.001),      # the mean of 2 and 0
    ([(RECT12_PEG / 2, 0.0, 0.025)], (0.01, 0, 0), 0.01),           # peg moved 10 mm in x
    ([(0.0, 0.0, 0.0)], (0.0, 0.0, -0.003), 0.003),                 # tip 3 mm under the floor
])
def test_sdf_reward_is_minus_log_of_the_mean_outside_distance(env, goal_at, monkeypatch,
                                                              points, shift, mean):
    monkeypatch.setattr(env, "_sdf_points", np.asarray(points, dtype=np.float64))
    peg = goal_at.copy()
    peg[:3, 3] += shift
    r = env._task_reward({"_peg": peg})
    assert r == pytest.approx(-math.log(mean + 1e-4), abs=1e-9)  # e.g. -log(0.0021) = 6.166


def test_sdf_reward_of_the_home_peg_is_minus_log_of_the_epsilon(env, goal_at):
    r = env._task_reward({"_peg": goal_at})
    assert r == pytest.approx(-math.log(1e-4), abs=1e-9)  # 9.2103


# -- the scripted nominal -------------------------------------------------------------------
# mutmut reruns only the tests that call a mutated function, and a module fixture's calls
# count for the first test only: this test plans its own nominal.
def test_scripted_nominal_bookkeeping_goal_and_first_steps(env, monkeypatch):
    s = env.after_reset
    hat = s.context_hat
    monkeypatch.setattr(env, "_ee0", s.ee0)
    nom = env.plan_nominal(hat, np.random.default_rng(0))
    for key, value in s.nominal.arrays().items():  # deterministic: the reset's nominal
        np.testing.assert_array_equal(nom.arrays()[key], value, err_msg=key)
    assert nom.dt == 0.02  # 50 Hz control
    k = len(nom)
    assert nom.ee_poses.shape == (k, 7) and nom.command_poses.shape == (k, 7)
    assert nom.command_twists.shape == (k, 6) and nom.object_poses.shape == (k, 7)
    assert nom.contact_points.shape == (k, 64, 3) and nom.contact_mask.shape == (k, 64)
    assert nom.wrenches.shape == (k, 3, 6)
    # The goal: the peg on the floor of the observed socket, 5 mm above its origin, unturned.
    want = F.compose(hat.socket_pose, np.r_[0.0, 0.0, 0.005, IDENTITY_Q])
    np.testing.assert_allclose(nom.goal, want, atol=1e-15)
    # The recorded twists integrate into the recorded set-points, from the start.
    cmd = s.ee0.copy()
    for t in range(k):
        cmd = integrate(cmd, nom.command_twists[t], nom.dt)
        np.testing.assert_allclose(cmd, nom.command_poses[t], atol=1e-12)
    p = nom.provenance
    assert p.planner == "scripted-insertion" and p.status == "SUCCESS"
    assert p.params == to_jsonable(env.script) and p.params["pre_insert_height"] == 0.005
    assert p.iterations is None and 0.0 < p.time_s < 30.0
    # The wrist row is the fingers' sum.
    np.testing.assert_allclose(nom.wrenches[:, 2], nom.wrenches[:, 0] + nom.wrenches[:, 1],
                               atol=1e-9)
    # It ends with the peg home in the observed socket, upright; it started above the top.
    tip = F.relative(F.pose_matrix(hat.socket_pose), F.pose_matrix(nom.object_poses[-1]))
    assert abs(tip[2, 3] - 0.005) < 1e-3 and math.hypot(tip[0, 3], tip[1, 3]) < 0.5e-3
    assert tip[2, 2] > math.cos(0.01)
    first = F.relative(F.pose_matrix(hat.socket_pose), F.pose_matrix(nom.object_poses[0]))
    assert first[2, 3] > 0.028
    # Knot 0 is the placed nominal scene; knot 1 is one control step (5 physics steps) of
    # the impedance towards the first set-point with its twist fed forward.
    scene = env._nominal_scene()
    scene.place(hat, s.ee0)
    ee = scene.robot.ee_pose()
    np.testing.assert_allclose(nom.ee_poses[0], ee, atol=1e-12)
    np.testing.assert_allclose(nom.object_poses[0], scene.world.pose(scene.peg), atol=1e-12)
    np.testing.assert_allclose(nom.wrenches[0], scene.wrenches(ee), atol=1e-9)
    pts, mask = F.pad_points(F.transform_points(F.inverse(F.pose_matrix(ee)),
                                                scene.contact_cloud()), 64)
    np.testing.assert_allclose(nom.contact_points[0], pts, atol=1e-9)
    np.testing.assert_array_equal(nom.contact_mask[0], mask)
    assert mask.sum() > 0  # the fingers touch the peg
    assert np.linalg.norm(nom.command_twists[0]) > 1e-4  # moving off at once
    scene.robot.set_target(nom.command_poses[0], nom.command_twists[0])
    scene.robot.update_model()
    for _ in range(5):
        scene.robot.apply_torques()
        scene.world.step()
    np.testing.assert_allclose(nom.ee_poses[1], scene.robot.ee_pose(), atol=1e-12)
    np.testing.assert_allclose(nom.object_poses[1], scene.world.pose(scene.peg), atol=1e-12)


def test_the_wait_for_the_arm_to_stop_reads_its_linear_speed(env, monkeypatch):
    # The script inserts once the end effector moves slower than 0.3 mm/s (a linear
    # speed): spinning it at 1 rad/s about each axis on top must not change the nominal.
    s = env.after_reset
    monkeypatch.setattr(env, "_ee0", s.ee0)
    robot = env._nominal_scene().robot
    real = robot.ee_twist
    monkeypatch.setattr(robot, "ee_twist", lambda: np.r_[real()[:3], 1.0, 1.0, 1.0])
    nom = env.plan_nominal(s.context_hat, np.random.default_rng(0))
    assert len(nom) == len(s.nominal)
    np.testing.assert_array_equal(nom.command_poses, s.nominal.command_poses)


@pytest.mark.parametrize("geometry, spin_deg", [("rect_12", 90.0), ("round_8", 80.0)])
def test_nominal_aligns_a_square_peg_to_the_hole_and_keeps_a_round_one(env, geometry, spin_deg):
    # The peg starts spun 80 deg about the socket axis: a square peg is turned to the nearest
    # of its 4 symmetric spins (90 deg), a round one keeps its spin.
    socket = np.r_[0.0, 0.02, 0.0, IDENTITY_Q]
    ctx = _ctx(geometry=geometry, socket_pose=socket,
               peg_start=np.r_[0.0, 0.0, 0.044, quat((0, 0, math.radians(80.0)))])
    env._initialize_episode(ctx, ctx)
    nom = env.plan_nominal(ctx, np.random.default_rng(0))
    end = F.relative(F.pose_matrix(socket), F.pose_matrix(nom.object_poses[-1]))
    spin = math.degrees(math.atan2(end[1, 0], end[0, 0]))
    assert spin == pytest.approx(spin_deg, abs=1.0)
    assert end[2, 3] == pytest.approx(0.005, abs=1e-3)
    assert math.hypot(end[0, 3], end[1, 3]) < 0.5e-3
