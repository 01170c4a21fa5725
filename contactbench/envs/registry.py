"""The one registration table of contactbench environments.

Every ``contactbench/*`` id is listed here, once, with the entry point of
its env class and of its family's :class:`~contactbench.envs.spec.TaskSpec`
(both ``module:name``, imported on first use, as Gymnasium resolves
``entry_point``). Importing :mod:`contactbench` registers them with
Gymnasium, so ``gym.make("contactbench/Insert-v0")`` works after ``import
contactbench`` (or directly as ``gym.make("contactbench:contactbench/Insert-v0")``).
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from types import MappingProxyType
from typing import Any

import gymnasium as gym

from contactbench.envs.spec import TaskSpec


def load_entry_point(entry_point: str) -> Any:
    """``"package.module:name"`` -> the object (ValueError naming the form otherwise)."""
    module, sep, name = entry_point.partition(":")
    if not sep or not module or not name:
        raise ValueError(f"an entry point is 'package.module:name'; got {entry_point!r}")
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"entry point {entry_point!r} cannot be loaded: {exc}") from exc


@cache
def _load_spec(entry_point: str) -> TaskSpec:
    spec = load_entry_point(entry_point)
    if not isinstance(spec, TaskSpec):
        raise ValueError(f"{entry_point} is a {type(spec).__name__}, not a TaskSpec")
    return spec


@dataclass(frozen=True)
class EnvEntry:
    """One registered environment.

    Attributes
    ----------
    id
        ``contactbench/<Task>-v<N>``.
    entry_point
        ``module:Class`` of the env, imported on first ``gym.make``.
    spec_entry_point
        ``module:NAME`` of the family's :class:`TaskSpec`, imported on first use.
    max_episode_steps
        Time limit, control steps.
    summary
        One line for ``contactbench envs`` and the README table.
    """

    id: str
    entry_point: str
    spec_entry_point: str
    max_episode_steps: int
    summary: str

    @property
    def task(self) -> TaskSpec:
        """The family's spec (what trainer, datasets, leaderboard and reproduce read)."""
        return _load_spec(self.spec_entry_point)


ENVS: tuple[EnvEntry, ...] = (
    EnvEntry(
        "contactbench/Insert-v0", "contactbench.envs.tasks.insert.env:InsertEnv",
        "contactbench.envs.tasks.insert.spec:SPEC", 300,
        "Insert a grasped IndustReal peg (round/square, 8-16 mm) into its socket; scripted "
        "nominal (thesis 7.4.1)"),
    EnvEntry(
        "contactbench/Pivot-v0", "contactbench.envs.tasks.pivot.env:PivotEnv",
        "contactbench.envs.tasks.pivot.spec:SPEC", 200,
        "Pivot a lying peg, box or bottle upright against a block; 2-D STOCS nominal "
        "(thesis 7.4.1)"),
)
_TABLE: dict[str, EnvEntry] = {e.id: e for e in ENVS}
REGISTRY: Mapping[str, EnvEntry] = MappingProxyType(_TABLE)
"""Every registered entry: the table above, plus any :func:`register` added (tests, plug-ins)."""


def entry(env_id: str) -> EnvEntry:
    """The registry entry of ``env_id``; ValueError listing the registered ids otherwise."""
    try:
        return REGISTRY[env_id]
    except (KeyError, TypeError):
        raise ValueError(f"unknown env id {env_id!r}; registered: {sorted(REGISTRY)}") from None


def task_spec(env_id: str) -> TaskSpec:
    """The :class:`TaskSpec` of a registered id."""
    return entry(env_id).task


def env_parameters(env_id: str) -> frozenset[str]:
    """Keyword arguments the env class of ``env_id`` accepts (its own and its bases')."""
    cls = load_entry_point(entry(env_id).entry_point)
    out: set[str] = set()
    for klass in cls.__mro__:
        init = klass.__dict__.get("__init__")
        if init is not None:
            out |= {p.name for p in inspect.signature(init).parameters.values()
                    if p.kind is p.KEYWORD_ONLY}
    return frozenset(out)


def check_env_kwargs(env_id: str, kwargs: Mapping[str, Any],
                     reserved: Mapping[str, str] | None = None) -> None:
    """ValueError unless every key of ``kwargs`` is an argument ``env_id`` takes.

    ``reserved`` maps the arguments the caller sets itself to what to pass
    instead (e.g. ``{"split": "--split"}``); they are refused too.
    """
    bad = [k for k in kwargs if k in (reserved or {})]
    if bad:
        instead = ", ".join(sorted({reserved[k] for k in bad}))
        raise ValueError(f"env kwargs {bad} are set for you; use {instead} instead")
    known = env_parameters(env_id)
    unknown = [k for k in kwargs if k not in known]
    if unknown:
        raise ValueError(f"{env_id} takes no keyword arguments {unknown}; it takes "
                         f"{sorted(known - set(reserved or {}))}")


def register(e: EnvEntry) -> None:
    """Add an entry to :data:`REGISTRY` and Gymnasium (idempotent for the same entry)."""
    if _TABLE.setdefault(e.id, e) != e:
        raise ValueError(f"{e.id} is already registered with another entry; bump its version")
    if e.id not in gym.registry:
        gym.register(id=e.id, entry_point=e.entry_point, max_episode_steps=e.max_episode_steps)


def register_all() -> None:
    """Register every entry of the table with Gymnasium (idempotent)."""
    for e in ENVS:
        register(e)


__all__ = ["ENVS", "REGISTRY", "EnvEntry", "check_env_kwargs", "entry", "env_parameters",
           "load_entry_point", "register", "register_all", "task_spec"]
