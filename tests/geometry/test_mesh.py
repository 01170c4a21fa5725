"""Tests of mesh repair and booleans (contactbench.geometry.mesh)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from contactbench.geometry import repair as R
from contactbench.geometry.assets import make_cup
from contactbench.geometry.mesh import (
    MeshError,
    as_watertight,
    boolean_difference,
    boolean_union,
    load_mesh,
)


@pytest.fixture
def coarse_remesh(monkeypatch):
    # The default grid (200 cells) takes ~10-20 s; 48 cells keep tests fast.
    monkeypatch.setattr(R, "_REMESH_CELLS", 48)


def _flat_sheet(n: int = 4) -> trimesh.Trimesh:
    g = np.linspace(0, 1, n + 1)
    x, y = np.meshgrid(g, g)
    v = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    f = [[a, a + 1, a + n + 2] for i in range(n) for a in [i * (n + 1) + j for j in range(n)]]
    f += [[a, a + n + 2, a + n + 1] for i in range(n) for a in [i * (n + 1) + j
                                                                 for j in range(n)]]
    return trimesh.Trimesh(v, f)


def _without(mesh: trimesh.Trimesh, drop: np.ndarray) -> trimesh.Trimesh:
    out = trimesh.Trimesh(mesh.vertices, mesh.faces[~drop], process=False)
    out.remove_unreferenced_vertices()
    return out


def _box(extents=(1.0, 1.0, 1.0), at=(0.0, 0.0, 0.0), inverted=False) -> trimesh.Trimesh:
    b = trimesh.creation.box(extents=extents)
    b.apply_translation(at)
    if inverted:
        b.invert()
    return b


def test_mesh_error_is_a_value_error():
    assert issubclass(MeshError, ValueError)


def test_closed_mesh_is_only_oriented():
    box = _box(inverted=True)
    out = as_watertight(box)
    assert out is not box and box.volume == pytest.approx(-1.0), "input not modified"
    assert out.metadata["repair"] == "none" and out.volume == pytest.approx(1.0)
    assert np.array_equal(out.vertices, box.vertices)


def test_open_box_is_filled():
    box = _box((0.1, 0.2, 0.3))
    open_box = _without(box, np.isclose(box.triangles_center[:, 2], 0.15))
    assert not open_box.is_watertight
    with pytest.raises(MeshError, match=r"open box: .*not watertight.*pass repair=True"):
        as_watertight(open_box, repair=False, name="open box")
    fixed = as_watertight(open_box)
    assert fixed.is_watertight and fixed.volume == pytest.approx(0.006)
    assert fixed.metadata["repair"] == "merge"


def test_flat_sheet_is_rejected():
    with pytest.raises(MeshError, match=r"sheet: .*not watertight.*pass a closed mesh"):
        as_watertight(_flat_sheet(), name="sheet")


@pytest.mark.parametrize(("verts", "faces"), [
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]]),  # single triangle
    ([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]]),  # collinear: zero area
    ([[0, 0, 0], [0, 0, 0], [0, 0, 0]], [[0, 1, 2]]),  # one point
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [[0, 1, 2], [1, 3, 2], [0, 1, 3]]),
], ids=["triangle", "collinear", "point", "overlapping"])
def test_degenerate_input_raises_mesh_error(verts, faces):
    # A degenerate convex hull once let scipy's QhullError escape.
    tri = trimesh.Trimesh(verts, faces, process=False)
    with pytest.raises(MeshError, match=r"^degenerate: .*not watertight.*pass a closed mesh"):
        as_watertight(tri, name="degenerate")


def test_closed_flat_mesh_encloses_no_volume():
    pillow = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 1]],
                             process=False)
    assert pillow.is_watertight and pillow.is_winding_consistent
    with pytest.raises(MeshError, match=r"^pillow: the mesh encloses no volume.*; pass a "):
        as_watertight(pillow, name="pillow")


@pytest.mark.parametrize("repair", [True, False])
def test_every_body_is_oriented_outwards(repair):
    # The total volume is positive, so a total-volume check misses the small body.
    mixed = trimesh.util.concatenate([_box(), _box((0.5, 0.5, 0.5), (3, 0, 0), inverted=True)])
    assert mixed.volume > 0
    out = as_watertight(mixed, repair=repair)
    assert sorted(b.volume for b in out.split(only_watertight=False)) == pytest.approx(
        [0.125, 1.0])
    assert out.volume == pytest.approx(1.125)
    assert out.metadata["repair"] == ("none+union" if repair else "none")
    assert out.contains([[3, 0, 0], [0, 0, 0]]).all()


@pytest.mark.parametrize("repair", [True, False])
def test_inward_body_inside_another_stays_a_cavity(repair):
    hollow = trimesh.util.concatenate([_box((2, 2, 2)), _box(inverted=True)])
    out = as_watertight(hollow, repair=repair)
    assert out.volume == pytest.approx(7.0) and out.body_count == 2
    assert not out.contains([[0, 0, 0]]).any() and out.contains([[0.75, 0, 0]]).all()
    # A solid inside the cavity is kept too.
    nested = trimesh.util.concatenate([hollow, _box((0.5, 0.5, 0.5))])
    out = as_watertight(nested, repair=repair)
    assert out.volume == pytest.approx(7.125) and out.body_count == 3
    assert out.contains([[0, 0, 0], [0.75, 0, 0]]).all() and not out.contains([[0.4, 0, 0]])


def test_repair_stages(coarse_remesh):
    # fins: a closed box plus a stray triangle hanging off one edge.
    box = _box()
    e = box.edges_unique[0]
    fin = trimesh.Trimesh(np.vstack([box.vertices, [[3.0, 3.0, 3.0]]]),
                          np.vstack([box.faces, [[e[0], e[1], 8]]]), process=False)
    out = as_watertight(fin, name="fin")
    assert out.metadata["repair"] == "fins" and out.volume == pytest.approx(1.0)
    # caps: a cup (not convex) with its 96-gon bottom face removed.
    cup = make_cup()
    open_cup = _without(cup, np.all(np.isclose(cup.vertices[cup.faces][:, :, 2], 0), axis=1))
    out = as_watertight(open_cup, name="open cup")
    assert out.metadata["repair"] == "caps" and out.volume == pytest.approx(cup.volume)
    # remesh: a torus with a curved patch cut out (no planar loop to cap).
    torus = trimesh.creation.torus(major_radius=1.0, minor_radius=0.3)
    c = torus.triangles_center
    holed = _without(torus, (c[:, 0] > 0.5) & (np.abs(c[:, 1]) < 0.2) & (c[:, 2] > 0))
    out = as_watertight(holed, name="holed torus")
    assert out.metadata["repair"] == "remesh" and out.is_watertight and out.body_count == 1
    assert out.volume == pytest.approx(torus.volume, rel=0.05)
    # union: two overlapping closed boxes become one solid.
    out = as_watertight(trimesh.util.concatenate([_box(), _box(at=(0.5, 0, 0))]))
    assert out.metadata["repair"] == "none+union" and out.body_count == 1
    assert out.volume == pytest.approx(1.5)
    # the message lists what each stage tried.
    sphere = trimesh.creation.icosphere(subdivisions=3)
    c = sphere.triangles_center
    patch = _without(sphere, ~((c[:, 2] > 0.5) & (c[:, 0] > 0)))
    with pytest.raises(MeshError, match=r"^patch: .*not watertight and could not be repaired "
                       r"\(merge: 40 open edges remain; fins: no fin faces to remove; caps: "
                       r"holes not planar .*; remesh: .*\); pass allow_open=True .*close it in "
                       r"a mesh editor"):
        as_watertight(patch, name="patch")


def test_sphere_with_a_curved_hole_is_remeshed_not_hulled(coarse_remesh):
    r = 0.05
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=r)
    c = sphere.triangles_center / r
    # A strip over the top, |y| < 0.28 r: 14% of the surface, its rim far from planar.
    drop = (np.abs(c[:, 1]) < 0.28) & (c[:, 2] > 0)
    assert sphere.area_faces[drop].sum() / sphere.area == pytest.approx(0.14, abs=0.01)
    holed = _without(sphere, drop)
    assert holed.convex_hull.volume == pytest.approx(sphere.volume, rel=0.01)
    out = as_watertight(holed, name="holed sphere")
    assert out.metadata["repair"] == "remesh" and out.is_watertight and out.body_count == 1
    # The remesh bridges the hole below the missing strip (where the winding
    # number crosses 1/2): a few % less than the sphere, unlike its hull.
    assert 0.95 * sphere.volume < out.volume < 0.98 * sphere.volume
    assert np.linalg.norm(out.vertices, axis=1).max() <= r + 1e-9
    assert not out.contains([[0, 0, 0.9 * r]]).any(), "the hull would hold this point"
    assert out.contains([[0, 0, 0.8 * r], [0, 0, -0.95 * r], [0.95 * r, 0, -0.1 * r]]).all()


def test_load_mesh_runs_the_full_pipeline(tmp_path):
    cup = make_cup()
    path = tmp_path / "open_cup.ply"
    _without(cup, np.all(np.isclose(cup.vertices[cup.faces][:, :, 2], 0), axis=1)).export(path)
    out = load_mesh(path)
    assert out.metadata["repair"] == "caps" and out.volume == pytest.approx(cup.volume)
    with pytest.raises(MeshError, match="not watertight"):
        load_mesh(path, repair=False)


def test_booleans_are_float64():
    # 1e-9 m offsets are below float32 resolution at 1 m.
    a, b = _box(at=(1 + 1e-9, 0, 0)), _box(at=(1.5 + 1e-9, 0, 0))
    u = boolean_union([a, b])
    assert u.is_watertight and u.volume == pytest.approx(1.5, rel=1e-12)
    assert u.bounds[:, 0] == pytest.approx([0.5 + 1e-9, 2.0 + 1e-9], abs=1e-13)
    d = boolean_difference(a, b, _box((0.2, 0.2, 2), (0.75 + 1e-9, 0, 0)))
    assert d.volume == pytest.approx(0.5 - 0.2 * 0.2 * 1, rel=1e-9)
    assert d.bounds[:, 0] == pytest.approx([0.5 + 1e-9, 1.0 + 1e-9], abs=1e-13)
    with pytest.raises(MeshError, match="pass closed"):
        boolean_union([_without(a, np.arange(12) == 0)])
