"""contactbench reproduce pcip on the smoke budget: cells, IQM table, findings, figures."""

import json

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
