"""Per-task isolation of ``reproduce stocs``: a task that cannot be built or planned is a row,
the batch goes on, ``--json`` always holds one row per task, and the exit status says so."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest
import trimesh
import yaml
from typer.testing import CliRunner

from contactbench.cli import EXIT_INTERRUPTED, EXIT_TASK_FAILED, app
from contactbench.planners.result import PlanResult, PlanStatus
from contactbench.reproduce import stocs
from contactbench.reproduce.stocs import load_tasks, run_tasks
from contactbench.reproduce.stocs import run as stocs_run

runner = CliRunner()


def _task(name: str, env_asset: str = "plane") -> dict:
    """A tiny user task: the 5 cm cube pushed 1 cm on the plane, 3 knots, coarse grids."""
    return {"name": name,
            "object": {"asset": "cube", "cloud_resolution_m": 0.01},
            "environment": {"asset": env_asset, "sdf_resolution_m": 0.01,
                            "bounds": [[-0.1, -0.1, -0.04], [0.1, 0.15, 0.1]]},
            "start": [0, 0, 0, 0, 0, 0, 1], "goal": [0, 0.01, 0, 0, 0, 0, 1],
            "manipulator_contact": {"points": [[0, -0.025, 0.025]], "normals": [[0, 1, 0]]},
            "mu_env": 0.5, "mu_mnp": 1.0, "mass": 0.1, "knots": 3,
            "relaxation": {"start": 1e-3, "goal": 1e-3}}


def _sheet(path: Path) -> Path:
    """An open 1 m square sheet (two triangles): no repair can make a solid of it."""
    sheet = trimesh.Trimesh(vertices=[[-0.5, -0.5, 0], [0.5, -0.5, 0], [0.5, 0.5, 0],
                                      [-0.5, 0.5, 0]], faces=[[0, 1, 2], [0, 2, 3]])
    sheet.export(path)
    return path


def _tasks_file(tmp_path: Path, *tasks: dict) -> Path:
    p = tmp_path / "tasks.yaml"
    p.write_text(yaml.safe_dump({"version": 2, "tasks": [copy.deepcopy(t) for t in tasks]}))
    return p


def test_an_unclosable_mesh_is_a_geometry_error_row_and_the_batch_goes_on(tmp_path):
    sheet = _sheet(tmp_path / "open_sheet.obj")
    path = _tasks_file(tmp_path, _task("cube_push"), _task("on_a_sheet", str(sheet)))
    out = tmp_path / "out" / "rows.json"
    res = runner.invoke(app, ["reproduce", "stocs", "--tasks-file", str(path), "--time-limit",
                              "10", "--json", str(out)])
    assert res.exit_code == EXIT_TASK_FAILED == 3, res.output
    rows = json.loads(out.read_text())
    assert [r["task"] for r in rows] == ["cube_push", "on_a_sheet"]
    planned, broken = rows
    assert planned["status"] in {s.value for s in PlanStatus}
    assert planned["outer_iters"] >= 1 and planned["n_points"] > 0
    assert broken["status"] == "GEOMETRY_ERROR"
    (message,) = broken["diagnostics"]
    assert message.startswith("MeshError: ") and str(sheet) in message
    assert broken["n_points"] is None and broken["robust_statuses"] == []
    assert set(broken) == set(planned)  # one schema for every row
    text = " ".join(res.output.split())
    assert "user tasks" in text and "cube_push" in text and "on_a_sheet" in text
    assert "GEOMETRY_ERROR" in text and "not planned: on_a_sheet (tamvo+sd+ts): " in text
    assert "Traceback" not in text


def test_any_other_exception_while_building_is_an_error_row(tmp_path, monkeypatch):
    tasks = load_tasks(_tasks_file(tmp_path, _task("first"), _task("second"), _task("third")))
    real_build = stocs.StocsTask.build

    def build(self, assets_dir=None):
        if self.name == "second":
            raise MemoryError("no room for the SDF")
        return real_build(self, assets_dir)

    monkeypatch.setattr(stocs.StocsTask, "build", build)
    monkeypatch.setattr(stocs_run, "plan", lambda problem, cfg: PlanResult(
        PlanStatus.SUCCESS, None, {"outer_iters": 1, "time_s": 0.5}, []))
    rows = run_tasks(tasks, time_limit=5)
    assert [(r["task"], r["status"]) for r in rows] == [
        ("first", "SUCCESS"), ("second", "ERROR"), ("third", "SUCCESS")]
    assert rows[1]["diagnostics"] == ["MemoryError: no room for the SDF"]
    # A ValueError of the geometry (here: a file that does not exist) is a GEOMETRY_ERROR.
    missing = load_tasks(_tasks_file(tmp_path, _task("gone", str(tmp_path / "gone.stl"))))
    (row,) = run_tasks(missing, time_limit=5)
    assert row["status"] == "GEOMETRY_ERROR" and "does not exist" in row["diagnostics"][0]


def test_exit_0_when_every_task_was_planned_whatever_its_status(tmp_path, monkeypatch):
    statuses = iter([PlanStatus.INFEASIBLE, PlanStatus.SUCCESS])
    monkeypatch.setattr(stocs_run, "plan", lambda problem, cfg: PlanResult(
        next(statuses), None, {"outer_iters": 1, "time_s": 0.5}, ["why"]))
    path = _tasks_file(tmp_path, _task("a"), _task("b"))
    res = runner.invoke(app, ["reproduce", "stocs", "--tasks-file", str(path), "--json",
                              str(tmp_path / "rows.json")])
    assert res.exit_code == 0, res.output
    rows = json.loads((tmp_path / "rows.json").read_text())
    assert [r["status"] for r in rows] == ["INFEASIBLE", "SUCCESS"]
    assert "not planned" not in res.output


@pytest.mark.parametrize("command", ["stocs", "stocs-oracles"])
def test_ctrl_c_keeps_the_rows_done_and_the_json_is_current_after_every_task(
        tmp_path, monkeypatch, command):
    out = tmp_path / "rows.json"
    seen_on_disk = []

    def plan(problem, cfg):
        if out.exists():  # what --json held when this solve began
            data = json.loads(out.read_text())
            seen_on_disk.append(len(data if command == "stocs" else data["rows"]))
        if len(seen_on_disk) == 1:
            raise KeyboardInterrupt
        return PlanResult(PlanStatus.SUCCESS, None, {"outer_iters": 1, "time_s": 0.5}, [])

    monkeypatch.setattr(stocs_run, "plan", plan)
    path = _tasks_file(tmp_path, _task("a"), _task("b"), _task("c"))
    res = runner.invoke(app, ["reproduce", command, "--tasks-file", str(path), "--json",
                              str(out)])
    assert res.exit_code == EXIT_INTERRUPTED == 130, res.output
    assert seen_on_disk == [1]  # task a's row was on disk before task b began
    data = json.loads(out.read_text())
    rows = data if command == "stocs" else data["rows"]
    n_oracles = 1 if command == "stocs" else len(stocs.ORACLES)
    assert len(rows) == 3 * n_oracles
    assert [(r["task"], r["status"]) for r in rows[:3]] == [
        ("a", "SUCCESS"), ("b", "INTERRUPTED"), ("c", "INTERRUPTED")]
    assert all(r["status"] == "INTERRUPTED" for r in rows[3:])
    assert "interrupted" in rows[1]["diagnostics"][0]
    assert "interrupted" in res.output


def test_the_failure_notes_and_tables_show_every_row():
    task = load_tasks(stocs.DEFAULT_TASKS_FILE)[0]
    rows = [stocs.failed_row(task, "mvo", "GEOMETRY_ERROR", "MeshError: x.obj: open"),
            {**stocs.failed_row(task, "mvo", "TIMEOUT", "slow"), "task": "other"}]
    assert stocs.failure_notes(rows) == [f"{task.name} (mvo): GEOMETRY_ERROR: MeshError: "
                                         "x.obj: open"]
    (table,) = stocs.results_tables(rows)
    assert table.row_count == 3  # the "Table 4.1" heading and both rows
    assert all(c.header != "robust" for c in table.columns)
