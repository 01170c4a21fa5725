"""Named meshes: procedural assets, pybullet_data meshes and the STOCS-3D scans.

Every mesh returned here is a :class:`trimesh.Trimesh` in metres, watertight,
with outward normals (``mesh.volume > 0``), and has passed through
:func:`contactbench.geometry.mesh.as_watertight`; except that with
``get_mesh(..., allow_open=True)`` an imported environment scan no exact
stage closes comes back open (``metadata["repair"] == "open"``, see
:func:`contactbench.geometry.mesh.as_surface`), for its SDF only.

Names understood by :func:`get_mesh`, tried in this order:

``<asset>``
    A procedural asset from :data:`ASSETS` (``list_assets()`` lists them).
    Built on first use, cached in memory, returned as a copy.
``pybullet:<name>``
    A mesh shipped in ``pybullet_data`` (see :data:`PYBULLET_MESHES`), scaled
    as its URDF scales it and kept in pybullet's frame.
``stocs3d:<name>``
    A mesh of the STOCS-3D experiments (``zmccmzty/STOCS-3D``), read at run
    time from ``assets_dir`` or ``$CONTACTBENCH_ASSETS_DIR`` and placed with
    the scale / map of the STOCS-3D task configurations (see
    :data:`STOCS3D_MESHES`). Nothing of it is stored in this package.
anything else
    A path to a mesh file, delegated to :func:`~contactbench.geometry.mesh.load_mesh`.

Imported meshes (``pybullet:``, ``stocs3d:``, files) go through the full
repair pipeline of :func:`contactbench.geometry.mesh.as_watertight` (its module
docstring lists the stages), which records what it did in
``mesh.metadata["repair"]``; procedural assets are closed by construction and
are only checked (``repair=False``), so a builder bug raises.

Frames
------
Manipulands, pegs, sockets and free-standing fixtures (shelf, plate rack):
origin at the centre of the bottom face, +z up. Support surfaces (plane,
curved_surface, uneven_terrain, tilted_hole): top surface at z = 0 (about z = 0
for the terrain), centred in x and y.

Modules
-------
``_registry``   :class:`AssetSpec`, the :data:`ASSETS` registry, :func:`get_mesh`
``external``    imported meshes: :data:`PYBULLET_MESHES`, :data:`STOCS3D_MESHES`
``shapes``      generic solids: box, cylinder, holed block, height field, extrusion
``industreal``  IndustReal pegs and sockets and their dimension table
``household``   bottle, cup, carton, bin
``fixtures``    support slabs, terrains, tilted hole, shelf, plate rack
``stocs``       procedural stand-ins for the STOCS meshes and 2-D scenes
``_build``      construction helpers shared by the builders
"""

from __future__ import annotations

from contactbench.geometry.assets import fixtures, grasp, household, industreal, shapes, stocs
from contactbench.geometry.assets._build import FACET_TOLERANCE_M
from contactbench.geometry.assets._registry import (
    ASSETS,
    KINDS,
    AssetSpec,
    asset_spec,
    get_mesh,
    list_assets,
)
from contactbench.geometry.assets.external import (
    ASSETS_DIR_ENV,
    PYBULLET_MESHES,
    STOCS3D_MESHES,
    MeshSource,
)
from contactbench.geometry.assets.fixtures import make_plate_rack, make_shelf
from contactbench.geometry.assets.household import make_bin, make_bottle, make_carton, make_cup
from contactbench.geometry.assets.industreal import (
    INDUSTREAL,
    PEG_KINDS,
    PEG_SIZES_MM,
    SOCKET_WALL_M,
    PegHoleDims,
    make_peg,
    make_socket,
    peg_dims,
)
from contactbench.geometry.assets.shapes import (
    fractal_heights,
    make_box,
    make_cylinder,
    make_extrusion,
    make_heightfield,
    make_holed_block,
)
from contactbench.geometry.assets.stocs import (
    make_basket,
    make_dish,
    make_hand_tool,
    make_koala,
    make_pill_bottle,
    make_pillow,
    make_shoe,
    make_sofa,
    tilted_slot_profile,
)

# One fixed order, so iterating ASSETS does not depend on import order.
ASSETS.update({s.name: s for s in (*industreal.SPECS, *shapes.SPECS, *household.SPECS,
                                   *fixtures.SPECS, *stocs.SPECS, *grasp.SPECS)})

__all__ = [
    "ASSETS",
    "ASSETS_DIR_ENV",
    "FACET_TOLERANCE_M",
    "INDUSTREAL",
    "KINDS",
    "PEG_KINDS",
    "PEG_SIZES_MM",
    "PYBULLET_MESHES",
    "SOCKET_WALL_M",
    "STOCS3D_MESHES",
    "AssetSpec",
    "MeshSource",
    "PegHoleDims",
    "asset_spec",
    "fractal_heights",
    "get_mesh",
    "list_assets",
    "make_basket",
    "make_bin",
    "make_bottle",
    "make_box",
    "make_carton",
    "make_cup",
    "make_cylinder",
    "make_dish",
    "make_extrusion",
    "make_hand_tool",
    "make_heightfield",
    "make_holed_block",
    "make_koala",
    "make_peg",
    "make_pill_bottle",
    "make_pillow",
    "make_plate_rack",
    "make_shelf",
    "make_shoe",
    "make_socket",
    "make_sofa",
    "peg_dims",
    "tilted_slot_profile",
]
