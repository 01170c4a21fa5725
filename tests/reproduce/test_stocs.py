"""The STOCS reproduction: the shipped tasks file, its validation, problem building, the CLI."""

from __future__ import annotations

import copy
import dataclasses
import json
import os
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from contactbench.cli import app
from contactbench.geometry import closest_points, get_mesh
from contactbench.geometry.transforms import quat_to_matrix
from contactbench.planners.result import PlanResult, PlanStatus
from contactbench.planners.stocs import StocsProblem
from contactbench.reproduce import stocs
from contactbench.reproduce.stocs import load_tasks, planar_contour, run_tasks, select_tasks
from contactbench.reproduce.stocs import run as stocs_run

# The STOCS-3D assets folder, read at import: the _no_assets fixture clears the variable.
_ASSETS = os.environ.get("CONTACTBENCH_ASSETS_DIR")
STOCS_DIR = Path(_ASSETS) if _ASSETS else None
FACTS = STOCS_DIR / "tasks_facts.json" if STOCS_DIR else None

# Thesis Tables 4.1 / 4.2 typed in independently of the YAML: (# Point, iters, index pts, s).
THESIS = {
    "uneven_dented_push": (543, 4, 9.05, 30.83),
    "tilted_hole_peg_insert": (214, 4, 12.93, 40.11),
    "curve1_bean_slide": (100, 7, 9.43, 72.74),
    "curve2_bean_slide": (100, 14, 14.29, 636.89),
    "plane_box_push": (764, 3, 5.75, 22.91),
    "plane_shoe_push": (17890, 5, 4.20, 92.41),
    "plane_koala_pivot": (67359, 3, 4.91, 37.93),
    "plane_mustard_pivot": (8424, 3, 9.15, 95.44),
    "plane_sphere_roll": (2362, 5, 3.78, 61.54),
    "plane_tool_rotate": (8316, 6, 4.95, 135.70),
    "plane_drug_roll": (5533, 13, 5.67, 361.72),
    "curve_koala_pivot": (67359, 9, 11.72, 277.36),
    "curve_sphere_roll": (2362, 4, 7.16, 89.73),
    "sofa_pillow": (13316, 7, 10.19, 424.5),
    "shelf_basket_push": (71961, 3, 13.11, 42.86),
    "plate_plate_slide": (67283, 3, 26.61, 116.6),
}
FACT_TASKS = {"plane_box_push": "plane_cube", "plane_shoe_push": "plane_shoe",
              "plane_mustard_pivot": "plane_mustard", "plane_drug_roll": "plane_drug",
              "plane_tool_rotate": "plane_tool", "curve_sphere_roll": "fractal_sphere"}

runner = CliRunner()


@pytest.fixture(scope="module")
def tasks():
    return {t.name: t for t in load_tasks()}


# -- the shipped file ----------------------------------------------------------------------


def test_shipped_file_has_the_16_tasks_with_the_thesis_numbers(tasks):
    assert list(tasks) == list(THESIS)
    assert [t.table for t in tasks.values()] == ["4.1"] * 4 + ["4.2"] * 12
    for name, (points, iters, index, time_s) in THESIS.items():
        th = tasks[name].thesis
        assert (th.points, th.outer_iters) == (points, iters), name
        assert th.index_points == pytest.approx(index) and th.time_s == pytest.approx(time_s)


def test_table_41_settings_follow_the_thesis(tasks):
    for t in list(tasks.values())[:4]:
        assert t.planar and t.object.planar_contour
        assert (t.knots, t.dt, t.mu_mnp, t.mu_env) == (11, 0.1, 1.0, 0.5)
        assert len(t.start) == len(t.goal) == 3


def test_every_task_works_without_the_assets_and_says_how_it_differs(tasks):
    for t in tasks.values():
        scans = [spec.mesh.needs_assets_dir for spec in (t.object, t.environment)]
        for spec in (t.object, t.environment):
            if spec.mesh.needs_assets_dir:
                assert spec.fallback is not None, t.name
                assert not spec.fallback.needs_assets_dir
        obj, env, stand_in = t.meshes_used(None)
        assert not obj.needs_assets_dir and not env.needs_assets_dir
        # A stand-in is a fallback for a scan; a mesh the file names itself is not one.
        assert stand_in == any(scans), t.name
        # Without the scans no thesis row runs on the thesis' meshes (the table's *).
        assert t.thesis_geometry(None) is False, t.name
        assert len(t.stand_in) > 40, f"{t.name}: say how the stand-in differs"
    assert [n for n, t in tasks.items() if not t.uses_stand_in(None)] == [
        "uneven_dented_push", "tilted_hole_peg_insert", "curve1_bean_slide", "curve2_bean_slide",
        "sofa_pillow", "shelf_basket_push", "plate_plate_slide"]


@pytest.mark.skipif(FACTS is None or not FACTS.is_file(),
                    reason="CONTACTBENCH_ASSETS_DIR unset or without tasks_facts.json")
def test_fact_tasks_use_the_facts(tasks):
    facts = json.loads(FACTS.read_text())
    for name, key in FACT_TASKS.items():
        t, f = tasks[name], facts[key]
        assert np.allclose(t.start, [*f["x_init"], *f["q_init_xyzw"]], atol=1e-9), name
        assert np.allclose(t.goal, [*f["x_goal"], *f["q_goal_xyzw"]], atol=1e-9), name
        assert np.allclose(t.contact_points, f["manipulator_contact_points"]), name
        assert np.allclose(t.contact_normals, f["manipulator_contact_normals"]), name
        assert (t.mass, t.mu_env, t.mu_mnp, t.knots, t.dt) == (
            f["mass"], f["mu_env"], f["mu_mnp"], f["N"], f["time_step"])
        assert (t.d_min, t.d_max) == (f["add_threshold"], f["active_threshold"]), name
        assert np.allclose(t.com, f["com"], atol=1e-15), name
    # Kept as given where physical; the corner / non-PD matrices are replaced.
    for name in ("plane_shoe_push", "plane_drug_roll", "plane_tool_rotate"):
        assert np.allclose(tasks[name].inertia, facts[FACT_TASKS[name]]["inertia"])
    assert np.allclose(tasks["plane_box_push"].inertia, np.eye(3) * 0.1 * 0.05**2 / 6)
    assert np.allclose(tasks["curve_sphere_roll"].inertia, np.eye(3) * 0.4 * 0.1 * 0.05**2)
    assert tasks["plane_mustard_pivot"].inertia is None
    assert np.linalg.eigvalsh(facts["plane_mustard"]["inertia"]).min() < 0
    for name in ("plane_box_push", "curve_sphere_roll", "plane_mustard_pivot"):
        assert "inertia" in tasks[name].notes


# -- validation ----------------------------------------------------------------------------


def _minimal() -> dict:
    return {"name": "plane_box_push", "table": "4.2",
            "object": {"asset": "cube", "cloud_resolution_m": 0.01},
            "environment": {"asset": "plane", "sdf_resolution_m": 0.005},
            "start": [0, 0, 0, 0, 0, 0, 1], "goal": [0, 0.1, 0, 0, 0, 0, 1],
            "manipulator_contact": {"points": [[0, -0.025, 0.025]], "normals": [[0, 1, 0]]},
            "mu_env": 0.5, "mu_mnp": 1.0, "mass": 0.1}


def _write(tmp_path: Path, *tasks_: dict) -> Path:
    p = tmp_path / "tasks.yaml"
    p.write_text(yaml.safe_dump({"tasks": list(tasks_)}))
    return p


def _set(d: dict, dotted: str, value) -> dict:
    d = copy.deepcopy(d)
    *path, last = dotted.split(".")
    node = d
    for k in path:
        node = node[k]
    if value is _DELETE:
        del node[last]
    else:
        node[last] = value
    return d


_DELETE = object()


def test_minimal_file_loads(tmp_path):
    (t,) = load_tasks(_write(tmp_path, _minimal()))
    assert t.name == "plane_box_push" and t.mu_env == 0.5 and t.knots == 11
    assert t.settle == "never" and t.inertia is None and t.thesis.points is None
    assert dataclasses.is_dataclass(t) and t.__dataclass_params__.frozen


def test_the_message_names_file_task_field_expectation_and_value(tmp_path):
    path = _write(tmp_path, _set(_minimal(), "mu_env", "abc"))
    with pytest.raises(ValueError) as err:
        load_tasks(path)
    assert str(err.value) == (f"tasks file {path}, task 'plane_box_push', field 'mu_env': "
                              "expected a number >= 0; got 'abc'")


def test_an_unknown_field_in_the_shipped_file_lists_the_allowed_ones(tmp_path):
    data = yaml.safe_load(stocs.DEFAULT_TASKS_FILE.read_text())
    koala = next(t for t in data["tasks"] if t["name"] == "plane_koala_pivot")
    koala["time_limit"] = 60
    path = tmp_path / "stocs_tasks.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ValueError) as err:
        load_tasks(path)
    assert str(err.value).startswith(
        f"tasks file {path}, task 'plane_koala_pivot', field 'time_limit': unknown field; "
        "allowed fields are name, table, object, environment, start, goal, ")


@pytest.mark.parametrize(("field", "value", "expect"), [
    ("mass", -1.0, "field 'mass': expected a number > 0; got -1.0"),
    ("mu_mnp", True, "field 'mu_mnp': expected a number >= 0; got True"),
    ("start", [0, 0, 0, 0, 0, 1],
     "field 'start': expected 7 numbers [x, y, z, qx, qy, qz, qw]; got [0.0, 0.0"),
    ("goal", [0, 0, 0, 0, 0, 0, 0], "field 'goal': expected 7 numbers [x, y, z, qx, qy, qz, "
     "qw] with a non-zero quaternion"),
    ("knots", 1.5, "field 'knots': expected an integer >= 2; got 1.5"),
    ("table", "4.3", "field 'table': expected one of '4.1', '4.2'; got '4.3'"),
    ("table", 4.2, "field 'table': expected one of '4.1', '4.2' or null; got 4.2"),
    ("dynamics", "dynamic", "field 'dynamics': expected one of 'quasi_static', "
     "'quasi_dynamic'; got 'dynamic'"),
    ("settle", "yes", "field 'settle': expected one of 'never', 'always', 'fallback', 'rest'"),
    ("mu_envv", 0.5, "field 'mu_envv': unknown field; allowed fields are name, table, "),
    ("mu_env", _DELETE, "field 'mu_env': required field is missing; given fields are "),
    ("object.cloud_resolution_m", _DELETE,
     "field 'object.cloud_resolution_m': required field is missing; given fields are asset"),
    ("object.cloud_resolution_m", 0.0,
     "field 'object.cloud_resolution_m': expected a number > 0; got 0.0"),
    ("object.fallback", {"asset": "cube", "pose": {"rotation": [0, 0, 0, 0]}},
     "field 'object.fallback.pose.rotation': expected 4 numbers [qx, qy, qz, qw] with a "
     "non-zero norm"),
    ("object.fallback", 3, "field 'object.fallback': expected a non-empty string or a mapping "
     "(fields: asset, scale, linear, pose, resolution_m) or null; got 3"),
    ("object.fallback", {"assett": "cube"},
     "field 'object.fallback.assett': unknown field; allowed fields are asset, scale, linear, "
     "pose, resolution_m"),
    ("object.scale", [1, 1], "field 'object.scale': expected a list of 3 numbers > 0"),
    ("object.scale", -1, "field 'object.scale': expected a number > 0; got -1"),
    ("environment.bounds", [[0, 0, 0], [1, -1, 1]],
     "field 'environment.bounds': expected [[xmin, ymin, zmin], [xmax, ymax, zmax]] with "
     "max > min"),
    ("environment", "plane", "field 'environment': expected a mapping (fields: asset, "
     "sdf_resolution_m, "),
    ("manipulator_contact.normals", [[0, 1, 0], [0, 1, 0]],
     "field 'manipulator_contact.normals': expected a list of 1 non-zero normals"),
    ("manipulator_contact.points", [],
     "field 'manipulator_contact.points': expected a list of 1 or more lists of 3 numbers"),
    ("manipulator_contact.points", [[0, 0]],
     "field 'manipulator_contact.points[0]': expected a list of 3 numbers; got [0, 0]"),
    ("inertia", [[1, 0, 0], [0, -1, 0], [0, 0, 1]],
     "field 'inertia': expected a symmetric positive-definite 3 x 3 matrix"),
    ("inertia", [[1, 2, 0], [0, 1, 0], [0, 0, 1]], "field 'inertia': expected a symmetric"),
    ("oracle", {"d_max": 0}, "field 'oracle.d_max': expected a number > 0; got 0"),
    ("thesis", {"points": 1.5}, "field 'thesis.points': expected an integer >= 1; got 1.5"),
    ("mu_strategy", "probing",
     "field 'mu_strategy': expected one of 'adaptive', 'monotone'; got 'probing'"),
    ("proximal_weight", -1.0, "field 'proximal_weight': expected a number >= 0; got -1.0"),
    ("row", " ", "field 'row': expected a non-empty string; got ' '"),
])
def test_malformed_task_names_task_and_field(tmp_path, field, value, expect):
    path = _write(tmp_path, _set(_minimal(), field, value))
    with pytest.raises(ValueError) as err:
        load_tasks(path)
    msg = str(err.value)
    assert msg.startswith(f"tasks file {path}, task 'plane_box_push', {expect}"), msg


def test_planar_tasks_need_a_contour_and_3_numbers(tmp_path):
    planar = _set(_minimal(), "planar", True)
    with pytest.raises(ValueError, match=r"field 'start': expected 3 numbers \[x, z, theta\]"):
        load_tasks(_write(tmp_path, planar))
    planar = _set(_set(planar, "start", [0, 0, 0]), "goal", [0.1, 0, 0])
    with pytest.raises(ValueError, match=r"field 'object\.planar_contour': expected true"):
        load_tasks(_write(tmp_path, planar))


def test_file_level_errors(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        load_tasks(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("tasks: [\n  {name: a\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        load_tasks(bad)
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ValueError, match=r"bad\.yaml: expected a mapping \(fields: tasks, "
                       r"version\); got \[1, 2\]"):
        load_tasks(bad)
    bad.write_text("tasks: []\nversion: 3\n")
    with pytest.raises(ValueError, match="field 'version': expected one of 1, 2; got 3"):
        load_tasks(bad)
    with pytest.raises(ValueError, match="task 'plane_box_push', field 'name': expected a name "
                       "no other task has; got 'plane_box_push', also task #1"):
        load_tasks(_write(tmp_path, _minimal(), _minimal()))
    with pytest.raises(ValueError, match="task #1, field 'name': expected a non-empty string; "
                       "got 3"):
        load_tasks(_write(tmp_path, _set(_minimal(), "name", 3)))
    with pytest.raises(ValueError, match="task #2: expected a mapping"):
        load_tasks(_write(tmp_path, _minimal(), "plane"))


def test_mesh_entries_take_a_name_or_a_mapping_and_one_or_three_scales(tmp_path):
    task = _set(_set(_minimal(), "object.fallback", "cube"), "object.scale", 2)
    task = _set(task, "environment.fallback", {"asset": "plane", "scale": [1, 2, 3],
                                               "pose": {"rotation": [0, 0, 0, 2]}})
    (t,) = load_tasks(_write(tmp_path, task))
    assert t.object.fallback == stocs.MeshRef("cube") and t.object.mesh.scale == (2.0,) * 3
    fb = t.environment.fallback
    assert fb.scale == (1.0, 2.0, 3.0) and fb.rotation == (0.0, 0.0, 0.0, 1.0)
    assert t.row == t.name and t.d_min == 1e-3 and t.contact_points == ((0.0, -0.025, 0.025),)


def test_select_tasks(tasks):
    ts = list(tasks.values())
    assert [t.name for t in select_tasks(ts, "plane_box_push, sofa_pillow")] == [
        "plane_box_push", "sofa_pillow"]
    assert len(select_tasks(ts, "4.1")) == 4 and len(select_tasks(ts, None)) == 16
    with pytest.raises(ValueError, match="did you mean 'plane_box_push'"):
        select_tasks(ts, "plane_box_psuh")


# -- building problems -----------------------------------------------------------------------


def test_box_push_stand_in_problem(tasks):
    t = tasks["plane_box_push"]
    prob, info = t.build()
    assert isinstance(prob, StocsProblem) and not prob.planar
    assert info["stand_in"] and info["object_asset"] == "cube"
    pts = prob.cloud.points
    assert t.thesis.points / 1.5 < len(pts) < 1.5 * t.thesis.points
    # The stand-in cube sits in the STOCS-3D corner frame, [0, 0.05]^3.
    assert np.allclose(pts.min(axis=0), 0, atol=1e-9) and np.allclose(pts.max(axis=0), 0.05)
    assert np.allclose(prob.inertia, np.eye(3) * 0.1 * 0.05**2 / 6)
    assert prob.knots == 11 and prob.friction_edges == 6 and len(prob.contact.points) == 4
    assert prob.env_sdf.resolution == 0.002
    assert np.allclose(prob.env_sdf.bounds, t.environment.bounds, atol=2e-3)
    d = closest_points(pts, prob.env_sdf, np.stack([prob.start, prob.goal])).distance
    assert np.allclose(d, 0.0, atol=1e-6)  # resting on the plane, not in it


def test_settle_and_mass_properties_from_the_mesh(tasks):
    t = dataclasses.replace(tasks["plane_box_push"], settle="always", inertia=None, com=None,
                            start=(0.5, 0.5, 0.03, 0, 0, 0, 1.0))
    prob = t.to_problem()
    assert prob.start[2] == pytest.approx(0.0, abs=1e-6)
    assert np.allclose(prob.com, [0.025, 0.025, 0.025])
    assert np.allclose(prob.inertia, np.eye(3) * 0.1 * 0.05**2 / 6)
    # A given COM off the centroid shifts the inertia (parallel axes).
    moved = dataclasses.replace(t, com=(0.025, 0.025, 0.035)).to_problem()
    assert moved.inertia[0, 0] == pytest.approx(0.1 * 0.05**2 / 6 + 0.1 * 0.01**2)


def test_rest_settle_turns_a_planar_object_onto_supports_either_side_of_its_com(tasks):
    t = tasks["uneven_dented_push"]
    assert t.settle == "rest"
    prob = t.to_problem()
    flat = dataclasses.replace(t, settle="always").to_problem()
    assert flat.start[2] == 0.0 and prob.start[2] != 0.0
    for pose in (prob.start, prob.goal):
        se3 = prob.se3(pose)
        world = quat_to_matrix(se3[3:])
        pw = prob.cloud.points @ world.T + se3[:3]
        touching = pw[prob.env_sdf.value(pw) < 3e-4]
        com_x = (world @ prob.com + se3[:3])[0]
        # Resting, not balanced on one point: supports left and right of the COM.
        assert touching[:, 0].min() < com_x < touching[:, 0].max()
        assert abs(prob.env_sdf.value(pw).min()) < 1e-5
    # Dropped flat, the start rests on one corner beside the COM.
    se3 = flat.se3(flat.start)
    pw = flat.cloud.points + se3[:3]
    assert pw[flat.env_sdf.value(pw) < 3e-4][:, 0].max() < se3[0] - 0.02


def test_rest_settle_rocks_a_tilted_box_flat(tasks):
    # 3-D: a cube balanced on an edge (tilted 0.3 rad about x) rocks down onto its face.
    q = [np.sin(0.15), 0.0, 0.0, np.cos(0.15)]
    t = dataclasses.replace(tasks["plane_box_push"], settle="rest",
                            start=(0.5, 0.5, 0.02, *q), goal=(0.5, 0.7, 0.02, *q))
    prob = t.to_problem()
    for pose in (prob.start, prob.goal):
        angle = 2 * np.arccos(min(abs(pose[6]), 1.0))
        assert angle < 5e-3  # flat to the search's last step (2e-3 rad per axis)
        d = closest_points(prob.cloud.points, prob.env_sdf, pose[None]).distance
        assert abs(d[0]) < 1e-5


def test_planar_peg_problem(tasks):
    t = tasks["tilted_hole_peg_insert"]
    prob = t.to_problem()
    assert prob.planar and prob.friction_edges == 2 and prob.start.shape == (3,)
    pts, nrm = prob.cloud.points, prob.cloud.normals
    assert t.thesis.points / 1.5 < len(pts) < 1.5 * t.thesis.points
    assert np.all(pts[:, 1] == 0) and np.allclose(nrm[:, 1], 0)
    assert np.allclose(np.linalg.norm(nrm, axis=1), 1)
    # In the slot, 1 mm off both walls, at the start and at the goal.
    d = closest_points(pts, prob.env_sdf, prob.se3(np.stack([prob.start, prob.goal]))).distance
    assert np.allclose(d, 1e-3, atol=1e-4)


def test_planar_contour_is_the_section_with_outward_normals():
    cloud = planar_contour(get_mesh("peg_2d"), 0.002)
    assert 100 <= len(cloud) <= 112  # 216 mm of perimeter every 2 mm
    centre = np.array([0.0, 0.0, 0.04])
    assert np.all(np.einsum("ij,ij->i", cloud.points - centre, cloud.normals) > 0)
    assert np.allclose(np.abs(cloud.points[:, 0]).max(), 0.014)
    with pytest.raises(ValueError, match="y = 0"):
        planar_contour(get_mesh("cube").apply_translation((0, 1, 0)), 0.002)


@pytest.mark.skipif(STOCS_DIR is None or not (STOCS_DIR / "manipulands" / "cube").is_dir(),
                    reason="CONTACTBENCH_ASSETS_DIR unset or without the STOCS-3D meshes")
def test_assets_dir_selects_the_scans(tasks, monkeypatch):
    t = tasks["plane_box_push"]
    obj, env, stand_in = t.meshes_used(STOCS_DIR)
    assert (obj.asset, env.asset, stand_in) == ("stocs3d:cube", "stocs3d:plane", False)
    monkeypatch.setenv("CONTACTBENCH_ASSETS_DIR", str(STOCS_DIR))
    prob, info = t.build()
    assert not info["stand_in"] and np.array_equal(prob.start, np.asarray(t.start))
    assert info["thesis_geometry"] is True


# -- running -------------------------------------------------------------------------------


def _tiny(tasks):
    t = tasks["plane_box_push"]
    return dataclasses.replace(t, object=dataclasses.replace(t.object, cloud_resolution_m=0.01),
                               knots=4, goal=(0.5, 0.53, 0.0, 0.0, 0.0, 0.0, 1.0))


def test_run_tasks_on_a_tiny_push_and_plot_it(tasks, tmp_path):
    seen = []
    rows = run_tasks([_tiny(tasks)], time_limit=15, plot_dir=tmp_path / "plots",
                     progress=lambda task, row: seen.append((task.name, row is None)))
    assert seen == [("plane_box_push", True), ("plane_box_push", False)]
    (row,) = rows
    assert row["status"] in {s.value for s in PlanStatus}
    for key in ("task", "status", "n_points", "outer_iters", "index_points", "time_s",
                "penetration_m", "balance_residual", "thesis_time_s", "thesis_outer_iters",
                "thesis_index_points", "time_ratio"):
        assert key in row
    assert row["outer_iters"] >= 1 and row["time_s"] > 0
    assert row["time_ratio"] == pytest.approx(22.91 / row["time_s"])
    json.dumps(row)  # JSON-friendly
    assert row["plot"] == Path(row["plot"]).name  # a name in the plot folder, no path
    png = tmp_path / "plots" / row["plot"]
    assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_task_chooses_the_solver_settings(tasks, tmp_path, monkeypatch):
    (t,) = load_tasks(_write(tmp_path, _set(_minimal(), "mu_strategy", "monotone")))
    assert t.mu_strategy == "monotone"
    assert tasks["plane_box_push"].mu_strategy == "adaptive"  # the default
    seen = []

    assert tasks["curve_sphere_roll"].proximal_weight == 10.0
    assert tasks["plane_box_push"].proximal_weight is None

    def spy(problem, cfg):
        seen.append((cfg.mu_strategy, cfg.proximal_weight))
        return PlanResult(PlanStatus.TIMEOUT, None, {"outer_iters": 0, "time_s": 1.0}, ["x"])

    monkeypatch.setattr(stocs_run, "plan", spy)
    run_tasks([_tiny(tasks), dataclasses.replace(_tiny(tasks), mu_strategy="monotone",
                                                 proximal_weight=3.0)], time_limit=5)
    assert seen == [("adaptive", 0.0), ("monotone", 3.0)]


def test_planner_failures_are_rows(tasks, monkeypatch):
    def boom(problem, cfg):
        raise RuntimeError("solver crashed")

    monkeypatch.setattr(stocs_run, "plan", boom)
    (row,) = run_tasks([_tiny(tasks)], time_limit=5)
    assert row["status"] == "ERROR" and "solver crashed" in row["diagnostics"][0]
    assert row["penetration_m"] is None and row["time_ratio"] is None

    monkeypatch.setattr(stocs_run, "plan", lambda problem, cfg: PlanResult(
        PlanStatus.TIMEOUT, None, {"outer_iters": 2, "time_s": 5.0}, ["time limit"]))
    (row,) = run_tasks([_tiny(tasks)], time_limit=5)
    assert row["status"] == "TIMEOUT" and row["outer_iters"] == 2
    with pytest.raises(ValueError, match="unknown oracle"):
        run_tasks([_tiny(tasks)], oracle="gso")


def test_oracle_summary_as_figs_47_48(tmp_path):
    rows = [{"task": t, "oracle": o, "status": s, "index_points": i, "time_s": 1.0}
            for t, o, s, i in [("a", "mvo", "SUCCESS", 10.0), ("b", "mvo", "TIMEOUT", None),
                               ("a", "tamvo+sd+ts", "SUCCESS", 4.0),
                               ("b", "tamvo+sd+ts", "SUCCESS", 6.0)]]
    mvo, full = stocs.summarise_oracles(rows)
    assert (mvo["oracle"], mvo["solved"], mvo["success_rate"]) == ("mvo", 1, 0.5)
    assert full["success_rate"] == 1.0 and full["common_tasks"] == ["a"]
    assert (mvo["index_points"], full["index_points"], full["index_points_all"]) == (10, 4, 5)
    from contactbench.reproduce.stocs.plot import plot_oracles

    assert plot_oracles([mvo, full], tmp_path / "o.png").read_bytes()[:4] == b"\x89PNG"


# -- the command line ----------------------------------------------------------------------


@pytest.mark.parametrize(("args", "expect"), [
    (["reproduce", "stocs", "--tasks", "nosuchtask"], "unknown task 'nosuchtask'"),
    (["reproduce", "stocs-oracles", "--tasks", "plane_box_psh"], "did you mean"),
    (["reproduce", "stocs", "--tasks", "plane_box_push", "--oracle", "gso"], "unknown oracle"),
    (["reproduce", "stocs", "--tasks-file", "/no/such/tasks.yaml"], "does not exist"),
    (["reproduce", "stocs", "--assets-dir", "/no/such/dir", "--tasks", "plane_box_push"],
     "is not a directory"),
    (["reproduce", "stocs", "--tasks", "plane_box_push", "--mu-strategy", "probing"],
     "--mu-strategy must be one of adaptive, monotone"),
])
def test_cli_bad_input_exits_2_with_one_message(args, expect):
    res = runner.invoke(app, args)
    assert res.exit_code == 2, res.output
    out = " ".join(res.output.split())
    assert "error:" in out and expect in out and "Traceback" not in out


def test_cli_malformed_file_exits_2(tmp_path):
    path = _write(tmp_path, _set(_minimal(), "mu_env", "abc"))
    res = runner.invoke(app, ["reproduce", "stocs", "--tasks-file", str(path)])
    assert res.exit_code == 2
    assert "field 'mu_env': expected a number >= 0; got 'abc'" in " ".join(res.output.split())


def test_cli_solver_settings_override_every_task(monkeypatch):
    seen = []

    def spy(problem, cfg):
        seen.append((cfg.mu_strategy, cfg.proximal_weight))
        return PlanResult(PlanStatus.TIMEOUT, None, {"outer_iters": 0, "time_s": 1.0}, ["x"])

    monkeypatch.setattr(stocs_run, "plan", spy)
    args = ["reproduce", "stocs", "--tasks", "curve_sphere_roll,plane_box_push",
            "--time-limit", "5"]
    assert runner.invoke(app, args).exit_code == 0
    assert seen == [("adaptive", 10.0), ("adaptive", 0.0)]  # each task's own
    seen.clear()
    res = runner.invoke(app, [*args, "--mu-strategy", "monotone", "--proximal-weight", "3"])
    assert res.exit_code == 0, res.output
    assert seen == [("monotone", 3.0), ("monotone", 3.0)]


def test_reproduce_and_the_suite_derive_from_min_slots(tasks):
    from contactbench.reproduce.stocs.run import MIN_SLOTS, _config
    from contactbench.reproduce.stocs.suite import suite_config

    assert MIN_SLOTS == 8
    assert _config(tasks["plane_box_push"], "tamvo+sd+ts", 60.0, None).min_slots == MIN_SLOTS
    assert suite_config().min_slots == MIN_SLOTS
