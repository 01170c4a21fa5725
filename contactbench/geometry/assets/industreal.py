"""IndustReal pegs and sockets (Tang, Lin et al. 2023): dimension table and builders."""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import trimesh

from contactbench.geometry.assets._build import (
    _SECTIONS,
    _check_positive,
    _finish,
    _polygon,
    _prism,
)
from contactbench.geometry.assets._registry import AssetSpec
from contactbench.geometry.assets.shapes import make_holed_block

__all__ = ["INDUSTREAL", "PEG_KINDS", "PEG_SIZES_MM", "SOCKET_WALL_M", "SPECS", "PegHoleDims",
           "make_peg", "make_socket", "peg_dims"]

PEG_KINDS = _SECTIONS  # the two cross-sections _polygon builds
PEG_SIZES_MM = (8, 12, 16)
SOCKET_WALL_M = 0.010


@dataclass(frozen=True)
class PegHoleDims:
    """Dimensions of one IndustReal peg and its socket (Tang, Lin et al. 2023).

    Attributes
    ----------
    kind
        ``"round"`` (circular cross-section) or ``"rect"`` (square cross-section).
    size_mm
        Nominal size: 8, 12 or 16.
    peg_size_m
        Peg diameter (round) or width (rect), m.
    hole_size_m
        Hole diameter or width, m.
    peg_length_m, hole_height_m, hole_depth_m
        Peg length (50 mm), socket height (28 mm), hole depth from the socket
        top (23 mm), m.
    clearance_m
        Diametral clearance ``hole_size_m - peg_size_m``, m (computed). The
        published table rounds the rectangular ones to 0.01 mm (0.18 listed
        for 0.1804).
    """

    kind: str
    size_mm: int
    peg_size_m: float
    hole_size_m: float
    peg_length_m: float = 0.050
    hole_height_m: float = 0.028
    hole_depth_m: float = 0.023
    clearance_m: float = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "clearance_m", self.hole_size_m - self.peg_size_m)

    @property
    def name(self) -> str:
        """Table key, e.g. ``"round_8"``."""
        return f"{self.kind}_{self.size_mm}"

    @property
    def hole_bottom_z_m(self) -> float:
        """Height of the hole floor above the socket's bottom face, m (5 mm)."""
        return self.hole_height_m - self.hole_depth_m


INDUSTREAL: Mapping[str, PegHoleDims] = MappingProxyType({
    d.name: d for d in (
        PegHoleDims("round", 8, 7.986e-3, 8.1e-3),
        PegHoleDims("round", 12, 11.983e-3, 12.2e-3),
        PegHoleDims("round", 16, 15.983e-3, 16.5e-3),
        PegHoleDims("rect", 8, 7.964e-3, 8.1444e-3),
        PegHoleDims("rect", 12, 11.957e-3, 12.1778e-3),
        PegHoleDims("rect", 16, 15.957e-3, 16.2182e-3),
    )
})


def peg_dims(kind: str, size_mm: int) -> PegHoleDims:
    """Look up the IndustReal dimensions of one peg type.

    Parameters
    ----------
    kind
        ``"round"`` or ``"rect"``.
    size_mm
        8, 12 or 16.
    """
    key = f"{kind}_{size_mm}"
    if key not in INDUSTREAL:
        raise ValueError(f"no IndustReal peg {kind!r} of {size_mm!r} mm; pass kind in "
                         f"{PEG_KINDS} and size_mm in {PEG_SIZES_MM}")
    return INDUSTREAL[key]


def make_peg(kind: str, size_mm: int) -> trimesh.Trimesh:
    """IndustReal peg with the exact dimensions of :data:`INDUSTREAL`.

    Parameters
    ----------
    kind
        ``"round"`` (cylinder) or ``"rect"`` (square cross-section).
    size_mm
        8, 12 or 16.

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre of the bottom face, +z along the peg axis;
        z in [0, 0.05] m. A round peg's facets lie within
        :data:`FACET_TOLERANCE_M` inside its nominal radius.
    """
    d = peg_dims(kind, size_mm)
    return _finish(_prism(_polygon(kind, d.peg_size_m), 0.0, d.peg_length_m), f"peg_{d.name}")


def make_socket(kind: str, size_mm: int, *, wall_m: float = SOCKET_WALL_M) -> trimesh.Trimesh:
    """IndustReal socket: a square block 28 mm high with a hole 23 mm deep.

    Parameters
    ----------
    kind
        ``"round"`` or ``"rect"``.
    size_mm
        8, 12 or 16.
    wall_m
        Wall thickness around the hole; the footprint is square, of side
        ``hole_size + 2 * wall_m`` (our choice: IndustReal's outer shape is
        not in the table).

    Returns
    -------
    trimesh.Trimesh
        Origin at the centre of the bottom face, hole open at the top along
        +z, its floor at z = 5 mm.
    """
    d = peg_dims(kind, size_mm)
    _check_positive("wall_m", wall_m)
    side = d.hole_size_m + 2 * wall_m
    mesh = make_holed_block((side, side), d.hole_height_m, kind, d.hole_size_m, d.hole_depth_m)
    return _finish(mesh, f"socket_{d.name}")


def _pegs_and_sockets() -> list[AssetSpec]:
    out = []
    for d in INDUSTREAL.values():
        shape = "diameter" if d.kind == "round" else "width"
        out.append(AssetSpec(
            f"peg_{d.name}", "peg",
            f"IndustReal {d.kind} {d.size_mm} mm peg: {shape} {d.peg_size_m * 1e3:g} mm, "
            "50 mm long; origin at the bottom face centre, +z along the axis",
            functools.partial(make_peg, d.kind, d.size_mm)))
        out.append(AssetSpec(
            f"socket_{d.name}", "socket",
            f"IndustReal {d.kind} {d.size_mm} mm socket: hole {shape} "
            f"{d.hole_size_m * 1e3:g} mm, 23 mm deep in a block 28 mm high with 10 mm "
            "walls; origin at the bottom face centre, hole along +z",
            functools.partial(make_socket, d.kind, d.size_mm)))
    return out


SPECS: tuple[AssetSpec, ...] = tuple(_pegs_and_sockets())
