"""PPO training of every method: a few iterations, checkpoints, resume, the curriculum."""

import json

import numpy as np
import pytest
import torch

from contactbench.policies import load_policy
from contactbench.policies.ppo import (
    METHODS,
    InsertCurriculum,
    SimAwarePPO,
    Trainer,
    load_trained,
    make_config,
    read_curve,
)

SMALL = {"geometries": ("rect_12",)}


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """Two smoke iterations of every method on Insert (one geometry)."""
    out = {}
    for name in METHODS:
        cfg = make_config("contactbench/Insert-v0", name, "smoke", 0, env_kwargs=SMALL)
        d = tmp_path_factory.mktemp(name)
        row = Trainer(cfg, d).run()
        out[name] = (d, row)
    return out


@pytest.mark.parametrize("name", sorted(METHODS))
def test_every_method_trains_and_writes_a_policy_package(trained, name):
    d, row = trained[name]
    assert row["iteration"] == 2 and row["env_steps"] == 32
    rows = read_curve(d / "curve.csv")
    assert [int(r["iteration"]) for r in rows] == [1, 2]
    assert (d / "curve.png").stat().st_size > 1000
    manifest = json.loads((d / "policy.json").read_text())
    m = METHODS[name]
    assert (manifest["obs_features"], manifest["action_mode"]) == (m.obs_features, m.action_mode)
    # The update moved the weights away from the seeded initialisation.
    s1 = torch.load(d / "model_1.pt", weights_only=False)["alg"]["actor_state_dict"]
    s2 = torch.load(d / "model_2.pt", weights_only=False)["alg"]["actor_state_dict"]
    assert any(not torch.equal(s1[k], s2[k]) for k in s1)


def _rollout_actions(policy, env_kwargs, seed=3, steps=12):
    import gymnasium as gym

    env = gym.make("contactbench/Insert-v0", obs_features=policy.obs_features,
                   action_mode=policy.action_mode, **env_kwargs)
    obs, _ = env.reset(seed=seed)
    policy.reset()
    acts = []
    for _ in range(steps):
        a = policy.act(obs)
        acts.append(a)
        obs, *_ = env.step(a)
    env.close()
    return np.stack(acts)


def test_checkpoint_load_gives_identical_actions(trained):
    d, _ = trained["pcip"]
    a = _rollout_actions(load_policy(d), SMALL)
    b = _rollout_actions(load_trained(d, d / "model_2.pt"), SMALL)
    np.testing.assert_array_equal(a, b)
    c = _rollout_actions(load_trained(d, d / "model_1.pt"), SMALL)
    assert not np.array_equal(a, c)  # a different checkpoint acts differently


def test_rerun_resumes_from_the_last_checkpoint(tmp_path):
    cfg = make_config("contactbench/Insert-v0", "rrl", "smoke", 1, env_kwargs=SMALL)
    Trainer(cfg, tmp_path).run()
    before = (tmp_path / "model_2.pt").read_bytes()
    (tmp_path / "model_2.pt").unlink()  # as if killed after iteration 1
    row = Trainer(cfg, tmp_path).run()
    assert row["iteration"] == 2
    rows = read_curve(tmp_path / "curve.csv")
    assert [int(r["iteration"]) for r in rows] == [1, 2]  # no duplicate rows
    assert (tmp_path / "model_2.pt").read_bytes() != b"" and before


def test_a_different_config_in_the_same_directory_is_refused(tmp_path):
    Trainer(make_config("contactbench/Insert-v0", "rl", "smoke", 0, env_kwargs=SMALL), tmp_path)
    with pytest.raises(ValueError, match="different config"):
        Trainer(make_config("contactbench/Insert-v0", "rl", "smoke", 1, env_kwargs=SMALL),
                tmp_path)


def test_make_config_rejects_unknown_names_with_the_choices():
    with pytest.raises(ValueError, match="pcip-nc"):
        make_config("contactbench/Insert-v0", "sac", "cpu-small", 0)
    with pytest.raises(ValueError, match="cpu-small"):
        make_config("contactbench/Insert-v0", "rl", "huge", 0)
    with pytest.raises(ValueError, match="registered"):
        make_config("contactbench/Nope-v0", "rl", "cpu-small", 0)


def test_table_7_6_parameters_per_env():
    ins = make_config("contactbench/Insert-v0", "pcip", "full", 0)
    piv = make_config("contactbench/Pivot-v0", "pcip", "full", 0)
    assert ins.ppo.entropy_coef == 1.0 and piv.ppo.entropy_coef == 0.0
    assert ins.ppo.gamma == 0.998 and ins.ppo.horizon == 128 and ins.ppo.epochs == 8
    assert ins.ppo.actor_hidden == (512, 256, 128) and ins.ppo.lstm_layers == 2
    assert ins.curriculum is not None and piv.curriculum is None  # 7.4.2: Insert only
    assert ins.budget.num_envs * ins.ppo.horizon == ins.ppo.minibatch_size


def test_curriculum_moves_as_reference_md_says():
    c = InsertCurriculum()
    assert c.update(0.01, 0.8) == pytest.approx(0.005)  # harder after success > 0.75
    assert c.update(0.0, 0.4) == pytest.approx(0.003)  # easier below 0.5
    assert c.update(0.004, 0.6) == pytest.approx(0.004)  # unchanged in between
    assert c.update(0.01, 0.1) == pytest.approx(0.01)  # capped at the start
    assert c.update(-0.008, 0.9) == pytest.approx(-0.01)  # floored at the real task
    assert c.update(0.002, None) == 0.002  # no finished episode, no move


def test_curriculum_starts_the_peg_inside_the_hole():
    import gymnasium as gym

    env = gym.make("contactbench/Insert-v0", obs_features="rl", **SMALL)
    env.unwrapped.set_curriculum_depth(0.01)
    heights = []
    for s in range(6):
        _, info = env.reset(seed=s)
        heights.append(info["tip_height_m"])
    env.unwrapped.set_curriculum_depth(None)
    _, info = env.reset(seed=0)
    env.close()
    d = env.unwrapped.dims
    inside = [h for h in heights if h < d.hole_depth_m]
    assert inside, heights  # U[-0.01, 0.01]: about half start in the hole
    assert info["tip_height_m"] > d.hole_depth_m  # off again: the real task


def test_sim_aware_update_zeroes_dropped_advantages():
    cfg = make_config("contactbench/Insert-v0", "rl", "smoke", 0, env_kwargs=SMALL)
    from rsl_rl.storage import RolloutStorage

    from contactbench.policies.ppo import _obs_td, build_models

    obs = _obs_td({"robot_config": np.zeros((2, 9)), "manipuland_pose": np.zeros((2, 6)),
                   "manipuland_goal": np.zeros((2, 6)), "critic": np.zeros((2, 36))}, 2)
    actor, critic, _ = build_models(obs, 6, cfg.ppo)
    storage = RolloutStorage("rl", 2, 4, obs, [6], "cpu")
    alg = SimAwarePPO(actor, critic, storage)
    torch.manual_seed(0)
    for _ in range(4):
        alg.act(obs)
        alg.process_env_step(obs, torch.randn(2), torch.zeros(2, dtype=torch.uint8), {})
    drop = torch.zeros(4, 2, dtype=torch.bool)
    drop[1, 0] = drop[3, 1] = True
    alg.compute_returns(obs, drop)
    adv = storage.advantages[..., 0]
    assert torch.all(adv[drop] == 0)
    assert torch.all(adv[~drop] != 0)


def test_a_trained_policy_carries_its_env_kwargs_into_eval(trained):
    from contactbench.evaluation import make_env

    d, _ = trained["rrl"]
    policy = load_policy(d)
    assert policy.env_kwargs == {"geometries": ["rect_12"]}
    env = make_env("contactbench/Insert-v0", policy, "train", "narrow")
    assert env.unwrapped.geometries == ("rect_12",)  # not every geometry, the default
    env.close()
    env = make_env("contactbench/Insert-v0", policy, "train", "narrow",
                   {"geometries": ("rect_12",), "action_scale": [0.01] * 3 + [0.1] * 3})
    assert env.unwrapped.action_scale[0] == 0.01
    env.close()
    with pytest.raises(ValueError, match="trained with"):
        make_env("contactbench/Insert-v0", policy, "train", "narrow",
                 {"geometries": ("round_8",)})
