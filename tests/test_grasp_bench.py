"""bench grasps: every trial planned, hold-tested and counted; bad input refused."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from contactbench import grasp_bench
from contactbench.cli import app


def test_sampled_grasps_are_held_and_counted(tmp_path):
    path = tmp_path / "g.json"
    res = CliRunner().invoke(app, ["bench", "grasps", "--planners", "sampling", "--starts", "1",
                                   "--json", str(path)])
    assert res.exit_code == 0, res.output
    out = json.loads(path.read_text())
    s = out["sampling"]
    assert s["trials"] == len(s["grasps"]) == len(grasp_bench.objects())
    # The rates are the rows' own counts, and a held grasp was planned first.
    assert s["hold_success_rate"] == sum(g["held"] for g in s["grasps"]) / s["trials"]
    assert all(g["status"] == "SUCCESS" for g in s["grasps"] if g["held"])
    assert s["hold_success_rate"] > 0.5
    assert {g["object"] for g in s["grasps"]} == {o.name for o in grasp_bench.objects()}


def test_bad_planners_are_refused():
    with pytest.raises(ValueError, match="planners must be among ipcc, ipcc_panda, sampling"):
        grasp_bench.run(["graspit"])
    res = CliRunner().invoke(app, ["bench", "grasps", "--planners", "x"])
    assert res.exit_code == 2 and "planners must be among" in res.output
