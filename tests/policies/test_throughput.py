"""``bench train``: the training rate is the loop's env steps over its timed phases."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from contactbench.cli import app
from contactbench.policies.runner import TIMING_PHASES
from contactbench.policies.throughput import train_throughput

SMALL = {"geometries": ["rect_12"]}


def test_train_throughput_accounts_for_every_env_step_and_second():
    ticks: list[str] = []
    r = train_throughput("contactbench/Insert-v0", "rl", iterations=2, budget="smoke",
                         env_kwargs=SMALL, progress=ticks.append)
    # smoke: 1 env x 16 steps per iteration.
    assert (r["num_envs"], r["env_steps"]) == (1, 32)
    loop = sum(r["phases_s"].values())
    assert set(r["phases_s"]) == set(TIMING_PHASES)
    assert r["train_steps_per_s"] == pytest.approx(32 / loop)
    assert r["raw_steps_per_s"] == pytest.approx(sum(r["raw_runs"]) / 2)
    assert r["ratio"] == pytest.approx(r["train_steps_per_s"] / r["raw_steps_per_s"])
    assert sum(r["phase_share"].values()) == pytest.approx(1.0)
    assert all(v > 0 for k, v in r["phases_s"].items() if k != "bookkeeping_s")
    # Two raw runs of 32 steps and two training iterations were reported.
    assert ticks.count("raw") == 64 and ticks.count("train") == 2


def test_bench_train_cli_writes_the_figures_and_refuses_bad_input(tmp_path):
    runner = CliRunner()
    r = runner.invoke(app, ["bench", "train", "--env", "contactbench/Insert-v0", "--method",
                            "bogus"])
    assert r.exit_code == 2 and "method must be one of" in r.output
    r = runner.invoke(app, ["bench", "train", "--env", "contactbench/Fly-v0"])
    assert r.exit_code == 2 and "unknown env ids" in r.output
    out = tmp_path / "t.json"
    r = runner.invoke(app, ["bench", "train", "--env", "contactbench/Insert-v0", "--method", "rl",
                            "--budget", "smoke", "--iterations", "1", "--json", str(out)])
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())
    assert doc["env_steps"] == 16 and doc["method"] == "rl" and "training / raw" in r.output
    assert {"train_steps_per_s", "raw_steps_per_s", "num_envs", "method", "env_id"} <= set(doc)
