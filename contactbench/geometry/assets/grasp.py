"""Grasp objects of the grasping family (thesis ch. 3, Table 3.1): wine glass, bowl, sphere.

The thesis grasps SIPCC_ICRA2021's wine glass (scaled 0.28), bowl (0.3) and a
sphere of radius 0.063 m with a Robotiq-like 3-finger gripper; the object is a
point cloud at 1 mm (thesis L571). SIPCC ships only the Klamp't object files
(``data/wineglass.obj``, ``data/bowl.obj``: a scale and a pose) and not the
``.off`` meshes they name, so the glass and the bowl here are procedural solids
of revolution, thin-walled (both faces of the wall are surface), sized so that
:func:`~contactbench.geometry.pointcloud.surface_points` at 1 mm gives about the
thesis' cloud sizes (436,804 and 674,594 points). Only the counts are matched:
the shapes are not the thesis' shapes. That sampler keeps about 1.22-1.26
points per mm^2 of surface (one per 1 mm voxel the surface crosses), so the
counts ask for 0.36 m^2 and 0.54 m^2 of surface, inner and outer faces
together: a wine glass 0.41 m tall and a bowl 0.42 m across, larger than
tableware (SIPCC's meshes, 0.28 and 0.3 of their unknown size, may be as
large, or their Klamp't clouds sample differently at the same nominal 1 mm).
Frames: origin at the centre of the bottom plane (under the foot), axis of
revolution +z.
"""

from __future__ import annotations

import math

import numpy as np
import trimesh

from contactbench.geometry.assets._build import (
    _check_positive,
    _finish,
    _round_segments,
    _signed_area,
)
from contactbench.geometry.assets._registry import AssetSpec, get_mesh

__all__ = ["SPECS", "bowl_profile", "make_bowl", "make_grasp_sphere", "make_wine_glass",
           "revolve_profile", "wine_glass_profile"]

# Chordal error of the facets (around and along the profile): 2% of the
# 1 mm cloud spacing of the thesis, so faceting moves points by far less
# than their spacing while keeping the meshes to ~10^5 faces.
CHORD_TOL_M = 20e-6

# The grasp sphere of SIPCC_ICRA2021 (data/sphere.obj: geomscale 0.063).
GRASP_SPHERE_RADIUS_M = 0.063


# --------------------------------------------------------------------------
# solids of revolution
# --------------------------------------------------------------------------

def _cross2(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def _check_simple(poly: np.ndarray) -> None:
    """Raise unless the closed polygon (N, 2) is simple (no edge meets a non-neighbour)."""
    a, b = poly, np.roll(poly, -1, axis=0)
    d = b - a
    # Neighbouring edges share a vertex; they only fail by doubling back.
    turn, back = _cross2(d, np.roll(d, -1, axis=0)), np.einsum("ij,ij->i", d, np.roll(d, -1, 0))
    scale = np.linalg.norm(d, axis=1) * np.linalg.norm(np.roll(d, -1, 0), axis=1)
    spike = np.flatnonzero((np.abs(turn) <= 1e-12 * scale) & (back < 0))
    if len(spike):
        i = (spike[0] + 1) % len(poly)
        raise ValueError(f"profile self-intersecting: it doubles back on itself at vertex {i} "
                         f"{tuple(poly[i])}; pass a simple (non-self-intersecting) profile")
    n = len(poly)
    i, k = np.triu_indices(n, 2)
    keep = ~((i == 0) & (k == n - 1))  # the first and last edges are neighbours too
    i, k = i[keep], k[keep]
    p, r, q, s = a[i], d[i], a[k], d[k]
    lo_i, hi_i = np.minimum(a[i], b[i]), np.maximum(a[i], b[i])
    lo_k, hi_k = np.minimum(a[k], b[k]), np.maximum(a[k], b[k])
    boxes = np.all((lo_i <= hi_k) & (lo_k <= hi_i), axis=1)
    # Orientation tests; touching (zero) counts as meeting, since a solid of
    # revolution that touches itself along a circle is not a manifold.
    o1, o2 = _cross2(r, q - p), _cross2(r, q + s - p)
    o3, o4 = _cross2(s, p - q), _cross2(s, p + r - q)
    hit = boxes & (o1 * o2 <= 0) & (o3 * o4 <= 0)
    if np.any(hit):
        j = int(np.flatnonzero(hit)[0])
        raise ValueError(f"profile self-intersecting: edge {i[j]} {tuple(a[i[j]])} -> "
                         f"{tuple(b[i[j]])} meets edge {k[j]} {tuple(a[k[j]])} -> "
                         f"{tuple(b[k[j]])}; pass a simple (non-self-intersecting) profile")


def _closed_profile(profile: np.ndarray) -> tuple[np.ndarray, bool]:
    """Validate a profile; return its vertices, CCW in the r-z plane, and if it meets the axis."""
    p = np.asarray(profile, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3 or not np.all(np.isfinite(p)):
        raise ValueError(f"profile must be a finite (N, 2) array of (r, z) vertices, N >= 3; "
                         f"got shape {p.shape}")
    if np.any(p[:, 0] < 0):
        i = int(np.flatnonzero(p[:, 0] < 0)[0])
        raise ValueError(f"profile has negative r at vertex {i} {tuple(p[i])}; a profile "
                         "lies in the half-plane r >= 0")
    on_axis = p[:, 0] == 0
    if on_axis[0] and on_axis[-1] and np.array_equal(p[0], p[-1]):
        raise ValueError(f"profile is a loop through the axis point {tuple(p[0])}; a loop must "
                         "keep r > 0 (a ring), an open profile must end at two different "
                         "points of the axis")
    if on_axis[0] and on_axis[-1]:
        closed_on_axis = True  # the axis segment from the last to the first vertex closes it
    elif np.array_equal(p[0], p[-1]):
        closed_on_axis = False
        p = p[:-1]  # a loop repeats its first vertex
    else:
        raise ValueError(f"profile is an open loop: its ends {tuple(p[0])} and {tuple(p[-1])} "
                         "are neither both on the axis (r = 0) nor the same point; end and "
                         "start it on the axis, or repeat the first vertex at the end")
    inner = on_axis[1:-1] if closed_on_axis else on_axis[:len(p)]
    if np.any(inner):
        i = int(np.flatnonzero(inner)[0]) + int(closed_on_axis)
        raise ValueError(f"profile touches the axis at vertex {i} {tuple(p[i])}; only the two "
                         "ends of an open profile may lie on the axis (r = 0)")
    step = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
    if np.any(step == 0):
        i = int(np.flatnonzero(step == 0)[0])
        raise ValueError(f"profile repeats vertex {i} {tuple(p[i])}; drop the duplicate")
    area = _signed_area(p)
    if abs(area) <= 1e-12 * float(np.ptp(p, axis=0).max()) ** 2:
        raise ValueError("profile encloses no area; pass a profile that bounds a region")
    _check_simple(p)
    if area < 0:
        p = p[::-1]  # an open profile keeps its axis ends at the ends
    return p, closed_on_axis


def revolve_profile(profile: np.ndarray, segments: int, *,
                    name: str = "revolve") -> trimesh.Trimesh:
    """Closed, outward-oriented solid of revolution of an r-z profile about +z.

    Parameters
    ----------
    profile
        (N, 2) float, vertices (r, z) in m, r >= 0, either winding. Either an
        open polyline whose two ends lie on the axis (r = 0; the axis closes
        it, e.g. a solid glass) and whose other vertices have r > 0, or a
        closed loop with r > 0 everywhere, its first vertex repeated at the
        end (a ring, e.g. a tube). The region it bounds must be simple.
    segments
        Facets around the axis, >= 3. Ring vertices lie on the true circles,
        so the faceted solid is the true one scaled by
        ``segments * sin(2 pi / segments) / (2 pi)`` in volume.
    name
        Used in error messages.

    Returns
    -------
    trimesh.Trimesh
        Watertight, outward normals (``volume > 0``); one ring of
        ``segments`` vertices per off-axis profile vertex and one vertex per
        axis end; ``2 * segments`` triangles per off-axis edge of the
        profile, ``segments`` per edge that ends on the axis.

    Raises
    ------
    ValueError
        A malformed profile: negative r, an open loop (ends neither both on
        the axis nor joined), an inner vertex on the axis, a repeated
        vertex, no enclosed area, or edges that cross or touch.
    """
    if not (isinstance(segments, int | np.integer) and segments >= 3):
        raise ValueError(f"segments must be an integer >= 3; got {segments!r}")
    p, closed_on_axis = _closed_profile(profile)
    m, n = int(segments), len(p)
    pole = p[:, 0] == 0
    t = 2 * np.pi * np.arange(m) / m
    ring = np.column_stack([np.cos(t), np.sin(t)])
    # Vertex index of (profile vertex i, angle j); an axis vertex is one pole.
    idx = np.empty((n, m), dtype=np.int64)
    verts, count = [], 0
    for i, (r, z) in enumerate(p):
        if pole[i]:
            verts.append([[0.0, 0.0, z]])
            idx[i] = count
            count += 1
        else:
            verts.append(np.column_stack([r * ring, np.full(m, z)]))
            idx[i] = count + np.arange(m)
            count += m
    edges = np.arange(n - 1) if closed_on_axis else np.arange(n)  # the axis edge adds nothing
    j, jn = np.arange(m), (np.arange(m) + 1) % m
    faces = []
    for i in edges:
        a, b = idx[i, j], idx[i, jn]
        c, d = idx[(i + 1) % n, jn], idx[(i + 1) % n, j]
        # With the profile CCW in (r, z), (a, b, c) runs along +theta then
        # along the profile, whose cross product points out of the region.
        if not pole[i]:
            faces.append(np.column_stack([a, b, c]))
        if not pole[(i + 1) % n]:
            faces.append(np.column_stack([a, c, d]))
    mesh = trimesh.Trimesh(np.vstack(verts), np.vstack(faces), process=False)
    return _finish(mesh, name)


# --------------------------------------------------------------------------
# profile pieces
# --------------------------------------------------------------------------

def _arc_steps(radius: float, sweep: float, tol: float = CHORD_TOL_M) -> int:
    """Chords for an arc of ``radius`` over ``sweep`` rad with sagitta <= tol."""
    if radius <= tol:
        return 1
    return max(1, math.ceil(abs(sweep) / (2 * math.acos(1 - tol / radius))))


def _arc(centre, radius: float, a0: float, a1: float) -> np.ndarray:
    """Points on a circular arc from angle a0 to a1 (rad), both ends included."""
    phi = np.linspace(a0, a1, _arc_steps(radius, a1 - a0) + 1)
    return np.asarray(centre, float) + radius * np.column_stack([np.cos(phi), np.sin(phi)])


class _Wall:
    """Inner surface of a bowl wall, the ellipse (a sin t, zc - c cos t), and its offsets."""

    def __init__(self, a: float, c: float, zc: float) -> None:
        self.a, self.c, self.zc = a, c, zc

    def point(self, t, offset: float = 0.0) -> np.ndarray:
        """(..., 2) points at parameter ``t``, moved ``offset`` along the outward normal."""
        t = np.asarray(t, float)
        st, ct = np.sin(t), np.cos(t)
        normal = np.stack([self.c * st, -self.a * ct], axis=-1)
        normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
        return np.stack([self.a * st, self.zc - self.c * ct], axis=-1) + offset * normal

    def normal_tangent(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        n = np.array([self.c * math.sin(t), -self.a * math.cos(t)])
        tau = np.array([self.a * math.cos(t), self.c * math.sin(t)])
        return n / np.linalg.norm(n), tau / np.linalg.norm(tau)

    def t_at_radius(self, r: float, offset: float) -> float:
        """Parameter in (0, pi/2] where the offset curve has radius r (it grows with t there)."""
        lo, hi = 0.0, 0.5 * math.pi
        for _ in range(60):  # bisection to float precision
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if self.point(mid, offset)[0] < r else (lo, mid)
        return 0.5 * (lo + hi)

    def samples(self, t0: float, t1: float, offset: float = 0.0) -> np.ndarray:
        """Points from t0 to t1 (both included), dense enough for :data:`CHORD_TOL_M`."""
        # Smallest curvature radius of an ellipse is min(a^2 / c, c^2 / a).
        rho = min(self.a**2 / self.c, self.c**2 / self.a) + offset
        length = max(self.a, self.c) * abs(t1 - t0)  # bounds the arc length
        steps = max(2, math.ceil(length / (2 * math.sqrt(2 * rho * CHORD_TOL_M))))
        return self.point(np.linspace(t0, t1, steps + 1), offset)


def _rim(wall: _Wall, t: float, thickness: float) -> np.ndarray:
    """Rounded lip: half circle from the outer face over the top to the inner face at ``t``."""
    n, tau = wall.normal_tangent(t)
    centre = wall.point(t) + 0.5 * thickness * n
    phi = np.linspace(0.0, math.pi, _arc_steps(0.5 * thickness, math.pi) + 1)
    return centre + 0.5 * thickness * (np.outer(np.cos(phi), n) + np.outer(np.sin(phi), tau))


# --------------------------------------------------------------------------
# wine glass and bowl
# --------------------------------------------------------------------------

def wine_glass_profile(bowl_radius: float = 0.104, bowl_depth: float = 0.16,
                       rim_angle: float = 0.68 * math.pi, stem_height: float = 0.16,
                       stem_radius: float = 0.009, foot_radius: float = 0.09, *,
                       wall: float = 0.0025, foot: float = 0.004) -> np.ndarray:
    """(r, z) profile of a thin-walled wine glass: foot, solid stem, ellipsoidal bowl.

    Parameters
    ----------
    bowl_radius, bowl_depth
        Semi-axes (r and z) of the ellipse that is the bowl's inner surface, m.
    rim_angle
        Ellipse parameter of the rim, in (pi/2, pi): past the equator the bowl
        closes in (tulip), the rim radius is ``bowl_radius * sin(rim_angle)``.
    stem_height
        From the top of the foot to the outside of the bowl's bottom, m.
    stem_radius, foot_radius
        m.
    wall, foot
        Bowl wall and foot thickness, m (the rim is their half-round lip).

    Returns
    -------
    (N, 2) float64
        From the axis under the foot (0, 0) out along the foot, up the stem,
        out along the bowl, over the rim and down the inside to the axis.
    """
    _check_positive("bowl_radius, bowl_depth, stem_height, stem_radius, foot_radius, wall, "
                    "foot", bowl_radius, bowl_depth, stem_height, stem_radius, foot_radius,
                    wall, foot)
    if not 0.5 * math.pi < rim_angle < math.pi:
        raise ValueError(f"rim_angle must be in (pi/2, pi); got {rim_angle!r}")
    if not 2 * stem_radius + foot < foot_radius:
        raise ValueError("the foot must reach beyond the stem: pass foot_radius > "
                         "2 * stem_radius + foot")
    fillet = stem_radius  # concave round where the stem meets the foot
    rise = 0.5 * foot  # the foot's top rises gently towards the stem
    z_stem = foot + rise + fillet
    h = 0.5 * foot
    bottom = np.array([[0.0, 0.0], [foot_radius - h, 0.0]])
    edge = _arc((foot_radius - h, h), h, -0.5 * math.pi, 0.5 * math.pi)
    round_ = _arc((stem_radius + fillet, z_stem), fillet, -0.5 * math.pi, -math.pi)
    shape = _Wall(bowl_radius, bowl_depth, 0.0)
    t_join = shape.t_at_radius(stem_radius, wall)  # the stem meets the bowl's outside
    # Place the bowl so its outside meets the stem stem_height above the foot.
    zc = foot + stem_height - float(shape.point(t_join, wall)[1])
    bowl = _Wall(bowl_radius, bowl_depth, zc)
    if zc - bowl_depth - wall <= z_stem:
        raise ValueError("the stem is shorter than its round into the foot; pass a larger "
                         "stem_height")
    outside = bowl.samples(t_join, rim_angle, wall)
    inside = bowl.samples(rim_angle, 0.0)
    prof = np.vstack([bottom, edge[1:], round_, outside, _rim(bowl, rim_angle, wall)[1:-1],
                      inside])
    prof[-1, 0] = 0.0  # exactly on the axis (sin 0 is 0, but be explicit)
    return prof


def bowl_profile(radius: float = 0.205, depth: float = 0.19, rim_angle: float = 0.5 * math.pi,
                 *, wall: float = 0.003, foot_radius: float = 0.09,
                 foot_width: float = 0.008, clearance: float = 0.004) -> np.ndarray:
    """(r, z) profile of a thin-walled serving bowl on a foot ring.

    Parameters
    ----------
    radius, depth
        Semi-axes (r and z) of the ellipse that is the inner surface, m.
    rim_angle
        Ellipse parameter of the rim, in (0, pi/2]: below pi/2 the wall still
        flares at the rim; the rim radius is ``radius * sin(rim_angle)``.
    wall
        Wall thickness, m (also the rim's half-round lip).
    foot_radius, foot_width
        Outer radius and radial width of the foot ring, m.
    clearance
        Height of the bowl's underside above the ring's bottom plane at the
        centre, m (the ring is as tall as that plus the wall's rise under it).

    Returns
    -------
    (N, 2) float64
        From the axis under the bowl out to the foot ring, down it and up its
        outside, out along the wall, over the rim and down the inside.
    """
    _check_positive("radius, depth, wall, foot_radius, foot_width, clearance", radius,
                    depth, wall, foot_radius, foot_width, clearance)
    if not 0 < rim_angle <= 0.5 * math.pi:
        raise ValueError(f"rim_angle must be in (0, pi/2]; got {rim_angle!r}")
    r_in = foot_radius - foot_width
    shape = _Wall(radius, depth, 0.0)
    t_rim_r = float(shape.point(rim_angle, wall)[0])
    if not 0 < r_in < foot_radius < t_rim_r:
        raise ValueError("the foot ring must fit under the bowl: pass foot_width < "
                         "foot_radius < the rim radius")
    t_in, t_out = shape.t_at_radius(r_in, wall), shape.t_at_radius(foot_radius, wall)
    # Lift the bowl so its underside clears the ring's bottom plane at the centre
    # (the bowl stands on the ring, not on its belly).
    bowl = _Wall(radius, depth, clearance - float(shape.point(0.0, wall)[1]))
    under = bowl.samples(0.0, t_in, wall)
    ring = np.array([[r_in, 0.0], [foot_radius, 0.0]])
    outside = bowl.samples(t_out, rim_angle, wall)
    inside = bowl.samples(rim_angle, 0.0)
    prof = np.vstack([under, ring, outside, _rim(bowl, rim_angle, wall)[1:-1], inside])
    prof[0, 0] = prof[-1, 0] = 0.0
    return prof


def _segments_for(profile: np.ndarray) -> int:
    return _round_segments(float(np.max(profile[:, 0])), CHORD_TOL_M)


def make_wine_glass(**dims: float) -> trimesh.Trimesh:
    """Thin-walled wine glass (see :func:`wine_glass_profile` for ``dims``).

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre of the foot's underside, +z up; facets within
        :data:`CHORD_TOL_M` of the true surface.
    """
    prof = wine_glass_profile(**dims)
    return revolve_profile(prof, _segments_for(prof), name="wine_glass")


def make_bowl(**dims: float) -> trimesh.Trimesh:
    """Thin-walled bowl on a foot ring (see :func:`bowl_profile` for ``dims``).

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre of the foot ring's bottom plane, +z up.
    """
    prof = bowl_profile(**dims)
    return revolve_profile(prof, _segments_for(prof), name="bowl")


def make_grasp_sphere(radius: float = GRASP_SPHERE_RADIUS_M) -> trimesh.Trimesh:
    """The library's ``"sphere"`` asset (icosphere) scaled to ``radius``.

    Returns
    -------
    trimesh.Trimesh
        Origin at its lowest vertex, like ``"sphere"`` (scaling about it keeps it there).
    """
    _check_positive("radius", radius)
    mesh = get_mesh("sphere")
    # Its vertices lie on the sphere, so their distance from the bounds' centre is its radius.
    r0 = float(np.linalg.norm(mesh.vertices - mesh.bounds.mean(axis=0), axis=1).max())
    mesh.apply_scale(radius / r0)
    return _finish(mesh, "grasp_sphere")


SPECS: tuple[AssetSpec, ...] = (
    AssetSpec("wine_glass", "manipuland", "thin-walled wine glass 0.413 m high, 0.213 m across "
              "(2.5 mm wall with a round lip, 4 mm foot): tulip bowl whose inner surface is an "
              "ellipsoid of semi-axes 104 x 160 mm cut at a rim of radius 88 mm, 0.247 m "
              "deep; solid stem 18 mm across and 0.16 m long; foot 0.18 m across; solid of "
              "revolution about +z, origin at the foot's underside centre. Stand-in for "
              "SIPCC_ICRA2021's wine glass at scale 0.28 (thesis Table 3.1), whose mesh is "
              "not published: sized so that its 1 mm surface_points cloud has about the "
              "thesis' 436,804 points (442,725 with seed 0)", make_wine_glass),
    AssetSpec("bowl", "manipuland", "thin-walled serving bowl 0.416 m across, 0.199 m high "
              "(3 mm wall with a round lip): inner surface a half ellipsoid of semi-axes 205 x "
              "190 mm (vertical rim); foot ring 0.18 m across and 8 mm wide, its underside "
              "4 mm above the ring's bottom plane at the centre; solid of revolution about "
              "+z, origin at the ring's bottom plane centre. Stand-in for SIPCC_ICRA2021's "
              "bowl at scale 0.3 (thesis Table 3.1), whose mesh is not published: sized so "
              "that its 1 mm surface_points cloud has about the thesis' 674,594 points",
              make_bowl),
    AssetSpec("grasp_sphere", "manipuland", "sphere of radius 0.063 m (SIPCC_ICRA2021's "
              "grasp sphere, thesis Table 3.2 and Fig. 3.4): the 'sphere' asset's icosphere "
              "(5,120 faces) scaled; origin at its lowest vertex", make_grasp_sphere),
)
