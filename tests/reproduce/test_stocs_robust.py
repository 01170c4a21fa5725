"""Robustness mode: perturbed copies at rounding level, and the rows' success fraction."""

from __future__ import annotations

import dataclasses
import json

import casadi as ca
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from contactbench.cli import app
from contactbench.planners.result import PlanResult, PlanStatus
from contactbench.planners.stocs import StocsConfig
from contactbench.reproduce import stocs
from contactbench.reproduce.stocs import load_tasks, perturb_config, perturb_problem, run_tasks
from contactbench.reproduce.stocs import run as stocs_run
from contactbench.reproduce.stocs.robust import MUMPS_ORDERINGS, POSITION_NUDGE_M

runner = CliRunner()


def _task_dict(name: str, goal_y: float) -> dict:
    """A tiny user task: the 5 cm cube pushed along y on the plane, 3 knots, coarse grids."""
    return {"name": name,
            "object": {"asset": "cube", "cloud_resolution_m": 0.01},
            "environment": {"asset": "plane", "sdf_resolution_m": 0.01,
                            "bounds": [[-0.1, -0.1, -0.04], [0.1, 0.15, 0.1]]},
            "start": [0.01, 0.02, 0, 0, 0, 0, 1], "goal": [0.01, goal_y, 0, 0, 0, 0, 1],
            "manipulator_contact": {"points": [[0, -0.025, 0.025]], "normals": [[0, 1, 0]]},
            "mu_env": 0.5, "mu_mnp": 1.0, "mass": 0.1, "knots": 3}


@pytest.fixture(scope="module")
def tasks_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("robust") / "tasks.yaml"
    p.write_text(yaml.safe_dump({"version": 2, "tasks": [_task_dict("a", 0.03),
                                                        _task_dict("b", 0.035)]}))
    return p


@pytest.fixture(scope="module")
def problem(tasks_file):
    return load_tasks(tasks_file)[0].to_problem()


@pytest.fixture(scope="module")
def planar_problem():
    return next(t for t in load_tasks() if t.name == "tilted_hole_peg_insert").to_problem()


def _rows_of(cloud) -> np.ndarray:
    return np.concatenate([cloud.points, cloud.normals], axis=1)


# -- perturb_problem --------------------------------------------------------------------------


def test_copy_0_is_the_problem_itself(problem):
    assert perturb_problem(problem, 0) is problem
    cfg = StocsConfig()
    assert perturb_config(cfg, 0) is cfg


@pytest.mark.parametrize("copy", [1, 2, 7])
def test_a_copy_differs_only_at_rounding_level(problem, copy):
    p = perturb_problem(problem, copy)
    # Positions moved by exactly the nudge; orientations untouched.
    for a, b in ((p.start, problem.start), (p.goal, problem.goal)):
        step = np.linalg.norm(a[:3] - b[:3])
        assert step == pytest.approx(POSITION_NUDGE_M, rel=1e-5)
        assert np.array_equal(a[3:], b[3:])
    assert not np.array_equal(p.start[:3] - problem.start[:3], p.goal[:3] - problem.goal[:3])
    # The same points, each with its own normal, in another order.
    assert len(p.cloud) == len(problem.cloud)
    assert not np.array_equal(p.cloud.points, problem.cloud.points)
    ours, theirs = _rows_of(p.cloud), _rows_of(problem.cloud)
    assert np.array_equal(ours[np.lexsort(ours.T)], theirs[np.lexsort(theirs.T)])
    # Nothing else changes.
    for f in dataclasses.fields(problem):
        if f.name in ("cloud", "start", "goal"):
            continue
        mine, orig = getattr(p, f.name), getattr(problem, f.name)
        same = mine is orig or (np.array_equal(mine, orig) if isinstance(orig, np.ndarray)
                                else mine == orig)
        assert same, f.name


def test_copies_are_deterministic_and_each_its_own(problem):
    a, again, other = (perturb_problem(problem, k) for k in (3, 3, 4))
    assert np.array_equal(a.start, again.start) and np.array_equal(a.goal, again.goal)
    assert np.array_equal(a.cloud.points, again.cloud.points)
    assert not np.array_equal(a.start, other.start)
    assert not np.array_equal(a.cloud.points, other.cloud.points)


def test_a_planar_copy_moves_x_and_z_only(planar_problem):
    p = perturb_problem(planar_problem, 1)
    for a, b in ((p.start, planar_problem.start), (p.goal, planar_problem.goal)):
        assert np.linalg.norm(a[:2] - b[:2]) == pytest.approx(POSITION_NUDGE_M, rel=1e-5)
        assert a[2] == b[2]  # theta
    assert np.all(p.cloud.points[:, 1] == 0.0)


@pytest.mark.parametrize("bad", [-1, 1.5, True, "2"])
def test_a_copy_index_is_an_integer_from_0(problem, bad):
    with pytest.raises(ValueError, match="copy must be an integer >= 0"):
        perturb_problem(problem, bad)
    with pytest.raises(ValueError, match="copy must be an integer >= 0"):
        perturb_config(StocsConfig(), bad)


# -- perturb_config ---------------------------------------------------------------------------


def test_a_copy_uses_another_mumps_ordering_and_keeps_the_other_options():
    cfg = StocsConfig(ipopt_extra={"ipopt.mumps_pivot_order": 5, "ipopt.acceptable_iter": 3},
                      mu_strategy="monotone")
    orders = [perturb_config(cfg, k).ipopt_extra["ipopt.mumps_pivot_order"] for k in range(1, 6)]
    assert orders == [0, 2, 6, 4, 0]
    p = perturb_config(cfg, 2)
    assert p.ipopt_extra["ipopt.acceptable_iter"] == 3
    assert dataclasses.replace(p, ipopt_extra=cfg.ipopt_extra) == cfg
    assert cfg.ipopt_extra["ipopt.mumps_pivot_order"] == 5  # the input is not touched


@pytest.mark.parametrize("order", MUMPS_ORDERINGS)
def test_casadis_ipopt_takes_each_ordering_and_solves_the_same_problem(order):
    x = ca.SX.sym("x", 3)
    nlp = {"x": x, "f": ca.sumsqr(x - 1) + x[0] * x[1], "g": x[0] + x[1]}
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"}
    base = ca.nlpsol("s", "ipopt", nlp, opts)
    ref = float(base(x0=[0, 0, 0], lbg=0, ubg=1)["f"])
    solver = ca.nlpsol("s", "ipopt", nlp, {**opts, "ipopt.mumps_pivot_order": order})
    f = float(solver(x0=[0, 0, 0], lbg=0, ubg=1)["f"])
    assert solver.stats()["return_status"] == "Solve_Succeeded"
    assert f == pytest.approx(ref, rel=1e-8)


# -- rows -------------------------------------------------------------------------------------


def test_robust_rows_carry_the_fraction_of_the_copies_statuses(tasks_file, monkeypatch):
    script = {"a": [PlanStatus.SUCCESS, PlanStatus.SUCCESS, PlanStatus.TIMEOUT,
                    PlanStatus.SUCCESS, RuntimeError("MUMPS ran out of memory")],
              "b": [PlanStatus.INFEASIBLE, PlanStatus.NOT_CONVERGED, PlanStatus.SUCCESS,
                    PlanStatus.SUCCESS, PlanStatus.SUCCESS]}
    seen = []
    tasks = load_tasks(tasks_file)
    base = {t.name: t.to_problem() for t in tasks}

    def plan(problem, cfg):
        name = next(n for n, p in base.items() if abs(p.goal[1] - problem.goal[1]) < 1e-6)
        seen.append((name, problem, cfg))
        outcome = script[name][sum(s[0] == name for s in seen) - 1]
        if isinstance(outcome, Exception):
            raise outcome
        return PlanResult(outcome, None, {"outer_iters": 1, "time_s": 0.1}, [])

    monkeypatch.setattr(stocs_run, "plan", plan)
    solves = []
    rows = run_tasks(tasks, time_limit=5, robustness=4,
                     on_solve=lambda task, copy: solves.append((task.name, copy)))
    a, b = rows
    assert a["status"] == "SUCCESS" and b["status"] == "INFEASIBLE"  # copy 0's own
    assert a["robust_statuses"] == ["SUCCESS", "TIMEOUT", "SUCCESS", "ERROR"]
    assert a["robust_success"] == 0.5
    assert b["robust_statuses"] == ["NOT_CONVERGED", "SUCCESS", "SUCCESS", "SUCCESS"]
    assert b["robust_success"] == 0.75
    assert solves == [(n, k) for n in "ab" for k in range(5)]
    # The planner saw the copies: copy 0 as built, copy k as perturb_problem / perturb_config.
    for (name, prob, cfg), k in zip(seen, list(range(5)) * 2, strict=True):
        expect = perturb_problem(base[name], k)
        assert np.array_equal(prob.start, expect.start), (name, k)
        assert np.array_equal(prob.cloud.points, expect.cloud.points), (name, k)
        assert cfg.ipopt_extra.get("ipopt.mumps_pivot_order") == (
            None if k == 0 else MUMPS_ORDERINGS[(k - 1) % 4])
    json.dumps(rows)
    # Without copies the keys are there, empty.
    (row,) = run_tasks(tasks[:1], time_limit=5)
    assert row["robust_success"] is None and row["robust_statuses"] == []
    with pytest.raises(ValueError, match="robustness must be an integer >= 0"):
        run_tasks(tasks, robustness=-1)


def test_robust_summary():
    assert stocs.robust_summary([]) == {"robust_success": None, "robust_statuses": []}
    assert stocs.robust_summary(["SUCCESS", PlanStatus.TIMEOUT, "SUCCESS"]) == {
        "robust_success": pytest.approx(2 / 3), "robust_statuses": ["SUCCESS", "TIMEOUT",
                                                                    "SUCCESS"]}


def test_cli_robustness_rows_and_column(tasks_file, tmp_path, monkeypatch):
    calls = []

    def plan(problem, cfg):
        calls.append(cfg.ipopt_extra.get("ipopt.mumps_pivot_order"))
        status = PlanStatus.TIMEOUT if len(calls) == 2 else PlanStatus.SUCCESS
        return PlanResult(status, None, {"outer_iters": 1, "time_s": 0.1}, [])

    monkeypatch.setattr(stocs_run, "plan", plan)
    out = tmp_path / "robust.json"
    res = runner.invoke(app, ["reproduce", "stocs", "--tasks-file", str(tasks_file),
                              "--robustness", "2", "--json", str(out)])
    assert res.exit_code == 0, res.output
    assert calls == [None, 0, 2] * 2
    rows = json.loads(out.read_text())
    assert [(r["robust_statuses"], r["robust_success"]) for r in rows] == [
        (["TIMEOUT", "SUCCESS"], 0.5), (["SUCCESS", "SUCCESS"], 1.0)]
    text = " ".join(res.output.split())
    assert "robust" in text and "1/2" in text and "2/2" in text
    res = runner.invoke(app, ["reproduce", "stocs", "--tasks-file", str(tasks_file),
                              "--robustness", "-1"])
    assert res.exit_code == 2


def test_a_real_tiny_push_under_a_perturbed_copy(tasks_file):
    task = load_tasks(tasks_file)[0]
    (row,) = run_tasks([task], time_limit=10, robustness=1, max_outer=3)
    assert row["status"] in {s.value for s in PlanStatus}
    (copy_status,) = row["robust_statuses"]
    assert copy_status in {s.value for s in PlanStatus}  # solved, not an ERROR
    assert row["robust_success"] == float(copy_status == "SUCCESS")
