"""The evaluation protocol of the leaderboard: conditions, public and hidden seeds.

A protocol fixes, per env id, everything a score depends on apart from the
policy: the conditions (in-distribution ``train`` / out-of-distribution
``test`` contexts, thesis Table 7.4, times the sensing perturbations
``none`` / ``narrow`` / ``wide``, Table 7.5), the episodes per condition,
the env keyword arguments, the public development seeds and the hidden
evaluation seeds. Every stored score records the protocol version it was
scored under, and entries of different versions are never ranked together.

Public development seeds are what a self-reported submission is run on; they
are the seeds ``contactbench eval --seed <dev_seed> --episodes <n>`` uses,
so the protocol's ``eval`` command lines reproduce them exactly. Hidden
evaluation seeds are derived from a secret that only the leaderboard store
holds (HMAC-SHA256), so a submitter cannot tune on them; only verified
entries are scored on them.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import shlex
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from contactbench.envs.context import PERTURBATIONS, SPLITS
from contactbench.envs.registry import ENVS
from contactbench.evaluation import episode_seeds

#: Seeds are 31-bit, as :func:`contactbench.evaluation.episode_seeds` makes them.
SEED_MODULUS = 2**31 - 1


@dataclass(frozen=True)
class Condition:
    """One evaluation condition: a context split and a perturbation level.

    Attributes
    ----------
    split
        ``"train"`` (in-distribution, ID) or ``"test"`` (out-of-distribution, OOD).
    perturbation
        ``"none"``, ``"narrow"`` or ``"wide"``.
    """

    split: str
    perturbation: str

    @property
    def key(self) -> str:
        """``"train/none"``: the stable name used in stored scores and the API."""
        return f"{self.split}/{self.perturbation}"

    @property
    def label(self) -> str:
        """``"ID none"``: the name shown on the page."""
        return f"{'ID' if self.split == 'train' else 'OOD'} {self.perturbation}"


#: The six conditions, in display order.
CONDITIONS: tuple[Condition, ...] = tuple(Condition(s, p) for s in SPLITS for p in PERTURBATIONS)


def _freeze(kwargs: Mapping[str, Any]) -> Mapping[str, Any]:
    return MappingProxyType({k: tuple(v) if isinstance(v, list) else v
                             for k, v in kwargs.items()})


@dataclass(frozen=True)
class EnvProtocol:
    """What the protocol fixes for one env id.

    Attributes
    ----------
    env_id
        A registered id, e.g. ``"contactbench/Insert-v0"``.
    episodes_per_condition
        Episodes per condition and training seed.
    dev_seed
        The public ``--seed`` the development episode seeds derive from.
    env_kwargs
        Keyword arguments the env is made with, besides split, perturbation,
        observation preset and action mode (empty: the full task).
    verify_time_limit_s
        Wall-clock budget of one verification (all conditions).
    """

    env_id: str
    episodes_per_condition: int
    dev_seed: int = 0
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    verify_time_limit_s: float = 3600.0

    def __post_init__(self) -> None:
        if self.episodes_per_condition < 1:
            raise ValueError(f"episodes_per_condition must be >= 1; got "
                             f"{self.episodes_per_condition}")
        object.__setattr__(self, "env_kwargs", _freeze(self.env_kwargs))

    def plain_env_kwargs(self) -> dict[str, Any]:
        """``env_kwargs`` with tuples as lists, as JSON and ``--env-kwargs`` carry them."""
        return {a: list(v) if isinstance(v, tuple) else v for a, v in self.env_kwargs.items()}

    def env_kwargs_json(self) -> str:
        """The ``--env-kwargs`` argument of this env's ``contactbench eval`` commands."""
        return json.dumps(self.plain_env_kwargs(), sort_keys=True, separators=(",", ":"))

    def dev_seeds(self) -> list[int]:
        """The public development episode seeds (the same for every condition)."""
        return episode_seeds(self.dev_seed, self.episodes_per_condition)


@dataclass(frozen=True)
class Protocol:
    """A versioned evaluation protocol.

    Attributes
    ----------
    version
        The identifier stored with every score, e.g. ``"1"``.
    description
        One line for the page.
    envs
        Per-env settings, keyed by env id.
    conditions
        The conditions every entry is scored on.
    """

    version: str
    description: str
    envs: Mapping[str, EnvProtocol]
    conditions: tuple[Condition, ...] = CONDITIONS

    def env(self, env_id: str) -> EnvProtocol:
        """The settings of ``env_id``; ``ValueError`` naming the known ids otherwise."""
        try:
            return self.envs[env_id]
        except (KeyError, TypeError):
            raise ValueError(f"unknown env id {env_id!r} for protocol {self.version}; "
                             f"pass one of {sorted(self.envs)}") from None

    def condition(self, key: str) -> Condition:
        for c in self.conditions:
            if c.key == key:
                return c
        raise ValueError(f"unknown condition {key!r}; pass one of "
                         f"{[c.key for c in self.conditions]}")

    def hidden_seeds(self, secret: bytes, env_id: str, condition: Condition) -> list[int]:
        """The hidden evaluation seeds of one condition (distinct, 31-bit).

        ``HMAC-SHA256(secret, "<version>/<env_id>/<condition>/<i>")`` for
        ``i = 0, 1, ...``; without the secret they cannot be predicted, and a
        new protocol version draws new ones.
        """
        if len(secret) < 16:
            raise ValueError("the hidden-seed secret must be at least 16 bytes")
        n = self.env(env_id).episodes_per_condition
        out: list[int] = []
        i = 0
        while len(out) < n:
            msg = f"{self.version}/{env_id}/{condition.key}/{i}".encode()
            digest = hmac.new(secret, msg, hashlib.sha256).digest()
            s = int.from_bytes(digest[:8], "big") % SEED_MODULUS
            if s not in out:
                out.append(s)
            i += 1
        return out

    def eval_commands(self, env_id: str) -> list[str]:
        """The ``contactbench eval`` command lines that produce a conforming self-report."""
        e = self.env(env_id)
        kwargs = f" --env-kwargs {shlex.quote(e.env_kwargs_json())}" if e.env_kwargs else ""
        return [f"contactbench eval --env {env_id} --policy POLICY --split {c.split} "
                f"--perturbation {c.perturbation} --episodes {e.episodes_per_condition} "
                f"--seed {e.dev_seed}{kwargs} --out {c.split}-{c.perturbation}.json"
                for c in self.conditions]

    def public(self) -> dict[str, Any]:
        """The protocol as published by ``GET /api/protocols`` (no secret, no hidden seeds)."""
        return {"version": self.version, "description": self.description,
                "conditions": [{"key": c.key, "split": c.split, "perturbation": c.perturbation,
                                "label": c.label} for c in self.conditions],
                "envs": {k: {"episodes_per_condition": e.episodes_per_condition,
                             "dev_seed": e.dev_seed, "dev_seeds": e.dev_seeds(),
                             "env_kwargs": e.plain_env_kwargs()}
                         for k, e in self.envs.items()}}


def _envs(smoke: bool) -> Mapping[str, EnvProtocol]:
    """One entry per shipped env id, sized by its family's ProtocolSpec."""
    out = {}
    for e in ENVS:
        p = e.task.protocol
        out[e.id] = (EnvProtocol(e.id, 1, env_kwargs=p.smoke_kwargs,
                                 verify_time_limit_s=p.smoke_time_limit_s) if smoke
                     else EnvProtocol(e.id, p.episodes_per_condition))
    return MappingProxyType(out)


_STANDARD_ENVS = _envs(smoke=False)
_SIZES = "/".join(sorted({str(e.episodes_per_condition) for e in _STANDARD_ENVS.values()}))

#: The leaderboard's protocol: each family's episodes per condition (50 for the thesis' tasks).
STANDARD = Protocol(
    version="1",
    description=f"6 conditions (ID/OOD x none/narrow/wide), {_SIZES} episodes each, full task",
    envs=_STANDARD_ENVS,
)

#: A tiny protocol for tests and demos: one episode per condition, one variant
#: (each family's smoke kwargs), so a verification takes seconds. Its scores are
#: ranked only against each other (the version differs).
SMOKE = Protocol(
    version="smoke-1",
    description="smoke test: 6 conditions, 1 episode each, one variant",
    envs=_envs(smoke=True),
)

PROTOCOLS: Mapping[str, Protocol] = MappingProxyType({p.version: p for p in (STANDARD, SMOKE)})


def get_protocol(version: str) -> Protocol:
    """The protocol of ``version``; ``ValueError`` naming the known versions otherwise."""
    try:
        return PROTOCOLS[version]
    except (KeyError, TypeError):
        raise ValueError(f"unknown protocol version {version!r}; pass one of "
                         f"{sorted(PROTOCOLS)}") from None


__all__ = ["CONDITIONS", "PROTOCOLS", "SMOKE", "STANDARD", "Condition", "EnvProtocol",
           "Protocol", "get_protocol"]
