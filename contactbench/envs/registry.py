"""The one registration table of contactbench environments.

Every ``contactbench/*`` id is listed here, once; importing
:mod:`contactbench` registers them with Gymnasium, so
``gym.make("contactbench/Insert-v0")`` works after ``import contactbench``
(or directly as ``gym.make("contactbench:contactbench/Insert-v0")``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import gymnasium as gym


@dataclass(frozen=True)
class EnvEntry:
    """One registered environment.

    Attributes
    ----------
    id
        ``contactbench/<Task>-v<N>``.
    entry_point
        ``module:Class``, imported on first ``gym.make``.
    max_episode_steps
        Time limit, control steps.
    summary
        One line for ``contactbench envs`` and the README table.
    kwargs
        Defaults passed to the class.
    smoke_kwargs
        Extra kwargs for a quick instance in the shared test harness (e.g.
        one object of several), so every id gets the same checks in CI time.
    """

    id: str
    entry_point: str
    max_episode_steps: int
    summary: str
    kwargs: Mapping[str, object] = field(default_factory=dict)
    smoke_kwargs: Mapping[str, object] = field(default_factory=dict)


ENVS: tuple[EnvEntry, ...] = (
    EnvEntry(
        "contactbench/Insert-v0", "contactbench.envs.tasks.insert:InsertEnv", 300,
        "Insert a grasped IndustReal peg (round/square, 8-16 mm) into its socket; scripted "
        "nominal (thesis 7.4.1)", smoke_kwargs={"geometries": ("rect_12", "round_8")}),
    EnvEntry(
        "contactbench/Pivot-v0", "contactbench.envs.tasks.pivot:PivotEnv", 200,
        "Pivot a lying peg, box or bottle upright against a block; 2-D STOCS nominal "
        "(thesis 7.4.1)", smoke_kwargs={"objects": ("peg",)}),
)
REGISTRY: Mapping[str, EnvEntry] = MappingProxyType({e.id: e for e in ENVS})


def register_all() -> None:
    """Register every entry with Gymnasium (idempotent)."""
    for e in ENVS:
        if e.id not in gym.registry:
            gym.register(id=e.id, entry_point=e.entry_point,
                         max_episode_steps=e.max_episode_steps, kwargs=dict(e.kwargs))


__all__ = ["ENVS", "REGISTRY", "EnvEntry", "register_all"]
