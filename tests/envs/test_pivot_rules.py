"""Pivot-v0's task rules against values worked out by hand (fast: one env, one reset).

Table 7.4's context and Table 7.5's perturbation are drawn from a scripted generator
that records the bounds asked for and returns chosen values, so each field is a hand
computation; the 5 degree success test sits on both sides of its tolerance; the
nominal's provenance and its fallback (no plan: hold) are checked against the planner's
own result.
"""

from __future__ import annotations

import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import contactbench.envs.tasks.pivot.env as pivot_env
from contactbench.envs import features as F
from contactbench.envs.tasks.pivot import PivotEnv, cached_plan, hold_nominal
from contactbench.envs.tasks.pivot.context import PivotContext
from contactbench.envs.tasks.pivot.nominal import nominal_from_plan
from contactbench.envs.tasks.pivot.scene import object_samples, plan_problem, start_geometry
from contactbench.planners.result import PlanResult, PlanStatus

MM = 1e-3
IDENTITY_Q = (0.0, 0.0, 0.0, 1.0)
PEG_MASS, MU_ENV = 0.1018503396, 0.5  # planners.pivot's standard peg mass (kg), friction


class ScriptedRng:
    """Stands in for a numpy Generator: records each draw's parameters, returns set values."""

    def __init__(self, *values):
        self.values = [np.asarray(v, dtype=np.float64) for v in values]
        self.calls: list[tuple] = []

    def integers(self, n):
        self.calls.append(("integers", n))
        return int(self.values.pop(0))

    def uniform(self, low, high):
        self.calls.append(("uniform", tuple(np.atleast_1d(low)), tuple(np.atleast_1d(high))))
        return self.values.pop(0)

    def normal(self, mean, std):
        self.calls.append(("normal", tuple(np.atleast_1d(mean)), tuple(np.atleast_1d(std))))
        return self.values.pop(0)


def yaw_q(angle: float) -> np.ndarray:
    return Rotation.from_euler("z", angle).as_quat()


def same_rotation(q1, q2, atol=1e-12) -> bool:
    return abs(abs(float(np.dot(q1, q2))) - 1.0) < atol


@pytest.fixture(scope="module")
def env():
    e = PivotEnv(perturbation="narrow", objects=("peg",))
    e.reset(seed=0)
    e.after_reset = SimpleNamespace(context=e.context, context_hat=e.context_hat,
                                    nominal=e.nominal, start=e.initial_command.copy())
    yield e
    e.close()


def _ctx(**kw) -> PivotContext:
    """A hand-built peg context: the block face 3 cm in front of the origin, facing the robot."""
    base = dict(object="peg", block_pose=np.r_[0.03, 0.0, 0.0, yaw_q(math.pi)],
                block_friction=1.0, object_friction=0.5, object_mass=0.1, object_offset=0.0)
    base.update(kw)
    return PivotContext(**base)


# -- construction ---------------------------------------------------------------------------
def test_bad_objects_are_rejected_with_the_allowed_list():
    for bad in ([], ("peg", "mug"), "mug"):
        with pytest.raises(ValueError) as err:
            PivotEnv(objects=bad)
        assert str(err.value) == ("objects must be a non-empty subset of ('peg', 'box', "
                                  f"'bottle'); got {bad!r}")


def test_one_object_as_a_string():
    e = PivotEnv(objects="peg")
    try:
        assert e.objects == ("peg",)
        assert sorted(e.scene.bodies) == ["peg"]
    finally:
        e.close()


# -- Table 7.4: the context -----------------------------------------------------------------
def test_train_context_is_table_7_4_drawn_in_order(env):
    rng = ScriptedRng(0, (0.04, -0.03), (0.05,), (1.05,), (0.95,), (1.08,))
    c = env._sample_context(rng)
    assert rng.calls == [("integers", 1),
                         ("uniform", (0.0, -0.1), (0.1, 0.1)),
                         ("normal", (0.0,), (0.1,)),
                         ("uniform", (0.9,), (1.1,)),
                         ("uniform", (0.9,), (1.1,)),
                         ("uniform", (0.9,), (1.1,))]
    assert c.object == "peg"
    # The face 5 cm (the peg's length) behind the far end at x = -0.05, plus 4 cm: 0.04.
    np.testing.assert_allclose(c.block_pose[:3], (0.04, -0.03, 0.0), atol=1e-15)
    assert same_rotation(c.block_pose[3:], yaw_q(math.pi + 0.05))  # +x towards the robot
    assert c.block_friction == pytest.approx(1.05, abs=1e-15)
    assert c.object_friction == pytest.approx(0.5 * 0.95, abs=1e-15)
    assert c.object_mass == pytest.approx(PEG_MASS * 1.08, abs=1e-15)
    assert c.object_offset == 0.0


def test_the_drawn_object_sets_the_block_distance_and_mass(env, monkeypatch):
    monkeypatch.setattr(env, "objects", ("peg", "box", "bottle"))
    rng = ScriptedRng(1, (0.0, 0.0), (0.0,), (1.0,), (1.0,), (1.0,))
    c = env._sample_context(rng)
    assert rng.calls[0] == ("integers", 3)
    # The 20 cm box: the face at -0.05 + 0.20 = 0.15; its mass 0.3 kg.
    assert c.object == "box" and c.block_pose[0] == pytest.approx(0.15, abs=1e-15)
    assert c.object_mass == pytest.approx(0.3, abs=1e-15)
    c = env._sample_context(ScriptedRng(2, (0.0, 0.0), (0.0,), (1.0,), (1.0,), (1.0,)))
    assert c.object == "bottle" and c.block_pose[0] == pytest.approx(0.14, abs=1e-12)


def test_test_split_rejects_draws_inside_the_training_support(env, monkeypatch):
    monkeypatch.setattr(env, "split", "test")
    rng = ScriptedRng(0, (0.05, 0.0), (0.15, -0.15),   # position: inside, outside
                      (0.05,), (0.15,),                 # yaw: |0.05| <= 0.1 inside
                      (1.0,), (1.15,), (1.0,), (0.85,), (1.0,), (1.18,))
    c = env._sample_context(rng)
    assert rng.calls[1] == ("uniform", (0.0, -0.2), (0.2, 0.2))
    assert rng.calls[3] == ("normal", (0.0,), (0.2,))
    assert rng.calls[5] == rng.calls[7] == rng.calls[9] == ("uniform", (0.8,), (1.2,))
    np.testing.assert_allclose(c.block_pose[:3], (0.15, -0.15, 0.0), atol=1e-15)
    assert same_rotation(c.block_pose[3:], yaw_q(math.pi + 0.15))
    assert c.block_friction == pytest.approx(1.15, abs=1e-15)
    assert c.object_friction == pytest.approx(0.425, abs=1e-15)  # 0.5 * 0.85
    assert c.object_mass == pytest.approx(PEG_MASS * 1.18, abs=1e-15)


def test_seeded_train_contexts_stay_inside_table_7_4(env):
    rng = np.random.default_rng(3)
    rows = [env._sample_context(rng) for _ in range(300)]
    xy = np.array([c.block_pose[:2] for c in rows])
    # x = 0 + U[0, 0.1], y = U[-0.1, 0.1]; the block stands on the table.
    assert xy[:, 0].min() >= 0.0 and xy[:, 0].max() <= 0.1 and xy[:, 0].max() > 0.099
    assert np.abs(xy[:, 1]).max() <= 0.1 and np.abs(xy[:, 1]).max() > 0.099
    assert all(c.block_pose[2] == 0.0 for c in rows)
    bf = np.array([c.block_friction for c in rows])
    assert 0.9 <= bf.min() < 0.902 and 1.098 < bf.max() <= 1.1


# -- Table 7.5: the observed context --------------------------------------------------------
def test_narrow_perturbation_moves_the_block_along_its_own_axes(env):
    ctx = _ctx(block_pose=np.r_[0.1, 0.02, 0.0, yaw_q(math.pi)], block_friction=1.0,
               object_mass=0.2, object_offset=0.002)
    rng = ScriptedRng((0.003, 0.0005), (0.001,), (-0.02,), (1.03,), (0.0003,))
    hat = env._perturb(ctx, rng)
    assert rng.calls == [("uniform", (0.0, -MM), (5 * MM, MM)),
                         ("normal", (0.0,), (0.001,)),
                         ("normal", (0.0,), (0.03,)),
                         ("normal", (1.0,), (0.03,)),
                         ("uniform", (-0.5 * MM,), (0.5 * MM,))]
    # The block faces world -x: 3 mm out of its face is 3 mm towards -x.
    np.testing.assert_allclose(hat.block_pose[:3], (0.097, 0.0195, 0.0), atol=1e-15)
    assert same_rotation(hat.block_pose[3:], yaw_q(math.pi + 0.001))
    assert hat.block_friction == pytest.approx(0.98, abs=1e-15)
    assert hat.object_mass == pytest.approx(0.206, abs=1e-15)      # 0.2 * 1.03
    assert hat.object_offset == pytest.approx(0.0023, abs=1e-15)   # 2 + 0.3 mm
    assert hat.object == "peg" and hat.object_friction == ctx.object_friction


def test_wide_perturbation_reads_the_wide_column(env, monkeypatch):
    monkeypatch.setattr(env, "perturbation", "wide")
    rng = ScriptedRng((0.0, 0.0), (0.0,), (0.0,), (1.0,), (0.0,))
    env._perturb(_ctx(), rng)
    assert rng.calls == [("uniform", (0.0, -MM), (10 * MM, MM)),
                         ("normal", (0.0,), (0.01,)),
                         ("normal", (0.0,), (0.08,)),
                         ("normal", (1.0,), (0.08,)),
                         ("uniform", (-MM,), (MM,))]


@pytest.mark.parametrize("noise, friction", [(-0.0101, 0.0), (-0.0099, 0.0001)])
def test_perturbed_block_friction_is_clamped_at_zero(env, noise, friction):
    hat = env._perturb(_ctx(block_friction=0.01),
                       ScriptedRng((0.0, 0.0), (0.0,), (noise,), (1.0,), (0.0,)))
    assert hat.block_friction == pytest.approx(friction, abs=1e-15)


@pytest.mark.parametrize("multiplier, mass", [(0.099, 0.01), (0.101, 0.0101)])
def test_perturbed_mass_multiplier_is_at_least_a_tenth(env, multiplier, mass):
    hat = env._perturb(_ctx(object_mass=0.1),
                       ScriptedRng((0.0, 0.0), (0.0,), (0.0,), (multiplier,), (0.0,)))
    assert hat.object_mass == pytest.approx(mass, abs=1e-15)


# -- the episode ----------------------------------------------------------------------------
@pytest.mark.parametrize("name, tilt_deg", [("peg", 0.0), ("box", 20.0), ("bottle", 10.0)])
def test_contact_ee_puts_the_fingertip_on_the_contact(name, tilt_deg):
    block = np.r_[0.05, 0.01, 0.0, yaw_q(math.pi)]
    contact = np.array([0.05, 0.002, 0.003])
    ee = PivotEnv._contact_ee(block, contact, name)
    # Block x is world -x (s = -1): the gripper points down with its x along world +x,
    # tilted about the block's y; the fingertip is the pads' (9 mm, 0, 8.4 mm) corner.
    down = np.diag([-1.0, 1.0, -1.0])
    rot = Rotation.from_euler("y", math.radians(tilt_deg)).as_matrix() @ down
    want = Rotation.from_matrix(F.pose_matrix(block)[:3, :3] @ rot).as_quat()
    assert same_rotation(ee[3:], want)
    tip = F.transform_points(F.pose_matrix(ee), np.array([[0.009, 0.0, 0.0084]]))[0]
    np.testing.assert_allclose(tip, F.transform_points(F.pose_matrix(block), contact[None])[0],
                               atol=1e-12)
    # For the block at (0.05, 0.01) turned by pi: the contact is at (0.0, 0.008, 0.003).
    np.testing.assert_allclose(tip, (0.0, 0.008, 0.003), atol=1e-12)


def test_initialize_episode_starts_behind_the_observed_contact(env):
    ctx = _ctx()
    hat = replace(ctx, block_pose=np.r_[0.033, 0.001, 0.0, yaw_q(math.pi)],
                  object_offset=0.0007)
    setup = env._initialize_episode(ctx, hat)
    # The peg's far-end contact is (0.05, 0, 1.6 mm) in the block frame; the pad starts
    # 10 mm further out and at the observed offset along the face: (0.06, 0.0007, 0.0016).
    contact = start_geometry("peg")[2]
    np.testing.assert_allclose(contact, (0.05, 0.0, 0.0015957), atol=1e-9)
    tip = F.transform_points(F.pose_matrix(setup.initial_command),
                             np.array([[0.009, 0.0, 0.0084]]))[0]
    # Observed block at (0.033, 0.001) facing -x: world (0.033 - 0.06, 0.001 - 0.0007).
    np.testing.assert_allclose(tip, (-0.027, 0.0003, 0.0015957), atol=1e-9)
    pre = contact + np.array([0.01, 0.0007, 0.0])
    np.testing.assert_allclose(setup.initial_command,
                               PivotEnv._contact_ee(hat.block_pose, pre, "peg"), atol=1e-15)
    np.testing.assert_allclose(env.block_axis, (0.0, 0.0, 1.0), atol=1e-15)
    np.testing.assert_array_equal(setup.keypoints, object_samples("peg", 64))
    np.testing.assert_allclose(setup.camera_target, (0.03, 0.0, 0.05), atol=1e-15)
    # The scene is the true one: the block where ctx has it.
    np.testing.assert_allclose(env.world.pose(env.scene.block)[:3], (0.03, 0.0, 0.0),
                               atol=1e-9)


def test_block_axis_is_the_true_blocks_up_axis(env):
    tilted = Rotation.from_euler("zx", (math.pi, 0.2)).as_quat()  # not physical: the axis
    ctx = _ctx(block_pose=np.r_[0.03, 0.0, 0.0, tilted])
    env._initialize_episode(ctx, _ctx())
    np.testing.assert_allclose(env.block_axis, Rotation.from_quat(tilted).apply((0, 0, 1)),
                               atol=1e-15)


# -- success and the angle reward -----------------------------------------------------------
@pytest.fixture()
def placed(env, monkeypatch):
    ctx = _ctx()
    env._initialize_episode(ctx, ctx)
    monkeypatch.setattr(env, "context", ctx)

    def put(tilt_deg, about="y"):
        q = Rotation.from_euler(about, math.radians(tilt_deg)).as_quat()
        env.world.set_pose(env.scene.body, (0.0, 0.0, 0.03), q)
    return put


@pytest.mark.parametrize("tilt, ok", [(0.0, True), (4.99, True), (5.01, False), (30.0, False),
                                      (-4.99, True), (-5.01, False)])
def test_success_is_within_5_degrees_of_the_block_axis(env, placed, tilt, ok):
    placed(tilt)
    ev = env._evaluate()
    assert ev["tilt_deg"] == pytest.approx(abs(tilt), abs=1e-9)
    assert ev["angle_reward"] == pytest.approx(math.cos(math.radians(tilt)), abs=1e-12)
    assert ev["success"] is ok
    assert ev["object"] == "peg"
    assert env._task_reward(ev) == ev["angle_reward"]


def test_tilt_about_x_counts_the_same(env, placed):
    placed(5.01, "x")
    assert env._evaluate()["success"] is False
    placed(4.99, "x")
    assert env._evaluate()["success"] is True


def test_cosine_is_clipped_before_the_arccos(env, placed, monkeypatch):
    # A block axis a rounding error longer than 1: z . axis > 1 would make acos fail.
    monkeypatch.setattr(env, "block_axis", np.array([0.0, 0.0, 1.0 + 1e-12]))
    placed(0.0)
    ev = env._evaluate()
    assert ev["angle_reward"] == 1.0 and ev["tilt_deg"] == 0.0 and ev["success"] is True
    placed(180.0)  # upside down: z . axis < -1
    ev = env._evaluate()
    assert ev["angle_reward"] == -1.0 and ev["tilt_deg"] == 180.0 and ev["success"] is False


def test_task_reward_is_the_angle_reward(env):
    assert env._task_reward({"angle_reward": 0.25}) == 0.25
    assert env._task_reward({"angle_reward": -0.5}) == -0.5


@pytest.mark.parametrize("table, block", [(0.0003, 0.0007), (0.0009, 0.0002)])
def test_penetration_is_the_deeper_of_table_and_block(env, placed, monkeypatch, table, block):
    placed(0.0)
    sc = env.scene
    depth = {(sc.body, sc.table): table, (sc.body, sc.block): block}
    monkeypatch.setattr(env.world, "contacts",
                        lambda a, b: SimpleNamespace(penetration=depth[(a, b)]))
    assert env._evaluate()["penetration_m"] == max(table, block)


def test_manipuland_pose_is_the_objects_body(env, placed):
    placed(3.0)
    np.testing.assert_allclose(env._manipuland_pose(), env.world.pose(env.scene.body), atol=0)
    np.testing.assert_allclose(env._manipuland_pose()[:3], (0.0, 0.0, 0.03), atol=1e-9)


# -- the nominal ----------------------------------------------------------------------------
def test_nominal_is_the_planned_pivot_with_its_provenance(env, monkeypatch):
    s = env.after_reset
    hat = s.context_hat
    monkeypatch.setattr(env, "initial_command", s.start)
    res = cached_plan(hat.object, float(hat.object_mass), float(hat.mu_env))
    nom = env.plan_nominal(hat, np.random.default_rng(0))
    want = nominal_from_plan(res.trajectory, hat, s.start, 0.02,
                             np.array([5000.0, 5000.0, 3000.0]), 64)
    for key, value in want.arrays().items():
        np.testing.assert_array_equal(nom.arrays()[key], value, err_msg=key)
    for key, value in s.nominal.arrays().items():  # the reset's nominal is the same
        np.testing.assert_array_equal(nom.arrays()[key], value, err_msg=key)
    p = nom.provenance
    assert p.planner == "stocs-pivot-2d" and p.status == "SUCCESS"
    problem = plan_problem(hat)
    assert p.params == {"object": "peg", "mass": hat.object_mass, "mu_env": hat.mu_env,
                        "mu_mnp": 1.0, "contact_offset": 0.8,
                        **{k: v for k, v in p.params.items()
                           if k not in ("object", "mass", "mu_env", "mu_mnp", "contact_offset")}}
    assert p.params == {k: getattr(problem, k) for k in p.params}
    assert p.iterations == res.stats["outer_iters"] and type(p.iterations) is int
    assert p.stats == {k: v for k, v in res.stats.items() if "time" not in k}
    assert "time_s" in res.stats and not any("time" in k for k in p.stats)
    assert p.time_s == res.stats["time_s"]


@pytest.mark.parametrize("stats, iterations", [({"time_s": 0.5, "penetration": 0.1}, None),
                                               ({"outer_iters": 7.0, "solve_time": 2.0}, 7)])
def test_without_a_plan_the_nominal_holds(env, monkeypatch, stats, iterations):
    s = env.after_reset
    hat = s.context_hat
    asked = []

    def no_plan(name, mass, mu_env):
        asked.append((name, mass, mu_env))
        return PlanResult(PlanStatus.INFEASIBLE, None, dict(stats))
    monkeypatch.setattr(pivot_env, "cached_plan", no_plan)
    monkeypatch.setattr(env, "initial_command", s.start)
    nom = env.plan_nominal(hat, np.random.default_rng(0))
    assert asked == [("peg", hat.object_mass, hat.mu_env)]
    want = hold_nominal(s.start, hat, 0.02, 64)
    assert len(nom) == 1
    for key, value in want.arrays().items():
        np.testing.assert_array_equal(nom.arrays()[key], value, err_msg=key)
    p = nom.provenance
    assert p.status == "INFEASIBLE" and p.iterations == iterations
    assert p.stats == {k: v for k, v in stats.items() if "time" not in k}
    assert p.time_s == stats.get("time_s")
