"""The STOCS tasks file as a versioned schema: versions, user tasks, state bounds, linear maps,
relaxation, stand-ins, and the README's documented example."""

from __future__ import annotations

import copy
import re
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from contactbench.geometry import get_mesh
from contactbench.reproduce import stocs
from contactbench.reproduce.stocs import load_tasks, select_tasks

README = Path(__file__).resolve().parents[2] / "README.md"


def _user_task(**extra) -> dict:
    """A small user task: the 5 cm cube on the procedural plane, coarse grids."""
    task = {"name": "cube_push",
            "object": {"asset": "cube", "cloud_resolution_m": 0.01},
            "environment": {"asset": "plane", "sdf_resolution_m": 0.01,
                            "bounds": [[-0.1, -0.1, -0.04], [0.1, 0.15, 0.1]]},
            "start": [0, 0, 0, 0, 0, 0, 1], "goal": [0, 0.02, 0, 0, 0, 0, 1],
            "manipulator_contact": {"points": [[0, -0.025, 0.025]], "normals": [[0, 1, 0]]},
            "mu_env": 0.5, "mu_mnp": 1.0, "mass": 0.1}
    task.update(copy.deepcopy(extra))
    return task


def _write(tmp_path: Path, *tasks: dict, version: int | None = 2, name="tasks.yaml") -> Path:
    data: dict = {"tasks": list(tasks)}
    if version is not None:
        data["version"] = version
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


def _readme_example() -> str:
    text = README.read_text()
    section = text.split("\n## STOCS tasks file\n", 1)[1].split("\n## ", 1)[0]
    example = section.split("\n### A user task\n", 1)[1]
    (block,) = re.findall(r"```yaml\n(.*?)```", example, flags=re.S)
    return block


# -- the README's example --------------------------------------------------------------------


def _y_up_mug_mm(path: Path) -> None:
    """A closed cylinder, r 40 mm, 100 mm tall along +y, written in millimetres."""
    body = trimesh.creation.cylinder(radius=40.0, height=100.0, sections=48)
    body.apply_translation((0.0, 0.0, 50.0))
    body.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, (1, 0, 0)))
    path.parent.mkdir(parents=True, exist_ok=True)
    body.export(path)


def test_the_readme_example_is_a_version_2_user_task_that_builds(tmp_path, monkeypatch):
    block = _readme_example()
    assert yaml.safe_load(block)["version"] == stocs.TASKS_FILE_VERSION
    path = tmp_path / "mug.yaml"
    path.write_text(block)
    (t,) = load_tasks(path)
    assert t.name == "mug_push" and t.table is None and t.is_user_task
    assert (t.start_tol, t.goal_tol) == (0.001, 0.005)
    assert t.object.mesh.linear == ((1.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 1.0, 0.0))
    assert select_tasks([t], "user") == [t]
    # With the scan it names, relative to the working directory, it builds.
    monkeypatch.chdir(tmp_path)
    _y_up_mug_mm(tmp_path / t.object.asset)
    prob, info = t.build()
    assert info["stand_in"] is False and info["thesis_geometry"] is None
    pts = prob.cloud.points
    # Millimetres to metres, then the scan's y onto our z: 0.1 m tall, on the plane.
    assert pts[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    assert pts[:, 2].max() == pytest.approx(0.1, abs=1e-9)
    assert np.allclose(prob.com, [0.0, 0.0, 0.05], atol=1e-4)
    assert np.array_equal(prob.position_bounds, np.asarray(t.state_bounds))
    assert (prob.start_tol, prob.goal_tol) == (0.001, 0.005)


def test_the_readme_documents_every_task_and_mesh_field():
    section = README.read_text().split("\n## STOCS tasks file\n", 1)[1]
    # The first cell of each table row: `name` or `a`, `b`.
    documented = {n for cell in re.findall(r"^\| (`[^|]+`) \|", section, flags=re.M)
                  for n in re.findall(r"`([a-z_]+)`", cell)}
    fields = {f.name for cls in (stocs.StocsTask, stocs.MeshRef)
              for f in cls.__dataclass_fields__.values() if f.init}
    fields |= {"version", "tasks", "fallback"}
    assert fields <= documented, sorted(fields - documented)


# -- versions ---------------------------------------------------------------------------------


def test_a_file_without_version_is_version_1_and_its_tolerances_still_load(tmp_path):
    v1 = _user_task(start_tol=0.01, goal_tol=0.02)
    for version in (None, 1):
        (t,) = load_tasks(_write(tmp_path, v1, version=version))
        assert t.relaxation == stocs.Relaxation(start=0.01, goal=0.02)
        assert (t.start_tol, t.goal_tol) == (0.01, 0.02)
    (t,) = load_tasks(_write(tmp_path, _user_task(goal_tol=0.02), version=None))
    assert (t.start_tol, t.goal_tol) == (1e-3, 0.02)


def test_version_2_names_the_relaxation_and_refuses_the_old_names(tmp_path):
    (t,) = load_tasks(_write(tmp_path, _user_task(relaxation={"start": 0.002, "goal": 0.1})))
    assert (t.start_tol, t.goal_tol) == (0.002, 0.1)
    path = _write(tmp_path, _user_task(start_tol=0.01))
    with pytest.raises(ValueError) as err:
        load_tasks(path)
    assert str(err.value) == (f"tasks file {path}, task 'cube_push', field 'start_tol': a "
                              "version 1 name; version 2 writes relaxation: {start: 0.01} (or "
                              "declare version: 1)")
    both = _write(tmp_path, _user_task(goal_tol=0.01, relaxation={"goal": 0.01}), version=1)
    with pytest.raises(ValueError, match="field 'goal_tol': give the tolerances once"):
        load_tasks(both)
    with pytest.raises(ValueError, match=r"field 'relaxation.start': expected a number >= 0"):
        load_tasks(_write(tmp_path, _user_task(relaxation={"start": -1})))
    with pytest.raises(ValueError, match="field 'version': expected one of 1, 2; got 3"):
        load_tasks(_write(tmp_path, _user_task(), version=3))


def test_the_shipped_file_is_version_2():
    data = yaml.safe_load(stocs.DEFAULT_TASKS_FILE.read_text())
    assert data["version"] == stocs.TASKS_FILE_VERSION == 2
    assert not any("start_tol" in t or "goal_tol" in t for t in data["tasks"])


# -- user tasks -------------------------------------------------------------------------------


def test_a_task_of_no_table_is_a_user_task_without_thesis_figures(tmp_path):
    thesis = _user_task(name="thesis_row", table="4.2", thesis={"time_s": 3.0})
    (user, row) = load_tasks(_write(tmp_path, _user_task(), thesis))
    assert user.table is None and user.is_user_task and not row.is_user_task
    assert user.thesis_geometry() is None and row.thesis_geometry() is False
    assert select_tasks([user, row], "user") == [user]
    assert select_tasks([user, row], "4.2") == [row]
    with pytest.raises(ValueError, match=r"field 'thesis': expected no thesis figures on a "
                       r"task with no table \(set table: '4.1' or '4.2', or leave thesis out"):
        load_tasks(_write(tmp_path, _user_task(thesis={"points": 10})))
    with pytest.raises(ValueError, match=r"field 'name': expected a name other than all, "
                       r"4\.1, 4\.2, user"):
        load_tasks(_write(tmp_path, _user_task(name="user")))


# -- state bounds -----------------------------------------------------------------------------


def test_state_bounds_are_checked_and_become_the_problems_position_bounds(tmp_path):
    box = [[-0.05, -0.05, -0.01], [0.05, 0.1, 0.05]]
    (t,) = load_tasks(_write(tmp_path, _user_task(state_bounds=box)))
    assert t.state_bounds == tuple(tuple(float(v) for v in b) for b in box)
    prob = t.to_problem()
    assert prob.position_bounds.shape == (2, 3) and np.array_equal(prob.position_bounds, box)
    assert load_tasks(_write(tmp_path, _user_task()))[0].to_problem().position_bounds is None
    for bad, expect in [
        ([[0, 0, 0], [1, -1, 1]], "field 'state_bounds': expected [[xmin, ymin, zmin], "
         "[xmax, ymax, zmax]] with max > min"),
        ([[0.01, -0.05, -0.01], [0.05, 0.1, 0.05]], "field 'start': expected a position "
         "inside state_bounds [[0.01, -0.05, -0.01], [0.05, 0.1, 0.05]] (or widen "
         "state_bounds)"),
        ([[-0.05, -0.05, -0.01], [0.05, 0.01, 0.05]], "field 'goal': expected a position "
         "inside state_bounds"),
        ([[0, 0, 0], [1, 1]], "field 'state_bounds[1]': expected a list of 3 numbers"),
    ]:
        with pytest.raises(ValueError) as err:
            load_tasks(_write(tmp_path, _user_task(state_bounds=bad)))
        assert f"task 'cube_push', {expect}" in str(err.value), str(err.value)


def test_planar_state_bounds_use_x_and_z_only(tmp_path):
    planar = _user_task(planar=True, start=[0.0, 0.0, 0.0], goal=[0.02, 0.0, 0.0],
                        object={"asset": "peg_2d", "cloud_resolution_m": 0.01,
                                "planar_contour": True},
                        state_bounds=[[-0.1, 1.0, -0.01], [0.1, 2.0, 0.1]])
    (t,) = load_tasks(_write(tmp_path, planar))  # the y range is not the plane's: unused
    assert t.state_bounds[0][1] == 1.0
    planar["state_bounds"] = [[-0.1, 1.0, 0.01], [0.1, 2.0, 0.1]]
    with pytest.raises(ValueError, match="field 'start': expected a position inside"):
        load_tasks(_write(tmp_path, planar))


# -- linear maps ------------------------------------------------------------------------------


def _second_moment_per_volume(mesh: trimesh.Trimesh) -> np.ndarray:
    # trimesh's inertia at density 1 is tr(S) I - S, S the second moment about the centroid.
    inertia = np.asarray(mesh.moment_inertia)
    return (np.trace(inertia) / 2 * np.eye(3) - inertia) / mesh.volume


def test_linear_map_between_scale_and_pose_and_the_mass_properties_follow(tmp_path):
    lin = [[1.0, 0.3, 0.0], [0.0, 1.0, 0.0], [0.1, 0.0, 0.8]]
    obj = {"asset": "cube", "scale": 2.0, "linear": lin,
           "pose": {"translation": [0.01, -0.02, 0.03]}, "cloud_resolution_m": 0.01}
    (t,) = load_tasks(_write(tmp_path, _user_task(object=obj)))
    prob = t.to_problem()
    # Independently: x -> L (2 x) + t, so c' = 2 L c + t and S' = 4 L S L^T per unit volume.
    cube = get_mesh("cube")
    m = 2.0 * np.asarray(lin)
    com = m @ np.asarray(cube.center_mass) + [0.01, -0.02, 0.03]
    s = m @ _second_moment_per_volume(cube) @ m.T
    assert np.allclose(prob.com, com, atol=1e-12)
    assert np.allclose(prob.inertia, 0.1 * (np.trace(s) * np.eye(3) - s), rtol=1e-9, atol=1e-15)
    # The cloud is sampled on the mapped solid: its corners are mapped cube corners.
    corners = np.array([[x, y, z] for x in (-0.025, 0.025) for y in (-0.025, 0.025)
                        for z in (0.0, 0.05)]) @ m.T + [0.01, -0.02, 0.03]
    assert np.allclose(prob.cloud.points.min(axis=0), corners.min(axis=0), atol=0.01)
    assert np.allclose(prob.cloud.points.max(axis=0), corners.max(axis=0), atol=0.01)


def test_a_reflection_keeps_the_solid_outward_and_a_singular_map_is_refused(tmp_path):
    mirror = stocs.MeshRef(asset="bottle", linear=((-1.0, 0, 0), (0, 1.0, 0), (0, 0, 1.0)))
    mesh = mirror.load()
    assert mesh.volume > 0 and mesh.is_winding_consistent
    plain = get_mesh("bottle")
    assert mesh.volume == pytest.approx(plain.volume, rel=1e-12)
    assert mesh.center_mass[0] == pytest.approx(-plain.center_mass[0], abs=1e-12)
    for lin in ([[1, 0, 0], [0, 1, 0], [1, 1, 0]], [[1e-12, 0, 0], [0, 1, 0], [0, 0, 1]]):
        obj = {"asset": "cube", "linear": lin, "cloud_resolution_m": 0.01}
        with pytest.raises(ValueError, match=r"task 'cube_push', field 'object.linear': "
                           r"expected a non-singular 3 x 3 matrix \(rows\)"):
            load_tasks(_write(tmp_path, _user_task(object=obj)))
    env = {"asset": "plane", "sdf_resolution_m": 0.01,
           "fallback": {"asset": "plane", "linear": [[0, 0, 0], [0, 1, 0], [0, 0, 1]]}}
    with pytest.raises(ValueError, match=r"field 'environment.fallback.linear': expected a "
                       "non-singular"):
        load_tasks(_write(tmp_path, _user_task(environment=env)))
    with pytest.raises(ValueError, match=r"field 'object.linear': expected a list of 3 lists "
                       "of 3 numbers; got"):
        obj = {"asset": "cube", "linear": [[1, 0, 0], [0, 1, 0]], "cloud_resolution_m": 0.01}
        load_tasks(_write(tmp_path, _user_task(object=obj)))


# -- stand-ins --------------------------------------------------------------------------------


def test_only_a_fallback_is_a_stand_in(tmp_path):
    mesh_file = tmp_path / "brick.stl"
    trimesh.creation.box((0.05, 0.03, 0.02)).export(mesh_file)
    by_path = _user_task(name="by_path", object={"asset": str(mesh_file),
                                                 "cloud_resolution_m": 0.01})
    pybullet = _user_task(name="pybullet", object={"asset": "pybullet:jenga",
                                                   "cloud_resolution_m": 0.01})
    scan = _user_task(name="scan", object={"asset": "stocs3d:cube", "fallback": "cube",
                                           "cloud_resolution_m": 0.01})
    tasks = {t.name: t for t in load_tasks(_write(tmp_path, by_path, pybullet, scan))}
    assert not tasks["by_path"].uses_stand_in() and not tasks["pybullet"].uses_stand_in()
    assert tasks["scan"].uses_stand_in()
    obj, _, stand_in = tasks["by_path"].meshes_used()
    assert obj.asset == str(mesh_file) and stand_in is False
    assert tasks["by_path"].build()[1]["stand_in"] is False


# -- open environment scans ---------------------------------------------------------------


def _open_top(path: Path) -> Path:
    """A 40 x 40 cm slab, top at z = 0, scanned from above: no bottom, and its side walls
    end at a wavy rim (3-5 cm down), so no planar cap or small-hole fill closes it."""
    slab = trimesh.creation.box(extents=[0.4, 0.4, 0.04])
    slab.apply_translation([0, 0, -0.02])
    for _ in range(3):
        slab = slab.subdivide()
    keep = slab.face_normals[:, 2] > -0.5
    v = slab.vertices.copy()
    rim = v[:, 2] < -0.039
    v[rim, 2] = -0.04 - 0.01 * np.sin(3 * np.arctan2(v[rim, 1], v[rim, 0]))
    trimesh.Trimesh(v, slab.faces[keep], process=False).export(path)
    return path


def test_an_open_scan_needs_no_field_and_gets_a_winding_number_sdf(tmp_path):
    env = {"asset": str(_open_top(tmp_path / "slab.obj")), "sdf_resolution_m": 0.005,
           "bounds": [[-0.1, -0.1, -0.03], [0.1, 0.15, 0.1]]}
    (task,) = load_tasks(_write(tmp_path, _user_task(environment=env)))
    prob = task.to_problem()
    assert prob.env_sdf.surface == "open"
    above, inside = prob.env_sdf.value(np.array([[0.0, 0.0, 0.01], [0.0, 0.0, -0.01]]))
    assert above == pytest.approx(0.01, abs=1e-3) and inside == pytest.approx(-0.01, abs=1e-3)


def test_a_floor_sheet_with_a_support_side_is_planned_on(tmp_path):
    from contactbench.planners.result import PlanStatus
    from contactbench.reproduce.stocs.run import run_task

    sheet = trimesh.Trimesh([[-0.2, -0.2, 0], [0.2, -0.2, 0], [0.2, 0.2, 0], [-0.2, 0.2, 0]],
                            [[0, 1, 2], [0, 2, 3]], process=False)
    sheet.export(tmp_path / "floor.obj")
    env = {"asset": str(tmp_path / "floor.obj"), "sdf_resolution_m": 0.005,
           "bounds": [[-0.1, -0.1, -0.03], [0.1, 0.15, 0.1]], "surface": "open",
           "support_side": "+z"}
    (task,) = load_tasks(_write(tmp_path, _user_task(environment=env, knots=5)))
    row = run_task(task, time_limit=120)
    assert row["status"] == str(PlanStatus.SUCCESS), row["diagnostics"]
    assert row["penetration_m"] <= 1e-3


def test_a_support_side_without_an_open_surface_is_refused(tmp_path):
    env = {"asset": "plane", "sdf_resolution_m": 0.01, "support_side": "+z"}
    with pytest.raises(ValueError, match=r'support_side.*surface: "open"'):
        load_tasks(_write(tmp_path, _user_task(environment=env)))
