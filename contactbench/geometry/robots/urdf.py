"""A small URDF reader and writer for :class:`~.kinematics.KinematicTree`.

Reads links (visual and collision geometry: meshes via trimesh with the
URDF's ``scale`` and ``<origin>``, boxes, cylinders, spheres and pybullet's
capsules), joints (revolute, continuous, prismatic, fixed) with their
limits and ``<mimic>`` tags. Writes a tree back as a URDF whose link meshes
are ``.obj`` files next to it, for pybullet.

Conventions follow URDF and pybullet: ``rpy`` is extrinsic x-y-z, ``R =
Rz(yaw) Ry(pitch) Rx(roll)`` (:func:`~contactbench.geometry.transforms.euler_to_quat`);
a continuous joint is a revolute one with infinite limits; limits with
``lower > upper`` mean unbounded, as in pybullet. A ``<mimic>`` tag is
recorded in :attr:`URDFJoint.mimic` but the joint keeps its own coordinate:
planners then treat coupled fingers as independent, and a simulator that
wants the coupling adds a gear constraint.

pybullet reads a URDF in double precision, so its link frames equal
:meth:`~.kinematics.KinematicTree.link_transforms` of the tree read here to
about 1e-15. Compare against its centre-of-mass frames: ``getLinkState``
returns the link frame itself (``worldLinkFramePosition``/``Orientation``,
items 4 and 5) rounded to float32, while items 0 and 1 (the centre-of-mass
frame) composed with the inverse of items 2 and 3 (the local inertial frame)
keep double precision.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from contactbench.geometry.mesh import as_watertight
from contactbench.geometry.robots.kinematics import Joint, KinematicTree, Link
from contactbench.geometry.transforms import (
    euler_to_quat,
    matrix_to_quat,
    quat_to_euler,
    quat_to_matrix,
)

GEOMETRY_KINDS = ("mesh", "box", "cylinder", "sphere", "capsule")
URDF_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")
# Largest radial gap between a faceted round primitive and the true surface:
# a small fraction of the 0.8 mm link SDF cells the grasp planner uses (thesis L571).
ROUND_TOLERANCE_M = 2e-5
_NAME_RE = re.compile(r"^[A-Za-z0-9_.\-]+$")


@dataclass(frozen=True, eq=False)
class URDFGeometry:
    """One ``<visual>`` or ``<collision>`` element.

    Attributes
    ----------
    kind : one of :data:`GEOMETRY_KINDS`
    origin : (4, 4) float64
        Link frame to geometry frame.
    filename : str or None
        The mesh file as written in the URDF (``package://`` and relative
        paths are resolved against ``base_dir`` when loaded).
    base_dir : Path or None
        Folder of the URDF file.
    scale : (3,) float64
        Mesh scale.
    size : (3,) float64
        Box edge lengths.
    radius, length : float
        Cylinder, sphere and capsule sizes (a capsule's length excludes its caps).
    """

    kind: str
    origin: np.ndarray
    filename: str | None = None
    base_dir: Path | None = None
    scale: np.ndarray = field(default_factory=lambda: np.ones(3))
    size: np.ndarray = field(default_factory=lambda: np.zeros(3))
    radius: float = 0.0
    length: float = 0.0


@dataclass(frozen=True)
class URDFLink:
    name: str
    collisions: tuple[URDFGeometry, ...] = ()
    visuals: tuple[URDFGeometry, ...] = ()


@dataclass(frozen=True, eq=False)
class URDFJoint:
    """One ``<joint>``; ``mimic`` is ``(joint, multiplier, offset)`` or None."""

    name: str
    kind: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float
    mimic: tuple[str, float, float] | None = None


@dataclass(frozen=True)
class URDFRobot:
    name: str
    path: Path | None
    links: tuple[URDFLink, ...]
    joints: tuple[URDFJoint, ...]

    @property
    def root(self) -> str:
        """The one link that is no joint's child."""
        children = {j.child for j in self.joints}
        roots = [lk.name for lk in self.links if lk.name not in children]
        if len(roots) != 1:
            raise ValueError(f"URDF {self.name!r} has {len(roots)} root links {roots}; a "
                             "robot needs exactly one link that is no joint's child")
        return roots[0]

    def link(self, name: str) -> URDFLink:
        for lk in self.links:
            if lk.name == name:
                return lk
        raise ValueError(f"URDF {self.name!r} has no link {name!r}; pass one of "
                         f"{[lk.name for lk in self.links]}")


# --------------------------------------------------------------------------- reading


def _floats(text: str | None, n: int, default: tuple[float, ...], what: str) -> np.ndarray:
    if text is None:
        return np.array(default, dtype=np.float64)
    try:
        vals = np.array([float(v) for v in text.split()], dtype=np.float64)
    except ValueError:
        raise ValueError(f"{what}: expected {n} numbers, got {text!r}") from None
    if vals.shape != (n,) or not np.all(np.isfinite(vals)):
        raise ValueError(f"{what}: expected {n} finite numbers, got {text!r}")
    return vals


def _origin(el: ET.Element | None, what: str) -> np.ndarray:
    """(4, 4) transform of an ``<origin xyz rpy>`` element (identity if absent)."""
    t = np.eye(4)
    if el is None:
        return t
    xyz = _floats(el.get("xyz"), 3, (0.0, 0.0, 0.0), f"{what} origin xyz")
    rpy = _floats(el.get("rpy"), 3, (0.0, 0.0, 0.0), f"{what} origin rpy")
    t[:3, :3] = quat_to_matrix(euler_to_quat(rpy))
    t[:3, 3] = xyz
    return t


def _geometry(el: ET.Element, base: Path | None, what: str) -> URDFGeometry:
    origin = _origin(el.find("origin"), what)
    geo = el.find("geometry")
    if geo is None or len(geo) == 0:
        raise ValueError(f"{what}: <geometry> with one of {GEOMETRY_KINDS} is required")
    g = geo[0]
    if g.tag == "mesh":
        if not g.get("filename"):
            raise ValueError(f"{what}: <mesh> needs a filename attribute")
        scale = _floats(g.get("scale"), 3, (1.0, 1.0, 1.0), f"{what} mesh scale")
        return URDFGeometry("mesh", origin, filename=g.get("filename"), base_dir=base,
                            scale=scale)
    if g.tag == "box":
        size = _floats(g.get("size"), 3, (0.0, 0.0, 0.0), f"{what} box size")
        return URDFGeometry("box", origin, size=size)
    if g.tag in ("cylinder", "sphere", "capsule"):
        radius = float(_floats(g.get("radius"), 1, (0.0,), f"{what} {g.tag} radius")[0])
        length = (0.0 if g.tag == "sphere"
                  else float(_floats(g.get("length"), 1, (0.0,), f"{what} {g.tag} length")[0]))
        return URDFGeometry(g.tag, origin, radius=radius, length=length)
    raise ValueError(f"{what}: unsupported geometry <{g.tag}>; pass one of {GEOMETRY_KINDS}")


def parse_urdf(source: str | Path) -> URDFRobot:
    """Parse a URDF file (or a URDF string starting with ``<``).

    Parameters
    ----------
    source
        Path of a ``.urdf`` file, or the XML text itself (meshes are then
        resolved against the current folder).
    """
    text = str(source)
    if text.lstrip().startswith("<"):
        path, base, xml = None, Path.cwd(), text
    else:
        path = Path(source)
        if not path.is_file():
            raise ValueError(f"URDF file {str(path)!r} does not exist; pass the path of a "
                             ".urdf file or the URDF text")
        base, xml = path.parent, path.read_text()
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as e:
        raise ValueError(f"{text if path is None else str(path)!r} is not valid XML: {e}") from None
    if root.tag != "robot":
        raise ValueError(f"a URDF's top element must be <robot>; got <{root.tag}>")
    name = root.get("name", "robot")
    links = []
    for el in root.findall("link"):
        lname = el.get("name")
        if not lname:
            raise ValueError(f"URDF {name!r}: a <link> has no name")
        cols = tuple(_geometry(c, base, f"link {lname!r} collision")
                     for c in el.findall("collision"))
        vis = tuple(_geometry(v, base, f"link {lname!r} visual") for v in el.findall("visual"))
        links.append(URDFLink(lname, cols, vis))
    joints = []
    for el in root.findall("joint"):
        jname, kind = el.get("name"), el.get("type")
        what = f"joint {jname!r}"
        if kind not in URDF_JOINT_TYPES:
            raise ValueError(f"{what}: type {kind!r} is not supported; pass one of "
                             f"{URDF_JOINT_TYPES} (floating and planar joints have no single "
                             "coordinate)")
        parent, child = el.find("parent"), el.find("child")
        if parent is None or child is None:
            raise ValueError(f"{what}: <parent link=...> and <child link=...> are required")
        axis_el = el.find("axis")
        axis = _floats(None if axis_el is None else axis_el.get("xyz"), 3, (1.0, 0.0, 0.0),
                       f"{what} axis")
        norm = float(np.linalg.norm(axis))
        if kind != "fixed":
            if norm < 1e-12:
                raise ValueError(f"{what}: a {kind} joint needs a non-zero axis")
            axis = axis / norm
        lo, hi = -math.inf, math.inf
        lim = el.find("limit")
        if kind in ("revolute", "prismatic") and lim is not None:
            lo = float(_floats(lim.get("lower"), 1, (0.0,), f"{what} lower")[0])
            hi = float(_floats(lim.get("upper"), 1, (0.0,), f"{what} upper")[0])
            if lo > hi:  # pybullet's convention for "no limits"
                lo, hi = -math.inf, math.inf
        if kind == "fixed":
            lo = hi = 0.0
        mim = el.find("mimic")
        mimic = None
        if mim is not None:
            mimic = (mim.get("joint", ""),
                     float(_floats(mim.get("multiplier"), 1, (1.0,), f"{what} mimic")[0]),
                     float(_floats(mim.get("offset"), 1, (0.0,), f"{what} mimic")[0]))
        joints.append(URDFJoint(jname, kind, parent.get("link"), child.get("link"),
                                _origin(el.find("origin"), what), axis,
                                lo, hi, mimic))
    return URDFRobot(name, path, tuple(links), tuple(joints))


def _mesh_path(geom: URDFGeometry) -> Path:
    raw = geom.filename or ""
    pkg = raw.startswith("package://")
    for prefix in ("package://", "file://"):
        if raw.startswith(prefix):
            raw = raw[len(prefix):]
    p = Path(raw)
    base = geom.base_dir or Path.cwd()
    cands = [p] if p.is_absolute() else [base / p]
    if pkg and len(p.parts) > 1:
        cands.append(base / Path(*p.parts[1:]))  # package://<package>/<path>
    for c in cands:
        if c.is_file():
            return c
    raise ValueError(f"mesh {geom.filename!r} not found (looked for "
                     f"{[str(c) for c in cands]}); pass a URDF whose mesh paths are relative "
                     "to its folder")


def round_segments(radius: float) -> int:
    """Facets around a circle of ``radius`` (m) within :data:`ROUND_TOLERANCE_M` of it."""
    n = math.pi / math.acos(max(1.0 - ROUND_TOLERANCE_M / radius, -1.0))
    return max(16, 4 * math.ceil(n / 4))


def geometry_mesh(geom: URDFGeometry) -> trimesh.Trimesh:
    """The triangle mesh of one geometry element, in the link frame (m)."""
    if geom.kind == "mesh":
        path = _mesh_path(geom)
        mesh = trimesh.load(path, force="mesh", process=True)
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            raise ValueError(f"mesh file {str(path)!r} holds no triangles")
        mesh.apply_transform(np.diag([*geom.scale, 1.0]))
    elif geom.kind == "box":
        mesh = trimesh.creation.box(extents=geom.size)
    elif geom.kind == "sphere":
        n = round_segments(geom.radius)
        mesh = trimesh.creation.uv_sphere(radius=geom.radius, count=[n, n])
    elif geom.kind == "cylinder":
        mesh = trimesh.creation.cylinder(radius=geom.radius, height=geom.length,
                                         sections=round_segments(geom.radius))
    else:
        n = round_segments(geom.radius)
        mesh = trimesh.creation.capsule(height=geom.length, radius=geom.radius, count=[n, n])
    mesh.apply_transform(geom.origin)
    return mesh


def link_mesh(link: URDFLink, *, geometry: str = "collision",
              robot: str = "robot") -> trimesh.Trimesh | None:
    """One closed mesh (link frame) of a link's collision (or visual) elements, or None.

    Several elements are concatenated and closed by
    :func:`~contactbench.geometry.mesh.as_watertight`, whose repair stages
    (merging duplicate vertices, fusing overlapping bodies) are recorded in
    ``mesh.metadata["repair"]``.
    """
    if geometry not in ("collision", "visual"):
        raise ValueError(f"geometry must be 'collision' or 'visual'; got {geometry!r}")
    elems = link.collisions if geometry == "collision" else link.visuals
    if not elems:
        return None
    parts = [geometry_mesh(g) for g in elems]
    mesh = parts[0] if len(parts) == 1 else trimesh.util.concatenate(parts)
    return as_watertight(mesh, name=f"{robot}:{link.name} {geometry} mesh")


def tree_from_urdf(source: str | Path | URDFRobot, *, root: str | None = None,
                   floating_base: bool = True, geometry: str = "collision",
                   name: str | None = None) -> KinematicTree:
    """A :class:`KinematicTree` of a URDF, or of the subtree below one of its links.

    Parameters
    ----------
    source
        A URDF path or text, or a parsed :class:`URDFRobot`.
    root
        The link that becomes link 0 (default: the URDF's root); links not
        below it are left out.
    floating_base
        Give the root a 6-DoF base pose in ``q``.
    geometry
        ``"collision"`` or ``"visual"``: which elements become :attr:`Link.mesh`.
    name
        The tree's name (default: the URDF's robot name).

    Notes
    -----
    Link 0 is the root, the other links keep the URDF's order, and the
    coordinates of ``q`` follow the URDF's joint order, so a tree written by
    :func:`write_urdf` reads back with the same indices.
    """
    robot = source if isinstance(source, URDFRobot) else parse_urdf(source)
    top = robot.root if root is None else robot.link(root).name
    by_parent: dict[str, list[URDFJoint]] = {}
    for j in robot.joints:
        by_parent.setdefault(j.parent, []).append(j)
    names, frontier, keep = [top], [top], set()
    while frontier:
        nxt = []
        for lk in frontier:
            for j in by_parent.get(lk, []):
                if j.child in names:
                    raise ValueError(f"URDF {robot.name!r}: link {j.child!r} is reached twice "
                                     "(a cycle or a link with two parents)")
                names.append(j.child)
                nxt.append(j.child)
                keep.add(j.name)
        frontier = nxt
    # The root first, then the URDF's own order, so write_urdf -> tree_from_urdf keeps indices.
    below = set(names)
    names = [top, *(lk.name for lk in robot.links if lk.name in below and lk.name != top)]
    index = {n: i for i, n in enumerate(names)}
    links = tuple(Link(n, link_mesh(robot.link(n), geometry=geometry, robot=robot.name))
                  for n in names)
    joints = tuple(
        Joint(j.name, "revolute" if j.kind == "continuous" else j.kind, index[j.parent],
              index[j.child], j.origin, j.axis if j.kind != "fixed" else np.zeros(3),
              j.lower, j.upper)
        for j in robot.joints if j.name in keep)
    return KinematicTree(links, joints, floating_base=floating_base,
                         name=robot.name if name is None else name)


# --------------------------------------------------------------------------- writing


def _num(x: float) -> str:
    return repr(float(x))


def _vec(v) -> str:
    return " ".join(_num(x) for x in v)


def _rpy(rot: np.ndarray) -> np.ndarray:
    return quat_to_euler(matrix_to_quat(rot, atol=1e-9))


def write_urdf(tree: KinematicTree, path: str | Path, *, density: float = 1000.0,
               effort: float = 100.0, velocity: float = 10.0) -> Path:
    """Write ``tree`` as a URDF with its link meshes as ``<link>.obj`` files in the same folder.

    Parameters
    ----------
    tree
        Its root link becomes the URDF's base link (a URDF has no floating
        joint: a simulator places the base, e.g. pybullet's
        ``resetBasePositionAndOrientation``).
    path
        Output ``.urdf`` file; its folder is created.
    density
        kg/m^3, for each link's mass, centre of mass and inertia (about the
        centre of mass, in the link axes; pybullet uses only the diagonal).
        Links without a mesh get 1 g and a tiny inertia.
    effort, velocity
        Written into every ``<limit>`` (N or N m, rad/s or m/s).

    Notes
    -----
    pybullet's base pose (``resetBasePositionAndOrientation``,
    ``getBasePositionAndOrientation``) is the base link's *inertial* frame,
    i.e. the link frame shifted to the centre of mass. Numbers are written
    as their shortest exact ``repr``.
    """
    path = Path(path)
    if path.suffix != ".urdf":
        raise ValueError(f"path must end in .urdf; got {str(path)!r}")
    if not (np.isfinite(density) and density > 0):
        raise ValueError(f"density must be a positive number of kg/m^3; got {density!r}")
    for name in [tree.name, *tree.link_names, *(j.name for j in tree.joints)]:
        if not _NAME_RE.match(name):
            raise ValueError(f"name {name!r} cannot be written as a file or URDF name; use "
                             "letters, digits, '_', '.' and '-'")
    path.parent.mkdir(parents=True, exist_ok=True)
    out = [f'<?xml version="1.0"?>\n<robot name="{tree.name}">']
    for link in tree.links:
        out.append(f'  <link name="{link.name}">')
        if link.mesh is not None:
            m = link.mesh.copy()
            m.density = density
            com, inertia, mass = m.center_mass, m.moment_inertia, m.mass
            m.export(path.parent / f"{link.name}.obj", file_type="obj", digits=12)
        else:
            com, inertia, mass = np.zeros(3), 1e-9 * np.eye(3), 1e-3
        i = inertia
        out.append(f'    <inertial><origin xyz="{_vec(com)}" rpy="0 0 0"/>'
                   f'<mass value="{_num(mass)}"/><inertia ixx="{_num(i[0, 0])}" '
                   f'ixy="{_num(i[0, 1])}" ixz="{_num(i[0, 2])}" iyy="{_num(i[1, 1])}" '
                   f'iyz="{_num(i[1, 2])}" izz="{_num(i[2, 2])}"/></inertial>')
        if link.mesh is not None:
            for tag in ("visual", "collision"):
                out.append(f'    <{tag}><origin xyz="0 0 0" rpy="0 0 0"/><geometry>'
                           f'<mesh filename="{link.name}.obj"/></geometry></{tag}>')
        out.append("  </link>")
    for j in tree.joints:
        kind = j.kind
        if kind == "revolute" and not (np.isfinite(j.lower) and np.isfinite(j.upper)):
            kind = "continuous"
        o = j.origin
        out.append(f'  <joint name="{j.name}" type="{kind}">')
        out.append(f'    <parent link="{tree.links[j.parent].name}"/>'
                   f'<child link="{tree.links[j.child].name}"/>')
        out.append(f'    <origin xyz="{_vec(o[:3, 3])}" rpy="{_vec(_rpy(o[:3, :3]))}"/>')
        if kind != "fixed":
            out.append(f'    <axis xyz="{_vec(j.axis)}"/>')
        if kind in ("revolute", "prismatic"):
            out.append(f'    <limit lower="{_num(j.lower)}" upper="{_num(j.upper)}" '
                       f'effort="{_num(effort)}" velocity="{_num(velocity)}"/>')
        out.append("  </joint>")
    out.append("</robot>\n")
    path.write_text("\n".join(out))
    return path


__all__ = [
    "GEOMETRY_KINDS",
    "ROUND_TOLERANCE_M",
    "URDFGeometry",
    "URDFJoint",
    "URDFLink",
    "URDFRobot",
    "geometry_mesh",
    "link_mesh",
    "parse_urdf",
    "round_segments",
    "tree_from_urdf",
    "write_urdf",
]
