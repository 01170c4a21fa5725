"""SDF grids against independent references (trimesh exact distance, analytic shapes)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from contactbench.geometry.mesh import MeshError
from contactbench.geometry.sdf import SDFGrid, build_sdf

RES = 2e-3
RADIUS = 0.05


@pytest.fixture(scope="module")
def sphere() -> trimesh.Trimesh:
    return trimesh.creation.icosphere(subdivisions=5, radius=RADIUS)


@pytest.fixture(scope="module")
def sphere_sdf(sphere) -> SDFGrid:
    return build_sdf(sphere, RES, cache=False)


@pytest.fixture(scope="module")
def box() -> trimesh.Trimesh:
    return trimesh.creation.box(extents=[0.08, 0.05, 0.03])


@pytest.fixture(scope="module")
def box_sdf(box) -> SDFGrid:
    return build_sdf(box, RES, cache=False)


def _inside_grid(grid: SDFGrid, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(grid.bounds[0], grid.bounds[1], size=(n, 3))


def test_values_match_trimesh_exact_distance(box, box_sdf):
    pts = _inside_grid(box_sdf, 3000, 0)
    exact = -trimesh.proximity.signed_distance(box, pts)  # trimesh: positive inside
    err = np.abs(box_sdf.value(pts) - exact)
    # Trilinear interpolation of an exact SDF errs by well under a cell; the worst
    # cases sit on the box's medial surfaces and edges where the SDF has kinks.
    assert err.max() < 0.5 * RES
    assert np.median(err) < 0.05 * RES


def test_values_match_analytic_sphere(sphere_sdf):
    pts = _inside_grid(sphere_sdf, 20000, 1)
    exact = np.linalg.norm(pts, axis=1) - RADIUS
    near = np.abs(exact) < 0.01
    err = np.abs(sphere_sdf.value(pts) - exact)
    # Facets of the icosphere are within ~0.02 mm of the sphere; the rest is interpolation.
    assert err[near].max() < 0.1 * RES
    assert err.max() < 0.5 * RES


def test_sign_convention(sphere_sdf):
    v = sphere_sdf.value(np.array([[0, 0, 0], [0, 0, RADIUS + 0.005]]))
    assert v[0] == pytest.approx(-RADIUS, abs=1e-4)
    assert v[1] == pytest.approx(0.005, abs=1e-4)


def test_gradient_matches_finite_differences_and_normal(sphere_sdf):
    rng = np.random.default_rng(2)
    dirs = rng.normal(size=(500, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    pts = dirs * rng.uniform(RADIUS - 0.006, RADIUS + 0.006, size=(500, 1))
    _, g = sphere_sdf.query(pts)
    eps = 1e-4
    fd = np.stack([(sphere_sdf.value(pts + eps * e) - sphere_sdf.value(pts - eps * e)) / (2 * eps)
                   for e in np.eye(3)], axis=1)
    # Interpolated stored gradients vs the derivative of the interpolated values:
    # they agree up to the curvature over one cell (h / R = 0.04 here).
    assert np.max(np.linalg.norm(g - fd, axis=1)) < 0.08
    assert np.max(np.linalg.norm(g - dirs, axis=1)) < 0.03
    assert np.allclose(np.linalg.norm(g, axis=1), 1.0, atol=0.03)
    assert np.allclose(sphere_sdf.normal(pts), dirs, atol=0.03)


def test_outside_grid_is_finite_lower_bound(sphere_sdf):
    rng = np.random.default_rng(3)
    far = rng.normal(size=(1000, 3))
    far = far / np.linalg.norm(far, axis=1, keepdims=True) * rng.uniform(0.08, 5.0, (1000, 1))
    v, g = sphere_sdf.query(far)
    exact = np.linalg.norm(far, axis=1) - RADIUS
    assert np.all(np.isfinite(v)) and np.all(np.isfinite(g))
    assert np.all(v > 0)
    assert np.all(v <= exact + 1e-6)
    # Continuous across the box boundary.
    edge = np.array([[sphere_sdf.bounds[1, 0], 0, 0]])
    step = np.array([1e-7, 0.0, 0.0])
    inner = sphere_sdf.value(edge - step)
    outer = sphere_sdf.value(edge + step)
    assert inner[0] == pytest.approx(outer[0], abs=1e-6)


def test_cropped_grid_outside_is_lower_bound_of_the_solid_it_cut(box, box_sdf):
    crop = box_sdf.crop(np.array([[0.0, -0.03, -0.02], [0.05, 0.03, 0.02]]))
    assert not crop.encloses_solid
    p = np.array([[-0.02, 0.0, 0.0]])  # inside the box solid, outside the cropped grid
    assert crop.value(p)[0] <= -trimesh.proximity.signed_distance(box, p)[0] + 1e-9
    assert crop.value(p)[0] < 0


def test_save_load_round_trip(tmp_path, sphere_sdf):
    path = sphere_sdf.save(tmp_path / "s.npz")
    back = SDFGrid.load(path)
    assert np.array_equal(back.values, sphere_sdf.values)
    assert np.array_equal(back.gradients, sphere_sdf.gradients)
    assert np.array_equal(back.origin, sphere_sdf.origin)
    assert back.resolution == sphere_sdf.resolution
    pts = _inside_grid(sphere_sdf, 100, 4)
    assert np.array_equal(back.value(pts), sphere_sdf.value(pts))


def test_load_rejects_other_files(tmp_path):
    bad = tmp_path / "bad.npz"
    np.savez(bad, foo=np.zeros(3))
    with pytest.raises(ValueError, match="not an SDF grid file"):
        SDFGrid.load(bad)
    with pytest.raises(ValueError, match="does not exist"):
        SDFGrid.load(tmp_path / "missing.npz")


def test_disk_cache_keyed_by_mesh_and_resolution(tmp_path, box):
    a = build_sdf(box, 4e-3, cache=tmp_path)
    files = sorted(tmp_path.glob("*.npz"))
    assert len(files) == 1
    b = build_sdf(box, 4e-3, cache=tmp_path)
    assert np.array_equal(a.values, b.values)
    assert len(list(tmp_path.glob("*.npz"))) == 1
    # A corrupted entry is rebuilt, not trusted.
    files[0].write_bytes(b"garbage")
    c = build_sdf(box, 4e-3, cache=tmp_path)
    assert np.array_equal(a.values, c.values)
    build_sdf(box, 5e-3, cache=tmp_path)
    moved = box.copy()
    moved.apply_translation([0.001, 0, 0])
    build_sdf(moved, 4e-3, cache=tmp_path)
    assert len(list(tmp_path.glob("*.npz"))) == 3


def test_casadi_linear_matches_numpy_query(box_sdf):
    f = box_sdf.to_casadi("linear")
    pts = _inside_grid(box_sdf, 50, 5)
    v, g = box_sdf.query(pts)
    for p, vi, gi in zip(pts, v, g, strict=True):
        phi, grad = f(p)
        assert float(phi) == pytest.approx(vi, abs=1e-7)
        assert np.allclose(np.asarray(grad).ravel(), gi, atol=1e-6)


def test_casadi_bspline_on_region_is_smooth_and_close(sphere_sdf):
    import casadi as ca

    region = np.array([[0.035, -0.01, -0.01], [0.065, 0.01, 0.01]])
    f = sphere_sdf.to_casadi("bspline", region=region)
    x = ca.MX.sym("x", 3)
    # The Hessian as the Jacobian of the gradient output (CasADi 3.8 aborts on
    # ca.hessian of the first output of a two-output Function).
    hess = ca.Function("h", [x], [ca.jacobian(f(x)[1], x)])
    p = np.array([0.052, 0.001, -0.002])
    phi, grad = f(p)
    assert float(phi) == pytest.approx(np.linalg.norm(p) - RADIUS, abs=2e-4)
    assert np.allclose(np.asarray(grad).ravel(), p / np.linalg.norm(p), atol=0.03)
    assert np.all(np.isfinite(np.asarray(hess(p))))


def test_bad_inputs_raise_helpful_errors(sphere_sdf):
    with pytest.raises(ValueError, match=r"shape \(N, 3\)"):
        sphere_sdf.value(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="NaN"):
        sphere_sdf.value(np.array([[0.0, np.nan, 0.0]]))
    with pytest.raises(ValueError, match="resolution"):
        build_sdf(trimesh.creation.box(), -1.0, cache=False)
    with pytest.raises(ValueError, match="method"):
        sphere_sdf.to_casadi("cubic")
    with pytest.raises(ValueError, match="bounds"):
        build_sdf(trimesh.creation.box(), 0.1, bounds=np.zeros((2, 3)), cache=False)


def test_non_watertight_mesh_is_rejected():
    sheet = trimesh.Trimesh(vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]],
                            faces=[[0, 1, 2], [1, 3, 2]])
    with pytest.raises(MeshError, match=r"not watertight.*surface=.open. and a support_side"):
        build_sdf(sheet, 0.1, surface="closed", cache=False)
    # auto takes it as an open surface, which a one-sided sheet cannot sign alone.
    with pytest.raises(MeshError, match=r"encloses no corner.*pass surface=.open. with "
                       "support_side"):
        build_sdf(sheet, 0.1, cache=False)
    assert issubclass(MeshError, ValueError)
