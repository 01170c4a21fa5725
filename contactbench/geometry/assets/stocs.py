"""STOCS stand-ins (thesis Tables 4.1 and 4.2).

Procedural replacements for the STOCS meshes that are not public (koala,
pillow, sofa, basket, shelf, plate) or not shipped with the package (the
scans read at run time as ``stocs3d:<name>``), and the 2-D scenes of Table
4.1 as extrusions along y: their profile lies in the x-z plane at y = 0,
where planar STOCS slices them. Frames: manipulands with the origin at the
bottom face centre, +z up (the pillow at its centre); 2-D environments with
the profile's nominal surface at z = 0, centred in x.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np
import trimesh

from contactbench.geometry.assets._build import (
    _box_manifold,
    _check_positive,
    _ellipsoid,
    _finish,
    _loft,
    _prism,
    _superellipse,
)
from contactbench.geometry.assets._registry import AssetSpec
from contactbench.geometry.assets.fixtures import make_shelf
from contactbench.geometry.assets.shapes import fractal_heights, make_extrusion, make_heightfield
from contactbench.geometry.mesh import from_manifold, to_manifold

__all__ = ["SPECS", "make_basket", "make_dish", "make_hand_tool", "make_koala",
           "make_pill_bottle", "make_pillow", "make_shoe", "make_sofa", "tilted_slot_profile"]


def _terrain_profile(x: np.ndarray, z: np.ndarray, thickness: float) -> np.ndarray:
    """Polygon under the curve z(x): the curve, then a flat bottom ``thickness`` below it."""
    bottom = float(np.min(z)) - thickness
    return np.vstack([np.column_stack([x, z]), [[x[-1], bottom], [x[0], bottom]]])


def _terrain_2d(kind: str) -> trimesh.Trimesh:
    # 0.6 m of profile at 1 mm steps, 3 cm thick, 0.2 m long in y.
    x = np.linspace(-0.3, 0.3, 601)
    if kind == "uneven":
        # Slopes stay below 21 deg, inside the 26.6 deg friction angle of mu_env = 0.5.
        z = 0.004 * np.sin(2 * np.pi * x / 0.15) + 0.002 * np.sin(2 * np.pi * x / 0.06 + 1.0)
    elif kind == "curve1":
        z = 0.4 * x**2
    elif kind == "curve2":
        z = 0.015 * np.sin(2 * np.pi * x / 0.25)
    else:  # pragma: no cover - private helper
        raise ValueError(kind)
    return make_extrusion(_terrain_profile(x, z, 0.03), 0.2)


def tilted_slot_profile(width: float = 0.2, height: float = 0.08, slot: float = 0.030,
                        depth: float = 0.05, tilt_deg: float = 30.0) -> np.ndarray:
    """x-z profile of a block (top at z = 0) with a slot tilted ``tilt_deg`` from vertical.

    Parameters
    ----------
    width, height
        Block size along x and z, m.
    slot, depth
        Slot width (normal to its axis) and depth along the axis from the
        entrance centre (0, 0) to the flat floor, m.
    tilt_deg
        Going down, the slot axis runs along (sin t, -cos t): it descends towards +x.

    Returns
    -------
    (N, 2) float64
        Polygon vertices (x, z), counter-clockwise.
    """
    _check_positive("width, height, slot, depth", width, height, slot, depth)
    t = math.radians(tilt_deg)
    axis = np.array([math.sin(t), -math.cos(t)])  # down the slot
    side = np.array([math.cos(t), math.sin(t)])  # across it, towards +x
    if depth * math.cos(t) + 0.5 * slot * math.sin(t) >= height:
        raise ValueError("the slot would break through the bottom; pass a larger height")
    half = 0.5 * slot
    x_top = half / math.cos(t)  # where each wall meets z = 0
    if x_top + depth * math.sin(t) + half >= 0.5 * width:
        raise ValueError("the slot would break through a side; pass a larger width")
    w = 0.5 * width
    return np.array([[-w, -height], [w, -height], [w, 0.0], [x_top, 0.0],
                     half * side + depth * axis, -half * side + depth * axis,
                     [-x_top, 0.0], [-w, 0.0]])


def _dented_profile(size: float = 0.06, dent_width: float = 0.03,
                    dent_depth: float = 0.012) -> np.ndarray:
    h = size / 2
    return np.array([[-h, 0.0], [-dent_width / 2, 0.0], [0.0, dent_depth],
                     [dent_width / 2, 0.0], [h, 0.0], [h, size], [-h, size]])


def _bean_profile(length: float = 0.08, height: float = 0.044, dent: float = 0.010,
                  n: int = 256) -> np.ndarray:
    t = 2 * np.pi * np.arange(n) / n
    a, b = length / 2, height / 2
    x = a * np.cos(t)
    # A dimple in the top makes it kidney-shaped (concave on top, convex below).
    z = b * (1 + np.sin(t)) - dent * np.exp(-(x / (0.4 * a)) ** 2) * np.maximum(np.sin(t), 0) ** 2
    return np.column_stack([x, z])


def make_shoe(length: float = 0.28, width: float = 0.098, height: float = 0.109
              ) -> trimesh.Trimesh:
    """Sneaker-like shoe (stand-in for the Google Scanned Objects shoe of STOCS).

    A flat sole, a low toe and a high heel (two ellipsoids), and an ankle
    opening cut into the top of the heel. Toe towards -y, heel towards +y.

    Parameters
    ----------
    length, width, height
        Overall size along y, x and z, m (defaults: the scanned shoe's).

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre of the sole's bottom face.
    """
    import manifold3d

    _check_positive("length, width, height", length, width, height)
    L, W, H = length, width, height
    sole = _prism(_superellipse(W / 2, L / 2, 2.2, 96), 0.0, 0.18 * H)
    toe = _ellipsoid((0, -0.22 * L, 0.18 * H), (0.46 * W, 0.28 * L, 0.32 * H))
    heel = _ellipsoid((0, 0.2 * L, 0.35 * H), (0.47 * W, 0.3 * L, 0.62 * H))
    body = manifold3d.Manifold.batch_boolean(
        [to_manifold(sole), toe, heel], manifold3d.OpType.Add)
    body = body.trim_by_plane((0.0, 0.0, 1.0), 0.0).trim_by_plane((0.0, -1.0, 0.0), -L / 2)
    opening = _ellipsoid((0, 0.24 * L, H + 0.01), (0.3 * W, 0.16 * L, 0.5 * H))
    return _finish(from_manifold(body - opening), "shoe")


def make_hand_tool() -> trimesh.Trimesh:
    """Clamp-like hand tool (stand-in for the scanned "tool" of STOCS, 0.19 x 0.05 x 0.064 m).

    Two parallel round bars along +x with a 3 mm gap, a flat head block at -x
    and a mushroom knob (elliptic cap on a post) on the head.

    Returns
    -------
    trimesh.Trimesh
        Lying on its bars and head; origin under the middle, z = 0 at the bottom.
    """
    import manifold3d

    parts = []
    for y in (-0.0135, 0.0135):
        bar = (manifold3d.Manifold.cylinder(0.118, 0.012, 0.012, 48)
               .rotate((0.0, 90.0, 0.0)).translate((-0.035, y, 0.015)))
        parts += [bar, _ellipsoid((0.083, y, 0.015), (0.012, 0.012, 0.012), 32)]
    parts.append(_box_manifold((-0.095, -0.025, 0.0), (-0.03, 0.024, 0.022)))
    parts.append(manifold3d.Manifold.cylinder(0.028, 0.008, 0.008, 32)
                 .translate((-0.063, 0.008, 0.02)))
    parts.append(manifold3d.Manifold.cylinder(0.0185, 1.0, 1.0, 64).scale((0.03, 0.013, 1.0))
                 .translate((-0.063, 0.008, 0.045)))
    man = manifold3d.Manifold.batch_boolean(parts, manifold3d.OpType.Add)
    return _finish(from_manifold(man), "hand_tool")


def make_pill_bottle(radius: float = 0.0308, height: float = 0.1132, *,
                     segments: int = 64) -> trimesh.Trimesh:
    """Pill bottle (stand-in for the scanned drug bottle): body, shoulder, neck and cap.

    Parameters
    ----------
    radius, height
        Body radius and overall height, m.
    segments
        Vertices per ring.

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre of the base, +z up.
    """
    _check_positive("radius, height", radius, height)
    r, h = radius, height
    prof = [(0.0, 0.925 * r), (0.02 * h, 0.985 * r), (0.045 * h, r), (0.78 * h, r),
            (0.82 * h, 0.91 * r), (0.835 * h, 0.73 * r), (0.85 * h, 0.73 * r),
            (0.85 * h, 0.86 * r), (0.99 * h, 0.86 * r), (h, 0.82 * r)]
    t = 2 * np.pi * np.arange(segments) / segments
    ring = np.column_stack([np.cos(t), np.sin(t)])
    loops = [np.column_stack([rr * ring, np.full(segments, z)]) for z, rr in prof]
    return _finish(_loft(loops), "pill_bottle")


def make_koala(height: float = 0.19) -> trimesh.Trimesh:
    """Sitting plush koala (stand-in for the STOCS koala, whose mesh is not public).

    Ellipsoids for body, head, ears, nose, arms hugging forward and feet,
    fused and cut flat at z = 0 where it sits. Face towards -y.

    Parameters
    ----------
    height
        Overall height, m (the STOCS contacts on its head are at z = 0.186).

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre of the flat bottom, +z up.
    """
    import manifold3d

    _check_positive("height", height)
    s = height / 0.19
    spec = [((0, 0.005, 0.065), (0.058, 0.05, 0.07)),  # body
            ((0, 0.0, 0.147), (0.05, 0.043, 0.043)),  # head
            ((0.05, 0.006, 0.172), (0.024, 0.012, 0.022)), ((-0.05, 0.006, 0.172),
                                                            (0.024, 0.012, 0.022)),  # ears
            ((0, -0.041, 0.14), (0.012, 0.01, 0.016)),  # nose
            ((0.045, -0.035, 0.085), (0.018, 0.022, 0.04)),  # arms
            ((-0.045, -0.035, 0.085), (0.018, 0.022, 0.04)),
            ((0.032, -0.04, 0.012), (0.02, 0.03, 0.018)),  # feet
            ((-0.032, -0.04, 0.012), (0.02, 0.03, 0.018))]
    parts = [_ellipsoid(np.multiply(c, s), np.multiply(a, s), 40) for c, a in spec]
    man = manifold3d.Manifold.batch_boolean(parts, manifold3d.OpType.Add)
    return _finish(from_manifold(man.trim_by_plane((0.0, 0.0, 1.0), 0.0)), "koala")


def make_pillow(size: Sequence[float] = (0.20, 0.20), thickness: float = 0.08, *,
                dimple: float = 0.35, n: int = 41) -> trimesh.Trimesh:
    """Puffy square cushion with a tufted dimple (stand-in for the STOCS pillow).

    Top and bottom are z = +/- h(u, v), h = t/2 (1 - u^4)(1 - v^4)(1 - d e^(-r^2/0.15^2))
    over the normalised square (u, v), meeting in a sharp seam at the edge.

    Parameters
    ----------
    size
        (2,) extent along x and y, m.
    thickness
        Largest thickness (away from the dimple), m.
    dimple
        Relative depth of the tuft at the centre, in [0, 1).
    n
        Grid nodes per side.

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre (the seam lies in z = 0).
    """
    sx, sy = (float(v) for v in size)
    _check_positive("size, thickness", sx, sy, thickness)
    if not 0 <= dimple < 1 or n < 4:
        raise ValueError("pass 0 <= dimple < 1 and n >= 4")
    u = np.linspace(-1.0, 1.0, n)
    gu, gv = np.meshgrid(u, u)  # [j, i]: u along x (i), v along y (j)
    h = (0.5 * thickness * (1 - gu**4) * (1 - gv**4)
         * (1 - dimple * np.exp(-(gu**2 + gv**2) / 0.15**2)))
    edge = (np.abs(gu) == 1) | (np.abs(gv) == 1)
    top = np.arange(n * n).reshape(n, n)
    bot = top.copy()
    inner = ~edge
    bot[inner] = n * n + np.arange(int(inner.sum()))
    xy = np.column_stack([0.5 * sx * gu.ravel(), 0.5 * sy * gv.ravel()])
    verts = np.vstack([np.column_stack([xy, h.ravel()]),
                       np.column_stack([xy[inner.ravel()], -h[inner]])])
    faces = []
    for j in range(n - 1):
        for i in range(n - 1):
            a, b, c, d = (j, i), (j, i + 1), (j + 1, i + 1), (j + 1, i)
            tris = [(a, b, c), (a, c, d)]
            # A triangle with three seam vertices would be its own mirror image.
            if any(all(edge[v] for v in tri) for tri in tris):
                tris = [(a, b, d), (b, c, d)]
            for tri in tris:
                faces.append([top[v] for v in tri])
                faces.append([bot[v] for v in tri[::-1]])
    return _finish(trimesh.Trimesh(verts, np.array(faces), process=True), "pillow")


def make_sofa(width: float = 1.2, depth: float = 0.6, seat: float = 0.2, *,
              back_height: float = 0.6, back: float = 0.15, arm: float = 0.1,
              arm_height: float = 0.4, groove: float = 0.01) -> trimesh.Trimesh:
    """Two-seat sofa: base, two seat cushions with a groove, backrest (-y) and arms.

    Parameters
    ----------
    width, depth
        Along x and y, m.
    seat
        Height of the cushion tops, m.
    back_height, back
        Backrest height and thickness (it spans y in [-depth/2, -depth/2 + back]), m.
    arm, arm_height
        Arm width and height, m.
    groove
        Gap between the two cushions, m (2 cm deep).

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre of the bottom face; the seat faces +y.
    """
    _check_positive("width, depth, seat, back_height, back, arm, arm_height", width, depth,
                    seat, back_height, back, arm, arm_height)
    import manifold3d

    w, d = width / 2, depth / 2
    y0 = -d + back - 1e-3
    parts = [_box_manifold((-w, -d, 0.0), (w, d, seat - 0.02)),
             _box_manifold((-w + arm - 1e-3, y0, seat - 0.03), (-groove / 2, d, seat)),
             _box_manifold((groove / 2, y0, seat - 0.03), (w - arm + 1e-3, d, seat)),
             _box_manifold((-w, -d, 0.0), (w, -d + back, back_height)),
             _box_manifold((-w, -d, 0.0), (-w + arm, d, arm_height)),
             _box_manifold((w - arm, -d, 0.0), (w, d, arm_height))]
    man = manifold3d.Manifold.batch_boolean(parts, manifold3d.OpType.Add)
    return _finish(from_manifold(man), "sofa")


def make_basket(extents: Sequence[float] = (0.36, 0.25, 0.215), *, wall: float = 0.005,
                base: float = 0.006, window: float = 0.035) -> trimesh.Trimesh:
    """Open basket with rows of windows in its walls and a handle slot in each end.

    Parameters
    ----------
    extents
        (3,) outer size, m.
    wall, base
        Wall and floor thickness, m.
    window
        Width of the windows, m (two rows, 5 cm high).

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre of the bottom face.
    """
    ex, ey, ez = (float(v) for v in extents)
    _check_positive("extents, wall, base, window", ex, ey, ez, wall, base, window)
    if 2 * wall >= min(ex, ey) or ez < 0.2:
        raise ValueError("basket walls do not fit; pass 2 * wall < width and a height >= 0.2 m")
    import manifold3d

    shell = (_box_manifold((-ex / 2, -ey / 2, 0.0), (ex / 2, ey / 2, ez))
             - _box_manifold((-ex / 2 + wall, -ey / 2 + wall, base),
                             (ex / 2 - wall, ey / 2 - wall, ez + 0.01)))
    cuts = []
    rows = ((0.04, 0.09), (0.11, 0.16))
    for z0, z1 in rows:
        for xc in np.linspace(-0.36 * ex, 0.36 * ex, 6):  # long walls (normal y)
            cuts.append(_box_manifold((xc - window / 2, -ey, z0), (xc + window / 2, ey, z1)))
        for yc in np.linspace(-0.3 * ey, 0.3 * ey, 4):  # short walls (normal x)
            cuts.append(_box_manifold((-ex, yc - window / 2, z0), (ex, yc + window / 2, z1)))
    cuts.append(_box_manifold((-ex, -0.05, 0.17), (ex, 0.05, 0.19)))  # handle slots
    man = shell - manifold3d.Manifold.batch_boolean(cuts, manifold3d.OpType.Add)
    return _finish(from_manifold(man), "basket")


def make_dish(radius: float = 0.10, height: float = 0.022, *,
              segments: int = 128) -> trimesh.Trimesh:
    """Dinner plate: a foot ring, a shallow well and a sloped rim, 3 mm thick (revolved).

    Parameters
    ----------
    radius, height
        Outer radius and overall height, m.
    segments
        Facets around.

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre of the bottom (the foot ring stands on z = 0);
        the well's top is at z = 0.32 ``height``.
    """
    import manifold3d

    _check_positive("radius, height", radius, height)
    r, h = radius, height
    prof = np.array([(0.0, 0.004), (0.44 * r, 0.004), (0.45 * r, 0.0), (0.52 * r, 0.0),
                     (0.54 * r, 0.004), (r, 0.86 * h), (r, h), (0.97 * r, h),
                     (0.55 * r, 0.32 * h), (0.0, 0.32 * h)])
    if prof[-1, 1] - prof[0, 1] < 1e-3:
        raise ValueError("dish too flat for a 4 mm foot; pass a larger height")
    man = manifold3d.Manifold.revolve(manifold3d.CrossSection([prof]), segments)
    return _finish(from_manifold(man), "dish")


def _curve_terrain() -> trimesh.Trimesh:
    return make_heightfield(fractal_heights((101, 101), seed=3, hurst=0.9, amplitude=0.05),
                            (1.0, 1.0), thickness=0.05)


_P = functools.partial
SPECS: tuple[AssetSpec, ...] = (
    AssetSpec("shoe", "manipuland", "sneaker 0.098 x 0.28 x 0.11 m (STOCS shoe stand-in): "
              "sole, low toe (-y), high heel (+y) with an ankle opening; origin at the sole's "
              "bottom centre", make_shoe),
    AssetSpec("hand_tool", "manipuland", "clamp-like tool 0.19 x 0.05 x 0.064 m (STOCS tool "
              "stand-in): two round bars along +x, a head block and a mushroom knob at -x; "
              "z = 0 at the bottom", make_hand_tool),
    AssetSpec("pill_bottle", "manipuland", "pill bottle, radius 30.8 mm, 113 mm high, with a "
              "neck and cap (STOCS drug stand-in); origin at the base centre", make_pill_bottle),
    AssetSpec("koala", "manipuland", "sitting plush koala 0.19 m high, face to -y (STOCS "
              "koala stand-in); origin at the flat bottom's centre", make_koala),
    AssetSpec("pillow", "manipuland", "puffy cushion 0.20 x 0.20 x 0.08 m with a tufted "
              "centre (STOCS pillow stand-in); origin at its centre", make_pillow),
    AssetSpec("basket", "manipuland", "open basket 0.36 x 0.25 x 0.215 m, 5 mm walls with two "
              "rows of windows and end handle slots (STOCS basket stand-in); origin at the "
              "bottom face centre", make_basket),
    AssetSpec("dish", "manipuland", "dinner plate, diameter 0.20 m, 22 mm high, 3 mm thick "
              "with a foot ring and a well (STOCS plate stand-in, also its environment); "
              "origin at the bottom centre", make_dish),
    AssetSpec("sofa", "environment", "sofa 1.2 x 0.6 m, seat at 0.2 m with two cushions, "
              "backrest 0.6 m high at -y, arms 0.4 m high (STOCS sofa stand-in); origin at "
              "the bottom face centre", make_sofa),
    AssetSpec("shelf_wide", "environment", "shelf 0.9 x 0.35 x 0.6 m, one board at 0.3 m, "
              "open to -y (STOCS shelf stand-in for the basket push); origin at the bottom "
              "face centre", _P(make_shelf, 0.9, 0.35, 0.6)),
    AssetSpec("curve_terrain", "environment", "rough curved terrain 1 x 1 m (fractal, seed "
              "3, Hurst 0.9, 1 cm grid), heights within +/- 5 cm of z = 0 (stand-in for "
              "STOCS-3D fractal.stl x 0.05)", _curve_terrain),
    AssetSpec("uneven_2d", "environment", "2-D uneven terrain: profile z = 4 sin(2 pi x / "
              "0.15) + 2 sin(2 pi x / 0.06 + 1) mm over x in [-0.3, 0.3] m, 3 cm thick, "
              "extruded 0.2 m along y", _P(_terrain_2d, "uneven")),
    AssetSpec("curve1_2d", "environment", "2-D curve 1: valley z = 0.4 x^2 over x in [-0.3, "
              "0.3] m, 3 cm thick, extruded 0.2 m along y", _P(_terrain_2d, "curve1")),
    AssetSpec("curve2_2d", "environment", "2-D curve 2: wave z = 15 sin(2 pi x / 0.25) mm "
              "over x in [-0.3, 0.3] m, 3 cm thick, extruded 0.2 m along y",
              _P(_terrain_2d, "curve2")),
    AssetSpec("tilted_hole_2d", "environment", "2-D tilted hole: block 0.2 x 0.08 m (top at "
              "z = 0) with a 30 mm slot 50 mm deep tilted 30 deg (descending to +x), "
              "extruded 0.2 m along y", lambda: make_extrusion(tilted_slot_profile(), 0.2)),
    AssetSpec("dented_2d", "manipuland", "2-D dented block: 60 x 60 mm square with a V dent "
              "30 mm wide, 12 mm deep in its bottom, extruded 20 mm along y; origin at the "
              "bottom centre", lambda: make_extrusion(_dented_profile(), 0.02)),
    AssetSpec("peg_2d", "manipuland", "2-D peg: 28 x 80 mm rectangle (1 mm clearance per "
              "side in tilted_hole_2d), extruded 20 mm along y; origin at the bottom centre",
              lambda: make_extrusion(np.array([[-0.014, 0.0], [0.014, 0.0], [0.014, 0.08],
                                               [-0.014, 0.08]]), 0.02)),
    AssetSpec("bean_2d", "manipuland", "2-D bean: 80 x 44 mm ellipse with a 10 mm dimple in "
              "its top, extruded 20 mm along y; origin at its lowest point",
              lambda: make_extrusion(_bean_profile(), 0.02)),
)
