"""Nominal banks as env providers: ``nominal="bank:PATH"`` or ``nominal="bank:NAME"``.

A bank is a ``"nominal"`` dataset. At reset the env samples c and c-hat
exactly as with ``nominal="online"`` (the provider is called after both
draws), the provider looks the pair up by its SHA-256
(:func:`~contactbench.datasets.schema.context_key`) and returns the stored
nominal. It then sets the env's generator to the state it had after the
online plan (recorded at generation), so the rng stream of a bank reset is
the online one whatever the planner drew. The nominal carries the recorded
provenance (planner, status, stats), so ``info`` is the online one too.

Keying by the contexts, not by the seed, means a wrong bank can never
hand out a nominal for another setup (another split, object subset or
perturbation gives other contexts). A reset whose contexts are not in the
bank raises ``ValueError`` saying which seeds the bank holds and how to
make one that covers the reset; it does not fall back to planning: a
silent fallback would hide a mis-configured bank behind seconds of
planning per reset, which is what a bank is there to avoid. A damaged
bank (a missing, unreadable or changed file, caught by the manifest's
checksums when the bank is loaded, data files included) raises
:class:`~contactbench.datasets.errors.DatasetCorrupt`, a ``ValueError``
naming the file and the ``contactbench dataset verify`` command to run;
a damaged named bank is reported, not regenerated over.

Named banks: ``"bank:default"`` is the env's own named bank, and
``"bank:<task>-v<N>-<split>-<perturbation>"`` (e.g. ``pivot-v0-train-narrow``)
names one explicitly. A named bank holds :data:`NAMED_BANK_EPISODES`
episodes from ``episode_seeds(0, N)`` (the seeds of ``contactbench eval
--seed 0``), is generated on first use, with a progress bar, into
``$CONTACTBENCH_HOME/banks/`` (default ``~/.cache/contactbench``), and
is keyed by the env's object subset (``geometries`` / ``objects``) too.
"""

from __future__ import annotations

import hashlib
import os
import re
import threading
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from contactbench.datasets.errors import DatasetCorrupt, DatasetError
from contactbench.datasets.reader import Dataset, load
from contactbench.datasets.schema import canonical_json, context_key, to_jsonable
from contactbench.envs.nominal import NominalTrajectory, Provenance
from contactbench.envs.registry import REGISTRY
from contactbench.paths import home

PREFIX = "bank:"
NAMED_BANK_EPISODES = 100
NAMED_BANK_SEED = 0
_NAME = re.compile(r"^(?P<task>[a-z0-9_]+)-v(?P<version>\d+)-(?P<split>train|test)-"
                   r"(?P<perturbation>none|narrow|wide)$")


def _env_id(env: Any) -> str:
    spec = getattr(env, "spec", None)
    if spec is not None:
        return spec.id
    cls = f"{type(env).__module__}:{type(env).__name__}"
    for entry in REGISTRY.values():
        if entry.entry_point == cls:
            return entry.id
    raise ValueError(f"{type(env).__name__} is not a registered contactbench env; a bank "
                     "needs one of " + ", ".join(sorted(REGISTRY)))


def _bank_kwargs(env: Any) -> dict[str, Any]:
    """The context-selecting kwargs of the env's TaskSpec that differ from the defaults."""
    out = {}
    for k in type(env).task.context_kwargs:
        if hasattr(env, k):
            out[k] = to_jsonable(getattr(env, k))
    defaults = type(env).__init__.__kwdefaults__ or {}
    return {k: v for k, v in out.items() if to_jsonable(defaults.get(k)) != v}


def named_bank_name(env: Any, name: str) -> str:
    """``"default"`` -> this env's bank name; other names are checked against the env."""
    env_id = _env_id(env)
    task, _, version = env_id.split("/", 1)[1].rpartition("-v")
    own = f"{task.lower()}-v{version}-{env.split}-{env.perturbation}"
    if name == "default":
        return own
    m = _NAME.match(name)
    if m is None:
        raise ValueError(f"nominal='bank:{name}': not a folder and not a bank name; pass "
                         "'bank:PATH' (a folder from `contactbench dataset generate`), "
                         f"'bank:default' or 'bank:{own}'")
    if name != own:
        raise ValueError(f"bank {name!r} is for another env, split or perturbation; this env "
                         f"({env_id}, split {env.split!r}, perturbation {env.perturbation!r}) "
                         f"uses 'bank:{own}' (or 'bank:default')")
    return name


def named_bank_dir(env: Any, name: str) -> Path:
    """The named bank's folder for ``env`` (suffixed when its object subset is not the default)."""
    kwargs = _bank_kwargs(env)
    suffix = ""
    if kwargs:
        suffix = "-" + hashlib.sha256(canonical_json(kwargs).encode()).hexdigest()[:10]
    return home() / "banks" / f"{named_bank_name(env, name)}{suffix}"


def ensure_named_bank(env: Any, name: str, workers: int | None = None) -> Path:
    """The named bank's folder, generated first (with a progress bar) when it is not finished."""
    from contactbench.datasets.generate import GenerateSpec, generate

    root = named_bank_dir(env, name)
    spec = GenerateSpec(env_id=_env_id(env), split=env.split, perturbation=env.perturbation,
                        episodes=NAMED_BANK_EPISODES, seed=NAMED_BANK_SEED,
                        env_kwargs=_bank_kwargs(env))
    try:
        load(root)
        return root
    except DatasetCorrupt:
        raise  # a damaged bank is the user's to look at, not to be written over
    except DatasetError:
        pass
    n = workers or max(1, min(NAMED_BANK_EPISODES, os.cpu_count() or 1))
    generate(spec, root, workers=n, progress=True)
    return root


_LOADED: dict[tuple[str, float], Dataset] = {}
_LOCK = threading.Lock()


def _load_cached(root: Path) -> Dataset:
    """One loaded index per bank folder and manifest time, shared by every env of a process."""
    from contactbench.datasets.schema import MANIFEST_PATH

    try:
        stamp = (root / MANIFEST_PATH).stat().st_mtime
    except OSError:
        stamp = -1.0
    key = (str(root.resolve()), stamp)
    with _LOCK:
        if key not in _LOADED:
            ds = load(root)
            ds.check()  # a bank is small and loaded once: hash its data files too
            _LOADED[key] = ds
        return _LOADED[key]


class BankProvider:
    """A nominal provider ``(env, context_hat, rng) -> NominalTrajectory`` backed by a bank.

    Parameters
    ----------
    source
        ``"bank:PATH"`` or ``"bank:NAME"`` (or the part after ``bank:``).
    """

    def __init__(self, source: str) -> None:
        self.source = source[len(PREFIX):] if source.startswith(PREFIX) else source
        if not self.source:
            raise ValueError("nominal='bank:' needs a path or a name, e.g. 'bank:./my_bank' "
                             "or 'bank:default'")
        self._dataset: Dataset | None = None

    def __repr__(self) -> str:
        return f"BankProvider({PREFIX + self.source!r})"

    def resolve(self, env: Any) -> Dataset:
        """Load (and for a named bank, first generate) the bank, checked against ``env``."""
        if self._dataset is None:
            path = Path(self.source).expanduser()
            if path.is_dir():
                root = path
            elif "/" in self.source or os.sep in self.source or self.source.startswith("."):
                raise ValueError(f"nominal bank folder {self.source!r} does not exist; pass "
                                 "a folder written by `contactbench dataset generate`, or "
                                 "'bank:default'")
            else:
                root = ensure_named_bank(env, self.source)
            try:
                ds = _load_cached(root)
            except DatasetCorrupt:
                raise  # its message names the file and the verify command
            except DatasetError as exc:
                raise ValueError(f"nominal='bank:{self.source}': {exc}") from None
            self._check(ds, env)
            self._dataset = ds
        return self._dataset

    def _check(self, ds: Dataset, env: Any) -> None:
        info = ds.info
        env_id = _env_id(env)
        where = f"nominal bank {info.root}"
        if info.kind != "nominal":
            raise ValueError(f"{where} holds rollouts, not nominals; generate a bank (no "
                             "--policy) with `contactbench dataset generate`")
        problems = []
        if info.env_id != env_id:
            problems.append(f"env {info.env_id} there, {env_id} here")
        if info.split != env.split:
            problems.append(f"split {info.split!r} there, {env.split!r} here")
        if info.perturbation != env.perturbation:
            problems.append(f"perturbation {info.perturbation!r} there, "
                            f"{env.perturbation!r} here")
        if info.contact_points != env.fcfg.contact_points:
            problems.append(f"{info.contact_points} contact points there, "
                            f"{env.fcfg.contact_points} here")
        if not np.isclose(1.0 / info.fps, env.dt, rtol=1e-9, atol=0.0):
            problems.append(f"control period {1.0 / info.fps} s there, {env.dt} s here")
        if problems:
            raise ValueError(f"{where} does not fit this env ({'; '.join(problems)}); "
                             "generate one with the same --env, --split and --perturbation")

    def __call__(self, env: Any, context_hat: Any, rng: np.random.Generator
                 ) -> NominalTrajectory:
        ds = self.resolve(env)
        key = context_key(env.context, context_hat)
        ep = ds.by_context_key.get(key)
        if ep is None:
            seeds = ds.seeds
            shown = ", ".join(map(str, seeds[:5])) + (", ..." if len(seeds) > 5 else "")
            gen = ds.info.generation.get("spec", {})
            raise ValueError(
                f"nominal bank {ds.info.root} has no nominal for this reset (seed "
                f"{getattr(env, 'np_random_seed', None)}, {env.split}, {env.perturbation}, "
                f"env kwargs {_bank_kwargs(env) or 'default'}): it holds {len(seeds)} "
                f"episodes, seeds {shown} (episode_seeds({gen.get('seed')}, "
                f"{gen.get('episodes')}), env kwargs {ds.info.env_kwargs or 'default'}). "
                "Reset with one of its seeds (contactbench.datasets.load(path).seeds), "
                "generate a bank that covers this seed with `contactbench dataset generate "
                f"--env {ds.info.env_id} --split {env.split} --perturbation "
                f"{env.perturbation} --episodes N --seed S --out DIR`, or pass "
                "nominal='online'")
        # Leave the generator where the online plan left it (see the module docstring).
        rng.bit_generator.state = ep.rng_state
        p = ep.planner
        return replace(ep.nominal(), provenance=Provenance(
            p.name, p.params, p.status, p.iterations, p.stats, p.time_s,
            source=f"bank {ds.info.root}"))


__all__ = ["NAMED_BANK_EPISODES", "BankProvider", "ensure_named_bank", "home",
           "named_bank_dir"]
