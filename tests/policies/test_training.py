"""PPO training of every method: a few iterations, checkpoints, resume, the curriculum."""

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from contactbench.envs.registry import REGISTRY, entry, load_entry_point, task_spec
from contactbench.envs.spec import TrainSpec
from contactbench.policies import load_policy
from contactbench.policies.algorithms import SimAwarePPO
from contactbench.policies.config import PPOConfig, make_config
from contactbench.policies.methods import METHODS
from contactbench.policies.runner import Trainer, build_models, load_trained, obs_td, read_curve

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


def test_the_config_is_the_task_specs():
    for env_id in ("contactbench/Insert-v0", "contactbench/Pivot-v0"):
        spec = task_spec(env_id)
        cfg = make_config(env_id, "pcip", "full", 0)
        assert cfg.ppo == replace(PPOConfig(), **spec.train.ppo_overrides())
        assert cfg.curriculum == spec.train.curriculum
    # A spec's overrides are all the trainer reads: another task gets its own values.
    spec = replace(task_spec("contactbench/Pivot-v0"),
                   train=TrainSpec(entropy_coef=0.5, init_std=0.02, max_std=None))
    ppo = PPOConfig.for_task(spec)
    assert (ppo.entropy_coef, ppo.init_std, ppo.max_std) == (0.5, 0.02, PPOConfig().max_std)


def test_the_config_json_keeps_its_keys():
    # A resume compares config.json for equality, so old run directories need these keys.
    d = make_config("contactbench/Insert-v0", "rrl", "smoke", 0).to_json()
    assert set(d["curriculum"]) == {"low", "start", "harder", "easier", "up", "down"}
    assert set(d) == {"env_id", "method", "budget", "seed", "ppo", "split", "perturbation",
                      "env_kwargs", "curriculum", "horizon_override"}


def test_curriculum_moves_as_section_7_4_2_says():
    c = make_config("contactbench/Insert-v0", "pcip", "full", 0).curriculum
    assert c.update(0.01, 0.8) == pytest.approx(0.005)  # harder after success > 0.75
    assert c.update(0.0, 0.4) == pytest.approx(0.003)  # easier below 0.5
    assert c.update(0.004, 0.6) == pytest.approx(0.004)  # unchanged in between
    assert c.update(0.01, 0.1) == pytest.approx(0.01)  # capped at the start
    assert c.update(-0.008, 0.9) == pytest.approx(-0.01)  # floored at the real task
    assert c.update(0.002, None) == 0.002  # no finished episode, no move


def _spy_levels(monkeypatch, env_id):
    """Record every level the trainer sets on the env."""
    cls = load_entry_point(entry(env_id).entry_point)
    seen, orig = [], cls.set_curriculum_level

    def spy(self, level):
        seen.append(level)
        orig(self, level)

    monkeypatch.setattr(cls, "set_curriculum_level", spy)
    return seen


def test_the_trainer_drives_the_curriculum_hook(tmp_path, monkeypatch):
    seen = _spy_levels(monkeypatch, "contactbench/Insert-v0")
    cfg = make_config("contactbench/Insert-v0", "rl", "smoke", 0, env_kwargs=SMALL)
    Trainer(cfg, tmp_path).run()
    assert seen[0] == cfg.curriculum.start and len(seen) == 1 + cfg.budget.iterations
    rows = read_curve(tmp_path / "curve.csv")
    assert [float(r["curriculum_level"]) for r in rows] == pytest.approx(seen[1:])
    state = torch.load(tmp_path / "model_2.pt", weights_only=False)
    assert state["curriculum_level"] == pytest.approx(seen[-1])


def test_resume_reads_a_checkpoint_and_curve_that_name_the_depth(tmp_path, monkeypatch):
    cfg = make_config("contactbench/Insert-v0", "rl", "smoke", 2, env_kwargs=SMALL)
    Trainer(cfg, tmp_path).run()
    # Rewrite iteration 1 as the trainer wrote it before the level was generic.
    state = torch.load(tmp_path / "model_1.pt", weights_only=False)
    del state["curriculum_level"]
    state["curriculum_depth"] = 0.007
    torch.save(state, tmp_path / "model_1.pt")
    (tmp_path / "model_2.pt").unlink()
    curve = tmp_path / "curve.csv"
    lines = curve.read_text().splitlines()
    first = lines[1].split(",")
    first[-1] = "0.007"
    curve.write_text("\n".join([lines[0].replace("curriculum_level", "curriculum_depth"),
                                ",".join(first)]) + "\n")
    seen = _spy_levels(monkeypatch, "contactbench/Insert-v0")
    row = Trainer(cfg, tmp_path).run()
    assert row["iteration"] == 2 and seen[0] == pytest.approx(0.007)
    assert curve.read_text().splitlines()[0].endswith(",curriculum_level")
    rows = read_curve(curve)
    assert float(rows[0]["curriculum_level"]) == pytest.approx(0.007)  # old row kept
    assert float(rows[1]["curriculum_level"]) == pytest.approx(seen[-1])


def test_a_package_naming_the_old_module_still_loads(trained, tmp_path):
    import shutil

    d, _ = trained["rl"]
    old = tmp_path / "old"
    shutil.copytree(d, old)
    manifest = json.loads((old / "policy.json").read_text())
    manifest["entry_point"] = "contactbench.policies.ppo:load_trained"
    (old / "policy.json").write_text(json.dumps(manifest))
    assert load_policy(old).obs_features == METHODS["rl"].obs_features


def test_no_policies_module_names_a_task():
    # Task-specific values come from the TaskSpec; a name in code would branch on a task.
    import ast
    from pathlib import Path

    import contactbench.policies

    tasks = {e.split("/")[-1].rsplit("-v", 1)[0] for e in REGISTRY}
    root = Path(contactbench.policies.__file__).parent
    for path in root.rglob("*.py"):
        tree = ast.parse(path.read_text())
        docs = {id(n.body[0].value) for n in ast.walk(tree)
                if isinstance(n, (ast.Module, ast.ClassDef, ast.FunctionDef))
                and n.body and isinstance(n.body[0], ast.Expr)}
        for n in ast.walk(tree):
            if isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in docs:
                text = n.value
            elif isinstance(n, ast.Name):
                text = n.id
            elif isinstance(n, ast.Attribute):
                text = n.attr
            elif isinstance(n, (ast.ClassDef, ast.FunctionDef)):
                text = n.name
            else:
                continue
            assert not [t for t in tasks if t in text], (path.name, n.lineno, text)


def test_curriculum_starts_the_peg_inside_the_hole():
    import gymnasium as gym

    env = gym.make("contactbench/Insert-v0", obs_features="rl", **SMALL)
    env.unwrapped.set_curriculum_level(0.01)
    heights = []
    for s in range(6):
        _, info = env.reset(seed=s)
        heights.append(info["tip_height_m"])
    env.unwrapped.set_curriculum_level(None)
    _, info = env.reset(seed=0)
    env.close()
    d = env.unwrapped.dims
    inside = [h for h in heights if h < d.hole_depth_m]
    assert inside, heights  # U[-0.01, 0.01]: about half start in the hole
    assert info["tip_height_m"] > d.hole_depth_m  # off again: the real task


def test_sim_aware_update_zeroes_dropped_advantages():
    cfg = make_config("contactbench/Insert-v0", "rl", "smoke", 0, env_kwargs=SMALL)
    from rsl_rl.storage import RolloutStorage

    obs = obs_td({"robot_config": np.zeros((2, 9)), "manipuland_pose": np.zeros((2, 6)),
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
