"""contactbench reproduce pcip on the smoke budget: cells, IQM table, findings, figures."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from contactbench.cli import app
from contactbench.reproduce import pcip


def test_reproduce_pcip_smoke(tmp_path):
    args = ["reproduce", "pcip", "--budget", "smoke", "--out", str(tmp_path), "--envs",
            "contactbench/Insert-v0", "--methods", "open-loop,rrl", "--seeds", "0", "--reps", "200"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "Figs. 7.7 / 7.8" in res.output and "PCIP > RRL" in res.output
    doc = json.loads((tmp_path / "pcip.json").read_text())
    # open loop and rrl, one seed, five conditions each
    assert len(doc["rows"]) == 10
    agg = doc["aggregate"]["contactbench/Insert-v0"]
    assert set(agg) == {"open-loop", "rrl"} and set(agg["rrl"]) == {
        "ID narrow", "OOD narrow", "ID none", "ID wide"}
    for cell in agg["rrl"].values():
        assert cell["lo"] <= cell["iqm"] <= cell["hi"]
    assert (tmp_path / "fig7_7_Insert-v0.png").stat().st_size > 1000
    # The learning curve of the one trained run: its iterations, one run, no band.
    curve = doc["curves"]["contactbench/Insert-v0"]["rrl"]
    assert curve["runs"] == 1 and curve["env_steps"] == [16.0, 32.0]
    assert curve["lo"] == curve["mean"] == curve["hi"]
    assert (tmp_path / "curves_Insert-v0.png").stat().st_size > 1000
    # A rerun trains and evaluates nothing new: every cell's file is reused.
    stamps = {p: p.stat().st_mtime_ns for p in (tmp_path / "eval").rglob("*.json")}
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps


def test_aggregate_is_the_iqm_over_seeds():
    rows = [{"env_id": "e", "method": "rl", "seed": s, "split": "train",
             "perturbation": "narrow", "success_rate": v} for s, v in enumerate((0.1, 0.5, 0.9,
                                                                                 0.3))]
    agg = pcip.aggregate(rows, reps=500)
    cell = agg["e"]["rl"]["ID narrow"]
    # IQM of 4 runs: the mean of the middle two
    assert abs(cell["iqm"] - 0.4) < 1e-9 and cell["runs"] == 4


def test_findings_compare_the_right_cells():
    agg = {"contactbench/Insert-v0": {
        "pcip": {"ID narrow": {"iqm": 0.8}, "OOD narrow": {"iqm": 0.6}},
        "rrl": {"ID narrow": {"iqm": 0.7}, "OOD narrow": {"iqm": 0.65}}}}
    f = {x["claim"]: x["holds"] for x in pcip.findings(agg)}
    assert f["PCIP > RRL, ID and OOD (Fig. 7.7)"] is False  # OOD 0.6 < 0.65
    assert f["RRL > RL, ID and OOD (Fig. 7.7)"] is None  # RL not run


def _curve_rows(pairs):
    """curve.csv rows from (episodes, success_rate or None) per iteration, 100 steps each."""
    return [{"iteration": str(i + 1), "env_steps": str(100 * (i + 1)), "episodes": str(n),
             "success_rate": "" if r is None else str(r)} for i, (n, r) in enumerate(pairs)]


def test_windowed_success_pools_the_episodes_of_the_last_iterations():
    rows = _curve_rows([(0, None), (1, 1.0), (3, 0.0), (0, None), (1, 1.0)])
    steps, rate = pcip.windowed_success(rows, window=2)
    assert steps.tolist() == [100, 200, 300, 400, 500]
    # NaN before any episode; then wins / episodes over iterations (i-1, i]
    assert np.isnan(rate[0])
    assert rate[1:].tolist() == [1.0, 0.25, 0.0, 1.0]
    assert pcip.windowed_success(rows, window=10)[1][-1] == 2 / 5
    with pytest.raises(ValueError, match="window must be >= 1"):
        pcip.windowed_success(rows, window=0)


def test_learning_curves_average_the_seeds_with_a_t_interval(tmp_path):
    from scipy import stats

    finals = (0.5, 0.55, 0.6)
    for seed, r in enumerate(finals):
        d = pcip.run_dir(tmp_path, "contactbench/Insert-v0", "rl", "cpu-small", seed)
        d.mkdir(parents=True)
        rows = _curve_rows([(1, 0.0), (5, r)])
        text = ["iteration,env_steps,episodes,success_rate"]
        text += [",".join(row[k] for k in ("iteration", "env_steps", "episodes",
                                          "success_rate")) for row in rows]
        (d / "curve.csv").write_text("\n".join(text) + "\n")
    curves = pcip.learning_curves(tmp_path, "cpu-small", envs=["contactbench/Insert-v0"],
                                  methods=["open-loop", "rl", "pcip"], seeds=[0, 1, 2],
                                  window=1)
    assert set(curves["contactbench/Insert-v0"]) == {"rl"}  # pcip never ran, open loop never trains
    c = curves["contactbench/Insert-v0"]["rl"]
    assert c["runs"] == 3 and c["mean"][0] == 0.0 and c["lo"][0] == c["hi"][0] == 0.0
    m = float(np.mean(finals))
    half = stats.t.ppf(0.975, 2) * float(np.std(finals, ddof=1)) / np.sqrt(3)
    assert c["mean"][1] == pytest.approx(m)
    assert c["lo"][1] == pytest.approx(max(0.0, m - half))
    assert c["hi"][1] == pytest.approx(min(1.0, m + half))
    assert pcip.plot_curves(curves, tmp_path)[0].stat().st_size > 1000


def test_every_training_budget_has_its_evaluation_size():
    from contactbench.policies.config import BUDGETS, make_config

    assert set(pcip.EPISODES) == set(BUDGETS)
    medium = make_config("contactbench/Insert-v0", "pcip", "cpu-medium", 0)
    assert medium.budget.num_envs * medium.horizon * medium.budget.iterations == 640_000
