"""Grasp objects (contactbench.geometry.assets.grasp): revolve_profile, wine glass, bowl, sphere.

Thesis Table 3.1 (L659-661): the wine glass cloud has 436,804 points, the bowl's
674,594, both at 1 mm (L571). Our stand-ins are sized to that with
``surface_points``; these tests hold them to it.
"""

from __future__ import annotations

import math

import igl
import numpy as np
import pytest

from contactbench.geometry import assets as A
from contactbench.geometry.assets import grasp as G
from contactbench.geometry.pointcloud import surface_points

THESIS_POINTS = {"wine_glass": 436_804, "bowl": 674_594}
# Measured with seed 0 (numpy 2.4): 1 mm cloud counts; volumes (m^3).
MEASURED_1MM = {"wine_glass": 442_725, "bowl": 676_495}
VOLUME_M3 = {"wine_glass": 5.4036e-4, "bowl": 8.6168e-4}


def k_volume(n: int) -> float:
    """Faceted / true volume of a solid of revolution with n facets (regular n-gon sections)."""
    return n * math.sin(2 * math.pi / n) / (2 * math.pi)


def pappus_volume(profile: np.ndarray) -> float:
    """2 pi times the first moment about the axis of the closed polygon (r, z): exact."""
    r, z = profile[:, 0], profile[:, 1]
    rn, zn = np.roll(r, -1), np.roll(z, -1)
    moment = np.sum((r + rn) * (r * zn - rn * z)) / 6.0
    return abs(2 * math.pi * moment)


def faceted_area(profile: np.ndarray, n: int, closed: bool) -> float:
    """Exact area of the faceted revolve: each profile edge sweeps n planar trapezoids."""
    a, b = profile, np.roll(profile, -1, axis=0)
    if not closed:
        a, b = a[:-1], b[:-1]  # the axis edge sweeps nothing
    s, c = math.sin(math.pi / n), math.cos(math.pi / n)
    height = np.hypot((b[:, 0] - a[:, 0]) * c, b[:, 1] - a[:, 1])
    return float(np.sum(n * s * (a[:, 0] + b[:, 0]) * height))


# --------------------------------------------------------------------------
# revolve_profile
# --------------------------------------------------------------------------

@pytest.mark.parametrize("n", [8, 48, 200])
def test_cylinder_volume_and_area(n):
    R, H = 0.03, 0.05
    prof = np.array([[0, 0], [R, 0], [R, H], [0, H]], float)
    m = G.revolve_profile(prof, n)
    assert m.is_watertight and m.is_winding_consistent and m.volume > 0
    assert len(m.vertices) == 2 * n + 2 and len(m.faces) == 4 * n
    # The faceted cylinder is a prism over a regular n-gon inscribed in the circle.
    polygon = 0.5 * n * R**2 * math.sin(2 * math.pi / n)
    assert m.volume == pytest.approx(polygon * H, rel=1e-12)
    assert m.area == pytest.approx(2 * polygon + 2 * n * R * math.sin(math.pi / n) * H, rel=1e-12)
    # Against the true cylinder, off by exactly the tessellation factors.
    tess_v = 1 - k_volume(n)
    tess_a = 1 - math.sin(math.pi / n) / (math.pi / n)  # side; the caps lose tess_v > tess_a
    true_v, true_a = math.pi * R**2 * H, 2 * math.pi * R**2 + 2 * math.pi * R * H
    assert 0 < (true_v - m.volume) / true_v <= tess_v * (1 + 1e-9)
    assert tess_a * (1 - 1e-9) <= (true_a - m.area) / true_a <= tess_v * (1 + 1e-9)
    assert m.bounds[0, 2] == 0 and m.bounds[1, 2] == H


@pytest.mark.parametrize("n", [8, 64])
def test_cone_volume_and_area(n):
    R, H = 0.04, 0.03
    m = G.revolve_profile(np.array([[0, 0], [R, 0], [0, H]], float), n)
    assert m.is_watertight and m.volume > 0
    base = 0.5 * n * R**2 * math.sin(2 * math.pi / n)
    slant = math.hypot(H, R * math.cos(math.pi / n))  # apex to a chord's midpoint
    assert m.volume == pytest.approx(base * H / 3, rel=1e-12)
    assert m.area == pytest.approx(base + n * R * math.sin(math.pi / n) * slant, rel=1e-12)
    true_v = math.pi * R**2 * H / 3
    true_a = math.pi * R**2 + math.pi * R * math.hypot(R, H)
    assert m.volume == pytest.approx(k_volume(n) * true_v, rel=1e-12)
    assert 0 < (true_a - m.area) / true_a <= 1 - k_volume(n)


def test_loop_profiles_make_rings():
    # A washer (rectangle loop) and a torus (polygon circle loop), either winding.
    n = 40
    washer = np.array([[0.02, 0], [0.03, 0], [0.03, 0.01], [0.02, 0.01], [0.02, 0]])
    t = 2 * np.pi * np.arange(32) / 32
    circle = np.column_stack([0.05 + 0.01 * np.cos(t), 0.01 * np.sin(t)])
    torus = np.vstack([circle, circle[:1]])
    for loop in (washer, torus, washer[::-1], torus[::-1]):
        m = G.revolve_profile(loop, n)
        assert m.is_watertight and m.is_winding_consistent and m.volume > 0
        assert m.euler_number == 0, "a ring has genus 1"
        assert m.volume == pytest.approx(k_volume(n) * pappus_volume(loop[:-1]), rel=1e-12)
        assert m.area == pytest.approx(faceted_area(loop[:-1], n, closed=True), rel=1e-12)
    assert G.revolve_profile(washer, n).volume == pytest.approx(
        k_volume(n) * math.pi * (0.03**2 - 0.02**2) * 0.01, rel=1e-12)


def test_bad_profiles_are_refused():
    square = np.array([[0, 0], [0.01, 0], [0.01, 0.01], [0, 0.01]], float)
    G.revolve_profile(square, 3)  # the smallest facet count
    cases = [
        (np.array([[0, 0], [-0.01, 0], [0, 0.01]]), "negative r"),
        (np.array([[0, 0], [0.01, 0], [0.01, 0.01]]), "open loop"),
        (np.array([[0.01, 0], [0.02, 0], [0.02, 0.01], [0.01, 0.01]]), "open loop"),
        # A bow tie: the first and third edges cross.
        (np.array([[0.01, 0], [0.03, 0.01], [0.03, 0], [0.01, 0.02], [0.01, 0]]),
         "self-intersecting"),
        # A vertex on a non-neighbouring edge (the solid would pinch along a circle).
        (np.array([[0, 0], [0.01, 0], [0.002, 0.01], [0.01, 0.01], [0, 0.01]]),
         "self-intersecting"),
        # A figure eight: two loops touching at one vertex.
        (np.array([[0.01, 0], [0.02, 0.01], [0.03, 0], [0.03, 0.02], [0.02, 0.01],
                   [0.01, 0.02], [0.01, 0]]), "self-intersecting"),
        (np.array([[0, 0], [0.01, 0], [0.01, 0.01], [0.02, 0.01], [0.005, 0.01],
                   [0, 0.02]]), "doubles back"),
        (np.array([[0, 0], [0.01, 0], [0, 0.005], [0.01, 0.01], [0, 0.01]]),
         "touches the axis"),
        (np.array([[0, 0], [0.01, 0], [0.01, 0], [0, 0.01]]), "repeats vertex"),
        (np.array([[0.01, 0], [0.02, 0], [0.03, 0], [0.01, 0]]), "encloses no area"),
        (np.zeros((2, 2)), r"\(N, 2\)"),
        (np.array([[0, 0], [np.nan, 0], [0, 1]]), r"\(N, 2\)"),
    ]
    for prof, message in cases:
        with pytest.raises(ValueError, match=message):
            G.revolve_profile(prof, 16)
    for segments in (2, 8.0, None):
        with pytest.raises(ValueError, match="segments"):
            G.revolve_profile(square, segments)
    with pytest.raises(ValueError, match="rim_angle"):
        G.wine_glass_profile(rim_angle=1.0)
    with pytest.raises(ValueError, match="stem_height"):
        G.wine_glass_profile(stem_height=0.005)
    with pytest.raises(ValueError, match="foot ring"):
        G.bowl_profile(foot_radius=0.5)


# --------------------------------------------------------------------------
# the grasp objects
# --------------------------------------------------------------------------

def test_registered_with_the_thesis_counts():
    for name in ("wine_glass", "bowl", "grasp_sphere"):
        assert name in A.list_assets("manipuland")
    for name, count in THESIS_POINTS.items():
        text = A.asset_spec(name).description
        assert f"{count:,}" in text and "not published" in text and "Table 3.1" in text


@pytest.mark.parametrize("name", ["wine_glass", "bowl"])
def test_glass_and_bowl_are_closed_thin_walled_and_outward(name):
    m = A.get_mesh(name)
    assert m.is_watertight and m.is_winding_consistent and m.body_count == 1
    assert m.euler_number == 2, "one solid without handles"
    prof = G.wine_glass_profile() if name == "wine_glass" else G.bowl_profile()
    n = G._segments_for(prof)
    # The exact volume of the faceted revolve of the profile, and its record.
    assert m.volume == pytest.approx(k_volume(n) * pappus_volume(prof), rel=1e-9)
    assert m.volume == pytest.approx(VOLUME_M3[name], rel=1e-4)
    assert m.area == pytest.approx(faceted_area(prof, n, closed=False), rel=1e-9)
    # Outward normals: just outside each face the winding number is 0, just
    # inside 1 (0.5 mm is within the 2.5-3 mm walls).
    rng = np.random.default_rng(1)
    f = rng.choice(len(m.faces), 400, replace=False)
    c, nrm = m.triangles_center[f], m.face_normals[f]
    w_out = igl.fast_winding_number(m.vertices, m.faces, c + 5e-4 * nrm)
    w_in = igl.fast_winding_number(m.vertices, m.faces, c - 5e-4 * nrm)
    assert np.all(np.abs(w_out) < 0.1) and np.all(np.abs(w_in - 1) < 0.1)
    assert m.bounds[0, 2] == pytest.approx(0.0, abs=1e-12)


def test_wall_thickness_and_dimensions():
    glass, bowl = A.get_mesh("wine_glass"), A.get_mesh("bowl")
    assert glass.extents == pytest.approx([0.2130, 0.2130, 0.4134], abs=5e-4)
    assert bowl.extents == pytest.approx([0.4160, 0.4160, 0.1985], abs=5e-4)
    # The wall is the offset of the inner ellipse: at the bowl's equator
    # (widest section) the section is two circles a wall apart.
    for mesh, prof, wall in ((glass, G.wine_glass_profile(), 0.0025),
                             (bowl, G.bowl_profile(), 0.003)):
        z_eq = prof[np.argmax(prof[:, 0]), 1]
        section = mesh.section(plane_origin=[0, 0, z_eq - 1e-4], plane_normal=[0, 0, 1])
        radii = [np.linalg.norm(e[:, :2], axis=1).mean() for e in section.discrete]
        assert len(radii) == 2
        assert max(radii) - min(radii) == pytest.approx(wall, rel=0.02)


def test_grasp_sphere_reuses_the_sphere_asset():
    s, base = A.get_mesh("grasp_sphere"), A.get_mesh("sphere")
    assert len(s.faces) == len(base.faces)
    centre = s.bounds.mean(axis=0)
    r = np.linalg.norm(s.vertices - centre, axis=1)
    assert r == pytest.approx(np.full(len(r), 0.063), abs=1e-12)
    assert s.vertices[:, 2].min() == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(s.vertices, base.vertices * (0.063 / 0.05), atol=1e-12)
    # An icosphere lies inside its sphere: 0.22% less volume at 5,120 faces.
    true_v = 4 / 3 * math.pi * 0.063**3
    assert 0 < (true_v - s.volume) / true_v < 5e-3


def test_1mm_cloud_counts_match_the_thesis():
    # The only 1 mm clouds here: 3-5 s each (8 samples per mm^2, then a sort).
    for name, thesis in THESIS_POINTS.items():
        n = len(surface_points(A.get_mesh(name), 1e-3, seed=0))
        assert 0.9 * thesis <= n <= 1.1 * thesis, (name, n, thesis)
        assert n == pytest.approx(MEASURED_1MM[name], rel=0.01)


def test_cloud_scaling_law_and_determinism():
    # N ~ kappa * area / h^2 with kappa ~1.2-1.3 (a voxel per sample, surfaces
    # crossing voxels obliquely), as long as the walls (>= 2.5 mm) are thicker
    # than a voxel's diagonal, so that inner and outer faces keep their own.
    clouds = {}
    for name in ("bowl", "wine_glass"):
        m = A.get_mesh(name)
        clouds[name] = surface_points(m, 2e-3, seed=3)
        kappa = len(clouds[name]) * 2e-3**2 / m.area
        assert 1.15 < kappa < 1.30, (name, kappa)
        assert 4 * len(clouds[name]) == pytest.approx(MEASURED_1MM[name], rel=0.03)
    a, glass = clouds["wine_glass"], A.get_mesh("wine_glass")
    b = surface_points(glass, 2e-3, seed=3)
    assert np.array_equal(a.points, b.points) and np.array_equal(a.normals, b.normals)
    c = surface_points(glass, 2e-3, seed=4)
    assert len(c) == pytest.approx(len(a), rel=0.01)
    assert not np.array_equal(c.points[:100], a.points[:100])
