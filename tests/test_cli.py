"""The contactbench command: version, env listing and the geometry benchmark."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from contactbench import __version__
from contactbench.cli import app, registered_env_ids
from contactbench.envs.tasks.insert import GEOMETRIES

runner = CliRunner()


def test_version():
    res = runner.invoke(app, ["--version"])
    assert res.exit_code == 0
    assert res.stdout.strip() == f"contactbench {__version__}"
    assert __version__ != "0.0.0+unknown"  # installed, so metadata is found


def test_envs_lists_the_registry():
    res = runner.invoke(app, ["envs"])
    assert res.exit_code == 0
    ids = registered_env_ids()
    assert ids == ["contactbench/Insert-v0", "contactbench/Pivot-v0"]
    for env_id in ids:
        assert env_id in res.stdout


def test_bench_commands_reject_unknown_input():
    res = runner.invoke(app, ["bench", "envs", "--ids", "contactbench/Fly-v0"])
    assert res.exit_code == 2 and "unknown env ids" in res.output
    res = runner.invoke(app, ["bench", "nominal", "--perturbations", "huge"])
    assert res.exit_code == 2 and "perturbations" in res.output


def test_bench_nominal_writes_rows(tmp_path):
    out = tmp_path / "n.json"
    res = runner.invoke(app, ["bench", "nominal", "--env", "contactbench/Insert-v0", "--seeds",
                              "2", "--perturbations", "none", "--json", str(out)])
    assert res.exit_code == 0, res.output
    rows = json.loads(out.read_text())["rows"]
    assert rows[0]["perturbation"] == "none" and rows[0]["seeds"] == 2
    assert rows[0]["variant"] is None and rows[0]["successes"] + rows[0]["invalid"] <= 2
    # One row per geometry drawn; together they are the first row.
    per = rows[1:]
    assert per and all(r["variant"] in GEOMETRIES for r in per)
    assert sum(r["seeds"] for r in per) == 2
    assert sum(r["successes"] for r in per) == rows[0]["successes"]


def test_bench_geometry_writes_the_figures(tmp_path):
    out = tmp_path / "g.json"
    res = runner.invoke(app, ["bench", "geometry", "--json", str(out), "--repeats", "1",
                              "--assets", "cube,peg_round_8"])
    assert res.exit_code == 0, res.stdout
    data = json.loads(out.read_text())
    for key in ("sdf_build_s", "query_points_per_s", "oracle_70k_11_poses_s", "oracle_70k_sd_s"):
        assert data[key] > 0
    assert data["oracle_points"] == 70_000
    assert data["sdf_build_faces"] >= 10_000
    assert [a["name"] for a in data["assets"]] == ["cube", "peg_round_8"]
    # SDF of a cube at 2 mm: exact on faces, kinks at edges stay under a cell.
    cube = data["assets"][0]
    assert cube["sdf_median_err_mm"] < 0.05 and cube["sdf_max_err_mm"] < 2.0
    assert "query_points_per_s" in res.stdout and "cube" in res.stdout


def test_bench_geometry_unknown_asset_is_a_clear_error():
    res = runner.invoke(app, ["bench", "geometry", "--no-speed", "--assets", "nosuchthing"])
    assert res.exit_code == 2
    assert "nosuchthing" in res.output and "Traceback" not in res.output


def test_bench_envs_json_layout(tmp_path):
    out = tmp_path / "e.json"
    res = runner.invoke(app, ["bench", "envs", "--steps", "20", "--rounds", "3", "--ids",
                              "contactbench/Insert-v0", "--no-reference", "--json", str(out)])
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    assert data["rounds"] == 3
    assert set(data["envs"]) == {"contactbench/Insert-v0"}
    row = data["envs"]["contactbench/Insert-v0"]
    assert row["steps"] == 20 and row["steps_per_s"] > 0
    assert row["steps_per_s"] >= row["steps_per_s_with_resets"]
    assert data["reference"] == {}


def test_throughput_turns_do_not_change_the_rollout():
    import gymnasium as gym
    import numpy as np

    from contactbench.bench import _Timed

    def make():
        return gym.make("contactbench/Insert-v0", geometries=("rect_12",))

    chunked, whole = _Timed(make, 3), _Timed(make, 3)
    chunked.run(7)
    chunked.run(13)
    whole.run(20)
    assert chunked.steps == whole.steps == 20
    assert np.array_equal(chunked.env.unwrapped.command_pose, whole.env.unwrapped.command_pose)
    chunked.env.close()
    whole.env.close()


def test_train_records_env_kwargs_and_eval_uses_them(tmp_path):
    run = tmp_path / "run"
    kwargs = {"geometries": ["rect_12"], "action_scale": [0.01] * 3 + [0.1] * 3}
    res = runner.invoke(app, ["train", "--env", "contactbench/Insert-v0", "--method", "rrl",
                              "--budget", "smoke", "--out", str(run),
                              "--env-kwargs", json.dumps(kwargs)])
    assert res.exit_code == 0, res.output
    assert json.loads((run / "config.json").read_text())["env_kwargs"] == kwargs
    out = tmp_path / "r.json"
    res = runner.invoke(app, ["eval", "--env", "contactbench/Insert-v0", "--policy", str(run),
                              "--episodes", "1", "--out", str(out)])
    assert res.exit_code == 0, res.output
    spec = json.loads(out.read_text())["env_spec"]["kwargs"]
    assert list(spec["action_scale"]) == kwargs["action_scale"]
    res = runner.invoke(app, ["train", "--env", "contactbench/Insert-v0", "--method", "rrl",
                              "--budget", "smoke", "--out", str(tmp_path / "bad"),
                              "--env-kwargs", "[1, 2]"])
    assert res.exit_code == 2 and "JSON object" in res.output
