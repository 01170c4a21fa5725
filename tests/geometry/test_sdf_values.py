"""SDFGrid and build_sdf against values worked out by hand.

Synthetic grids hold fields whose trilinear interpolation is known in closed form;
meshed grids use a 0.1 m cube centred at the origin at 1 cm, whose corner values
are distances to a face, an edge or a vertex of the cube.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
import trimesh

from contactbench.geometry import sdf as S
from contactbench.geometry.mesh import MeshError, as_watertight, mesh_hash
from contactbench.geometry.sdf import SDFGrid, build_sdf, check_points, default_cache_dir

H = 0.1  # synthetic grid spacing, m
CUBE = 0.1  # cube side, m
RES = 0.01  # cube grid spacing, m


def _grid(shape=(3, 3, 3), *, origin=(0.0, 0.0, 0.0), field=None, grad=None, **kw) -> SDFGrid:
    """A grid whose corner (i, j, k) holds field(i, j, k) and gradient grad(i, j, k)."""
    i, j, k = np.meshgrid(*(np.arange(n, dtype=np.float64) for n in shape), indexing="ij")
    field = field or (lambda i, j, k: i + 2 * j + 4 * k + 8 * i * j * k)
    grad = grad or (lambda i, j, k: np.stack([i, j, k], axis=-1))
    return SDFGrid(values=field(i, j, k), gradients=grad(i, j, k), origin=np.asarray(origin),
                   resolution=H, **kw)


@pytest.fixture(scope="module")
def cube() -> trimesh.Trimesh:
    return trimesh.creation.box(extents=[CUBE, CUBE, CUBE])


@pytest.fixture
def cube_sdf(cube) -> SDFGrid:
    # Function scope (0.03 s): mutmut 3 credits a module-scoped fixture's build_sdf call to
    # the first test that uses it only, so the other tests would never see build_sdf mutants.
    return build_sdf(cube, RES, cache=False)


def _sheet(half: float = 0.05, n: int = 4, z=lambda x, y: 0.0 * x) -> trimesh.Trimesh:
    """An n x n triangulated square sheet over [-half, half]^2 at height z(x, y), normals +z."""
    g = np.linspace(-half, half, n + 1)
    x, y = np.meshgrid(g, g)
    v = np.column_stack([x.ravel(), y.ravel(), z(x.ravel(), y.ravel())])
    a = (np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]).ravel()
    f = np.vstack([np.column_stack([a, a + 1, a + n + 2]),
                   np.column_stack([a, a + n + 2, a + n + 1])])
    return trimesh.Trimesh(v, f, process=False)


# -- check_points ----------------------------------------------------------------------------

def test_check_points_takes_one_point_and_returns_contiguous_float64():
    one = check_points([1, 2, 3])
    assert one.shape == (1, 3) and one.dtype == np.float64
    np.testing.assert_array_equal(one, [[1.0, 2.0, 3.0]])
    f = np.asfortranarray(np.arange(12, dtype=np.float32).reshape(4, 3))
    out = check_points(f)
    assert out.flags.c_contiguous and out.dtype == np.float64
    np.testing.assert_array_equal(out, f)


@pytest.mark.parametrize("shape", [(4, 2), (6,), (2, 3, 1), (3, 4)])
def test_check_points_refuses_other_shapes_naming_them(shape):
    with pytest.raises(ValueError, match=rf"^pts must have shape \(N, 3\) \(or \(3,\) for one "
                       rf"point\); got {re.escape(str(shape))}$"):
        check_points(np.zeros(shape), "pts")


def test_check_points_counts_the_rows_with_nan_or_inf():
    p = np.zeros((5, 3))
    p[0, 1] = np.nan
    p[2] = [np.inf, np.nan, -np.inf]  # one row, however many bad entries
    p[4, 2] = -np.inf
    with pytest.raises(ValueError, match=r"^points contains 3 rows with NaN or inf; pass finite "
                       r"coordinates$"):
        check_points(p)


# -- SDFGrid construction -------------------------------------------------------------------

def test_grid_packs_values_and_gradients_and_converts_types():
    g = _grid((2, 3, 2), origin=[[1, 2, 3]], encloses_solid=np.bool_(False))
    assert g.packed.shape == (2, 3, 2, 4) and g.packed.dtype == np.float32
    # Corner (1, 2, 1): value 1 + 4 + 4 + 16 = 25, gradient (1, 2, 1).
    np.testing.assert_array_equal(g.packed[1, 2, 1], [25.0, 1.0, 2.0, 1.0])
    assert np.shares_memory(g.values, g.packed) and np.shares_memory(g.gradients, g.packed)
    assert g.values.shape == (2, 3, 2) and g.gradients.shape == (2, 3, 2, 3)
    assert g.origin.dtype == np.float64 and g.origin.shape == (3,)
    assert type(g.resolution) is float and type(g.encloses_solid) is bool
    assert g.encloses_solid is False
    assert (g.surface, g.support_side) == ("closed", None)
    assert _grid(encloses_solid=1).encloses_solid is True


def test_grid_axes_are_the_corner_coordinates():
    g = _grid((3, 4, 2), origin=(1.0, 2.0, 3.0))
    ax = g.axes()
    np.testing.assert_allclose(ax[0], [1.0, 1.1, 1.2], rtol=0, atol=1e-15)
    np.testing.assert_allclose(ax[1], [2.0, 2.1, 2.2, 2.3], rtol=0, atol=1e-15)
    np.testing.assert_allclose(ax[2], [3.0, 3.1], rtol=0, atol=1e-15)


@pytest.mark.parametrize("shape", [(2, 2), (2, 1, 2), (1, 2, 2), (2, 2, 1)])
def test_grid_needs_two_corners_per_axis(shape):
    v = np.zeros(shape)
    with pytest.raises(ValueError, match=rf"^values must be a 3-D grid with at least 2 corners "
                       rf"per axis; got shape {re.escape(str(shape))}$"):
        SDFGrid(v, np.zeros((*shape, 3)), np.zeros(3), 0.1)


def test_grid_of_two_corners_per_axis_is_accepted():
    assert SDFGrid(np.zeros((2, 2, 2)), np.zeros((2, 2, 2, 3)), np.zeros(3), 0.1).shape == (2,) * 3


def test_grid_refuses_gradients_of_another_shape():
    with pytest.raises(ValueError, match=r"^gradients must have shape \(2, 2, 2, 3\); "
                       r"got \(2, 2, 2\)$"):
        SDFGrid(np.zeros((2, 2, 2)), np.zeros((2, 2, 2)), np.zeros(3), 0.1)


@pytest.mark.parametrize("origin", [np.zeros(2), np.zeros(4), np.array([0.0, np.inf, 0.0]),
                                    np.array([np.nan, 0.0, 0.0])])
def test_grid_refuses_a_bad_origin(origin):
    with pytest.raises(ValueError, match=r"^origin must be 3 finite numbers; got "):
        SDFGrid(np.zeros((2, 2, 2)), np.zeros((2, 2, 2, 3)), origin, 0.1)


@pytest.mark.parametrize("res", [0.0, -0.1, np.nan, np.inf])
def test_grid_refuses_a_bad_resolution(res):
    with pytest.raises(ValueError, match=r"^resolution must be a positive number of metres; "
                       rf"got {re.escape(repr(res))}$"):
        SDFGrid(np.zeros((2, 2, 2)), np.zeros((2, 2, 2, 3)), np.zeros(3), res)


def test_grid_accepts_a_tiny_resolution():
    assert SDFGrid(np.zeros((2, 2, 2)), np.zeros((2, 2, 2, 3)), np.zeros(3),
                   1e-300).resolution == 1e-300


@pytest.mark.parametrize("where", ["values", "gradients"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_grid_refuses_non_finite_values_or_gradients(where, bad):
    v, g = np.zeros((2, 2, 2)), np.zeros((2, 2, 2, 3))
    (v if where == "values" else g)[1, 1, 1] = bad
    with pytest.raises(ValueError, match=r"^values and gradients must be finite$"):
        SDFGrid(v, g, np.zeros(3), 0.1)


@pytest.mark.filterwarnings("ignore:overflow encountered in cast:RuntimeWarning")
@pytest.mark.parametrize("where", ["values", "gradients"])
def test_grid_refuses_numbers_too_large_for_float32(where):
    # 1e39 is finite in float64 but inf in float32 (max 3.4e38), the dtype the grid stores.
    v, g = np.zeros((2, 2, 2)), np.zeros((2, 2, 2, 3))
    (v if where == "values" else g)[0, 1, 0] = 1e39
    with pytest.raises(ValueError, match=r"^values and gradients must be finite$"):
        SDFGrid(v, g, np.zeros(3), 0.1)
    (v if where == "values" else g)[0, 1, 0] = 3e38  # still finite in float32
    assert SDFGrid(v, g, np.zeros(3), 0.1).packed.max() == pytest.approx(3e38, rel=1e-6)


def test_grid_resolution_becomes_a_python_float():
    g = SDFGrid(np.zeros((2, 2, 2)), np.zeros((2, 2, 2, 3)), np.zeros(3), np.float32(0.5))
    assert type(g.resolution) is float and g.resolution == 0.5
    assert type(SDFGrid(np.zeros((2, 2, 2)), np.zeros((2, 2, 2, 3)), np.zeros(3),
                        2).resolution) is float


def test_grid_surface_and_support_side_rules():
    v, g = np.zeros((2, 2, 2)), np.zeros((2, 2, 2, 3))
    ok = SDFGrid(v, g, np.zeros(3), 0.1, surface="open", support_side="-y")
    assert (ok.surface, ok.support_side) == ("open", "-y")
    assert SDFGrid(v, g, np.zeros(3), 0.1, surface="open").support_side is None
    with pytest.raises(ValueError, match=r"^surface must be 'closed' or 'open'; got 'auto'$"):
        SDFGrid(v, g, np.zeros(3), 0.1, surface="auto")
    msg = (r"^support_side must be None or, for surface='open', one of \('\+x', '-x', '\+y', "
           r"'-y', '\+z', '-z'\); got {} with surface {}$")
    with pytest.raises(ValueError, match=msg.format("'up'", "'open'")):
        SDFGrid(v, g, np.zeros(3), 0.1, surface="open", support_side="up")
    with pytest.raises(ValueError, match=msg.format(r"'\+z'", "'closed'")):
        SDFGrid(v, g, np.zeros(3), 0.1, surface="closed", support_side="+z")


# -- queries ----------------------------------------------------------------------------------

def test_value_is_the_trilinear_interpolation_of_the_corners():
    g = _grid(origin=(1.0, -1.0, 0.5))
    # Cell coordinates (0.25, 0.5, 0.75) + (1, 0, 0): trilinear of i + 2j + 4k + 8ijk is the
    # polynomial itself: 1.25 + 1 + 3 + 8 * 1.25 * 0.5 * 0.75 = 5.25 + 3.75 = 9.0.
    p = np.array([1.0 + 0.125, -1.0 + 0.05, 0.5 + 0.075])
    assert g.value(p)[0] == pytest.approx(9.0, abs=1e-6)
    v, grad = g.query(p)
    assert v[0] == pytest.approx(9.0, abs=1e-6)
    # The stored gradient (i, j, k) interpolates to the cell coordinates themselves.
    np.testing.assert_allclose(grad[0], [1.25, 0.5, 0.75], atol=1e-6)
    np.testing.assert_allclose(g.gradient(p)[0], [1.25, 0.5, 0.75], atol=1e-6)
    # sqrt(1.25^2 + 0.5^2 + 0.75^2) = sqrt(2.375)
    np.testing.assert_allclose(g.normal(p)[0], np.array([1.25, 0.5, 0.75]) / np.sqrt(2.375),
                               atol=1e-6)


def test_outside_the_box_the_value_depends_on_whether_the_grid_encloses_the_solid():
    const = {"field": lambda i, j, k: 0.05 + 0 * i,
             "grad": lambda i, j, k: np.stack([0 * i, 0 * i, 1 + 0 * i], axis=-1)}
    whole = _grid((2, 2, 2), **const)  # box [0, 0.1]^3, value 0.05, gradient +z
    cut = _grid((2, 2, 2), encloses_solid=False, **const)
    p = np.array([[0.4, 0.05, 0.05]])  # 0.3 m beyond the +x face
    # Enclosing: max(d, v - d) = max(0.3, 0.05 - 0.3) = 0.3, gradient the outward +x.
    v, g = whole.query(p)
    assert v[0] == pytest.approx(0.3, abs=1e-7)
    np.testing.assert_allclose(g[0], [1.0, 0.0, 0.0], atol=1e-7)
    assert whole.value(p)[0] == pytest.approx(0.3, abs=1e-7)
    # Cropped: v - d = 0.05 - 0.3 = -0.25, gradient the one at the clamped point.
    v, g = cut.query(p)
    assert v[0] == pytest.approx(-0.25, abs=1e-7)
    np.testing.assert_allclose(g[0], [0.0, 0.0, 1.0], atol=1e-7)
    assert cut.value(p)[0] == pytest.approx(-0.25, abs=1e-7)


def test_normal_is_zero_only_where_the_gradient_vanishes():
    def tiny(scale):
        return _grid((2, 2, 2), grad=lambda i, j, k: np.stack([scale + 0 * i, 0 * i, 0 * i], -1))

    p = np.array([[0.05, 0.05, 0.05]])
    # |g| = 2e-12 is above the 1e-12 cut-off: normalised to +x; 5e-13 is below: zero.
    np.testing.assert_allclose(tiny(2e-12).normal(p), [[1.0, 0.0, 0.0]], atol=1e-6)
    np.testing.assert_array_equal(tiny(5e-13).normal(p), [[0.0, 0.0, 0.0]])
    # A gradient of 3 normalises to 1, not to 3.
    np.testing.assert_allclose(tiny(3.0).normal(p), [[1.0, 0.0, 0.0]], atol=1e-7)


@pytest.mark.parametrize("n", [2, 3])
def test_normals_of_several_points_are_each_normalised(n):
    g = _grid()  # stored gradient (i, j, k): the cell coordinates
    cells = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 1.5, 2.0]])[:n]
    # |(1, 0, 0)| = 1, |(0, 2, 0)| = 2, |(0, 1.5, 2)| = 2.5.
    want = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.6, 0.8]])[:n]
    np.testing.assert_allclose(g.normal(H * cells), want, atol=1e-7)


# -- save and load -------------------------------------------------------------------------

def test_save_load_round_trips_every_field(tmp_path):
    g = _grid((2, 3, 2), origin=(0.5, -0.5, 2.0), encloses_solid=False, surface="open",
              support_side="-x")
    path = tmp_path / "a" / "b" / "g.npz"  # the folders do not exist yet
    assert g.save(path) == path
    assert g.save(path) == path  # overwriting is fine
    assert sorted(p.name for p in path.parent.iterdir()) == ["g.npz"]  # no temporary left
    back = SDFGrid.load(str(path))
    np.testing.assert_array_equal(back.packed, g.packed)
    np.testing.assert_array_equal(back.origin, [0.5, -0.5, 2.0])
    assert back.resolution == H and back.encloses_solid is False
    assert (back.surface, back.support_side) == ("open", "-x")
    with np.load(path) as data:
        assert int(data["format_version"]) == 2 == S.SDF_FORMAT_VERSION
    closed = SDFGrid.load(_grid().save(tmp_path / "c.npz"))
    assert (closed.surface, closed.support_side, closed.encloses_solid) == ("closed", None, True)


def test_save_needs_the_npz_suffix(tmp_path):
    with pytest.raises(ValueError, match=r"^SDF files use the \.npz suffix; got '.*g\.npy'$"):
        _grid().save(tmp_path / "g.npy")
    assert list(tmp_path.iterdir()) == []


def _fields(g: SDFGrid) -> dict:
    return {"values": g.values, "gradients": g.gradients, "origin": g.origin,
            "resolution": np.float64(g.resolution), "encloses_solid": np.bool_(True)}


def test_load_names_the_missing_fields(tmp_path):
    f = _fields(_grid())
    del f["resolution"], f["encloses_solid"]
    np.savez(tmp_path / "x.npz", **f)
    with pytest.raises(ValueError, match=r"^'.*x\.npz' is not an SDF grid file \(missing "
                       r"\['encloses_solid', 'resolution'\]\); pass a file written by "
                       r"SDFGrid\.save$"):
        SDFGrid.load(tmp_path / "x.npz")
    with pytest.raises(ValueError, match=r"^SDF file '.*nope\.npz' does not exist; pass a path "
                       r"written by SDFGrid\.save$"):
        SDFGrid.load(tmp_path / "nope.npz")
    (tmp_path / "dir.npz").mkdir()
    with pytest.raises(ValueError, match="does not exist"):
        SDFGrid.load(tmp_path / "dir.npz")


@pytest.mark.parametrize("version", [0, 3])
def test_load_refuses_other_format_versions(tmp_path, version):
    f = _fields(_grid())
    np.savez(tmp_path / "x.npz", format_version=np.int64(version), **f)
    with pytest.raises(ValueError, match=rf"^'.*x\.npz' has SDF format {version}, expected 2; "
                       r"rebuild it with build_sdf$"):
        SDFGrid.load(tmp_path / "x.npz")
    # A file with no version at all is version 0.
    np.savez(tmp_path / "y.npz", **f)
    with pytest.raises(ValueError, match=r"has SDF format 0, expected 2"):
        SDFGrid.load(tmp_path / "y.npz")


def test_version_1_files_are_closed_and_version_2_reads_its_surface(tmp_path):
    g = _grid()
    # Version 1 carries no surface: closed, even if surface fields happen to be there.
    np.savez(tmp_path / "v1.npz", format_version=np.int64(1), surface=np.str_("open"),
             support_side=np.str_("+z"), **_fields(g))
    v1 = SDFGrid.load(tmp_path / "v1.npz")
    assert (v1.surface, v1.support_side) == ("closed", None)
    np.testing.assert_array_equal(v1.values, g.values)
    np.savez(tmp_path / "v2.npz", format_version=np.int64(2), surface=np.str_("open"),
             support_side=np.str_(""), **_fields(g))
    assert (SDFGrid.load(tmp_path / "v2.npz").surface,
            SDFGrid.load(tmp_path / "v2.npz").support_side) == ("open", None)


# -- CasADi ----------------------------------------------------------------------------------

def test_casadi_linear_is_the_trilinear_interpolation_with_named_ports():
    g = _grid()
    f = g.to_casadi()
    assert (f.name(), f.name_in(), f.name_out()) == ("sdf", ["x"], ["phi", "grad"])
    phi, grad = f([0.025, 0.05, 0.075])  # cell coordinates (0.25, 0.5, 0.75): see above
    # 0.25 + 1 + 3 + 8 * 0.25 * 0.5 * 0.75 = 5.0
    assert float(phi) == pytest.approx(5.0, abs=1e-9)
    np.testing.assert_allclose(np.asarray(grad).ravel(), [0.25, 0.5, 0.75], atol=1e-9)
    phi, grad = f([0.175, 0.15, 0.1])  # cell coordinates (1.75, 1.5, 1): corner-free
    # 1.75 + 3 + 4 + 8 * 1.75 * 1.5 * 1 = 8.75 + 21 = 29.75
    assert float(phi) == pytest.approx(29.75, abs=1e-9)
    np.testing.assert_allclose(np.asarray(grad).ravel(), [1.75, 1.5, 1.0], atol=1e-9)
    assert g.to_casadi("linear", name="phi_a").name() == "phi_a"


def test_casadi_on_a_region_matches_the_full_grid_there():
    g = _grid((5, 5, 5))
    region = np.array([[0.22, 0.12, 0.05], [0.28, 0.18, 0.15]])
    f = g.to_casadi(region=region)
    p = [0.25, 0.15, 0.1]  # cell coordinates (2.5, 1.5, 1)
    # 2.5 + 3 + 4 + 8 * 2.5 * 1.5 * 1 = 9.5 + 30 = 39.5
    assert float(f(p)[0]) == pytest.approx(39.5, abs=1e-9)


def test_casadi_on_a_region_only_knows_the_region():
    # v = i^2 along x: corners 0, 1, 4, 9. Cropped to the cell x in [0.1, 0.2] (i = 1..2),
    # the interpolant continues that cell's line 1 + 3 (i - 1) outside it: at i = 3 it gives
    # 7, where the full grid has 9.
    sq = {"field": lambda i, j, k: i * i, "grad": lambda i, j, k: _ijk3(2 * i, 0 * i, 0 * i)}
    g = _grid((4, 2, 2), **sq)
    full = g.to_casadi()
    part = g.to_casadi(region=np.array([[0.12, 0.0, 0.0], [0.18, 0.1, 0.1]]))
    assert float(full([0.3, 0.05, 0.05])[0]) == pytest.approx(9.0, abs=1e-9)
    assert float(part([0.3, 0.05, 0.05])[0]) == pytest.approx(7.0, abs=1e-9)
    assert float(part([0.15, 0.05, 0.05])[0]) == pytest.approx(2.5, abs=1e-9)  # 1 + 1.5


def _ijk3(a, b, c):
    return np.stack([a, b, c], axis=-1)


def test_casadi_bspline_reproduces_a_linear_field_and_its_gradient():
    lin = {"field": lambda i, j, k: 1 + 0.2 * i + 0.3 * j - 0.1 * k,
           "grad": lambda i, j, k: np.stack([2 + 0 * i, 3 + 0 * i, -1 + 0 * i], -1)}
    g = _grid((5, 4, 6), **lin)  # v = 1 + 2x + 3y - z in metres (h = 0.1)
    f = g.to_casadi("bspline", name="b")
    assert (f.name(), f.name_in(), f.name_out()) == ("b", ["x"], ["phi", "grad"])
    phi, grad = f([0.13, 0.17, 0.31])
    assert float(phi) == pytest.approx(1 + 0.26 + 0.51 - 0.31, abs=1e-6)  # 1.46
    np.testing.assert_allclose(np.asarray(grad).ravel(), [2.0, 3.0, -1.0], atol=1e-5)


def test_casadi_refuses_other_methods():
    with pytest.raises(ValueError, match=r"^method must be 'linear' or 'bspline'; got 'cubic'$"):
        _grid().to_casadi("cubic")


# -- crop ---------------------------------------------------------------------------------

def test_crop_keeps_the_surface_mode_and_is_never_enclosing():
    g = _grid((4, 4, 4), surface="open", support_side="+z")
    c = g.crop(np.array([[0.05, 0.05, 0.05], [0.15, 0.15, 0.15]]))
    assert (c.surface, c.support_side, c.encloses_solid) == ("open", "+z", False)
    assert c.shape == (3, 3, 3) and c.resolution == H
    # A region below the box is clipped to its first cell.
    low = g.crop(np.array([[-1.0, -1.0, -1.0], [-0.5, -0.5, -0.5]]))
    assert low.shape == (2, 2, 2)
    np.testing.assert_array_equal(low.origin, [0.0, 0.0, 0.0])


def test_crop_accepts_a_flat_region_and_names_a_reversed_one():
    g = _grid((4, 4, 4))
    flat = g.crop(np.array([[0.15, 0.15, 0.1], [0.15, 0.15, 0.1]]))
    assert flat.shape == (2, 2, 2)
    np.testing.assert_allclose(flat.origin, [0.1, 0.1, 0.1], atol=1e-15)
    with pytest.raises(ValueError, match=r"^region must be a \(2, 3\) array \[\[xmin, ymin, "
                       r"zmin\], \[xmax, ymax, zmax\]\] with max >= min; got "):
        g.crop(np.array([[0.1, 0.1, 0.1], [0.2, 0.2, 0.0999]]))


# -- build_sdf: closed ---------------------------------------------------------------------

def test_cube_grid_box_and_corner_values(cube_sdf):
    g = cube_sdf
    # Default padding max(4 * 0.01, 0.01) = 0.04: box [-0.09, 0.09], 0.18 / 0.01 + 1 = 19.
    assert g.shape == (19, 19, 19)
    np.testing.assert_allclose(g.origin, [-0.09] * 3, atol=1e-15)
    assert g.resolution == RES and g.encloses_solid is True
    assert (g.surface, g.support_side) == ("closed", None)
    # Corner i sits at x = -0.09 + 0.01 i; the cube's faces are at +-0.05.
    assert g.values[9, 9, 9] == pytest.approx(-0.05, abs=1e-7)  # centre: 5 cm to every face
    assert g.values[12, 9, 9] == pytest.approx(-0.02, abs=1e-7)  # x = 0.03: 2 cm to +x face
    assert g.values[0, 9, 9] == pytest.approx(0.04, abs=1e-7)  # x = -0.09: 4 cm off -x face
    assert g.values[0, 0, 9] == pytest.approx(0.04 * np.sqrt(2), abs=1e-7)  # to an edge
    assert g.values[18, 18, 18] == pytest.approx(0.04 * np.sqrt(3), abs=1e-7)  # to a vertex


def test_cube_gradients_are_central_differences_over_the_spacing(cube_sdf):
    g = cube_sdf.gradients
    # x = 0.03: (v(0.04) - v(0.02)) / 0.02 = (-0.01 - -0.03) / 0.02 = 1.
    np.testing.assert_allclose(g[12, 9, 9], [1.0, 0.0, 0.0], atol=1e-6)
    # x = -0.09, the first corner: one-sided (v(-0.08) - v(-0.09)) / 0.01 = -1.
    np.testing.assert_allclose(g[0, 9, 9], [-1.0, 0.0, 0.0], atol=1e-6)
    # The centre: v(+-0.01) = -0.04 on every axis, so zero.
    np.testing.assert_allclose(g[9, 9, 9], [0.0, 0.0, 0.0], atol=1e-6)
    # On the -x face corner x = -0.05: (v(-0.04) - v(-0.06)) / 0.02 = (-0.01 - 0.01) / 0.02.
    np.testing.assert_allclose(g[4, 9, 9], [-1.0, 0.0, 0.0], atol=1e-6)


def test_default_padding_is_at_least_one_centimetre():
    small = trimesh.creation.box(extents=[0.02, 0.02, 0.02])
    # 4 * 0.002 = 0.008 < 0.01: the box is [-0.02, 0.02], 0.04 / 0.002 + 1 = 21 corners.
    fine = build_sdf(small, 0.002, bounds=None, cache=False)
    np.testing.assert_allclose(fine.origin, [-0.02] * 3, atol=1e-15)
    assert fine.shape == (21, 21, 21)
    # 4 * 0.004 = 0.016 > 0.01: the box is [-0.026, 0.026], 0.052 / 0.004 + 1 = 14.
    coarse = build_sdf(small, 0.004, cache=False)
    np.testing.assert_allclose(coarse.origin, [-0.026] * 3, atol=1e-15)
    assert coarse.shape == (14, 14, 14)


def test_explicit_padding_and_whether_the_box_encloses_the_cube(cube):
    tight = build_sdf(cube, RES, padding=0.0, cache=False)
    # No margin: the box is the cube's own bounds, which it does not strictly enclose.
    np.testing.assert_allclose(tight.origin, [-0.05] * 3, atol=1e-15)
    assert tight.shape == (11, 11, 11) and tight.encloses_solid is False
    assert tight.values[5, 5, 5] == pytest.approx(-0.05, abs=1e-7)
    loose = build_sdf(cube, RES, padding=0.001, cache=False)
    assert loose.encloses_solid is True
    np.testing.assert_allclose(loose.origin, [-0.051] * 3, atol=1e-15)
    # 0.102 / 0.01 = 10.2 -> 11 cells -> 12 corners.
    assert loose.shape == (12, 12, 12)


@pytest.mark.parametrize("pad", [-1e-9, np.nan, np.inf])
def test_bad_padding_is_refused(cube, pad):
    with pytest.raises(ValueError, match=r"^padding must be a non-negative number of metres; "
                       rf"got {re.escape(repr(pad))}$"):
        build_sdf(cube, RES, padding=pad, cache=False)


def test_bounds_give_the_box_and_decide_enclosure(cube):
    b = np.array([[-0.06, -0.06, -0.06], [0.06, 0.06, 0.0]])
    g = build_sdf(cube, RES, bounds=b, cache=False)
    np.testing.assert_array_equal(g.origin, b[0])
    assert g.shape == (13, 13, 7) and g.encloses_solid is False  # cuts the cube at z = 0
    assert g.values[6, 6, 6] == pytest.approx(-0.05, abs=1e-7)  # the corner (0, 0, 0)
    # Upper bound exactly on the cube's top face: not strictly enclosing; 1 mm above is.
    on = build_sdf(cube, RES, bounds=[[-0.06, -0.06, -0.06], [0.06, 0.06, 0.05]], cache=False)
    assert on.encloses_solid is False
    above = build_sdf(cube, RES, bounds=[[-0.06, -0.06, -0.06], [0.06, 0.06, 0.051]],
                      cache=False)
    assert above.encloses_solid is True
    # Lower bound exactly on the cube's -x face, or cutting it at z = 0: not enclosing.
    lo_on = build_sdf(cube, RES, bounds=[[-0.05, -0.06, -0.06], [0.06, 0.06, 0.06]],
                      cache=False)
    assert lo_on.encloses_solid is False
    lo_cut = build_sdf(cube, RES, bounds=[[-0.06, -0.06, 0.0], [0.06, 0.06, 0.06]], cache=False)
    assert lo_cut.encloses_solid is False
    # A box thinner than one cell still has two corners along that axis.
    thin = build_sdf(cube, RES, bounds=[[-0.06, -0.06, 0.0], [0.06, 0.06, 0.001]], cache=False)
    assert thin.shape == (13, 13, 2)


@pytest.mark.parametrize("bounds", [np.zeros((3, 2)), [[0, 0, 0], [0.1, 0.1, 0.0]],
                                    [[0, 0, 0], [0.1, np.nan, 0.1]], [[0, 0, 0], [0.1, -0.1, 0.1]]])
def test_bad_bounds_are_refused(cube, bounds):
    with pytest.raises(ValueError, match=r"^bounds must be a \(2, 3\) array \[\[xmin, ymin, "
                       r"zmin\], \[xmax, ymax, zmax\]\] with max > min; got "):
        build_sdf(cube, RES, bounds=np.asarray(bounds, dtype=float), cache=False)


@pytest.mark.parametrize("res", [0.0, -0.01, np.nan, np.inf])
def test_bad_resolution_is_refused(cube, res):
    with pytest.raises(ValueError, match=r"^resolution must be a positive number of metres; "
                       rf"got {re.escape(repr(res))}$"):
        build_sdf(cube, res, cache=False)


def test_zero_resolution_is_refused_before_any_arithmetic(cube):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no division by zero on the way to the refusal
        with pytest.raises(ValueError, match=r"^resolution must be a positive number of "
                           r"metres; got 0\.0$"):
            build_sdf(cube, 0.0, cache=False)


def test_surface_and_support_side_arguments_are_checked(cube):
    with pytest.raises(ValueError, match=r"^surface must be one of \('auto', 'closed', "
                       r"'open'\); got 'solid'$"):
        build_sdf(cube, RES, surface="solid", cache=False)
    with pytest.raises(ValueError, match=r"^support_side must be one of \('\+x', '-x', '\+y', "
                       r"'-y', '\+z', '-z'\) \(the side objects rest on\) or None; got 'z'$"):
        build_sdf(cube, RES, surface="open", support_side="z", cache=False)
    with pytest.raises(ValueError, match=r"^support_side='\+z' signs an open surface; pass "
                       r"surface='open' with it \(got surface='auto'\), or drop it$"):
        build_sdf(cube, RES, support_side="+z", cache=False)


def _hash(cube) -> str:
    return mesh_hash(as_watertight(cube))


def test_the_corner_limit_is_sixty_million(cube, tmp_path):
    # 3.985 / 0.01 = 398.5 -> 399 cells -> 400 corners; 3.735 -> 375: 400 * 375 * 400 = 60M.
    b = np.array([[-2.0, -2.0, -2.0], [1.985, 1.735, 1.985]])
    # Exactly 60M is allowed: a cache entry under its key is returned without sampling.
    key = f"{_hash(cube)}_0.01_0.04_-2_-2_-2_1.985_1.735_1.985_closed.npz"
    _grid().save(tmp_path / key)
    # The entry must load, or build_sdf would sample all 60M corners (minutes) instead.
    np.testing.assert_array_equal(SDFGrid.load(tmp_path / key).values, _grid().values)
    got = build_sdf(cube, RES, bounds=b, cache=tmp_path)
    np.testing.assert_array_equal(got.values, _grid().values)
    # One more row of corners along x (3.995 -> 400 cells -> 401): 401 * 375 * 400.
    b[1, 0] = 1.995
    with pytest.raises(ValueError, match=r"^a 0\.01 m grid over this box has 60,150,000 "
                       r"corners \(> 60M\); pass a coarser resolution or smaller bounds$"):
        build_sdf(cube, RES, bounds=b, cache=tmp_path)


# -- build_sdf: cache ------------------------------------------------------------------------

def test_cache_file_names_carry_every_key_part(cube, tmp_path):
    h = _hash(cube)
    build_sdf(cube, RES, cache=tmp_path)
    build_sdf(cube, RES, padding=0.02, cache=tmp_path)
    build_sdf(cube, RES, bounds=[[-0.06, -0.06, -0.06], [0.06, 0.06, 0.0]], cache=tmp_path)
    build_sdf(cube, RES, surface="open", support_side="+z", cache=tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([
        f"{h}_0.01_0.04_closed.npz",
        f"{h}_0.01_0.02_closed.npz",
        f"{h}_0.01_0.04_-0.06_-0.06_-0.06_0.06_0.06_0_closed.npz",
        f"{h}_0.01_0.04_open+z.npz"])


def test_a_cache_hit_is_read_not_rebuilt(cube, tmp_path):
    built = build_sdf(cube, RES, cache=tmp_path)
    (path,) = tmp_path.iterdir()
    marked = SDFGrid(built.values + 1.0, built.gradients, built.origin, built.resolution)
    marked.save(path)
    again = build_sdf(cube, RES, cache=str(tmp_path))
    np.testing.assert_array_equal(again.values, built.values + 1.0)


@pytest.mark.parametrize("content", [b"", b"garbage", "old-version", "missing-field"])
def test_a_stale_cache_entry_is_rebuilt_and_overwritten(cube, cube_sdf, tmp_path, content):
    name = f"{_hash(cube)}_0.01_0.04_closed.npz"
    if content == "old-version":
        np.savez(tmp_path / name, format_version=np.int64(9), **_fields(_grid()))
    elif content == "missing-field":
        np.savez(tmp_path / name, values=np.zeros((2, 2, 2)))
    else:
        (tmp_path / name).write_bytes(content)  # b"" is an EOFError in np.load
    got = build_sdf(cube, RES, cache=tmp_path)
    np.testing.assert_array_equal(got.values, cube_sdf.values)
    np.testing.assert_array_equal(SDFGrid.load(tmp_path / name).values, cube_sdf.values)


def test_a_truncated_cache_entry_is_rebuilt(cube, cube_sdf, tmp_path):
    # A half-written .npz raises zipfile.BadZipFile, which once escaped build_sdf.
    cube_sdf.save(tmp_path / "full.npz")
    data = (tmp_path / "full.npz").read_bytes()
    (tmp_path / f"{_hash(cube)}_0.01_0.04_closed.npz").write_bytes(data[: len(data) // 2])
    got = build_sdf(cube, RES, cache=tmp_path)
    np.testing.assert_array_equal(got.values, cube_sdf.values)


def test_cache_true_uses_the_home_folder_and_false_writes_nothing(cube, tmp_path, monkeypatch):
    monkeypatch.setenv("CONTACTBENCH_HOME", str(tmp_path / "home"))
    assert default_cache_dir() == tmp_path / "home" / "sdf"
    build_sdf(cube, RES, cache=False)
    assert not (tmp_path / "home").exists()
    build_sdf(cube, RES)
    assert [p.name for p in (tmp_path / "home" / "sdf").iterdir()] == [
        f"{_hash(cube)}_0.01_0.04_closed.npz"]


# -- build_sdf: open surfaces ----------------------------------------------------------------

def test_auto_and_open_on_a_closed_cube(cube, cube_sdf):
    auto = build_sdf(cube, RES, surface="auto", cache=False)
    assert auto.surface == "closed"
    np.testing.assert_array_equal(auto.values, cube_sdf.values)
    # Signed by the winding number instead, the same values (w is 1 inside, 0 outside).
    op = build_sdf(cube, RES, surface="open", cache=False)
    assert (op.surface, op.support_side, op.encloses_solid) == ("open", None, True)
    np.testing.assert_allclose(op.values, cube_sdf.values, atol=1e-7)


def test_open_bottom_cube_is_signed_by_its_winding_number(cube):
    top = trimesh.Trimesh(cube.vertices, cube.faces[cube.face_normals[:, 2] > -0.5],
                          process=False)
    g = build_sdf(top, RES, surface="open", padding=0.03, cache=False)
    assert (g.surface, g.encloses_solid) == ("open", True)
    # Corner i at -0.08 + 0.01 i. Above the top (z = 0.07): 2 cm out; 2 cm under it: 2 cm in.
    assert g.values[8, 8, 15] == pytest.approx(0.02, abs=1e-7)
    assert g.values[8, 8, 11] == pytest.approx(-0.02, abs=1e-7)
    assert g.values[8, 8, 8] == pytest.approx(-0.05, abs=1e-7)  # the centre
    # Below the missing bottom (z = -0.07): 2 cm from the open rim's walls' lower edge.
    assert g.values[8, 8, 1] == pytest.approx(np.hypot(0.02, 0.05), abs=1e-7)


def test_the_winding_contradiction_limit_is_one_percent(cube, monkeypatch):
    seen = []

    def fake(mesh, offset):
        seen.append(offset)
        return frac

    monkeypatch.setattr(S, "winding_contradiction", fake)
    frac = 0.01
    assert build_sdf(cube, RES, surface="open", cache=False).surface == "open"
    assert seen == [pytest.approx(0.1 * RES)]  # probes 1 mm in front of the faces
    frac = 0.0101
    with pytest.raises(MeshError, match=r"^the winding number calls the space in front of 1% "
                       r"of this open surface inside, so its sign would be wrong there\. A "
                       r"surface concave .*pass surface='open' with support_side \(e\.g\. "
                       r"'\+z', the side objects rest on\)\. Thin parts whose other side is "
                       r"missing \(boards scanned without their undersides\) cannot be signed "
                       r"from one side: close the scan in a mesh editor \(e\.g\. MeshLab, "
                       r"Blender\)\. Faces wound inward: fix their orientation$"):
        build_sdf(cube, RES, surface="open", cache=False)


def test_each_surface_mode_checks_the_mesh_its_own_way(cube, cube_sdf):
    closed = build_sdf(cube, RES, surface="closed", cache=False)
    assert closed.surface == "closed"
    np.testing.assert_array_equal(closed.values, cube_sdf.values)
    with pytest.raises(MeshError, match=r"^mesh: the mesh is not watertight and could not be "
                       r"repaired \(all its vertices lie in one plane"):
        build_sdf(_sheet(), RES, surface="closed", cache=False)
    with pytest.raises(ValueError, match=r"^mesh: expected a trimesh\.Trimesh, got str; "):
        build_sdf("cube.stl", RES, surface="open", cache=False)
    flat = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]], process=False)
    with pytest.raises(MeshError, match=r"^mesh: the mesh has no faces of nonzero area; pass "
                       r"a surface mesh$"):
        build_sdf(flat, RES, surface="open", cache=False)


def test_a_sheet_without_a_side_is_refused(cube):
    with pytest.raises(MeshError, match=r"^the open surface encloses no corner of the grid by "
                       r"its winding number \(a one-sided sheet .* pass surface='open' with "
                       r"support_side \(e\.g\. '\+z', the side objects rest on\), or bounds "
                       r"that include the solid below the surface$"):
        build_sdf(_sheet(), RES, surface="open", cache=False)


def _slab(thickness: float) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=[0.1, 0.1, thickness])


def test_an_open_surface_must_enclose_a_corner_half_a_cell_deep():
    # Corners at z = -0.02 + 0.01 k: the slab's middle corner layer z = 0 lies half its
    # thickness deep. 6 mm > 5 mm (half a cell) is enough; 4 mm is not.
    b = [[-0.06, -0.06, -0.02], [0.06, 0.06, 0.02]]
    g = build_sdf(_slab(0.012), RES, surface="open", bounds=b, cache=False)
    assert g.values[6, 6, 2] == pytest.approx(-0.006, abs=1e-7)
    assert g.values.min() == pytest.approx(-0.006, abs=1e-7)
    # Exactly half a cell (a 1 cm slab, 5 mm deep) is not enough: the test is strict.
    for t in (0.01, 0.008):
        with pytest.raises(MeshError, match="encloses no corner"):
            build_sdf(_slab(t), RES, surface="open", bounds=b, cache=False)


def test_a_closed_cube_signed_by_its_support_side_is_the_closed_cube(cube, cube_sdf):
    # Up from a corner inside: the top only (odd); from below: bottom and top (even). The
    # walls are parallel to the ray and never crossed.
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the walls are dropped, not divided by their zero area
        g = build_sdf(cube, RES, surface="open", support_side="+z", cache=False)
    assert (g.surface, g.support_side, g.encloses_solid) == ("open", "+z", False)
    np.testing.assert_allclose(g.values, cube_sdf.values, atol=1e-7)


def test_winding_numbers_match_the_exact_ones_on_every_corner(cube):
    import igl

    top = trimesh.Trimesh(cube.vertices, cube.faces[cube.face_normals[:, 2] > -0.5],
                          process=False)
    verts, faces = np.asarray(top.vertices, float), np.asarray(top.faces, np.int64)
    # A box 9 cells past the cube on each side (so most corners are interpolated).
    axes = [-0.14 + RES * np.arange(29)] * 3
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    dist = np.abs(igl.signed_distance(pts, verts, faces)[0])
    w = S._winding_numbers(verts, faces, axes, RES, dist)
    exact = igl.fast_winding_number(verts, faces, pts)
    near = dist <= 1.5 * np.sqrt(3) * 4 * RES
    assert near.sum() > 1000 and (~near).sum() > 1000
    np.testing.assert_allclose(w[near], exact[near], atol=1e-9)
    # Far corners: interpolated from the 4-cell lattice, w is harmonic and smooth there
    # (measured worst error 1.17e-3).
    np.testing.assert_allclose(w[~near], exact[~near], atol=1.5e-3)


def test_far_winding_numbers_are_the_trilinear_interpolation_of_a_four_cell_lattice():
    import igl
    from scipy.interpolate import RegularGridInterpolator

    # An off-centre open-bottom box of unequal sides, on a grid of unequal corner counts.
    box = trimesh.creation.box(extents=[0.1, 0.06, 0.04]).apply_translation([0.01, -0.02, 0.005])
    top = trimesh.Trimesh(box.vertices, box.faces[box.face_normals[:, 2] > -0.5], process=False)
    verts, faces = np.asarray(top.vertices, float), np.asarray(top.faces, np.int64)
    axes = [-0.13 + RES * np.arange(30), -0.12 + RES * np.arange(23),
            -0.09 + RES * np.arange(19)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    dist = np.abs(igl.signed_distance(pts, verts, faces)[0])
    w = S._winding_numbers(verts, faces, axes, RES, dist)
    # The lattice: every 4th corner from the first, reaching past the last corner.
    lat = [a[0] + 4 * RES * np.arange(len(a) // 4 + 2) for a in axes]
    lat_pts = np.stack(np.meshgrid(*lat, indexing="ij"), axis=-1).reshape(-1, 3)
    w_lat = igl.fast_winding_number(verts, faces, lat_pts).reshape([len(a) for a in lat])
    far = dist > 1.5 * np.sqrt(3) * 4 * RES  # 10.4 cm
    assert far.sum() > 500
    want = RegularGridInterpolator(lat, w_lat)(pts[far])
    np.testing.assert_allclose(w[far], want, rtol=0, atol=1e-9)
    np.testing.assert_allclose(w[~far], igl.fast_winding_number(verts, faces, pts[~far]),
                               rtol=0, atol=1e-12)


# -- build_sdf: support side -----------------------------------------------------------------

def _support(mesh, axes, side, res=RES):
    return S._support_inside(np.asarray(mesh.vertices, float),
                             np.asarray(mesh.faces, np.int64), axes, res, side)


@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.2, 0.3)])
@pytest.mark.parametrize("z0", [-0.02, 0.02, -0.06])
def test_a_sheet_larger_than_the_grid_covers_every_line(offset, z0):
    # The tilted sheet z = 0.2 (x - ox) + 0.1 (y - oy) + 0.0035 over a 0.1 m square around
    # (ox, oy), 13 x 13 cells (vertices off the grid lines); the grid, 7 x 5 lines inside
    # the square, with 6 corners from z0 up: crossing the sheet (z0 = -0.02), all above it
    # (0.02; the sheet stays under 0.0115 there) or all below it (-0.06, up to -0.01).
    ox, oy = offset
    sheet = _sheet(n=13, z=lambda x, y: 0.2 * x + 0.1 * y + 0.0035).apply_translation(
        [ox, oy, 0.0])
    axes = [ox - 0.03 + RES * np.arange(7), oy - 0.02 + RES * np.arange(5),
            z0 + RES * np.arange(6)]
    x, y, z = np.meshgrid(*axes, indexing="ij")
    below = z < 0.2 * (x - ox) + 0.1 * (y - oy) + 0.0035
    assert below.any() == (z0 < 0) and below.all() == (z0 == -0.06)
    np.testing.assert_array_equal(_support(sheet, axes, "+z"), below)
    np.testing.assert_array_equal(_support(sheet, axes, "-z"), ~below)


def test_a_triangle_smaller_than_a_cell_crossing_one_line():
    # Legs of 0.8 mm on a 1 mm grid: it holds the line through (2, 2) mm only
    # (0.002 + 0.002 <= 0.0017 + 0.0025); its doubled area 6.4e-7 m^2 is under one cell's.
    tri = trimesh.Trimesh([[0.0017, 0.0017, 0.0], [0.0025, 0.0017, 0.0], [0.0017, 0.0025, 0.0]],
                          [[0, 1, 2]], process=False)
    axes = [1e-3 * np.arange(5), 1e-3 * np.arange(5), -0.002 + 1e-3 * np.arange(5)]
    want = np.zeros((5, 5, 5), dtype=bool)
    want[2, 2, :2] = True  # z = -2, -1 mm: below it
    np.testing.assert_array_equal(_support(tri, axes, "+z", 1e-3), want)
    want[2, 2] = [False, False, False, True, True]  # z = 1, 2 mm: above it
    np.testing.assert_array_equal(_support(tri, axes, "-z", 1e-3), want)


SIDES = {"+z": (2, 1), "-z": (2, -1), "+x": (0, 1), "-x": (0, -1), "+y": (1, 1), "-y": (1, -1)}


def _turned(mesh: trimesh.Trimesh, axis: int) -> trimesh.Trimesh:
    """The sheet with its z coordinate moved to ``axis`` (a permutation of the axes)."""
    order = {2: [0, 1, 2], 0: [2, 0, 1], 1: [1, 2, 0]}[axis]
    v = np.asarray(mesh.vertices)[:, order]
    faces = np.asarray(mesh.faces)
    return trimesh.Trimesh(v, faces, process=False)


@pytest.mark.parametrize("side", list(SIDES))
def test_a_flat_sheet_signed_by_its_support_side(side):
    axis, sign = SIDES[side]
    g = build_sdf(_turned(_sheet(), axis), RES, surface="open", support_side=side,
                  padding=0.0205, cache=False)
    assert (g.surface, g.support_side, g.encloses_solid) == ("open", side, False)
    # Box [-0.0705, 0.0705] in-plane (14.1 -> 15 cells), [-0.0205, 0.0205] across (4.1 -> 5):
    # corners at -0.0205 + 0.01 k across, none on the sheet.
    assert g.shape[axis] == 6 and sorted(g.shape) == [6, 16, 16]
    idx = [7, 7, 7]  # in-plane -0.0005: over the sheet
    for k in range(6):
        idx[axis] = k
        # Objects rest on the `side` side: the other side is inside, at the height.
        height = -0.0205 + 0.01 * k
        assert g.values[tuple(idx)] == pytest.approx(sign * height, abs=1e-7), (side, k)
    # Beside the sheet (in-plane corner 15 at 0.0795, 2.95 cm past its edge), on the inside
    # side (across -0.0105 for +, 0.0095 for -): outside, at the distance to the edge.
    idx = [7, 7, 7]
    idx[next(i for i in range(3) if i != axis)] = 15
    idx[axis] = 1 if sign > 0 else 3
    across = -0.0105 if sign > 0 else 0.0095
    assert g.values[tuple(idx)] == pytest.approx(np.hypot(0.0295, across), abs=1e-7)


def test_support_inside_counts_crossings_of_three_tilted_sheets():
    # Sheets z = 0.2 x + 0.1 y + c, c = 0.0035, 0.0335, 0.0635 (never on a corner), over
    # [-0.05, 0.05]^2: a corner is inside if its ray towards the side crosses an odd number
    # of them. Corner lines are shifted by +1e-7 cells in x and y, so the lines at -0.05
    # cross the sheets and those at +0.05 miss them. 13 x 13 cells of 7.7 mm: triangles
    # smaller than a grid cell, with vertices off the grid lines.
    cs = (0.0035, 0.0335, 0.0635)
    sheets = trimesh.util.concatenate(
        [_sheet(n=13, z=lambda x, y, c=c: 0.2 * x + 0.1 * y + c) for c in cs])
    axes = [-0.08 + RES * np.arange(17), -0.08 + RES * np.arange(17),
            -0.04 + RES * np.arange(14)]
    x, y, z = np.meshgrid(*axes, indexing="ij")
    over = (x > -0.05 - 1e-6) & (x < 0.05 - 1e-6) & (y > -0.05 - 1e-6) & (y < 0.05 - 1e-6)
    n_above = over * sum((z < 0.2 * x + 0.1 * y + c).astype(int) for c in cs)
    n_below = over * sum((z > 0.2 * x + 0.1 * y + c).astype(int) for c in cs)
    up = _support(sheets, axes, "+z")
    down = _support(sheets, axes, "-z")
    assert up.shape == (17, 17, 14) and up.dtype == bool
    np.testing.assert_array_equal(up, n_above % 2 == 1)
    np.testing.assert_array_equal(down, n_below % 2 == 1)
    # By hand at x = y = 0 (i = j = 8): sheets at 0.0035, 0.0335, 0.0635; z = -0.04 + 0.01 k.
    # Up: k <= 4 crosses 3 (in), k = 5..7 two, 8..10 one (in), 11..13 none.
    t, f = [True], [False]
    np.testing.assert_array_equal(up[8, 8], t * 5 + f * 3 + t * 3 + f * 3)
    np.testing.assert_array_equal(down[8, 8], f * 5 + t * 3 + f * 3 + t * 3)
    # At x = 0.04, y = 0.03 (i = 12, j = 11) the sheets are at 0.0145, 0.0445, 0.0745:
    # k <= 5 below all three, 6..8 two, 9..11 one, 12..13 none.
    np.testing.assert_array_equal(up[12, 11], t * 6 + f * 3 + t * 3 + f * 2)
    # Beside the sheets (x = 0.05 and past it), nothing is crossed.
    assert not up[13:].any() and not down[13:].any()
