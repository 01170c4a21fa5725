"""The baselines of thesis section 7.4.5 as observation presets and action modes (Table 7.3)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType


@dataclass(frozen=True)
class Method:
    """A baseline: its Table 7.3 feature preset and its action mode.

    Attributes
    ----------
    name
        The name ``contactbench train --method`` takes.
    obs_features
        The env's ``obs_features`` preset.
    action_mode
        ``"absolute"`` or ``"residual"`` (added to the nominal command).
    """

    name: str
    obs_features: str
    action_mode: str


METHODS: Mapping[str, Method] = MappingProxyType({
    m.name: m for m in (
        Method("rl", "rl", "absolute"),
        Method("rrl", "rrl", "residual"),
        Method("pcip", "pcip", "residual"),
        Method("pcip-np", "pcip_np", "residual"),
        Method("pcip-nc", "pcip_nc", "residual"),
        Method("pcip-nw", "pcip_nw", "residual"),
    )
})

__all__ = ["METHODS", "Method"]
