"""Nominal providers: where an episode's nominal trajectory comes from.

A provider is a callable ``(env, context_hat, rng) -> NominalTrajectory``
(:class:`NominalProvider`). The env's ``nominal`` kwarg names one:
``"online"`` plans at reset with the task's planner; ``"<scheme>:<arg>"``
loads the provider registered for ``scheme`` from its entry point and calls
it with ``arg`` (``"bank:PATH"`` or ``"bank:NAME"``, the nominal banks of
:mod:`contactbench.datasets.bank`), the way Gymnasium resolves an env's
``entry_point``; a callable is used as it is. Plug-ins add schemes with
:func:`register_provider` or an ``importlib.metadata`` entry point in the
``contactbench.nominal_providers`` group.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib.metadata import entry_points
from typing import Any, Protocol, runtime_checkable

import numpy as np

from contactbench.envs.nominal import NominalTrajectory
from contactbench.envs.registry import load_entry_point

ENTRY_POINT_GROUP = "contactbench.nominal_providers"


@runtime_checkable
class NominalProvider(Protocol):
    """Makes the nominal of one reset, planned for the observed context ``context_hat``.

    It may draw from ``rng`` (the env's generator); a provider that stands in
    for the online planner leaves ``rng`` where the planner would have.
    """

    def __call__(self, env: Any, context_hat: Any, rng: np.random.Generator
                 ) -> NominalTrajectory: ...


class OnlineProvider:
    """Plan at reset with the task's own planner (``env.plan_nominal``)."""

    def __call__(self, env: Any, context_hat: Any, rng: np.random.Generator
                 ) -> NominalTrajectory:
        return env.plan_nominal(context_hat, rng)

    def __repr__(self) -> str:
        return "OnlineProvider()"


# scheme -> "module:factory"; the factory takes the text after "scheme:".
_SCHEMES: dict[str, str] = {"bank": "contactbench.datasets.bank:BankProvider"}


def register_provider(scheme: str, entry_point: str) -> None:
    """Make ``nominal="<scheme>:<arg>"`` call ``entry_point``'s factory with ``arg``."""
    if not scheme.isidentifier() or scheme == "online":
        raise ValueError(f"a provider scheme is an identifier other than 'online'; got "
                         f"{scheme!r}")
    if _SCHEMES.get(scheme, entry_point) != entry_point:
        raise ValueError(f"provider scheme {scheme!r} is already registered as "
                         f"{_SCHEMES[scheme]}")
    _SCHEMES[scheme] = entry_point


def schemes() -> dict[str, str]:
    """Every known scheme -> entry point (the table, then installed plug-ins)."""
    out = dict(_SCHEMES)
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        out.setdefault(ep.name, ep.value)
    return out


def make_provider(nominal: str | Callable[..., NominalTrajectory]) -> NominalProvider:
    """The provider the ``nominal`` kwarg names (see the module docstring).

    Raises
    ------
    ValueError
        For anything else, naming the accepted forms.
    """
    if callable(nominal):
        return nominal
    if nominal == "online":
        return OnlineProvider()
    scheme, sep, arg = nominal.partition(":") if isinstance(nominal, str) else ("", "", "")
    # The built-in table first: the installed plug-ins are read only for other schemes.
    known = _SCHEMES if scheme in _SCHEMES else schemes()
    if not sep or scheme not in known:
        raise ValueError(
            "nominal must be 'online', 'bank:PATH', 'bank:NAME', '<scheme>:<arg>' for a "
            f"registered scheme ({', '.join(sorted(schemes()))}) or a callable (env, "
            f"context_hat, rng) -> NominalTrajectory; got {nominal!r}")
    return load_entry_point(known[scheme])(arg)


__all__ = ["ENTRY_POINT_GROUP", "NominalProvider", "OnlineProvider", "make_provider",
           "register_provider", "schemes"]
