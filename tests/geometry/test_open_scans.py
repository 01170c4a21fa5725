"""Open environment scans, unions of convex hulls and stray pieces (mesh, repair and sdf)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from contactbench.geometry import repair as R
from contactbench.geometry.benchmark import open_shelf_scan, open_table_scan, without_faces
from contactbench.geometry.mesh import (
    MeshError,
    as_surface,
    as_watertight,
    boolean_union,
    from_manifold,
    load_mesh,
)
from contactbench.geometry.pointcloud import surface_points
from contactbench.geometry.sdf import SDFGrid, build_sdf

# The box: 0.2 x 0.15 x 0.04 m, top face at z = 0.
HALF = np.array([0.1, 0.075, 0.02])
CENTRE = np.array([0.0, 0.0, -0.02])


def _fine(mesh: trimesh.Trimesh, max_edge: float) -> trimesh.Trimesh:
    v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge)
    return trimesh.Trimesh(v, f)


def _box_sdf(p: np.ndarray) -> np.ndarray:
    """Exact signed distance of the box (negative inside)."""
    q = np.abs(p - CENTRE) - HALF
    return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)


@pytest.fixture(scope="module")
def box() -> trimesh.Trimesh:
    return _fine(trimesh.creation.box(extents=2 * HALF).apply_translation(CENTRE), 0.02)


@pytest.fixture(scope="module")
def open_box(box) -> trimesh.Trimesh:
    return without_faces(box, box.face_normals[:, 2] < -0.5)


@pytest.fixture(scope="module")
def table():
    closed, scan = open_table_scan()
    return closed, scan


def _over_top(n: int, z: tuple[float, float], seed: int, margin: float = 0.012) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-HALF[0] + margin, HALF[0] - margin, n),
                            rng.uniform(-HALF[1] + margin, HALF[1] - margin, n),
                            rng.uniform(*z, n)])


# --------------------------------------------------------------------------
# winding-number sign
# --------------------------------------------------------------------------

def test_open_bottom_box_matches_the_closed_box_near_its_top(box, open_box):
    assert R.edge_defects(open_box)[0] == 48
    grid = build_sdf(open_box, 4e-3, surface="open", padding=0.03, cache=False)
    ref = build_sdf(box, 4e-3, surface="closed", padding=0.03, cache=False)
    assert grid.surface == "open" and grid.support_side is None and grid.encloses_solid
    above = _over_top(2000, (1e-3, 0.02), 0)
    below = _over_top(2000, (-8e-3, -1e-3), 1)
    for p in (above, below):
        # The nearest surface is the kept top face: trilinear interpolation of a
        # planar distance is exact, up to float32 storage (measured 4e-9 m).
        assert np.abs(grid.value(p) - _box_sdf(p)).max() < 1e-7
        assert np.abs(grid.value(p) - ref.value(p)).max() < 1e-7
    assert np.all(grid.value(above) > 0) and np.all(grid.value(below) < 0)
    # Under the missing bottom is outside, as for the closed box.
    under = _over_top(200, (-0.07, -0.05), 2)
    assert np.all(grid.value(under) > 0) and np.all(ref.value(under) > 0)


def test_auto_uses_a_closed_solid_when_an_exact_stage_closes_it(box, open_box):
    # The open bottom is one planar loop: the caps stage closes it exactly.
    grid = build_sdf(open_box, 4e-3, padding=0.03, cache=False)
    ref = build_sdf(box, 4e-3, padding=0.03, cache=False)
    assert grid.surface == "closed" and ref.surface == "closed"
    p = np.random.default_rng(5).uniform(-HALF - 0.02, HALF + 0.02, (3000, 3)) + CENTRE
    assert np.abs(grid.value(p) - ref.value(p)).max() < 1e-7


def test_furniture_scan_with_open_undersides_works_in_auto_mode(table, tmp_path):
    closed, scan = table
    n_open, _ = R.edge_defects(scan)
    assert n_open > 100
    surf = as_surface(scan, name="table scan")
    assert surf.metadata["repair"] == "open" and not surf.is_watertight
    assert "caps: an open end is pinched" in surf.metadata["repair_failed"]
    region = np.array([[-0.45, -0.3, 0.67], [0.45, 0.3, 0.79]])
    grid = build_sdf(scan, 5e-3, bounds=region, cache=False)
    ref = build_sdf(closed, 5e-3, bounds=region, cache=False)
    assert grid.surface == "open" and ref.surface == "closed"
    top = without_faces(scan, scan.face_normals[:, 2] < 0.9)
    pts, _ = trimesh.sample.sample_surface(top, 2000, seed=0)
    rng = np.random.default_rng(0)
    above = pts + [0, 0, 1] * rng.uniform(1e-3, 0.02, (len(pts), 1))
    below = pts - [0, 0, 1] * rng.uniform(1e-3, 0.01, (len(pts), 1))
    exact_above = -trimesh.proximity.signed_distance(closed, above)
    exact_below = -trimesh.proximity.signed_distance(closed, below)
    assert np.abs(grid.value(above) - exact_above).max() < 1e-7
    assert np.all(grid.value(above) > 0) and np.all(grid.value(below) < 0)
    # Below the top it is as accurate as the closed table's own grid (1.2 mm
    # at the top's edges, where the SDF has a kink inside a cell).
    err = np.abs(grid.value(below) - exact_below)
    assert err.max() <= np.abs(ref.value(below) - exact_below).max() + 1e-7
    assert err.max() < 1.3e-3
    # The same through load_mesh / get_mesh with allow_open.
    from contactbench.geometry.assets import get_mesh

    path = tmp_path / "table_scan.ply"
    scan.export(path)
    for loaded in (load_mesh(path, allow_open=True), get_mesh(str(path), allow_open=True)):
        assert loaded.metadata["repair"] == "open"
        assert "merge: " in loaded.metadata["repair_failed"]
        assert build_sdf(loaded, 5e-3, bounds=region, cache=False).surface == "open"
    as_given = load_mesh(path, repair=False, allow_open=True)
    assert as_given.metadata["repair"] == "open"
    assert "repair=False" in as_given.metadata["repair_failed"]
    # A mesh an exact stage closes comes back closed with allow_open too.
    assert get_mesh("pybullet:mug", allow_open=True).metadata["repair"] == "caps+union"


def test_objects_still_need_a_closed_mesh(table):
    surf = as_surface(table[1], name="table scan")
    msg = r"open surface \(loaded with allow_open=True.*objects .* need a closed solid"
    with pytest.raises(MeshError, match=msg):
        as_watertight(surf)
    with pytest.raises(MeshError, match=msg):
        surface_points(surf, 0.01)
    with pytest.raises(MeshError, match=msg):
        build_sdf(surf, 0.01, surface="closed", cache=False)


def test_thin_boards_without_undersides_are_refused_with_the_reason():
    _, scan = open_shelf_scan()
    with pytest.raises(MeshError, match=r"space in front of 29% of this open surface inside"
                       r".*Thin parts whose other side is missing .*close the scan"):
        build_sdf(scan, 0.01, cache=False)


def _bowl(outside_kept: bool):
    import manifold3d

    ball = manifold3d.Manifold.sphere(0.1, 64)
    bowl = _fine(from_manifold((ball - manifold3d.Manifold.sphere(0.08, 64))
                               .trim_by_plane((0.0, 0.0, -1.0), 0.0)), 0.02)
    nz = bowl.face_normals[:, 2]
    return bowl, without_faces(bowl, nz < (-0.95 if outside_kept else -1e-6))


def test_bowl_scanned_from_above_needs_a_support_side():
    bowl, scan = _bowl(outside_kept=False)
    with pytest.raises(MeshError, match=r"space in front of .* inside.*bowl.*support_side"):
        build_sdf(scan, 4e-3, surface="open", cache=False)
    grid = build_sdf(scan, 4e-3, surface="open", support_side="+z", padding=0.03, cache=False)
    ref = build_sdf(bowl, 4e-3, surface="closed", padding=0.03, cache=False)
    inner = without_faces(scan, scan.face_normals[:, 2] < 0.3)
    pts, face = trimesh.sample.sample_surface(inner, 1500, seed=1)
    p = pts + inner.face_normals[face] * np.random.default_rng(1).uniform(-0.01, 0.02, (1500, 1))
    exact = -trimesh.proximity.signed_distance(bowl, p)
    err = np.abs(grid.value(p) - exact)
    # Interpolation error alone (0.18 mm); the closed bowl's own grid errs by
    # 1.57 mm at 10 mm depth, where its SDF kinks between inside and outside.
    assert err.max() < 0.2e-3 and np.abs(ref.value(p) - exact).max() < 1.6e-3
    assert np.all(np.sign(grid.value(p)[np.abs(exact) > 1e-3])
                  == np.sign(exact[np.abs(exact) > 1e-3]))


def test_bowl_missing_its_foot_is_signed_by_winding_number():
    bowl, scan = _bowl(outside_kept=True)
    # auto caps the planar foot; the winding number needs no closing.
    assert build_sdf(scan, 8e-3, cache=False).surface == "closed"
    grid = build_sdf(scan, 4e-3, surface="open", padding=0.03, cache=False)
    inner = without_faces(scan, scan.face_normals[:, 2] < 0.3)
    pts, face = trimesh.sample.sample_surface(inner, 1500, seed=2)
    p = pts + inner.face_normals[face] * np.random.default_rng(2).uniform(-0.005, 0.02, (1500, 1))
    exact = -trimesh.proximity.signed_distance(bowl, p)
    assert np.abs(grid.value(p) - exact).max() < 0.2e-3


# --------------------------------------------------------------------------
# support side
# --------------------------------------------------------------------------

def _sheet(n: int = 10, size: float = 0.3) -> trimesh.Trimesh:
    """A flat n x n grid sheet in the plane z = 0, centred, normals +z."""
    g = np.linspace(-size / 2, size / 2, n + 1)
    x, y = np.meshgrid(g, g)
    v = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    a = (np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]).ravel()
    f = np.vstack([np.column_stack([a, a + 1, a + n + 2]),
                   np.column_stack([a, a + n + 2, a + n + 1])])
    return trimesh.Trimesh(v, f)


def test_open_sheet_with_a_support_side():
    sheet = _sheet()
    for surface in ("auto", "open"):
        with pytest.raises(MeshError, match=r"encloses no corner.*support_side"):
            build_sdf(sheet, 5e-3, surface=surface, cache=False)
    up = build_sdf(sheet, 5e-3, surface="open", support_side="+z", padding=0.02, cache=False)
    down = build_sdf(sheet, 5e-3, surface="open", support_side="-z", padding=0.02, cache=False)
    assert up.surface == "open" and up.support_side == "+z" and not up.encloses_solid
    rng = np.random.default_rng(3)
    p = np.column_stack([rng.uniform(-0.14, 0.14, (2, 1000)).T, rng.uniform(-0.02, 0.02, 1000)])
    assert np.abs(up.value(p) - p[:, 2]).max() < 1e-7
    assert np.abs(down.value(p) + p[:, 2]).max() < 1e-7
    # Beside the sheet nothing is above: outside, at the distance to its edge.
    beside = np.array([[0.16, 0.0, -0.01]])
    assert up.value(beside)[0] == pytest.approx(np.hypot(0.01, 0.01), abs=1e-6)
    # Any axis: the sheet turned to the plane x = 0, objects resting on +x.
    wall = sheet.copy().apply_transform(trimesh.transformations.rotation_matrix(
        np.pi / 2, [0, 1, 0]))
    side = build_sdf(wall, 5e-3, surface="open", support_side="+x", padding=0.02, cache=False)
    assert np.abs(side.value(p[:, ::-1]) - p[:, 2]).max() < 1e-7


def test_one_sided_terrain_with_support_side_matches_the_solid():
    from contactbench.geometry.assets import fractal_heights, make_heightfield

    solid = make_heightfield(fractal_heights((25, 25), seed=1, amplitude=0.01), (0.3, 0.3),
                             thickness=0.03)
    terrain = without_faces(solid, solid.face_normals[:, 2] < 0.1)  # the top surface only
    assert R.edge_defects(terrain)[0] == 96
    # Its rim is within 5% of a plane, but a fan across it would cut the bumps.
    with pytest.raises(MeshError, match="a fan cap would cut through the surface"):
        R.cap_planar_holes(terrain)
    with pytest.raises(MeshError, match="support_side"):
        build_sdf(terrain, 5e-3, cache=False)
    grid = build_sdf(terrain, 5e-3, surface="open", support_side="+z", padding=0.03,
                     cache=False)
    ref = build_sdf(solid, 5e-3, surface="closed", padding=0.03, cache=False)
    rng = np.random.default_rng(4)
    pts, face = trimesh.sample.sample_surface(terrain, 2000, seed=4)
    p = pts + terrain.face_normals[face] * rng.uniform(-0.01, 0.02, (2000, 1))
    p = p[np.all(np.abs(p[:, :2]) < 0.14, axis=1)]
    exact = -trimesh.proximity.signed_distance(solid, p)
    err = np.abs(grid.value(p) - exact)
    assert err.max() <= np.abs(ref.value(p) - exact).max() + 1e-7
    assert err.max() < 1.5e-3 and np.sqrt(np.mean(err**2)) < 0.15e-3


def test_support_side_and_surface_arguments_are_checked(box):
    with pytest.raises(ValueError, match=r"pass surface='open' with it"):
        build_sdf(box, 0.01, support_side="+z", cache=False)
    with pytest.raises(ValueError, match=r"support_side must be one of .*'\+z'"):
        build_sdf(box, 0.01, surface="open", support_side="up", cache=False)
    with pytest.raises(ValueError, match=r"surface must be one of \('auto', 'closed', 'open'\)"):
        build_sdf(box, 0.01, surface="watertight", cache=False)
    v = np.zeros((2, 2, 2))
    g = np.zeros((2, 2, 2, 3))
    with pytest.raises(ValueError, match="surface must be 'closed' or 'open'"):
        SDFGrid(v, g, np.zeros(3), 0.1, surface="solid")
    with pytest.raises(ValueError, match="support_side must be None or"):
        SDFGrid(v, g, np.zeros(3), 0.1, surface="closed", support_side="+z")


# --------------------------------------------------------------------------
# cache and files
# --------------------------------------------------------------------------

def test_cache_key_separates_surface_modes(tmp_path, box):
    modes = [{"surface": "closed"}, {"surface": "open"},
             {"surface": "open", "support_side": "+z"}]
    built = [build_sdf(box, 8e-3, cache=tmp_path, **kw) for kw in modes]
    assert len(list(tmp_path.glob("*.npz"))) == 3
    # auto on a closed mesh is the closed entry, not a fourth one.
    assert build_sdf(box, 8e-3, cache=tmp_path).surface == "closed"
    assert len(list(tmp_path.glob("*.npz"))) == 3
    for kw, first in zip(modes, built, strict=True):
        again = build_sdf(box, 8e-3, cache=tmp_path, **kw)
        assert again.surface == kw["surface"] and again.support_side == kw.get("support_side")
        assert np.array_equal(again.values, first.values)


def test_surface_is_saved_and_version_1_files_are_closed(tmp_path, open_box):
    grid = build_sdf(open_box, 8e-3, surface="open", support_side="-y", cache=False)
    back = SDFGrid.load(grid.save(tmp_path / "g.npz"))
    assert (back.surface, back.support_side, back.encloses_solid) == ("open", "-y", False)
    crop = back.crop(np.array([[-0.05, -0.05, -0.02], [0.05, 0.05, 0.01]]))
    assert (crop.surface, crop.support_side) == ("open", "-y")
    old = tmp_path / "v1.npz"
    np.savez(old, values=grid.values, gradients=grid.gradients, origin=grid.origin,
             resolution=np.float64(grid.resolution), encloses_solid=np.bool_(True),
             format_version=np.int64(1))
    v1 = SDFGrid.load(old)
    assert v1.surface == "closed" and v1.support_side is None


# --------------------------------------------------------------------------
# unions of closed bodies, strays
# --------------------------------------------------------------------------

def test_teddy_convex_decomposition_loads_as_one_solid():
    pybullet_data = pytest.importorskip("pybullet_data")
    from pathlib import Path

    path = Path(pybullet_data.getDataPath()) / "teddy2_VHACD_CHs.obj"
    hulls = trimesh.load(path, force="mesh", process=True).split(only_watertight=False)
    vols = np.array([h.volume for h in hulls])
    assert len(hulls) == 15 and all(h.is_watertight for h in hulls) and vols.min() > 0
    teddy = load_mesh(path)
    assert teddy.metadata["repair"] == "none+union"
    assert teddy.is_watertight and R.edge_defects(teddy) == (0, 0)
    # Overlaps only remove volume: 0.100886 m^3 against a sum of 0.100897.
    assert vols.max() < teddy.volume <= vols.sum()
    assert vols.sum() - teddy.volume == pytest.approx(1.12e-5, rel=0.01)
    sdf = build_sdf(teddy, 0.02, cache=False)
    assert sdf.surface == "closed" and sdf.value(hulls[int(np.argmax(vols))].centroid)[0] < 0


def test_union_keeps_the_topology_of_bodies_touching_at_an_edge():
    a = trimesh.creation.box(bounds=[[0, 0, 0], [1, 1, 1]])
    b = trimesh.creation.box(bounds=[[1, 1, 0], [2, 2, 1]])
    u = boolean_union([a, b])
    # Merging the two bodies' vertices on the shared edge would make it non-manifold.
    assert u.is_watertight and R.edge_defects(u) == (0, 0) and u.volume == pytest.approx(2.0)
    out = as_watertight(trimesh.util.concatenate([a, b]))
    assert out.metadata["repair"] == "none+union" and out.volume == pytest.approx(2.0)


def test_union_volume_is_checked(monkeypatch):
    a = trimesh.creation.box(bounds=[[0, 0, 0], [1, 1, 1]])
    b = trimesh.creation.box(bounds=[[0.5, 0, 0], [1.5, 1, 1]])
    # A union larger than the sum of its bodies is a broken boolean.
    monkeypatch.setattr(R, "fuse", lambda bodies: trimesh.creation.box(extents=(2, 1.5, 1)))
    with pytest.raises(MeshError, match=r"union of its 2 closed bodies has volume 3, outside "
                       r"\[largest body 1, sum 2\]"):
        as_watertight(trimesh.util.concatenate([a, b]), name="pair")


def _tetrahedron() -> trimesh.Trimesh:
    return trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]],
                           [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])


def test_tetrahedron_plus_stray_triangle():
    tet = _tetrahedron()
    stray = trimesh.Trimesh(np.vstack([tet.vertices, [[2, 2, 2], [3, 2, 2], [2, 3, 2]]]),
                            np.vstack([tet.faces, [[4, 5, 6]]]))
    out = as_watertight(stray, name="tet")
    assert out.metadata["repair"] == "merge+strays" and out.metadata["repair_dropped_faces"] == 1
    assert out.volume == pytest.approx(1 / 6) and len(out.faces) == 4
    with pytest.raises(MeshError, match=r"^tet: the mesh is not watertight \(3 open edges: a "
                       r"stray open piece of 1 face that bounds no volume, which repair=True "
                       r"drops\); pass repair=True"):
        as_watertight(stray, repair=False, name="tet")
    # An environment keeps it: a flat open piece may be a floor.
    kept = as_surface(stray, name="tet")
    assert kept.metadata["repair"] == "open" and len(kept.faces) == 5
    # Touching the solid at a vertex only, and a second flat piece of two faces.
    two = trimesh.Trimesh(
        np.vstack([tet.vertices, [[0, 0, 1], [1, 0, 2], [0, 1, 2]],
                   [[5, 5, 5], [6, 5, 5], [5, 6, 5], [6, 6, 5]]]),
        np.vstack([tet.faces, [[4, 5, 6]], [[7, 8, 10], [7, 10, 9]]]), process=True)
    out = as_watertight(two, name="tet")
    assert out.metadata["repair"] == "merge+strays" and out.metadata["repair_dropped_faces"] == 3
    with pytest.raises(MeshError, match=r"2 stray open pieces of 3 faces in all that bound no "
                       "volume"):
        as_watertight(two, repair=False, name="tet")


def test_a_curved_open_piece_is_not_a_stray():
    # Not flat: it could bound volume, so it is not silently dropped.
    tet = _tetrahedron()
    cap = trimesh.creation.icosphere(subdivisions=1, radius=0.3).apply_translation((3, 3, 3))
    cap = without_faces(cap, cap.triangles_center[:, 2] < 3)
    assert R.flat_open_pieces(trimesh.util.concatenate([tet, cap])) == []


def test_remesh_keeps_the_marching_cubes_topology(monkeypatch):
    # Open-bottomed boards: faces at round coordinates, on the grid planes of an
    # unshifted remesh grid, where contour vertices coincide; merging them by
    # position made 1,667 non-manifold edges.
    boards = [trimesh.creation.box(extents=(0.8, 0.5, 0.04)).apply_translation((0, 0, 0.73))]
    boards += [trimesh.creation.box(extents=(0.04, 0.04, 0.71))
               .apply_translation((x * 0.36, y * 0.21, 0.355)) for x in (-1, 1) for y in (-1, 1)]
    table = trimesh.util.concatenate(
        [without_faces(b, np.isclose(b.triangles_center[:, 2], b.bounds[0, 2])) for b in boards])
    out = R.remesh(table, 48)
    assert R.edge_defects(out) == (0, 0) and out.is_winding_consistent
    # The shifted grid leaves no coincident vertices to merge.
    assert R.edge_defects(trimesh.Trimesh(out.vertices, out.faces, process=True)) == (0, 0)
    # On an unshifted grid they coincide, and the topology is still kept.
    monkeypatch.setattr(R, "_REMESH_SHIFT", 0.0)
    assert R.edge_defects(R.remesh(table, 48)) == (0, 0)
