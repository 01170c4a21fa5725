"""The Policy protocol, and how a policy is named on the command line.

Evaluation (:mod:`contactbench.evaluation`), dataset rollouts and the
leaderboard depend only on :class:`Policy`. A policy says which observation
preset and action mode its env must be made with, so ``eval`` builds the env
the policy was trained on.

A policy *package* is a directory holding ``policy.json``::

    {"entry_point": "module:function", "obs_features": "pcip",
     "action_mode": "residual"}

``entry_point`` is imported (a ``file.py:function`` path relative to the
directory works too) and called with the directory; it returns a
:class:`Policy`. Checkpoints written by ``contactbench train`` are packages
of this kind, so a trained policy and a submitted one load the same way.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Protocol, runtime_checkable

import numpy as np

from contactbench.envs.base import ACTION_MODES, FEATURE_PRESETS
from contactbench.typed import load_dataclass

MANIFEST = "policy.json"

# An older run directory's policy.json may name an entry point that moved.
_MOVED_ENTRY_POINTS = {
    "contactbench.policies.ppo:load_trained": "contactbench.policies.runner:load_trained",
}


@runtime_checkable
class Policy(Protocol):
    """What evaluation needs of a policy.

    Attributes
    ----------
    name
        A short label for scorecards and results files.
    obs_features
        The observation preset the env is made with (``"rl"``, ``"pcip"``, ...).
    action_mode
        ``"residual"`` (added to the nominal command) or ``"absolute"``.
    """

    name: str
    obs_features: str
    action_mode: str

    def reset(self) -> None:
        """Called at every episode start (clears recurrent state)."""

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """One observation (the env's Dict) -> one action (6,), in [-1, 1]."""


@dataclass
class OpenLoopPolicy:
    """Section 7.4.5's open loop: issue the nominal's planned command, nothing more.

    A zero residual on the ``residual`` action mode is exactly the planned
    command twist.
    """

    name: str = "open-loop"
    obs_features: str = "rl"
    action_mode: str = "residual"

    def reset(self) -> None:
        pass

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        return np.zeros(6, dtype=np.float32)


Preset = Literal[tuple(FEATURE_PRESETS)]
ActionMode = Literal[ACTION_MODES]


@dataclass(frozen=True)
class _ManifestFile:
    """``policy.json`` as written: ``entry_point`` is required, the rest has defaults."""

    entry_point: str
    obs_features: Preset = "pcip"
    action_mode: ActionMode = "residual"
    name: str | None = None


@dataclass(frozen=True)
class PolicyManifest:
    """The parsed ``policy.json`` of a policy package."""

    entry_point: str
    obs_features: str
    action_mode: str
    name: str

    @classmethod
    def read(cls, directory: Path) -> PolicyManifest:
        path = directory / MANIFEST
        if not path.is_file():
            raise ValueError(f"{directory} is not a policy package: it has no {MANIFEST} "
                             "(pass 'open-loop' or a directory written by `contactbench train`)")
        try:
            raw = json.loads(path.read_text())
        except json.JSONDecodeError as e:
            raise ValueError(f"{path} is not valid JSON: {e}") from None
        if not isinstance(raw, dict):
            raise ValueError(f"{path} must be a JSON object with a string 'entry_point' "
                             "('module:function' or 'file.py:function')")
        m = load_dataclass(_ManifestFile, raw, where=str(path))
        entry = _MOVED_ENTRY_POINTS.get(m.entry_point, m.entry_point)
        return cls(entry, m.obs_features, m.action_mode, m.name or directory.name)


def _import_entry(entry_point: str, directory: Path):
    target, sep, attr = entry_point.rpartition(":")
    if not sep or not target or not attr:
        raise ValueError(f"entry_point must look like 'module:function' or 'file.py:function'; "
                         f"got {entry_point!r}")
    if target.endswith(".py"):
        path = (directory / target).resolve()
        if directory.resolve() not in path.parents:
            raise ValueError(f"entry_point file {target!r} must lie inside {directory}")
        name = f"_contactbench_policy_{abs(hash(path))}"
        spec = importlib.util.spec_from_file_location(name, path)
        if spec is None or spec.loader is None:
            raise ValueError(f"cannot import {path}")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    else:
        module = importlib.import_module(target)
    fn = getattr(module, attr, None)
    if fn is None:
        raise ValueError(f"{target} has no attribute {attr!r} (entry_point {entry_point!r})")
    return fn


def load_policy(spec: str | Path) -> Policy:
    """``"open-loop"`` or a policy-package directory -> a :class:`Policy`.

    Raises
    ------
    ValueError
        With what to pass instead, for an unknown name, a directory without
        a manifest, or an entry point that does not return a Policy.
    """
    if str(spec) == "open-loop":
        return OpenLoopPolicy()
    directory = Path(spec)
    if not directory.is_dir():
        raise ValueError(f"policy must be 'open-loop' or a policy-package directory; "
                         f"{str(spec)!r} is neither")
    manifest = PolicyManifest.read(directory)
    policy = _import_entry(manifest.entry_point, directory)(directory)
    for attr in ("reset", "act"):
        if not callable(getattr(policy, attr, None)):
            raise ValueError(f"{manifest.entry_point} returned {type(policy).__name__}, which "
                             f"has no {attr}(); it must implement contactbench.policies.Policy")
    # The manifest is the authority on how the env is built.
    for attr, value in (("obs_features", manifest.obs_features),
                        ("action_mode", manifest.action_mode), ("name", manifest.name)):
        if getattr(policy, attr, None) is None:
            try:
                setattr(policy, attr, value)
            except AttributeError:
                pass
    return policy


__all__ = ["MANIFEST", "OpenLoopPolicy", "Policy", "PolicyManifest", "load_policy"]
