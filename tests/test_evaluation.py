"""contactbench eval: determinism, the results schema, the CLI and bad input."""

import copy
import json

import pytest
from typer.testing import CliRunner

from contactbench.cli import app
from contactbench.envs.tasks.insert import GEOMETRIES
from contactbench.evaluation import (
    episode_seeds,
    evaluate,
    strip_timing,
    validate_results,
    wilson_interval,
)
from contactbench.policies import OpenLoopPolicy, load_policy

SMALL = {"geometries": ("rect_12",)}


@pytest.fixture(scope="module")
def doc():
    return evaluate("contactbench/Insert-v0", OpenLoopPolicy(), split="train",
                    perturbation="wide", seeds=episode_seeds(5, 3), seed=5, env_kwargs=SMALL)


def test_eval_is_deterministic_apart_from_timings(doc):
    again = evaluate("contactbench/Insert-v0", OpenLoopPolicy(), split="train",
                     perturbation="wide", seeds=episode_seeds(5, 3), seed=5, env_kwargs=SMALL)
    assert json.dumps(strip_timing(doc), sort_keys=True) == \
        json.dumps(strip_timing(again), sort_keys=True)
    other = evaluate("contactbench/Insert-v0", OpenLoopPolicy(), split="train",
                     perturbation="wide", seeds=episode_seeds(6, 3), seed=6, env_kwargs=SMALL)
    assert [e["return"] for e in other["episodes"]] != [e["return"] for e in doc["episodes"]]


def test_parallel_workers_give_the_same_episodes(doc):
    """Two worker processes, each with its own env, score the same episodes in seed order."""
    seen = []
    par = evaluate("contactbench/Insert-v0", OpenLoopPolicy(), split="train",
                   perturbation="wide", seeds=episode_seeds(5, 3), seed=5, env_kwargs=SMALL,
                   workers=2, progress=seen.append)
    assert json.dumps(strip_timing(par), sort_keys=True) == \
        json.dumps(strip_timing(doc), sort_keys=True)
    assert sorted(r.seed for r in seen) == sorted(episode_seeds(5, 3))


def test_a_policy_that_cannot_travel_to_workers_is_refused_with_what_to_pass():
    class Local(OpenLoopPolicy):  # a class inside a function does not pickle
        pass

    with pytest.raises(ValueError, match=r"cannot be pickled .* pass workers=1"):
        evaluate("contactbench/Insert-v0", Local(), seeds=[1], env_kwargs=SMALL, workers=2)
    with pytest.raises(ValueError, match="executor must be one of"):
        evaluate("contactbench/Insert-v0", OpenLoopPolicy(), seeds=[1], executor="dask")
    with pytest.raises(ValueError, match="--ray-address needs --executor ray"):
        evaluate("contactbench/Insert-v0", OpenLoopPolicy(), seeds=[1], ray_address="auto")


def test_results_validate_and_hold_what_the_issue_lists(doc):
    validate_results(json.loads(json.dumps(doc)))
    assert doc["env_id"] == "contactbench/Insert-v0" and doc["env_spec"]["max_episode_steps"]
    assert set(doc["episodes"][0]) == {"seed", "success", "return", "steps",
                                       "max_penetration_m", "invalid", "variant"}
    assert {e["variant"] for e in doc["episodes"]} <= set(GEOMETRIES)
    assert doc["summary"]["episodes"] == 3 and len(doc["summary"]["ci95"]) == 2
    assert doc["versions"]["contactbench"] and "git_commit" in doc
    assert all(e["steps"] == 300 for e in doc["episodes"])


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d.pop("episodes"), "episodes"),
    (lambda d: d.__setitem__("split", "validation"), "split"),
    (lambda d: d["episodes"][0].__setitem__("success", "yes"), "success"),
    (lambda d: d["episodes"][0].__setitem__("extra", 1), "extra"),
    (lambda d: d["summary"].__setitem__("success_rate", 0.999), "summary does not match"),
    (lambda d: d.__setitem__("env_id", "Insert"), "env_id"),
])
def test_schema_rejects_broken_results(doc, mutate, message):
    bad = copy.deepcopy(doc)
    mutate(bad)
    with pytest.raises(ValueError, match=message):
        validate_results(bad)


def test_wilson_interval_and_seeds():
    lo, hi = wilson_interval(0, 20)
    assert lo == 0 and 0.1 < hi < 0.2
    lo, hi = wilson_interval(20, 20)
    assert hi == 1 and 0.8 < lo < 0.9
    assert episode_seeds(0, 5) == episode_seeds(0, 5)
    assert len(set(episode_seeds(0, 100))) == 100
    assert set(episode_seeds(0, 10)).isdisjoint(episode_seeds(1, 10))
    with pytest.raises(ValueError):
        episode_seeds(0, 0)


def test_load_policy_bad_input(tmp_path):
    with pytest.raises(ValueError, match="open-loop"):
        load_policy("closed-loop")
    with pytest.raises(ValueError, match=r"policy\.json"):
        load_policy(tmp_path)
    (tmp_path / "policy.json").write_text("{nope")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_policy(tmp_path)
    (tmp_path / "policy.json").write_text(json.dumps({"entry_point": "../evil.py:make"}))
    with pytest.raises(ValueError, match="inside"):
        load_policy(tmp_path)
    (tmp_path / "policy.json").write_text(json.dumps({"entry_point": "p.py:make",
                                                      "obs_features": "everything"}))
    with pytest.raises(ValueError, match="obs_features"):
        load_policy(tmp_path)


def test_a_policy_package_with_a_file_entry_point(tmp_path):
    (tmp_path / "p.py").write_text(
        "import numpy as np\n"
        "class P:\n"
        "    name = 'still'\n    obs_features = 'rl'\n    action_mode = 'absolute'\n"
        "    def reset(self): pass\n"
        "    def act(self, obs): return np.zeros(6, np.float32)\n"
        "def make(directory): return P()\n")
    (tmp_path / "policy.json").write_text(json.dumps(
        {"entry_point": "p.py:make", "obs_features": "rl", "action_mode": "absolute"}))
    pol = load_policy(tmp_path)
    assert pol.name == "still" and pol.action_mode == "absolute"
    d = evaluate("contactbench/Insert-v0", pol, perturbation="none", seeds=[1],
                 env_kwargs=SMALL)
    assert d["episodes"][0]["success"] is False  # standing still inserts nothing


def test_eval_cli_writes_json_and_prints_the_scorecard(tmp_path):
    out = tmp_path / "r.json"
    res = CliRunner().invoke(app, ["eval", "--env", "contactbench/Pivot-v0", "--episodes", "1",
                                   "--perturbation", "none", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "contactbench scorecard" in res.output and "success" in res.output
    validate_results(json.loads(out.read_text()))


@pytest.mark.parametrize("args, message", [
    (["--env", "contactbench/Nope-v0"], "unknown env"),
    (["--env", "contactbench/Insert-v0", "--split", "val"], "--split"),
    (["--env", "contactbench/Insert-v0", "--perturbation", "huge"], "--perturbation"),
    (["--env", "contactbench/Insert-v0", "--policy", "/no/such/dir"], "open-loop"),
    (["--env", "contactbench/Insert-v0", "--executor", "dask"], "executor must be one of"),
    (["--env", "contactbench/Insert-v0", "--ray-address", "auto"],
     "--ray-address needs --executor ray"),
])
def test_eval_cli_bad_input_is_one_clear_line(args, message):
    res = CliRunner().invoke(app, ["eval", *args, "--episodes", "1"])
    assert res.exit_code == 2
    assert message in res.output and "Traceback" not in res.output


def test_a_policy_json_typo_is_refused_not_ignored(tmp_path):
    # A misspelt key would otherwise leave the default features in place, silently.
    (tmp_path / "policy.json").write_text(json.dumps({"entry_point": "p.py:make",
                                                      "obs_feature": "rl"}))
    with pytest.raises(ValueError, match=r"field 'obs_feature': unknown field; allowed fields "
                                         r"are entry_point, obs_features, action_mode, name"):
        load_policy(tmp_path)
    (tmp_path / "policy.json").write_text(json.dumps({"entry_point": 3}))
    with pytest.raises(ValueError, match=r"field 'entry_point': expected a string"):
        load_policy(tmp_path)
