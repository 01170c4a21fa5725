"""Rollout datasets: frames are env steps of the policy; Minari export (when installed)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from typer.testing import CliRunner

import contactbench  # noqa: F401  (registers the envs)
from contactbench.datasets import load
from contactbench.datasets.cli import dataset_app
from contactbench.datasets.generate import GenerateSpec, generate
from contactbench.datasets.verify import verify

KWARGS = {"geometries": ["rect_12"]}


@pytest.fixture(scope="module")
def rollouts(tmp_path_factory):
    root = tmp_path_factory.mktemp("rollouts") / "ds"
    generate(GenerateSpec("contactbench/Insert-v0", episodes=1, policy="open-loop",
                          env_kwargs=KWARGS), root, progress=False)
    return root


def test_rollout_frames_are_the_env_steps(rollouts) -> None:
    assert verify(rollouts) == []
    ds = load(rollouts)
    ep = ds[0]
    assert ds.info.kind == "rollout" and ep.length == 300
    assert ep.outcome["policy"] == "open-loop" and ep.outcome["steps"] == 300
    fr = ep.frames
    assert fr["action"].shape == (300, 6) and not fr["action"].any()
    assert fr["next.done"].tolist() == [False] * 299 + [True]
    assert fr["next.success"][-1] == ep.outcome["success"]
    np.testing.assert_allclose(fr["next.reward"].sum(), ep.outcome["return"], rtol=1e-5)
    env = gym.make("contactbench/Insert-v0", obs_features="rl", **KWARGS)
    obs, _ = env.reset(seed=ep.seed)
    for k, v in obs.items():
        np.testing.assert_array_equal(fr[f"observation.{k}"][0], v, err_msg=k)
    for t in range(3):
        obs, *_ = env.step(np.zeros(6, np.float32))
        np.testing.assert_array_equal(fr["observation.robot_config"][t + 1],
                                      obs["robot_config"])
    nom = env.unwrapped.nominal
    k = min(299, len(nom) - 1)
    np.testing.assert_array_equal(fr["nominal.command_twist"][-1], nom.command_twists[k])
    assert ep.final_observation.size == sum(np.prod(s.shape) for s in
                                            env.observation_space.spaces.values())
    with pytest.raises(ValueError, match="rebuilds a bank episode"):
        ep.nominal()


def test_export_minari(rollouts, tmp_path) -> None:
    minari = pytest.importorskip("minari")
    runner = CliRunner()
    res = runner.invoke(dataset_app, ["export-minari", str(rollouts), "--dataset-id",
                                      "contactbench/insert-open-loop-v0", "--minari-root",
                                      str(tmp_path)])
    assert res.exit_code == 0, res.output
    m = minari.load_dataset("contactbench/insert-open-loop-v0")
    assert m.total_episodes == 1 and m.total_steps == 300
    e = next(m.iterate_episodes())
    ep = load(rollouts)[0]
    np.testing.assert_array_equal(e.actions, ep.frames["action"])
    np.testing.assert_array_equal(e.rewards, ep.frames["next.reward"])
    np.testing.assert_array_equal(e.observations["robot_config"][:-1],
                                  ep.frames["observation.robot_config"])
    again = runner.invoke(dataset_app, ["export-minari", str(rollouts), "--dataset-id",
                                        "contactbench/insert-open-loop-v0", "--minari-root",
                                        str(tmp_path)])
    assert again.exit_code == 2 and "--overwrite" in again.output


def test_export_minari_refuses_a_bank(tmp_path) -> None:
    pytest.importorskip("minari")
    root = tmp_path / "bank"
    generate(GenerateSpec("contactbench/Insert-v0", episodes=1, env_kwargs=KWARGS), root,
             progress=False)
    res = CliRunner().invoke(dataset_app, ["export-minari", str(root), "--dataset-id",
                                           "contactbench/x-v0", "--minari-root",
                                           str(tmp_path / "m")])
    assert res.exit_code == 2 and "is a nominal bank" in res.output
