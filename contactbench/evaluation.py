"""Score a :class:`~contactbench.policies.Policy` on an env: ``contactbench eval``.

The results file is the unit every later layer trusts: leaderboard
submissions, the reproduce tables and the demo scorecard all read it. Its
JSON Schema is ``contactbench/schemas/results.schema.json``
(:func:`validate_results`). Everything in it is a function of the env id,
the policy, the split, the perturbation and the seeds, except the
``timing`` block, so the same seed gives the same file apart from timings.
"""

from __future__ import annotations

import hashlib
import json
import math
import pickle
import platform
import subprocess
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from functools import lru_cache
from importlib import metadata, resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

import gymnasium as gym
import numpy as np

import contactbench
from contactbench.envs.context import PERTURBATIONS, SPLITS, check_choice
from contactbench.envs.registry import REGISTRY, check_env_kwargs
from contactbench.executor import check_executor, run_tasks
from contactbench.policies.base import Policy

SCHEMA_VERSION = 1
VERSIONED_PACKAGES = ("contactbench", "numpy", "pybullet", "gymnasium", "torch", "rsl-rl-lib")


@dataclass(frozen=True)
class EpisodeResult:
    """One evaluated episode.

    ``invalid`` marks an episode the interpenetration guard dropped
    (``info["invalid_episode"]``: a step deeper than the task's guard); it is
    left out of the success rate, since its physics is not trusted, but kept
    in the file. ``variant`` is the
    episode's geometry or object (``info["variant"]``), for per-object rows.
    """

    seed: int
    success: bool
    ret: float
    steps: int
    max_penetration_m: float
    invalid: bool
    variant: str | None = None

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["return"] = d.pop("ret")
        if d["variant"] is None:
            del d["variant"]
        return d


def episode_seeds(seed: int, episodes: int) -> list[int]:
    """The ``episodes`` env seeds that ``--seed seed`` stands for (distinct, 31-bit)."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1; got {episodes}")
    if seed < 0:
        raise ValueError(f"seed must be >= 0; got {seed}")
    state = np.random.SeedSequence(seed).generate_state(episodes, dtype=np.uint64)
    return [int(s % (2**31 - 1)) for s in state]


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """95% Wilson score interval of a binomial proportion (sane at 0 and n)."""
    if n == 0:
        return (float("nan"), float("nan"))
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def run_episode(env: gym.Env, policy: Policy, seed: int) -> EpisodeResult:
    """Roll ``policy`` out for one episode from ``env.reset(seed=seed)``."""
    obs, info = env.reset(seed=seed)
    policy.reset()
    ret, steps, pen, invalid = 0.0, 0, float(info.get("penetration_m", 0.0)), False
    while True:
        action = np.asarray(policy.act(obs), dtype=np.float32)
        obs, reward, term, trunc, info = env.step(action)
        ret += float(reward)
        steps += 1
        pen = max(pen, float(info.get("penetration_m", 0.0)))
        invalid = invalid or bool(info.get("invalid_episode", False))
        if term or trunc:
            break
    variant = info.get("variant")
    return EpisodeResult(int(seed), bool(info["success"]) and not invalid, ret, steps, pen,
                         invalid, None if variant is None else str(variant))


#: The env arguments evaluation sets itself, and where each comes from.
EVAL_SETS: Mapping[str, str] = MappingProxyType({
    "split": "split (--split)", "perturbation": "perturbation (--perturbation)",
    "obs_features": "the policy's obs_features", "action_mode": "the policy's action_mode"})


def make_env(env_id: str, policy: Policy, split: str, perturbation: str,
             env_kwargs: dict[str, Any] | None = None) -> gym.Env:
    """The env ``policy`` expects: its observation preset, action mode and env kwargs.

    A policy may carry ``env_kwargs`` (a trained one: those of its training
    run, such as ``action_scale``); they are merged with ``env_kwargs``, and
    a key given both ways with different values is refused, since the policy
    would otherwise be scored on an env it was not trained for.
    """
    if env_id not in REGISTRY:
        raise ValueError(f"unknown env id {env_id!r}; registered: {sorted(REGISTRY)} "
                         "(`contactbench envs` lists them)")
    check_choice("split", split, SPLITS)
    check_choice("perturbation", perturbation, PERTURBATIONS)
    check_env_kwargs(env_id, env_kwargs or {}, EVAL_SETS)
    kwargs = dict(getattr(policy, "env_kwargs", None) or {})
    for k, v in (env_kwargs or {}).items():
        if k in kwargs and _plain(kwargs[k]) != _plain(v):
            raise ValueError(f"env kwarg {k!r}: the policy was trained with {kwargs[k]!r}, "
                             f"got {v!r}; leave it out to use the policy's")
        kwargs[k] = v
    return gym.make(env_id, split=split, perturbation=perturbation,
                    obs_features=policy.obs_features, action_mode=policy.action_mode, **kwargs)


def _plain(v: Any) -> Any:
    """Tuples and lists compare alike (a run's config.json stores tuples as lists)."""
    return [_plain(x) for x in v] if isinstance(v, (list, tuple)) else v


def summarize(episodes: Sequence[EpisodeResult]) -> dict[str, Any]:
    """``{success_rate, ci95, episodes, valid_episodes, invalid_episodes, mean_return}``."""
    valid = [e for e in episodes if not e.invalid]
    k = sum(e.success for e in valid)
    n = len(valid)
    lo, hi = wilson_interval(k, n)
    return {"success_rate": k / n if n else None, "ci95": [lo, hi] if n else None,
            "episodes": len(episodes), "valid_episodes": n,
            "invalid_episodes": len(episodes) - n,
            "mean_return": float(np.mean([e.ret for e in episodes])) if episodes else None}


def package_versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for name in VERSIONED_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    out["python"] = platform.python_version()
    return out


def git_commit() -> str | None:
    """The commit of the contactbench checkout, or None when it is not one."""
    root = Path(contactbench.__file__).resolve().parent.parent
    try:
        res = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return res.stdout.strip() if res.returncode == 0 else None


def env_spec(env_id: str, env: gym.Env) -> dict[str, Any]:
    spec = env.spec
    kwargs = {k: (v if isinstance(v, (str, int, float, bool, type(None), list, tuple)) else repr(v))
              for k, v in (spec.kwargs if spec else {}).items()}
    return {"id": env_id, "entry_point": str(spec.entry_point) if spec else None,
            "max_episode_steps": spec.max_episode_steps if spec else None, "kwargs": kwargs}


def evaluate(env_id: str, policy: Policy, *, split: str = "train", perturbation: str = "narrow",
             seeds: Sequence[int], env_kwargs: dict[str, Any] | None = None,
             seed: int | None = None,
             progress: Callable[[EpisodeResult], None] | None = None,
             workers: int = 1, executor: str = "local",
             ray_address: str | None = None) -> dict[str, Any]:
    """Evaluate ``policy`` on one episode per seed and return the results document.

    Parameters
    ----------
    env_id
        A registered id, e.g. ``"contactbench/Insert-v0"``.
    policy
        Any :class:`~contactbench.policies.Policy`; with more than one worker
        or with Ray it must pickle (the shipped and trained policies do).
    split, perturbation
        Table 7.4 context distribution and Table 7.5 sensing error.
    seeds
        Env seeds, one episode each (see :func:`episode_seeds`).
    seed
        The ``--seed`` the seeds came from, recorded when given.
    progress
        Called with each episode's result as it finishes.
    workers, executor, ray_address
        Where the episodes run (:func:`contactbench.executor.run_tasks`):
        one process each with its own env, on a local pool or a Ray cluster.
        Each episode is reset from its seed, so the episodes are the same
        whatever the workers; only ``timing`` differs.

    Returns
    -------
    dict
        Valid under ``results.schema.json``, episodes in the order of ``seeds``.
    """
    if not seeds:
        raise ValueError("pass at least one seed")
    check_executor(executor, workers, ray_address)
    parallel = workers > 1 or executor != "local"
    t0 = time.perf_counter()
    env = make_env(env_id, policy, split, perturbation, env_kwargs)
    try:
        spec = env_spec(env_id, env)
        results = [] if parallel else [_report(run_episode(env, policy, int(s)), progress)
                                       for s in seeds]
    finally:
        env.close()
    if parallel:
        try:
            blob = pickle.dumps(policy)
        except Exception as exc:
            raise ValueError(f"the policy {policy.name!r} cannot be pickled for other processes "
                             f"({type(exc).__name__}: {exc}); pass workers=1 (--workers 1) or "
                             "a policy package") from None
        job = (env_id, blob, split, perturbation, pickle.dumps(dict(env_kwargs or {})))
        done: dict[int, EpisodeResult] = {}
        for i, r in run_tasks(episode_task, [(*job, i, int(s)) for i, s in enumerate(seeds)],
                              workers, executor, ray_address):
            done[i] = _report(r, progress)
        results = [done[i] for i in range(len(seeds))]
    wall = time.perf_counter() - t0
    steps = sum(r.steps for r in results)
    return {
        "schema_version": SCHEMA_VERSION,
        "env_id": env_id,
        "env_spec": spec,
        "policy": {"name": str(policy.name), "obs_features": policy.obs_features,
                   "action_mode": policy.action_mode},
        "split": split,
        "perturbation": perturbation,
        "seed": seed,
        "episodes": [r.to_json() for r in results],
        "summary": summarize(results),
        "versions": package_versions(),
        "git_commit": git_commit(),
        "timing": {"wall_s": wall, "env_steps": steps,
                   "steps_per_s": steps / wall if wall > 0 else None},
    }


def _report(r: EpisodeResult, progress: Callable[[EpisodeResult], None] | None
            ) -> EpisodeResult:
    if progress is not None:
        progress(r)
    return r


_WORKER_ENVS: dict[tuple[str, ...], tuple[gym.Env, Policy]] = {}


def episode_task(env_id: str, policy_blob: bytes, split: str, perturbation: str,
                 env_kwargs_blob: bytes, index: int, seed: int) -> tuple[int, EpisodeResult]:
    """Worker: episode ``index`` from ``reset(seed=seed)``; the env is made once per process."""
    key = (env_id, hashlib.sha256(policy_blob).hexdigest(), split, perturbation,
           hashlib.sha256(env_kwargs_blob).hexdigest())
    if key not in _WORKER_ENVS:
        policy = pickle.loads(policy_blob)
        _WORKER_ENVS[key] = (make_env(env_id, policy, split, perturbation,
                                      pickle.loads(env_kwargs_blob)), policy)
    env, policy = _WORKER_ENVS[key]
    return index, run_episode(env, policy, seed)


def results_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a results file."""
    text = resources.files("contactbench").joinpath("schemas/results.schema.json").read_text()
    return json.loads(text)


@lru_cache(maxsize=1)
def _validator():
    import jsonschema

    return jsonschema.Draft202012Validator(results_schema())


def validate_results(doc: Any) -> None:
    """Raise ``ValueError`` naming the first problem when ``doc`` is not a valid results file."""
    errors = sorted(_validator().iter_errors(doc), key=lambda e: list(e.absolute_path))
    if errors:
        e = errors[0]
        where = "/".join(str(p) for p in e.absolute_path) or "<root>"
        raise ValueError(f"not a contactbench results file: at {where}: {e.message}")
    summary = summarize([EpisodeResult(int(x["seed"]), bool(x["success"]), float(x["return"]),
                                       int(x["steps"]), float(x["max_penetration_m"]),
                                       bool(x["invalid"])) for x in doc["episodes"]])
    if doc["summary"]["success_rate"] != summary["success_rate"] or \
            doc["summary"]["episodes"] != summary["episodes"]:
        raise ValueError("not a contactbench results file: summary does not match its episodes "
                         f"(episodes give success_rate {summary['success_rate']})")


def strip_timing(doc: dict[str, Any]) -> dict[str, Any]:
    """``doc`` without its run-dependent ``timing`` block (for comparisons)."""
    return {k: v for k, v in doc.items() if k != "timing"}


__all__ = [
    "SCHEMA_VERSION",
    "EpisodeResult",
    "episode_seeds",
    "episode_task",
    "evaluate",
    "make_env",
    "results_schema",
    "run_episode",
    "strip_timing",
    "summarize",
    "validate_results",
    "wilson_interval",
]
