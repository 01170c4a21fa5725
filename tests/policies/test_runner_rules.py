"""The training loop's rules: curriculum levels, resume equality, the helpers, the loop's books."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil

import gymnasium as gym
import numpy as np
import pytest
import torch
from rsl_rl.modules import EmpiricalNormalization

from contactbench.envs.tasks.insert import InsertEnv
from contactbench.policies import runner
from contactbench.policies.algorithms import ReturnNormalizer, SimAwarePPO
from contactbench.policies.config import make_config
from contactbench.policies.runner import (
    CURVE_FIELDS,
    TIMING_PHASES,
    WORKER_THREAD_VARS,
    TorchThreads,
    Trainer,
    _drop_flags,
    _episode_ends,
    build_models,
    checkpoint_iteration,
    checkpoint_level,
    checkpoints,
    env_factory,
    load_trained,
    make_vec_env,
    obs_td,
    read_curve,
)

SMALL = {"geometries": ["rect_12"]}
EPISODE = 4  # steps per episode here: 16-step rollouts end on an episode boundary


@pytest.fixture
def seeded_env(monkeypatch):
    """Insert-v0 whose episodes all start from seed 0 and last 4 steps; records each reset.

    Every episode then starts in the same state (given the curriculum level), so a resumed
    run that restores everything sees the rollouts an uninterrupted run sees.
    """
    resets: list[tuple[int | None, float | None]] = []
    orig_reset, orig_step = InsertEnv.reset, InsertEnv.step

    def reset(self, *, seed=None, options=None):
        resets.append((seed, self.curriculum_level))
        return orig_reset(self, seed=0, options=options)

    def step(self, action):
        obs, reward, term, _, info = orig_step(self, action)
        return obs, reward, term, info["t"] >= EPISODE, info

    monkeypatch.setattr(InsertEnv, "reset", reset)
    monkeypatch.setattr(InsertEnv, "step", step)
    return resets


def test_every_training_episode_starts_at_the_curriculum_level(tmp_path, seeded_env):
    cfg = make_config("contactbench/Insert-v0", "rl", "smoke", 0, env_kwargs=SMALL)
    Trainer(cfg, tmp_path).run()
    # The rollouts start at the last seeded reset (a reset only for the spaces may precede
    # it); 2 iterations x 16 steps / 4 = 8 episodes end there, 8 autoresets. No episode has
    # a success rate (truncated before judged), so the level stays at the start, 0.01.
    first = max(i for i, (seed, _) in enumerate(seeded_env) if seed is not None)
    run = seeded_env[first:]
    assert [level for _, level in run] == [cfg.curriculum.start] * 9


def test_a_resumed_run_equals_an_uninterrupted_one(tmp_path, seeded_env):
    cfg = make_config("contactbench/Insert-v0", "rl", "smoke", 0, env_kwargs=SMALL)
    full, resumed = tmp_path / "full", tmp_path / "resumed"
    Trainer(cfg, full).run()
    shutil.copytree(full, resumed)
    (resumed / "model_2.pt").unlink()  # as if killed after iteration 1
    del seeded_env[:]
    Trainer(cfg, resumed).run()
    # The resumed run resets at seed 0 + 7919 x 1 (the env here ignores it).
    assert [seed for seed, _ in seeded_env if seed is not None] == [0, 7919]
    a = torch.load(full / "model_2.pt", weights_only=False)
    b = torch.load(resumed / "model_2.pt", weights_only=False)
    for part in ("actor_state_dict", "critic_state_dict"):
        for k, v in a["alg"][part].items():
            torch.testing.assert_close(b["alg"][part][k], v, msg=f"{part} {k}")
    na, nb = a["reward_norm"], b["reward_norm"]
    assert nb.pop("returns") == pytest.approx(na.pop("returns")) and nb == pytest.approx(na)
    assert torch.equal(b["torch_rng"], a["torch_rng"])
    skip = {"wall_s"}
    rows_a, rows_b = read_curve(full / "curve.csv"), read_curve(resumed / "curve.csv")
    assert [{k: v for k, v in r.items() if k not in skip} for r in rows_b] == \
        [{k: v for k, v in r.items() if k not in skip} for r in rows_a]


# ---------------------------------------------------------------------------------------------
# Pure helpers
# ---------------------------------------------------------------------------------------------

def test_drop_flags_take_a_finished_episodes_flag_from_final_info_only():
    dones = np.array([True, True, False])
    # env 0 ended on a dropped step although the new episode's first info says no; env 1 ended
    # clean although the reset info says dropped (the final info wins); env 2 runs on, its
    # stale final_info entry ignored and its own flag kept.
    infos = {"drop_step": np.array([0, 1, 1]),
             "final_info": {"drop_step": np.array([1, 0, 0])}}
    flags = _drop_flags(infos, dones, 3)
    assert flags.dtype == np.bool_ and flags.tolist() == [True, False, True]
    assert infos["drop_step"].tolist() == [0, 1, 1]  # the step infos are not written into
    # Without a step flag the finished envs still get theirs from final_info.
    only_final = {"final_info": {"drop_step": np.array([True, False, True])}}
    assert _drop_flags(only_final, dones, 3).tolist() == [True, False, False]
    assert _drop_flags({"final_info": {}}, dones, 3).tolist() == [False, False, False]


def test_episode_ends_are_success_and_invalid_of_the_finished_envs():
    dones = np.array([True, True, True, True, False])
    final = {"success": np.array([True, True, False, False, True]),
             "invalid_episode": np.array([False, True, False, True, True])}
    # A success only counts when valid; the running env 4 (stale final entries) is not read.
    assert _episode_ends({"final_info": final}, dones) == [
        (True, False), (False, True), (False, False), (False, True)]
    # Keys missing: no success, not invalid.
    assert _episode_ends({}, dones[:2]) == [(False, False), (False, False)]
    only_success = {"final_info": {"success": np.array([True, False])}}
    assert _episode_ends(only_success, np.array([True, True])) == [(True, False), (False, False)]
    only_bad = {"final_info": {"invalid_episode": np.array([False, True])}}
    assert _episode_ends(only_bad, np.array([False, True])) == [(False, True)]
    assert _episode_ends({"final_info": final}, np.zeros(5, bool)) == []


def test_obs_td_is_a_float32_batch():
    td = obs_td({"a": [[1, 2], [3, 4]], "b": np.array([[0.5], [1.5]], np.float64)}, 2)
    assert td.batch_size == torch.Size([2]) and set(td.keys()) == {"a", "b"}
    assert td["a"].dtype == td["b"].dtype == torch.float32
    assert td["a"].tolist() == [[1.0, 2.0], [3.0, 4.0]] and td["b"].tolist() == [[0.5], [1.5]]


def test_checkpoint_level_reads_the_new_key_then_the_old_one():
    assert checkpoint_level({"curriculum_level": 0.004}) == 0.004
    assert checkpoint_level({"curriculum_depth": 0.006}) == 0.006  # older checkpoints
    assert checkpoint_level({"curriculum_level": 0.004, "curriculum_depth": 0.006}) == 0.004
    assert checkpoint_level({"curriculum_level": None, "curriculum_depth": 0.006}) is None
    assert checkpoint_level({}) is None


def test_checkpoints_sort_by_iteration_not_by_name(tmp_path):
    for name in ("model_10.pt", "model_9.pt", "model_2.pt", ".model_3.pt.tmp", "curve.csv"):
        (tmp_path / name).write_text("")
    assert [p.name for p in checkpoints(tmp_path)] == ["model_2.pt", "model_9.pt", "model_10.pt"]
    assert checkpoint_iteration(tmp_path / "model_10.pt") == 10
    assert checkpoints(str(tmp_path / "nothing")) == []


def test_done_iterations_are_the_last_checkpoints(tmp_path):
    trainer = Trainer(loop_config(), tmp_path / "a" / "b")  # parents made
    assert trainer.done_iterations == 0 and trainer.checkpoints() == []
    for name in ("model_9.pt", "model_10.pt"):
        (tmp_path / "a" / "b" / name).write_text("")
    assert trainer.done_iterations == 10
    assert trainer.checkpoints() == [tmp_path / "a/b/model_9.pt", tmp_path / "a/b/model_10.pt"]


def test_the_curve_appends_and_a_resumed_row_replaces_the_later_ones(tmp_path):
    trainer = Trainer(loop_config(), tmp_path)
    for it in (1, 2, 3):
        trainer._append_curve({"iteration": it, "env_steps": 8 * it, "success_rate": None,
                               "curriculum_level": 0.25 * it})
    trainer._append_curve({"iteration": 2, "env_steps": 99, "episodes": 0})
    # Rows 2 and 3 of the killed run go: only iterations < 2 stay before the new row 2.
    # 12 columns: row 1 has 9 empty ones between env_steps and the level (10 commas), row 2
    # 8 empty ones after episodes.
    text = (tmp_path / "curve.csv").read_text()
    assert text == (",".join(CURVE_FIELDS) + "\n" + "1,8" + "," * 10 + "0.25\n"
                    + "2,99,,0" + "," * 8 + "\n")
    rows = read_curve(tmp_path / "curve.csv")
    assert [(r["iteration"], r["env_steps"], r["curriculum_level"]) for r in rows] == \
        [("1", "8", "0.25"), ("2", "99", "")]
    assert list(rows[0]) == list(CURVE_FIELDS)


def test_read_curve_reads_the_old_level_column(tmp_path):
    path = tmp_path / "curve.csv"
    path.write_text("iteration,curriculum_depth,success_rate\n1,0.01,\n2,0.005,0.5\n")
    assert read_curve(path) == [
        {"iteration": "1", "curriculum_level": "0.01", "success_rate": ""},
        {"iteration": "2", "curriculum_level": "0.005", "success_rate": "0.5"}]


def test_a_run_directory_refuses_another_config_and_holds_the_manifest(tmp_path):
    cfg = loop_config()
    Trainer(cfg, tmp_path)
    assert (tmp_path / "config.json").read_text() == json.dumps(cfg.to_json(), indent=2)
    manifest = {"entry_point": "contactbench.policies.runner:load_trained",
                "obs_features": "rl", "action_mode": "absolute", "name": "rl (smoke, seed 1)"}
    assert (tmp_path / "policy.json").read_text() == json.dumps(manifest, indent=2)
    Trainer(cfg, tmp_path)  # the same config (tuples read back as lists) resumes
    other = dataclasses.replace(cfg, seed=2)
    want = (f"{tmp_path} holds a run with a different config; pass a new --out directory "
            "(or delete it) to start another run")
    with pytest.raises(ValueError) as err:
        Trainer(other, tmp_path)
    assert str(err.value) == want
    assert json.loads((tmp_path / "config.json").read_text())["seed"] == 1


def test_build_models_follow_the_ppo_config():
    base = loop_config().ppo
    pointnet = dataclasses.replace(base.pointnet, out_dim=5)  # not the default config
    ppo = dataclasses.replace(base, init_std=0.03, max_std=0.07, small_init=0.5,
                              actor_hidden=(8, 8), lstm_layers=2, pointnet=pointnet)
    obs = obs_td(fake_obs(0.0), 2)
    torch.manual_seed(0)
    actor, critic, groups = build_models(obs, 6, ppo)
    torch.manual_seed(0)
    plain, _, _ = build_models(obs, 6, dataclasses.replace(ppo, small_init=0.0))
    assert groups == {"actor": ["manipuland_goal", "manipuland_pose", "robot_config"],
                      "critic": ["critic"]}
    assert actor.flat_keys == groups["actor"] and actor.cloud_keys == []
    assert actor._pointnet_cfg == pointnet  # used by cloud keys (none in the rl features)
    assert torch.equal(actor.distribution.std_param, torch.full((6,), 0.03))
    assert actor.distribution.std_range == [1e-3, 0.07]
    assert isinstance(actor.rnn.rnn, torch.nn.LSTM)
    assert (actor.rnn.rnn.hidden_size, actor.rnn.rnn.num_layers) == (8, 2)
    linear = [m for m in actor.mlp.modules() if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linear] == [(8, 8), (8, 8), (8, 6)]
    assert isinstance(actor.mlp[1], torch.nn.ELU) and isinstance(critic.mlp[1], torch.nn.ELU)
    # small_init scales the last layer's weights (0.5 x the same draw) and zeroes its bias;
    # the two layers before keep theirs.
    plain_linear = [m for m in plain.mlp.modules() if isinstance(m, torch.nn.Linear)]
    last, plain_last = linear[-1], plain_linear[-1]
    assert torch.equal(last.weight, 0.5 * plain_last.weight)
    assert torch.equal(last.bias, torch.zeros(6)) and not torch.equal(plain_last.bias, last.bias)
    for m, p in zip(linear[:2], plain_linear[:2], strict=True):
        assert torch.equal(m.weight, p.weight) and torch.equal(m.bias, p.bias)
    critic_linear = [m for m in critic.mlp.modules() if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in critic_linear] == [(36, 8), (8, 1)]
    assert isinstance(critic.obs_normalizer, EmpiricalNormalization)


def test_env_factory_makes_the_configs_training_env(monkeypatch):
    made = []
    monkeypatch.setattr(runner.gym, "make", lambda *a, **kw: made.append((a, kw)) or "env")
    cfg = dataclasses.replace(loop_config(), perturbation="wide")
    assert env_factory(cfg)() == "env"
    assert made == [(("contactbench/Insert-v0",),
                     {"split": "train", "perturbation": "wide", "obs_features": "rl",
                      "action_mode": "absolute", "geometries": ["rect_12"]})]


# ---------------------------------------------------------------------------------------------
# Threads of the env workers and of the trainer
# ---------------------------------------------------------------------------------------------

def test_children_start_single_threaded_and_the_variables_come_back(monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "4")
    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    with runner._single_threaded_children():
        assert [os.environ.get(k) for k in WORKER_THREAD_VARS] == ["1"] * 4
    assert os.environ["OMP_NUM_THREADS"] == "4" and "MKL_NUM_THREADS" not in os.environ
    with pytest.raises(RuntimeError), runner._single_threaded_children():
        raise RuntimeError
    assert os.environ["OMP_NUM_THREADS"] == "4" and "MKL_NUM_THREADS" not in os.environ


def test_make_vec_env_builds_the_worker_processes_single_threaded(monkeypatch):
    built = []

    def fake(kind):
        def build(fns, **kw):
            built.append((kind, len(fns), kw, {k: os.environ.get(k) for k in WORKER_THREAD_VARS}))
            return kind
        return build

    monkeypatch.setattr(gym.vector, "AsyncVectorEnv", fake("async"))
    monkeypatch.setattr(gym.vector, "SyncVectorEnv", fake("sync"))
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    for v in WORKER_THREAD_VARS[1:]:
        monkeypatch.delenv(v, raising=False)
    cfg = loop_config()
    same_step = gym.vector.AutoresetMode.SAME_STEP
    unset = {"OMP_NUM_THREADS": "3", **dict.fromkeys(WORKER_THREAD_VARS[1:])}
    assert make_vec_env(cfg) == "async"
    one = dataclasses.replace(cfg, budget=dataclasses.replace(cfg.budget, num_envs=1))
    assert make_vec_env(one) == "sync"  # one env runs in this process
    assert built == [
        ("async", 2, {"autoreset_mode": same_step, "context": "spawn"},
         dict.fromkeys(WORKER_THREAD_VARS, "1")),
        ("sync", 1, {"autoreset_mode": same_step}, unset)]
    assert {k: os.environ.get(k) for k in WORKER_THREAD_VARS} == unset


def test_torch_threads_apply_per_phase_and_restore_the_first_count():
    before = torch.get_num_threads()
    torch.set_num_threads(3)
    try:
        threads = TorchThreads(rollout=2, update=1)
        threads.apply("rollout")
        assert torch.get_num_threads() == 2
        threads.apply("update")
        assert torch.get_num_threads() == 1
        threads.apply("rollout")
        threads.restore()
        assert torch.get_num_threads() == 3  # the count before the first apply, not 1 or 2
        only_update = TorchThreads(rollout=None, update=2)
        only_update.apply("rollout")
        assert torch.get_num_threads() == 3  # None: left as is
        only_update.apply("update")
        assert torch.get_num_threads() == 2
        torch.set_num_threads(3)
        default = TorchThreads()  # the rollout on one thread, the update left as is
        default.apply("update")
        assert torch.get_num_threads() == 3
        TorchThreads().restore()  # nothing applied: nothing to restore
        assert torch.get_num_threads() == 3
        default.apply("rollout")
        assert torch.get_num_threads() == 1
        default.apply("update")
        assert torch.get_num_threads() == 1
        default.restore()
        assert torch.get_num_threads() == 3
    finally:
        torch.set_num_threads(before)


# ---------------------------------------------------------------------------------------------
# The plot and the policy package
# ---------------------------------------------------------------------------------------------

def test_the_plot_shows_success_and_reward_per_env_step(tmp_path, monkeypatch):
    import matplotlib.figure
    import matplotlib.pyplot as plt

    trainer = Trainer(loop_config(), tmp_path)
    for it, rate in ((1, 1.0), (2, None), (3, 0.25)):
        trainer._append_curve({"iteration": it, "env_steps": 8 * it, "success_rate": rate,
                               "mean_reward": 0.5 * it})
    seen = []
    orig = matplotlib.figure.Figure.savefig
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig",
                        lambda fig, *a, **kw: seen.append(fig) or orig(fig, *a, **kw))
    with matplotlib.rc_context({"figure.dpi": 50, "savefig.dpi": 50}):  # a user's rc file
        assert trainer.plot() == tmp_path / "curve.png"
    (fig,) = seen
    a, b = fig.axes
    geometry = [ax.get_subplotspec().get_geometry() for ax in (a, b)]
    assert geometry == [(1, 2, 0, 0), (1, 2, 1, 1)]  # side by side
    np.testing.assert_array_equal(a.lines[0].get_xdata(), [8.0, 16.0, 24.0])
    np.testing.assert_array_equal(a.lines[0].get_ydata(), [1.0, np.nan, 0.25])  # "" -> gap
    assert (a.lines[0].get_marker(), a.lines[0].get_linestyle()) == (".", "-")
    np.testing.assert_array_equal(b.lines[0].get_xdata(), [8.0, 16.0, 24.0])
    np.testing.assert_array_equal(b.lines[0].get_ydata(), [0.5, 1.0, 1.5])
    assert a.get_ylim() == (-0.05, 1.05)
    assert (a.get_xlabel(), a.get_ylabel()) == ("env steps", "success (finished episodes)")
    assert (b.get_xlabel(), b.get_ylabel()) == ("env steps", "mean reward per step")
    assert fig.texts[0].get_text() == "rl on contactbench/Insert-v0 (smoke, seed 1)"
    # 9 x 3.2 in at 100 dpi, whatever the rc file says.
    assert plt.imread(tmp_path / "curve.png").shape == (320, 900, 4)
    assert not plt.fignum_exists(fig.number)


def test_load_trained_rebuilds_the_actor_of_the_last_checkpoint(tmp_path):
    cfg = dataclasses.replace(loop_config(), env_kwargs={"geometries": ("rect_12",)})
    with pytest.raises(ValueError) as err:
        load_trained(Trainer(cfg, tmp_path).out)
    assert str(err.value) == (f"{tmp_path} has no model_*.pt checkpoint yet; train first "
                              "(`contactbench train ... --out DIR`)")
    actor, _, _ = build_models(obs_td(fake_obs(0.0), 2), 6, cfg.ppo)
    last = [m for m in actor.mlp.modules() if isinstance(m, torch.nn.Linear)][-1]
    shapes = {k: list(v.shape[1:]) for k, v in fake_obs(0.0).items()}
    for it, bias in ((1, 0.25), (2, 0.75), (3, 0.5)):
        with torch.no_grad():
            last.weight.zero_()
            last.bias.copy_(torch.arange(6) * bias)  # the mean action is then this bias
        torch.save({"alg": {"actor_state_dict": actor.state_dict()}, "obs_shapes": shapes,
                    "num_actions": 6}, tmp_path / f"model_{it}.pt")
    policy = load_trained(str(tmp_path))
    assert (policy.name, policy.obs_features, policy.action_mode) == \
        ("rl (smoke, seed 1)", "rl", "absolute")
    assert policy.env_kwargs == {"geometries": ["rect_12"]}  # as config.json holds it
    assert not policy.actor.training
    one = {k: v[0].astype(np.float64) for k, v in fake_obs(3.0).items()}  # cast to float32
    policy.reset()
    act = policy.act(one)
    assert act.dtype == np.float32 and act.tolist() == [0.0, 0.5, 1.0, 1.5, 2.0, 2.5]
    first = load_trained(tmp_path, tmp_path / "model_1.pt")
    assert first.act(one).tolist() == [0.0, 0.25, 0.5, 0.75, 1.0, 1.25]
    with pytest.raises(ValueError):
        load_trained(tmp_path, tmp_path / "model_7.pt")
    # A manifest without a name and a config without env kwargs: the method's name, no kwargs.
    (tmp_path / "policy.json").write_text(json.dumps({"entry_point": runner.ENTRY_POINT}))
    raw = json.loads((tmp_path / "config.json").read_text())
    del raw["env_kwargs"]
    (tmp_path / "config.json").write_text(json.dumps(raw))
    bare = load_trained(tmp_path)
    assert (bare.name, bare.env_kwargs) == ("rl", {})


# ---------------------------------------------------------------------------------------------
# The loop, on a scripted vector env and a fake clock
# ---------------------------------------------------------------------------------------------

OBS_DIMS = {"critic": 36, "manipuland_goal": 6, "manipuland_pose": 6, "robot_config": 9}
N, HORIZON, ITERATIONS = 2, 4, 4
#: Episode ends by global step g (iteration g // 4 + 1): env -> (term, trunc, success, invalid,
#: drop flag of the last step). g3 env 1 ends terminated and truncated at once.
ENDS = {1: {0: (True, False, True, False, False)},
        3: {0: (True, False, True, True, True), 1: (True, True, True, False, False)},
        4: {1: (False, True, False, False, False)},
        5: {0: (True, False, True, True, False)},
        6: {0: (True, False, True, False, False), 1: (True, False, False, False, False)},
        9: {1: (True, False, False, True, False)},
        # Both envs end with iteration 3, so no LSTM state crosses its checkpoint.
        11: {0: (False, True, False, True, True), 1: (False, True, False, True, False)}}
#: (g, env) flagged in the step's own info; (3, 1) and (11, 0) are the new episode's reset
#: info of an env that ended, which its final info overrides.
STEP_DROPS = {(2, 1), (3, 1), (7, 0), (8, 1), (11, 0)}
# Seconds the fake clock moves: per step act 1, env step 2, storage 0.25; per iteration
# returns 4 + update 8 and the level call 0.5: 4 x 3.25 + 12 + 0.5 = 25.5 per iteration.
ACT_S, STEP_S, STORE_S, RETURNS_S, UPDATE_S, CALL_S = 1.0, 2.0, 0.25, 4.0, 8.0, 0.5


def loop_config(**ppo):
    cfg = make_config("contactbench/Insert-v0", "rl", "smoke", 1, env_kwargs=SMALL,
                      horizon=HORIZON)
    budget = dataclasses.replace(cfg.budget, num_envs=N, iterations=ITERATIONS,
                                 checkpoint_every=3)
    small = {"lstm_hidden": 8, "lstm_layers": 1, "actor_hidden": (8,), "critic_hidden": (8,),
             "minibatch_size": 4, **ppo}
    return dataclasses.replace(cfg, budget=budget, ppo=dataclasses.replace(cfg.ppo, **small))


def fake_obs(value):
    return {k: np.full((N, d), value, np.float32) for k, d in OBS_DIMS.items()}


class Clock:
    def __init__(self, now=0.0):
        self.now = now

    def perf_counter(self):
        return self.now


def script_reward(g):
    """g + 10 x env; env 1 gets 2**24 in iteration 4, where a float32 mean loses the 1s."""
    return np.array([g, 2.0**24 if g >= 12 else g + 10], np.float32)


class ScriptedVec:
    """A vector env stepping through ENDS / STEP_DROPS from global step ``g``.

    Obs are all ``g + 1`` after step g, as after a reset there (the first reset, for the
    spaces only, gives -1); the rewards are :func:`script_reward`. Non-finished envs get
    stale ``True`` final-info entries.
    """

    single_action_space = gym.spaces.Box(-1, 1, (6,), np.float32)

    def __init__(self, clock, g=0):
        self.clock, self.g = clock, g
        self.resets, self.calls, self.actions, self.closed = [], [], [], False

    def reset(self, seed=None):
        self.resets.append(seed)
        return fake_obs(self.g if len(self.resets) > 1 else -1.0), {}

    def step(self, actions):
        self.clock.now += STEP_S
        self.actions.append(actions.shape)
        g, ends = self.g, ENDS.get(self.g, {})
        self.g += 1
        term, trunc = np.zeros(N, bool), np.zeros(N, bool)
        final = {k: np.ones(N, bool) for k in ("success", "invalid_episode", "drop_step")}
        for i, (te, tr, ok, bad, drop) in ends.items():
            term[i], trunc[i] = te, tr
            final["success"][i], final["invalid_episode"][i], final["drop_step"][i] = ok, bad, drop
        infos = {"drop_step": np.array([(g, i) in STEP_DROPS for i in range(N)])}
        if ends:
            infos["final_info"] = final
        return fake_obs(g + 1.0), script_reward(g), term, trunc, infos

    def call(self, name, *args):
        self.clock.now += CALL_S
        self.calls.append((name, *args))

    def close(self):
        self.closed = True


PPO_METHODS = {m: getattr(SimAwarePPO, m)
               for m in ("act", "process_env_step", "compute_returns", "update")}


class Spy:
    """What the loop hands PPO; the update returns set losses (those of iteration k + 1)."""

    def __init__(self, monkeypatch, k=0):
        self.k, self.acted, self.steps, self.returns, self.algs = k, [], [], [], []
        self.phases = []
        self.clock = Clock()
        monkeypatch.setattr(runner, "time", self.clock)
        orig = PPO_METHODS  # not an earlier Spy's wrappers

        def act(alg, obs):
            self.clock.now += ACT_S
            self.acted.append(obs["manipuland_pose"][:, 0].tolist())
            return orig["act"](alg, obs)

        def process_env_step(alg, obs, rewards, dones, extras):
            self.clock.now += STORE_S
            self.steps.append((obs["robot_config"][:, 0].tolist(), rewards.clone(), dones.clone(),
                               extras["time_outs"].clone()))
            return orig["process_env_step"](alg, obs, rewards, dones, extras)

        def compute_returns(alg, obs, drop=None):
            self.clock.now += RETURNS_S
            self.returns.append((obs["critic"][:, 0].tolist(), drop.clone()))
            return orig["compute_returns"](alg, obs, drop)

        def update(alg):
            self.clock.now += UPDATE_S
            self.algs.append(alg)
            orig["update"](alg)
            k, self.k = self.k, self.k + 1
            return ({"value": 0.5 + k, "surrogate": -0.25 - k, "entropy": 2.0 + k},
                    {"Optimizer/learning_rate": 0.5 ** (k + 1),
                     "Model/mean_policy_std": 0.125 * (k + 1)})

        for name, f in (("act", act), ("process_env_step", process_env_step),
                        ("compute_returns", compute_returns), ("update", update)):
            monkeypatch.setattr(SimAwarePPO, name, f)

    def train(self, monkeypatch, cfg, out, g=0, now=0.0):
        spy = self

        class Threads(TorchThreads):
            def apply(self, phase):
                spy.phases.append(phase)

            def restore(self):
                spy.phases.append("restore")

        self.clock.now = now
        self.vec = ScriptedVec(self.clock, g)
        monkeypatch.setattr(runner, "make_vec_env", lambda c: self.vec if c is cfg else None)
        self.progress = []
        self.trainer = Trainer(cfg, out, progress=self.progress.append, threads=Threads())
        self.row = self.trainer.run()
        return self


@pytest.fixture
def loop(tmp_path, monkeypatch):
    """4 iterations x 2 envs x 4 steps, checkpoints every 3 (and at the end), seed 1.

    Function-scoped on purpose: mutmut 3 credits what a fixture runs to the first test
    using it, so a module-scoped run would test the loop's mutants with one test only.
    """
    return Spy(monkeypatch).train(monkeypatch, loop_config(), tmp_path / "run")


def reference_rewards(cfg, steps):
    """The rewards scaled as ReturnNormalizer scales them, fed the script's rewards / dones."""
    norm, out = ReturnNormalizer(cfg.ppo.gamma, N), []
    for g in range(steps):
        dones = np.zeros(N, bool)
        for i, (te, tr, *_) in ENDS.get(g, {}).items():
            dones[i] = te or tr
        out.append(torch.as_tensor(norm(script_reward(g).astype(np.float64), dones),
                                   dtype=torch.float32))
    return out, norm.state()


def test_the_loop_hands_ppo_each_step(loop):
    cfg = loop.trainer.cfg
    # act sees the second reset's obs (0, not the first's -1: the level set, then reset), then
    # each step's.
    assert loop.acted == [[g + 0.0] * N for g in range(16)]
    assert loop.vec.actions == [(N, 6)] * 16
    assert [obs for obs, *_ in loop.steps] == [[g + 1.0] * N for g in range(16)]
    want, _ = reference_rewards(cfg, 16)
    for g, (_, rewards, _, _) in enumerate(loop.steps):
        assert torch.equal(rewards, want[g]), g
    dones = [d.tolist() for _, _, d, _ in loop.steps]
    assert loop.steps[0][2].dtype == torch.uint8
    assert [g for g, d in enumerate(dones) if any(d)] == [1, 3, 4, 5, 6, 9, 11]
    assert dones[3] == [1, 1] and dones[4] == [0, 1] and dones[6] == [1, 1]
    # A time-out is a truncation that is not also a termination: g4 env 1 and g11 both envs
    # (g3 env 1 is both).
    outs = torch.stack([t for *_, t in loop.steps])
    assert outs.dtype == torch.float32
    assert torch.nonzero(outs).tolist() == [[4, 1], [11, 0], [11, 1]]
    # compute_returns gets the last obs (4 x iteration) and the drop mask, g % 4 by env.
    assert [obs for obs, _ in loop.returns] == [[4.0] * N, [8.0] * N, [12.0] * N, [16.0] * N]
    masks = [torch.nonzero(drop).tolist() for _, drop in loop.returns]
    assert masks == [[[2, 1], [3, 0]], [[3, 0]], [[0, 1], [3, 0]], []]
    assert loop.returns[0][1].dtype == torch.bool and loop.returns[0][1].shape == (HORIZON, N)
    assert loop.algs[0].num_mini_batches == 2  # 2 x 4 steps / minibatch 4
    assert loop.phases == ["rollout", "update"] * 4 + ["restore"]
    assert loop.vec.closed


def test_the_loop_writes_one_curve_row_per_iteration(loop):
    rows = read_curve(loop.trainer.out / "curve.csv")
    # success: it 1 ends (ok), (ok, invalid), (ok) -> 2/2; it 2 (fail), (ok, invalid), (ok),
    # (fail) -> 1/3; it 3 three invalid ends; it 4 none. Level 0.01 -0.005 (> 0.75), +0.003
    # (< 0.5), then held. Mean reward of it k < 4: steps 4k-4..4k-1 and envs + 0, + 10:
    # 4k + 2.5; of it 4: (12 + 13 + 14 + 15 + 4 x 2**24) / 8 = 67108918 / 8.
    want = [
        ["1", "8", "25.5", "3", "1.0", "6.5", "0.5", "-0.25", "2.0", "0.5", "0.125", "0.005"],
        ["2", "16", "51.0", "4", "0.3333333333333333", "10.5", "1.5", "-1.25", "3.0", "0.25",
         "0.25", "0.008"],
        ["3", "24", "76.5", "3", "", "14.5", "2.5", "-2.25", "4.0", "0.125", "0.375", "0.008"],
        ["4", "32", "102.0", "0", "", "8388614.75", "3.5", "-3.25", "5.0", "0.0625", "0.5",
         "0.008"]]
    assert [[r[k] for k in CURVE_FIELDS] for r in rows] == want
    keys = ("iteration", "env_steps", "wall_s", "episodes", "success_rate", "curriculum_level")
    assert [tuple(r[k] for k in keys) for r in loop.progress] == [
        (1, 8, 25.5, 3, 1.0, 0.005), (2, 16, 51.0, 4, 1 / 3, 0.008),
        (3, 24, 76.5, 3, None, 0.008), (4, 32, 102.0, 0, None, 0.008)]
    assert list(loop.row) == list(CURVE_FIELDS) and loop.row == loop.progress[-1]


def test_the_loop_moves_the_curriculum_after_each_iteration(loop):
    cfg = loop.trainer.cfg
    assert loop.vec.resets == [1, 1]  # the spaces' reset, then the first episodes' at seed 1
    assert loop.vec.calls == [("set_curriculum_level", cfg.curriculum.start)] + [
        ("set_curriculum_level", lv) for lv in (0.005, 0.008, 0.008, 0.008)]


def test_the_loop_times_its_phases_on_the_clock(loop):
    # 4 iterations x (4 steps x act 1 / env 2 / storage 0.25, returns 4 + update 8, call 0.5).
    assert loop.trainer.timings == {"policy_s": 16.0, "env_s": 32.0, "storage_s": 4.0,
                                    "update_s": 48.0, "bookkeeping_s": 2.0, "env_steps": 32.0}
    phases = sum(loop.trainer.timings[k] for k in TIMING_PHASES)
    assert phases == loop.row["wall_s"] == 4 * 25.5


def test_the_loop_checkpoints_every_third_and_the_last_iteration(loop):
    out = loop.trainer.out
    assert sorted(p.name for p in out.iterdir()) == [
        "config.json", "curve.csv", "curve.png", "model_3.pt", "model_4.pt", "policy.json"]
    shapes = {k: [d] for k, d in OBS_DIMS.items()}
    for it, wall in ((3, 76.5), (4, 102.0)):
        state = torch.load(out / f"model_{it}.pt", weights_only=False)
        assert (state["iteration"], state["curriculum_level"], state["wall_s"]) == \
            (it, 0.008, wall)
        assert (state["obs_shapes"], state["num_actions"]) == (shapes, 6)
        assert state["reward_norm"] == reference_rewards(loop.trainer.cfg, 4 * it)[1]
        assert state["torch_rng"].dtype == torch.uint8
        assert set(state["alg"]) == {"actor_state_dict", "critic_state_dict",
                                     "optimizer_state_dict"}
    assert loop.trainer.done_iterations == 4


def test_a_resumed_loop_continues_the_curve_clock_and_rewards(loop, tmp_path, monkeypatch):
    full = loop.trainer.out
    shutil.copytree(full, tmp_path / "resumed")
    (tmp_path / "resumed" / "model_4.pt").unlink()  # as if killed in iteration 4
    again = Spy(monkeypatch, k=3).train(monkeypatch, loop.trainer.cfg, tmp_path / "resumed",
                                        g=12, now=1000.0)
    # Resumed at iteration 3: reset at seed 1 + 7919 x 3, the checkpoint's level set first.
    assert again.vec.resets == [1, 23758]
    assert again.vec.calls == [("set_curriculum_level", 0.008)] * 2
    # One iteration; its wall time continues from the checkpoint's 76.5 s.
    assert again.trainer.timings == {"policy_s": 4.0, "env_s": 8.0, "storage_s": 1.0,
                                     "update_s": 12.0, "bookkeeping_s": 0.5, "env_steps": 8.0}
    assert (tmp_path / "resumed" / "curve.csv").read_text() == (full / "curve.csv").read_text()
    assert again.row == loop.row
    # The return normaliser came back, so iteration 4's rewards are scaled the same.
    for a, b in zip(again.steps, loop.steps[12:], strict=True):
        assert torch.equal(a[1], b[1])
    a = torch.load(full / "model_4.pt", weights_only=False)
    b = torch.load(tmp_path / "resumed" / "model_4.pt", weights_only=False)
    for part in ("actor_state_dict", "critic_state_dict"):
        for k, v in a["alg"][part].items():
            assert torch.equal(b["alg"][part][k], v), (part, k)
    assert b["reward_norm"] == a["reward_norm"] and torch.equal(b["torch_rng"], a["torch_rng"])


def test_a_finished_run_trains_no_more(loop, monkeypatch):
    before = (loop.trainer.out / "curve.csv").read_text()
    again = Spy(monkeypatch).train(monkeypatch, loop.trainer.cfg, loop.trainer.out)
    assert again.row == {} and again.steps == [] and again.progress == []
    assert again.vec.resets == [1, 1 + 7919 * 4]
    assert (loop.trainer.out / "curve.csv").read_text() == before


def test_a_run_without_curriculum_or_reward_scaling(tmp_path, monkeypatch):
    cfg = loop_config(normalize_reward=False)
    cfg = dataclasses.replace(cfg, curriculum=None,
                              budget=dataclasses.replace(cfg.budget, iterations=1))
    run = Spy(monkeypatch).train(monkeypatch, cfg, tmp_path)
    assert run.vec.resets == [1] and run.vec.calls == []  # no level: the first reset serves
    assert loop_rewards(run) == [[g, g + 10] for g in range(4)]  # unscaled
    assert run.row["curriculum_level"] is None
    assert read_curve(tmp_path / "curve.csv")[0]["curriculum_level"] == ""
    state = torch.load(tmp_path / "model_1.pt", weights_only=False)
    assert state["reward_norm"] is None and state["curriculum_level"] is None
    assert run.trainer.timings["bookkeeping_s"] == 0.0  # no level call


def loop_rewards(run):
    return [r.tolist() for _, r, _, _ in run.steps]
