"""The STOCS generalisation suite: its tasks, their geometry, the rows, the summary, the CLI."""

from __future__ import annotations

import inspect
import json
import math

import numpy as np
import pybullet_data
import pytest
import trimesh
import yaml
from typer.testing import CliRunner

from contactbench.cli import app, bench_stocs_suite
from contactbench.geometry import closest_points
from contactbench.geometry.transforms import quat_to_matrix, quat_to_rotvec
from contactbench.planners.result import PlanResult, PlanStatus
from contactbench.planners.stocs import StocsTrajectory, check_trajectory
from contactbench.reproduce.stocs import load_tasks, run_tasks, suite
from contactbench.reproduce.stocs import run as stocs_run
from contactbench.reproduce.stocs.suite import SuiteTask, run_suite, suite_tasks, summarise

runner = CliRunner()


@pytest.fixture(scope="module", autouse=True)
def _private_cache(tmp_path_factory):
    # SDFs built here (once per module) rather than read from ~/.cache.
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CONTACTBENCH_HOME", str(tmp_path_factory.mktemp("sdf_cache")))
        yield


def _cube(kind: str = "push", **changes) -> SuiteTask:
    """The 5 cm procedural cube, coarse cloud, 4 knots, moved along +x."""
    fields = dict(name=f"cube_{kind}", mesh="cube", kind=kind, extent_m=0.05, mu_env=0.5,
                  heading_rad=0.0, amount=0.03 if kind == "push" else math.radians(60),
                  cloud_resolution_m=0.01, knots=4)
    return SuiteTask(**{**fields, **changes})


def _scripted(status=PlanStatus.SUCCESS, diagnostics=("converged",)):
    return lambda problem, cfg: PlanResult(status, None, {"outer_iters": 2, "time_s": 1.5,
                                                          "index_points": 3.0},
                                           list(diagnostics))


# -- drawing the tasks -------------------------------------------------------------------------


def test_the_same_seed_draws_the_same_tasks_and_a_longer_suite_extends_a_shorter():
    tasks = suite_tasks(8, seed=3)
    assert tasks == suite_tasks(8, seed=3)
    assert suite_tasks(4, seed=3) == tasks[:4]
    assert suite_tasks(8, seed=4) != tasks
    assert [t.kind for t in tasks] == ["push", "pivot"] * 4
    assert len({t.name for t in tasks}) == 8
    for t in tasks:
        assert suite.EXTENT_RANGE_M[0] <= t.extent_m <= suite.EXTENT_RANGE_M[1]
        assert suite.MU_ENV_RANGE[0] <= t.mu_env <= suite.MU_ENV_RANGE[1]
        assert t.mesh.startswith("pybullet_data/")
        low, high = (suite.PUSH_DISTANCE_RANGE_M if t.kind == "push"
                     else np.radians(suite.PIVOT_ANGLE_RANGE_DEG))
        assert low <= t.amount <= high
    assert {t.kind for t in suite_tasks(5, seed=3, kinds="pivot")} == {"pivot"}
    many = suite_tasks(60, seed=0)
    meshes = {t.mesh for t in many}
    assert any("random_urdfs/" in m for m in meshes) and meshes & set(suite.NAMED_MESHES)
    # A ball has no edge to pivot about: it is only pushed.
    assert {t.mesh for t in many if t.kind == "push"} & set(suite.PUSH_ONLY)
    assert not {t.mesh for t in many if t.kind == "pivot"} & set(suite.PUSH_ONLY)


@pytest.mark.parametrize(("args", "match"), [
    ((0, 0, "push"), "n must be an integer >= 1"),
    ((2, -1, "push"), "seed must be an integer >= 0"),
    ((2, 0, "push,roll"), "kinds must be a comma-separated list of push, pivot"),
    ((2, 0, ""), "kinds must be"),
])
def test_bad_arguments_say_what_to_pass(args, match):
    with pytest.raises(ValueError, match=match):
        suite_tasks(*args)


def test_a_task_refuses_bad_fields():
    with pytest.raises(ValueError, match="kind must be one of push, pivot"):
        _cube(kind="roll")
    with pytest.raises(ValueError, match="extent_m must be a positive number"):
        _cube(extent_m=0.0)


# -- geometry ------------------------------------------------------------------------------------


def test_a_push_rests_on_the_plane_and_is_pushed_from_behind_at_40_percent_height():
    heading = math.radians(30)
    problem, info = _cube(heading_rad=heading).build()
    d = np.array([math.cos(heading), math.sin(heading), 0.0])
    assert float(closest_points(problem.cloud.points, problem.env_sdf, problem.start).distance
                 ) == pytest.approx(0.0, abs=1e-6)
    assert problem.goal[:3] - problem.start[:3] == pytest.approx(0.03 * d)
    assert problem.mu_env == 0.5 and problem.mu_mnp == suite.MU_MNP
    pts, normals = problem.contact.points, problem.contact.normals
    assert info["n_contact"] == len(pts) >= 3
    assert np.all((pts - problem.com) @ d < -0.02)  # on the side away from the motion
    assert np.all(normals @ d >= suite.MIN_FACING)
    assert np.median(pts[:, 2]) == pytest.approx(0.4 * 0.05, abs=1e-6)
    assert info["angle_deg"] is None and problem.knots == 4
    assert info["patch_height"] == 0.4


def test_a_pivot_turns_about_the_front_bottom_edge_short_of_tipping_over():
    problem, info = _cube("pivot").build()
    # A cube tips over at 45 deg; the 60 deg drawn are capped at 0.9 of it.
    assert info["angle_deg"] == pytest.approx(0.9 * 45.0)
    rotvec = quat_to_rotvec(problem.goal[3:])
    assert rotvec == pytest.approx([0.0, math.radians(40.5), 0.0], abs=1e-9)
    # The front bottom edge (x = +2.5 cm) stays where it was; the goal is only lowered until
    # the cloud, whose points lie up to a spacing from the edge, touches the plane.
    edge = np.array([0.025, 0.0, 0.0])
    moved = quat_to_matrix(problem.goal[3:]) @ edge + problem.goal[:3]
    assert moved[:2] == pytest.approx(edge[:2] + problem.start[:2], abs=1e-9)
    assert -0.01 < moved[2] <= 1e-9
    assert float(closest_points(problem.cloud.points, problem.env_sdf, problem.goal).distance
                 ) == pytest.approx(0.0, abs=1e-6)
    assert np.all(problem.contact.points[:, 2] > 0.5 * 0.05)
    assert info["patch_height"] == suite.PIVOT_HEIGHTS[0]


def test_a_pivot_of_a_ball_is_refused_as_geometry(tmp_path):
    path = tmp_path / "ball.obj"
    trimesh.creation.icosphere(subdivisions=3, radius=0.03).export(path)
    with pytest.raises(ValueError, match=r"tips over after \d\.\d deg"):
        _cube("pivot", mesh=str(path)).build()
    assert _cube(mesh=str(path)).build()[1]["patch_height"] == 0.4  # a push is fine


def test_the_planner_settings_are_those_of_a_default_task_of_the_tasks_file(tmp_path,
                                                                           monkeypatch):
    minimal = {"name": "t", "object": {"asset": "cube", "cloud_resolution_m": 0.02},
               "environment": {"asset": "plane", "sdf_resolution_m": 0.02,
                               "bounds": [[-0.1, -0.1, -0.04], [0.1, 0.1, 0.1]]},
               "start": [0, 0, 0, 0, 0, 0, 1], "goal": [0, 0.01, 0, 0, 0, 0, 1],
               "manipulator_contact": {"points": [[0, -0.025, 0.02]], "normals": [[0, 1, 0]]},
               "mu_env": 0.5, "mu_mnp": 1.0, "mass": 0.1}
    path = tmp_path / "tasks.yaml"
    path.write_text(yaml.safe_dump({"version": 2, "tasks": [minimal]}))
    seen = []
    monkeypatch.setattr(stocs_run, "plan", lambda problem, cfg: seen.append(cfg) or
                        _scripted()(problem, cfg))
    run_tasks(load_tasks(path), time_limit=42.0)
    monkeypatch.setattr(suite, "plan", lambda problem, cfg: seen.append(cfg) or
                        _scripted()(problem, cfg))
    run_suite([_cube()], time_limit=42.0)
    assert seen[0] == seen[1] == suite.suite_config(42.0)


# -- rows and summary ----------------------------------------------------------------------------


def test_the_failure_causes_of_scripted_rows():
    def row(status, checks=(), time_s=1.0):
        return {"status": status, "check_failures": list(checks), "time_s": time_s}

    rows = [row("SUCCESS", time_s=2.0), row("NOT_CONVERGED", ["friction cone", "balance"]),
            row("NOT_CONVERGED", ["complementarity"], 4.0), row("NOT_CONVERGED"),
            row("INFEASIBLE", ["penetration"], 8.0), row("TIMEOUT", [], 60.0),
            row("GEOMETRY_ERROR", time_s=None), row("NOT_CONVERGED", ["friction cone"])]
    assert [suite.failure_cause(r) for r in rows] == [
        None, "friction cone", "complementarity", "NOT_CONVERGED", "INFEASIBLE", "TIMEOUT",
        "GEOMETRY_ERROR", "friction cone"]
    out = summarise(rows)
    assert out["success_rate"] == pytest.approx(1 / 8)
    assert out["time_median_s"] == pytest.approx(2.0)  # of the 7 rows with a time
    assert out["failures"] == {"friction cone": 2, "GEOMETRY_ERROR": 1, "INFEASIBLE": 1,
                               "NOT_CONVERGED": 1, "TIMEOUT": 1, "complementarity": 1}
    assert list(out["failures"]) == ["friction cone", "GEOMETRY_ERROR", "INFEASIBLE",
                                     "NOT_CONVERGED", "TIMEOUT", "complementarity"]
    assert summarise([]) == {"success_rate": 0.0, "time_median_s": 0.0, "failures": {}}


def test_the_checkers_own_messages_name_the_failed_checks(monkeypatch):
    problem, _ = _cube().build()
    n, k = problem.knots, len(problem.contact.points)
    still = np.tile(problem.start, (n, 1))  # never moves, no forces: unbalanced, goal missed
    traj = StocsTrajectory(times=np.arange(n) * problem.dt, poses=still,
                           linear_velocity=np.zeros((n, 3)), angular_velocity=np.zeros((n, 3)),
                           manipulator_points=np.zeros((n, k, 3)),
                           manipulator_forces=np.zeros((n, k, 3)),
                           contact_points=[np.zeros((0, 3))] * n,
                           contact_forces=[np.zeros((0, 3))] * n)
    failures = check_trajectory(problem, traj).failures
    assert failures
    monkeypatch.setattr(suite, "plan", _scripted(PlanStatus.NOT_CONVERGED,
                                                 ["not converged in 20 outer iterations: "
                                                  "check: balance 1 > 0.01", *failures]))
    row = suite.run_suite_task(_cube())
    assert row["check_failures"][:2] == ["balance", "goal pose"]
    assert len(row["check_failures"]) == len(failures)
    assert row["failure"] == "balance"


def test_an_unbuildable_mesh_is_a_geometry_error_row_and_the_suite_goes_on(tmp_path,
                                                                           monkeypatch):
    sheet = trimesh.Trimesh(vertices=[[0, 0, 0], [0.05, 0, 0], [0.05, 0.05, 0], [0, 0.05, 0]],
                            faces=[[0, 1, 2], [0, 2, 3]])
    sheet.export(tmp_path / "open_sheet.obj")
    monkeypatch.setattr(suite, "plan", _scripted())
    tasks = [_cube(name="sheet", mesh=str(tmp_path / "open_sheet.obj")), _cube(),
             _cube(name="gone", mesh="pybullet_data/random_urdfs/none/none.obj")]
    out = run_suite(tasks)
    sheet_row, cube_row, gone_row = out["tasks"]
    assert [r["status"] for r in out["tasks"]] == ["GEOMETRY_ERROR", "SUCCESS",
                                                   "GEOMETRY_ERROR"]
    assert sheet_row["diagnostics"][0].startswith("MeshError: ")
    assert "no exact repair stage closes it" in sheet_row["diagnostics"][0]
    assert "does not exist" in gone_row["diagnostics"][0]
    assert pybullet_data.getDataPath() not in json.dumps(out)  # no machine paths
    assert "pybullet_data/random_urdfs/none/none.obj" in gone_row["diagnostics"][0]
    assert sheet_row["time_s"] is None and sheet_row["n_points"] is None
    assert set(sheet_row) == set(cube_row)
    assert out["failures"] == {"GEOMETRY_ERROR": 2}
    assert out["success_rate"] == pytest.approx(1 / 3)


def test_a_tiny_push_of_the_duck_is_solved_and_solved_alike_twice():
    task = SuiteTask(name="tiny", mesh="pybullet_data/duck_vhacd.obj", kind="push",
                     extent_m=0.06, mu_env=0.5, heading_rad=0.0, amount=0.03,
                     cloud_resolution_m=0.012, knots=4)
    first, second = (suite.run_suite_task(task, time_limit=30) for _ in range(2))
    assert first["status"] == "SUCCESS", first["diagnostics"]
    assert first["failure"] is None and first["check_failures"] == []
    keys = ("status", "outer_iters", "index_points", "n_points", "n_contact")
    assert [first[k] for k in keys] == [second[k] for k in keys]


# -- the command ---------------------------------------------------------------------------------


def test_the_command_writes_exactly_the_four_keys(tmp_path, monkeypatch):
    monkeypatch.setattr(suite, "plan", _scripted(PlanStatus.NOT_CONVERGED, [
        "not converged", "friction cone 8.64 N exceeds 0.001"]))
    out = tmp_path / "res" / "suite.json"
    res = runner.invoke(app, ["bench", "stocs-suite", "--n", "2", "--kinds", "push",
                              "--json", str(out), "--time-limit", "5"])
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    assert list(data) == ["tasks", "success_rate", "time_median_s", "failures"]
    assert isinstance(data["success_rate"], float) and isinstance(data["time_median_s"], float)
    assert data["failures"] == {"friction cone": 2}
    assert all(isinstance(k, str) and isinstance(v, int) for k, v in data["failures"].items())
    assert [r["task"] for r in data["tasks"]] == [t.name for t in suite_tasks(2, 0, "push")]
    for r in data["tasks"]:
        assert set(r) == set(data["tasks"][0])  # one schema for every row
        assert {"task", "mesh", "kind", "extent_m", "mu_env", "status", "time_s", "outer_iters",
                "failure", "check_failures", "diagnostics"} <= set(r)
        assert isinstance(r["status"], str) and isinstance(r["extent_m"], float)
        assert isinstance(r["time_s"], float) and isinstance(r["outer_iters"], int)
    text = " ".join(res.output.split())
    assert "NOT_CONVERGED" in text and "friction cone" in text and "success 0/2" in text


def test_the_command_refuses_bad_kinds_and_defaults_to_the_suites(tmp_path):
    res = runner.invoke(app, ["bench", "stocs-suite", "--kinds", "roll"])
    assert res.exit_code == 2 and "push, pivot" in res.output
    params = inspect.signature(bench_stocs_suite).parameters
    assert params["n"].default == suite.DEFAULT_N
    assert params["time_limit"].default == suite.DEFAULT_TIME_LIMIT_S
    assert suite.parse_kinds(params["kinds"].default) == suite.KINDS
