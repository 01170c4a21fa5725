"""Tests of the asset library (contactbench.geometry.assets); mesh repair is in test_mesh.py."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
import trimesh

from contactbench.geometry import assets as A
from contactbench.geometry.assets._build import _round_segments

# IndustReal dimension table (Tang, Lin et al. 2023), typed in here independently of the
# module (mm).
TABLE_MM = {
    ("round", 8): (7.986, 8.1, 0.114),
    ("round", 12): (11.983, 12.2, 0.217),
    ("round", 16): (15.983, 16.5, 0.517),
    ("rect", 8): (7.964, 8.1444, 0.18),
    ("rect", 12): (11.957, 12.1778, 0.22),
    ("rect", 16): (15.957, 16.2182, 0.26),
}
PEG_LENGTH, HOLE_HEIGHT, HOLE_DEPTH = 0.050, 0.028, 0.023
TOL = A.FACET_TOLERANCE_M
EXACT = 1e-9  # float round-off on mm-sized coordinates


def _stocs3d_dir() -> Path | None:
    """The STOCS-3D meshes named by $CONTACTBENCH_ASSETS_DIR (the folder or its parent)."""
    raw = os.environ.get(A.ASSETS_DIR_ENV)
    if not raw:
        return None
    root = Path(raw).expanduser()
    return root / "stocs3d" if (root / "stocs3d").is_dir() else root


STOCS_DIR = _stocs3d_dir()


def first_hits(mesh: trimesh.Trimesh, origins, directions) -> np.ndarray:
    """Distance along each ray to its first hit (inf where it misses)."""
    origins = np.atleast_2d(np.asarray(origins, float))
    directions = np.atleast_2d(np.asarray(directions, float))
    directions = np.broadcast_to(directions, origins.shape)
    locs, ray_idx, _ = mesh.ray.intersects_location(origins, directions, multiple_hits=True)
    out = np.full(len(origins), np.inf)
    d = np.einsum("ij,ij->i", locs - origins[ray_idx], directions[ray_idx])
    np.minimum.at(out, ray_idx, d)
    return out


def radial_rays(z: float, n: int = 97):
    # Angles off the polygon's vertices and edge midpoints' symmetry lines.
    t = 2 * np.pi * (np.arange(n) + 0.37) / n
    dirs = np.column_stack([np.cos(t), np.sin(t), np.zeros(n)])
    return np.tile([0.0, 0.0, z], (n, 1)), dirs


# --------------------------------------------------------------------------
# registry
# --------------------------------------------------------------------------

def test_registry_is_consistent():
    assert set(A.list_assets()) == set(A.ASSETS)
    for name, spec in A.ASSETS.items():
        assert spec.name == name and spec.kind in A.KINDS and spec.description
        assert A.asset_spec(name) is spec
    by_kind = [n for k in A.KINDS for n in A.list_assets(k)]
    assert sorted(by_kind) == A.list_assets()
    expected = {f"{p}_{k}_{s}" for p in ("peg", "socket") for k, s in TABLE_MM}
    assert expected <= set(A.ASSETS)
    for name in ("box", "box_large", "bottle", "cup", "carton", "bin", "block", "plane",
                 "curved_surface", "uneven_terrain", "tilted_hole", "shelf", "plate_rack"):
        assert name in A.ASSETS
    assert A.list_assets("peg") == sorted(f"peg_{k}_{s}" for k, s in TABLE_MM)
    with pytest.raises(ValueError, match="manipuland"):
        A.list_assets("furniture")
    with pytest.raises(ValueError, match="peg_round_8"):
        A.asset_spec("peg_round_9")


@pytest.mark.parametrize("name", A.list_assets())
def test_asset_is_closed_outward_and_deterministic(name):
    first = A.asset_spec(name).builder()
    second = A.asset_spec(name).builder()
    assert isinstance(first, trimesh.Trimesh)
    assert first.is_watertight and first.is_winding_consistent
    assert first.volume > 0, "normals must point outwards"
    assert first.body_count == 1, "an asset is one solid"
    assert np.array_equal(first.vertices, second.vertices)
    assert np.array_equal(first.faces, second.faces)
    assert np.all(first.extents < 2.0), "metres, not millimetres"


def test_get_mesh_caches_but_returns_copies():
    a = A.get_mesh("peg_round_8")
    a.vertices[:] = 0.0
    a.apply_translation((1, 2, 3))
    b = A.get_mesh("peg_round_8")
    assert b is not a
    assert np.allclose(b.bounds, [[-0.003993, -0.003993, 0], [0.003993, 0.003993, 0.05]])
    assert np.array_equal(b.vertices, A.make_peg("round", 8).vertices)


def test_unknown_names_list_the_valid_ones():
    with pytest.raises(ValueError) as err:
        A.get_mesh("teapot")
    msg = str(err.value)
    for part in ("peg_round_8", "socket_rect_16", "bottle", "pybullet:", "mug", "stocs3d:",
                 "mustard", "CONTACTBENCH_ASSETS_DIR", ".obj"):
        assert part in msg
    with pytest.raises(ValueError, match="did you mean 'bottle'"):
        A.get_mesh("botle")
    with pytest.raises(ValueError, match="mug"):
        A.get_mesh("pybullet:teapot")
    with pytest.raises(ValueError, match="mustard"):
        A.get_mesh("stocs3d:koala", assets_dir=".")


def test_builders_reject_bad_input():
    with pytest.raises(ValueError, match="round"):
        A.make_peg("hex", 8)
    with pytest.raises(ValueError, match="size_mm"):
        A.make_peg("round", 10)
    with pytest.raises(ValueError, match="3 lengths"):
        A.make_box((0.1, 0.1))
    with pytest.raises(ValueError, match="positive"):
        A.make_box((0.1, -0.1, 0.1))
    with pytest.raises(ValueError, match="frame"):
        A.make_box((0.1, 0.1, 0.1), frame="side")
    with pytest.raises(ValueError, match="bottom"):
        A.make_holed_block((0.1, 0.1), 0.02, "round", 0.01, 0.03)
    with pytest.raises(ValueError, match="side wall"):
        A.make_holed_block((0.02, 0.02), 0.05, "rect", 0.021, 0.01)
    with pytest.raises(ValueError, match="heights"):
        A.make_heightfield(np.zeros(5), (1.0, 1.0))


# --------------------------------------------------------------------------
# IndustReal pegs and sockets
# --------------------------------------------------------------------------

@pytest.mark.parametrize(("kind", "size"), list(TABLE_MM))
def test_dimension_table(kind, size):
    peg_mm, hole_mm, clearance_mm = TABLE_MM[kind, size]
    d = A.peg_dims(kind, size)
    assert d is A.INDUSTREAL[f"{kind}_{size}"]
    assert d.peg_size_m == pytest.approx(peg_mm * 1e-3, abs=1e-12)
    assert d.hole_size_m == pytest.approx(hole_mm * 1e-3, abs=1e-12)
    assert (d.peg_length_m, d.hole_height_m, d.hole_depth_m) == (PEG_LENGTH, HOLE_HEIGHT,
                                                                 HOLE_DEPTH)
    assert d.hole_bottom_z_m == pytest.approx(0.005, abs=1e-12)
    # Diametral clearance = hole - peg; the table rounds it to 0.01 mm for rect pegs.
    assert d.clearance_m == pytest.approx((hole_mm - peg_mm) * 1e-3, abs=1e-12)
    assert d.clearance_m == pytest.approx(clearance_mm * 1e-3, abs=0.005e-3)
    with pytest.raises(AttributeError):
        d.peg_size_m = 0.0  # frozen


@pytest.mark.parametrize(("kind", "size"), list(TABLE_MM))
def test_peg_dimensions_from_mesh(kind, size):
    peg_mm = TABLE_MM[kind, size][0]
    half = 0.5e-3 * peg_mm
    peg = A.get_mesh(f"peg_{kind}_{size}")
    lo, hi = peg.bounds
    assert lo[2] == pytest.approx(0.0, abs=EXACT) and hi[2] == pytest.approx(PEG_LENGTH,
                                                                             abs=EXACT)
    assert np.allclose(0.5 * (lo[:2] + hi[:2]), 0.0, atol=EXACT), "axis on z"
    if kind == "round":
        # Facets between the inscribed polygon and the nominal circle.
        r = np.linalg.norm(peg.vertices[:, :2], axis=1)
        assert np.allclose(r[r > 1e-9], half, atol=EXACT)
        o, d = radial_rays(0.5 * PEG_LENGTH)
        start = half + 1e-3  # rays from outside, towards the axis
        radius = start - first_hits(peg, o + start * d, -d)
        assert np.all(radius <= half + EXACT) and np.all(radius >= half - TOL - EXACT)
        inside = [[0.0, half - 2 * TOL, 0.5 * PEG_LENGTH]]
    else:
        assert np.allclose(hi[:2] - lo[:2], 2 * half, atol=EXACT)
        inside = [[half - 2 * TOL, half - 2 * TOL, 0.5 * PEG_LENGTH]]
    outside = [[0.0, half + 2 * TOL, 0.5 * PEG_LENGTH], [0.0, 0.0, PEG_LENGTH + 2 * TOL]]
    assert peg.contains(inside).all() and not peg.contains(outside).any()


@pytest.mark.parametrize(("kind", "size"), list(TABLE_MM))
def test_socket_dimensions_from_mesh(kind, size):
    hole_mm = TABLE_MM[kind, size][1]
    half = 0.5e-3 * hole_mm
    sock = A.get_mesh(f"socket_{kind}_{size}")
    lo, hi = sock.bounds
    assert lo[2] == pytest.approx(0.0, abs=EXACT) and hi[2] == pytest.approx(HOLE_HEIGHT,
                                                                             abs=EXACT)
    # Footprint: hole + 2 x 10 mm walls, centred on the hole axis.
    assert np.allclose(hi[:2] - lo[:2], 2 * half + 2 * A.SOCKET_WALL_M, atol=EXACT)
    assert np.allclose(lo[:2] + hi[:2], 0.0, atol=EXACT)
    z_mid = HOLE_HEIGHT - 0.5 * HOLE_DEPTH
    o, d = radial_rays(z_mid)
    dist = first_hits(sock, o, d)  # from the axis, inside the hole, to its wall
    if kind == "round":
        assert np.all(dist <= half + EXACT) and np.all(dist >= half - TOL - EXACT)
    else:
        # Square hole: wall distance is half / max(|cos|, |sin|).
        expect = half / np.max(np.abs(d[:, :2]), axis=1)
        assert np.allclose(dist, expect, atol=EXACT)
    # Open at the top, floor at 28 - 23 = 5 mm.
    down = first_hits(sock, [[0.0, 0.0, 0.1], [0.3 * half, -0.2 * half, 0.1]], [0, 0, -1])
    assert np.allclose(0.1 - down, HOLE_HEIGHT - HOLE_DEPTH, atol=EXACT)
    e = 2 * TOL
    probes_in = [[0, 0, 0.005 - e], [0, half + e, z_mid], [half + e, 0, 0.001],
                 [0, half + e, HOLE_HEIGHT - e]]
    probes_out = [[0, 0, 0.005 + e], [0, half - e, z_mid], [0, half - e, HOLE_HEIGHT - e],
                  [0, 0, HOLE_HEIGHT + e]]
    assert sock.contains(probes_in).all() and not sock.contains(probes_out).any()


@pytest.mark.parametrize(("kind", "size"), list(TABLE_MM))
def test_measured_clearance_matches_table(kind, size):
    peg_mm, hole_mm, _ = TABLE_MM[kind, size]
    peg, sock = A.get_mesh(f"peg_{kind}_{size}"), A.get_mesh(f"socket_{kind}_{size}")
    # Along +x both polygons have a vertex (round) or a face (rect): exact sizes.
    peg_w = 2 * (0.01 - first_hits(peg, [[0.01, 0, 0.02]], [[-1, 0, 0]])[0])
    hole_w = 2 * first_hits(sock, [[0, 0, 0.015]], [[1, 0, 0]])[0]
    assert hole_w - peg_w == pytest.approx((hole_mm - peg_mm) * 1e-3, abs=4 * TOL)
    assert hole_w - peg_w == pytest.approx(A.peg_dims(kind, size).clearance_m, abs=4 * TOL)
    # The peg fits: its widest point is inside the hole's narrowest.
    r_peg = np.linalg.norm(peg.vertices[:, :2], axis=1).max()
    o, d = radial_rays(0.015, 360)
    assert r_peg < first_hits(sock, o, d).min() or kind == "rect"


def test_round_facet_error_is_below_tolerance():
    for d in A.INDUSTREAL.values():
        if d.kind != "round":
            continue
        for r in (d.peg_size_m / 2, d.hole_size_m / 2):
            n = _round_segments(r)
            assert n >= 128 and n % 8 == 0
            assert r * (1 - math.cos(math.pi / n)) <= TOL < 5e-6


# --------------------------------------------------------------------------
# other shapes
# --------------------------------------------------------------------------

def test_bottle_is_dense_enough_for_1mm_clouds():
    b = A.get_mesh("bottle")
    assert 1e4 <= b.area / 1e-3**2 <= 1e5  # tens of thousands of points at 1 mm
    assert 1000 <= len(b.faces) <= 10000
    assert np.allclose(b.extents, (0.095, 0.060, 0.190), atol=1e-3)
    assert b.contains([[0, 0, 0.1], [0, 0, 0.185]]).all()
    assert not b.contains([[0.04, 0.0, 0.17]]).any()  # above the shoulder, off the neck


def test_shapes_have_their_features():
    cup = A.get_mesh("cup")
    assert not cup.contains([[0, 0, 0.05]]).any(), "hollow"
    assert cup.contains([[0, 0, 0.003], [0.0385 + 0.028, 0, 0.0475]]).all(), "base, handle"
    bin_ = A.get_mesh("bin")
    assert not bin_.contains([[0, 0, 0.05]]).any() and bin_.contains([[0, 0, 0.003]]).all()
    assert first_hits(bin_, [[0, 0, 1.0]], [[0, 0, -1]])[0] == pytest.approx(1.0 - 0.006)
    carton = A.get_mesh("carton")
    assert carton.extents[2] == pytest.approx(0.195)
    assert carton.contains([[0, 0, 0.18]]).all() and not carton.contains([[0.03, 0, 0.18]])
    shelf = A.get_mesh("shelf")
    assert shelf.contains([[0, 0, 0.4]]).all() and not shelf.contains([[0, 0, 0.2]]).any()
    rack = A.get_mesh("plate_rack")
    assert rack.contains([[-0.12, 0.06, 0.1]]).all() and not rack.contains([[-0.105, 0.06,
                                                                             0.1]]).any()
    plane = A.get_mesh("plane")
    assert plane.bounds[1][2] == pytest.approx(0.0) and np.allclose(plane.extents,
                                                                   (1, 1, 0.05))
    hole = A.get_mesh("tilted_hole")
    assert hole.bounds[1][2] == pytest.approx(0.0)
    axis = np.array([math.sin(math.radians(30)), 0, -math.cos(math.radians(30))])
    assert not hole.contains([0.045 * axis]).any(), "tilted hole along its axis"
    assert hole.contains([[0, 0, -0.045], [0, 0, -0.07]]).all(), "straight down is solid"
    # An oblique cut through the entry centre keeps the prism volume: area x depth.
    assert 0.2 * 0.2 * 0.08 - hole.volume == pytest.approx(0.03**2 * 0.05, rel=1e-9)


def test_heightfields():
    x = np.linspace(-0.5, 0.5, 11)
    ramp = np.tile(0.1 * x + 0.2, (6, 1))  # z = 0.1 x + 0.2 on a 1 x 0.5 m patch
    hf = A.make_heightfield(ramp, (1.0, 0.5), thickness=0.1)
    assert hf.volume == pytest.approx(1.0 * 0.5 * (0.2 - (0.15 - 0.1)), rel=1e-9)
    assert first_hits(hf, [[0.25, 0.1, 1.0]], [[0, 0, -1]])[0] == pytest.approx(1 - 0.225)
    h0 = A.fractal_heights((33, 33), seed=3, amplitude=0.02)
    assert np.array_equal(h0, A.fractal_heights((33, 33), seed=3, amplitude=0.02))
    assert not np.allclose(h0, A.fractal_heights((33, 33), seed=4, amplitude=0.02))
    assert np.abs(h0).max() == pytest.approx(0.02) and abs(h0.mean()) < 1e-12
    terrain = A.get_mesh("uneven_terrain")
    top = terrain.vertices[terrain.vertices[:, 2] > -0.03, 2]
    assert abs(top.mean()) < 2e-3 and np.ptp(top) > 0.01
    curve = A.get_mesh("curved_surface")
    assert first_hits(curve, [[0, 0, 1.0], [0.3, 0, 1.0]], [[0, 0, -1]]) == pytest.approx(
        [1.0, 1.0 - 0.08])


# --------------------------------------------------------------------------
# imported meshes
# --------------------------------------------------------------------------

def test_pybullet_mug_and_tray():
    mug = A.get_mesh("pybullet:mug")
    assert mug.is_watertight and mug.volume > 0 and mug.body_count == 1
    assert mug.metadata["repair"] == "caps+union"
    assert np.allclose(mug.extents, (0.082, 0.1216, 0.1), atol=1e-3)
    assert not mug.contains([[0, 0, 0.05]]).any(), "the mug stays hollow"
    tray = A.get_mesh("pybullet:tray")
    assert tray.is_watertight and tray.body_count == 1 and tray.volume > 0
    assert tray.metadata["repair"].endswith("+union")
    assert np.allclose(tray.extents, (0.59, 0.59, 0.136), atol=2e-3)
    assert tray.contains([[0, 0, 0.0]]).all() and not tray.contains([[0, 0, 0.05]]).any()


def test_missing_assets_dir_is_explained(monkeypatch, tmp_path):
    monkeypatch.delenv(A.ASSETS_DIR_ENV, raising=False)
    with pytest.raises(ValueError, match=r"assets_dir=.*CONTACTBENCH_ASSETS_DIR"):
        A.get_mesh("stocs3d:mustard")
    with pytest.raises(ValueError, match="not a directory"):
        A.get_mesh("stocs3d:mustard", assets_dir=tmp_path / "nope")
    with pytest.raises(ValueError, match=r"textured\.obj"):
        A.get_mesh("stocs3d:mustard", assets_dir=tmp_path)


@pytest.mark.skipif(STOCS_DIR is None or not STOCS_DIR.is_dir(),
                    reason=f"set {A.ASSETS_DIR_ENV} to the STOCS-3D meshes (or their parent)")
def test_stocs3d_scans(monkeypatch):
    mustard = A.get_mesh("stocs3d:mustard", assets_dir=STOCS_DIR)
    assert mustard.is_watertight and mustard.is_winding_consistent and mustard.volume > 0
    assert mustard.metadata["repair"] == "fins"
    assert np.allclose(mustard.extents, (0.097, 0.067, 0.191), atol=2e-3)
    assert 3e-4 < mustard.volume < 1e-3
    cube = A.get_mesh("stocs3d:cube", assets_dir=str(STOCS_DIR))
    assert cube.is_watertight and np.allclose(cube.extents, 0.05)  # STOCS-3D scale 0.05
    assert cube.volume == pytest.approx(0.05**3)
    # The env var may point at the folder or at its parent.
    parent = STOCS_DIR.parent if STOCS_DIR.name == "stocs3d" else STOCS_DIR
    monkeypatch.setenv(A.ASSETS_DIR_ENV, str(parent))
    plane = A.get_mesh("stocs3d:plane")
    assert plane.bounds[1][2] == pytest.approx(0.0) and plane.extents[2] == pytest.approx(0.25)


def test_mesh_file_path_delegates_to_load_mesh(tmp_path):
    path = tmp_path / "block.stl"
    A.get_mesh("block").export(path)
    m = A.get_mesh(str(path))
    assert m.is_watertight and m.volume == pytest.approx(0.075 * 0.025 * 0.015)
    assert m.metadata["repair"] == "none"
    with pytest.raises(ValueError, match="does not exist"):
        A.get_mesh(str(tmp_path / "missing.obj"))


# --------------------------------------------------------------------------
# STOCS stand-ins (thesis Tables 4.1 / 4.2)
# --------------------------------------------------------------------------

# name: (extents (x, y, z) m, upper bound on volume / convex-hull volume)
STOCS_STAND_INS = {
    "shoe": ((0.098, 0.28, 0.1009), 0.95),
    "hand_tool": ((0.19, 0.051, 0.0635), 0.7),
    "pill_bottle": ((0.0616, 0.0616, 0.1132), 1.0),
    "koala": ((0.148, 0.125, 0.194), 0.8),
    "pillow": ((0.20, 0.20, 0.079), 1.0),
    "basket": ((0.36, 0.25, 0.215), 0.2),
    "dish": ((0.20, 0.20, 0.022), 0.4),
    "sofa": ((1.2, 0.6, 0.6), 0.7),
    "shelf_wide": ((0.9, 0.35, 0.6), 0.3),
}


def test_stocs_stand_ins_registered_with_size_and_non_convexity():
    for name, (extents, hull_ratio) in STOCS_STAND_INS.items():
        m = A.get_mesh(name)
        assert A.asset_spec(name).kind in ("manipuland", "environment")
        assert np.allclose(m.extents, extents, atol=2e-3), (name, m.extents)
        assert m.volume / m.convex_hull.volume < hull_ratio, name
    for name in ("uneven_2d", "curve1_2d", "curve2_2d", "tilted_hole_2d", "curve_terrain"):
        assert A.asset_spec(name).kind == "environment"
    for name in ("dented_2d", "peg_2d", "bean_2d"):
        assert A.asset_spec(name).kind == "manipuland"


def test_stand_in_details():
    # Manipulands stand on z = 0 (pillow: centred); the shoe's toe is low and its heel high.
    for name in ("shoe", "hand_tool", "pill_bottle", "koala", "basket", "dish"):
        assert A.get_mesh(name).bounds[0][2] == pytest.approx(0.0, abs=1e-9), name
    assert np.allclose(A.get_mesh("pillow").bounds[:, 2], [-0.0396, 0.0396], atol=1e-3)
    shoe = A.get_mesh("shoe")
    toe = first_hits(shoe, [[0, -0.11, 0.5]], [0, 0, -1])[0]
    heel = first_hits(shoe, [[0, 0.12, 0.5]], [0, 0, -1])[0]
    assert 0.5 - toe < 0.06 < 0.5 - heel
    # The ankle opening: its floor lies more than 2 cm below the collar beside it.
    floor, collar = 0.5 - first_hits(shoe, [[0, 0.067, 0.5], [0.025, 0.067, 0.5]],
                                     [0, 0, -1])
    assert floor < collar - 0.02
    # The dish's well is 7 mm up, its foot ring on the floor, its rim at 22 mm.
    dish = A.get_mesh("dish")
    assert 0.5 - first_hits(dish, [[0, 0, 0.5]], [0, 0, -1])[0] == pytest.approx(0.00704)
    assert 0.5 - first_hits(dish, [[0.0985, 0, 0.5]], [0, 0, -1])[0] == pytest.approx(0.022)
    # The basket has windows: a ray through one passes both long walls.
    basket = A.get_mesh("basket")
    through = basket.ray.intersects_any([[0.0259, -1.0, 0.065], [0.0259, -1.0, 0.1]],
                                        [[0, 1, 0], [0, 1, 0]])
    assert list(through) == [False, True]
    # The sofa's seat is at 0.2 m, its backrest at -y.
    sofa = A.get_mesh("sofa")
    assert 1.0 - first_hits(sofa, [[-0.25, 0.0, 1.0]], [0, 0, -1])[0] == pytest.approx(0.2)
    assert 1.0 - first_hits(sofa, [[-0.25, -0.2, 1.0]], [0, 0, -1])[0] == pytest.approx(0.6)


def test_extrusions_are_2d_sections_at_y0():
    prof = np.array([[0.0, 0.0], [0.05, 0.0], [0.05, 0.02], [0.02, 0.02], [0.02, 0.04],
                     [0.0, 0.04]])  # an L, non-convex
    m = A.make_extrusion(prof, 0.1)
    assert m.is_watertight and m.volume == pytest.approx((0.05 * 0.02 + 0.02 * 0.02) * 0.1)
    assert np.allclose(m.bounds, [[0, -0.05, 0], [0.05, 0.05, 0.04]])
    assert np.allclose(A.make_extrusion(prof[::-1], 0.1).vertices.min(axis=0), m.bounds[0])
    # The section at y = 0 is the L: inside its two arms, outside its notch.
    assert list(m.contains([[0.01, 0, 0.03], [0.04, 0, 0.01], [0.04, 0, 0.03]])) == [
        True, True, False]
    with pytest.raises(ValueError, match="intersects itself"):
        A.make_extrusion(np.array([[0, 0], [2, 2], [2, 0], [0, 1.0]]), 0.1)
    with pytest.raises(ValueError, match="no area"):
        A.make_extrusion(np.array([[0, 0], [1, 0], [2, 0.0]]), 0.1)
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        A.make_extrusion(np.zeros((4, 3)), 0.1)
    # 2-D scenes are long in y, so their SDF at y = 0 is the 2-D distance.
    for name in ("uneven_2d", "curve1_2d", "curve2_2d", "tilted_hole_2d"):
        assert A.get_mesh(name).extents[1] == pytest.approx(0.2)


def test_tilted_slot_profile():
    p = A.tilted_slot_profile()
    wall_r, floor_r, floor_l, wall_l = p[3], p[4], p[5], p[6]
    axis = np.array([0.5, -math.sqrt(3) / 2])
    assert np.linalg.norm(floor_r - floor_l) == pytest.approx(0.030)  # slot width
    assert np.dot(floor_r - wall_r, [axis[1], -axis[0]]) == pytest.approx(0.0, abs=1e-12)
    assert np.dot(0.5 * (floor_l + floor_r), axis) == pytest.approx(0.05)  # depth on the axis
    assert wall_r[1] == wall_l[1] == 0.0 and wall_r[0] == -wall_l[0]
    with pytest.raises(ValueError, match="bottom"):
        A.tilted_slot_profile(height=0.03)
    with pytest.raises(ValueError, match="side"):
        A.tilted_slot_profile(width=0.08)
