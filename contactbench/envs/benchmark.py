"""Env benchmarks: throughput (``bench envs``) and open-loop nominal success (``bench nominal``)."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass

import gymnasium as gym
import numpy as np

import contactbench  # noqa: F401  (registers the ids)

REFERENCE_ID = "PandaPush-v3"


@dataclass(frozen=True)
class Throughput:
    """Steps per second of one env id.

    Attributes
    ----------
    steps_per_s
        Env steps per second, resets excluded.
    steps_per_s_with_resets
        Including the resets (and, for contactbench ids, their nominal plans).
    reset_s
        Mean reset time, s.
    steps, resets
        What was run.
    """

    steps_per_s: float
    steps_per_s_with_resets: float
    reset_s: float
    steps: int
    resets: int


def measure(make: Callable[[], gym.Env], steps: int, seed: int = 0,
            progress: Callable[[int], None] | None = None) -> Throughput:
    """Run ``steps`` env steps with seeded uniform random actions and time them."""
    env = make()
    rng = np.random.default_rng(seed)
    env.action_space.seed(seed)
    t_step = t_reset = 0.0
    resets = 0
    t0 = time.perf_counter()
    env.reset(seed=seed)
    t_reset += time.perf_counter() - t0
    resets += 1
    low, high = env.action_space.low, env.action_space.high
    for i in range(steps):
        a = rng.uniform(low, high).astype(env.action_space.dtype)
        t0 = time.perf_counter()
        _, _, term, trunc, _ = env.step(a)
        t_step += time.perf_counter() - t0
        if term or trunc:
            t0 = time.perf_counter()
            env.reset(seed=seed + resets)
            t_reset += time.perf_counter() - t0
            resets += 1
        if progress is not None:
            progress(i)
    env.close()
    return Throughput(steps / t_step, steps / (t_step + t_reset), t_reset / resets, steps,
                      resets)


def throughput(env_ids: Iterable[str], steps: int = 2000, seed: int = 0,
               reference: bool = True,
               progress: Callable[[str, int], None] | None = None) -> dict:
    """``{"envs": {id: {...}}, "reference": {"PandaPush-v3": {...}}}`` (reference if installed).

    Every contactbench id runs with all features on (``obs_features="pcip"``).
    """
    out: dict = {"envs": {}, "reference": {}}
    for env_id in env_ids:
        cb = (lambda i, e=env_id: progress(e, i)) if progress else None
        res = measure(lambda e=env_id: gym.make(e, obs_features="pcip"), steps, seed, cb)
        out["envs"][env_id] = asdict(res)
    if reference:
        try:
            import panda_gym  # noqa: F401
        except ImportError:
            out["reference_missing"] = "panda-gym is not installed (pip install panda-gym)"
        else:
            cb = (lambda i: progress(REFERENCE_ID, i)) if progress else None
            out["reference"][REFERENCE_ID] = asdict(
                measure(lambda: gym.make(REFERENCE_ID), steps, seed, cb))
    return out


@dataclass(frozen=True)
class OpenLoopRow:
    """Open-loop nominal execution over seeds at one perturbation level."""

    env_id: str
    split: str
    perturbation: str
    seeds: int
    successes: int
    invalid: int
    variant: str | None = None
    """The geometry or object these seeds drew; None for all of them."""

    @property
    def success_rate(self) -> float:
        valid = self.seeds - self.invalid
        return self.successes / valid if valid else float("nan")


def open_loop(env_id: str, seeds: Sequence[int], perturbation: str, split: str = "train",
              progress: Callable[[], None] | None = None, **kwargs) -> list[OpenLoopRow]:
    """Execute the nominal open loop (zero residual) for each seed; success at the end.

    Returns the row over all seeds, then one per variant (geometry or
    object) the seeds drew, sorted by name. Episodes the interpenetration
    guard marks invalid are left out of the success rate, as REFERENCE.md's
    guard says.
    """
    from contactbench.evaluation import evaluate
    from contactbench.policies import OpenLoopPolicy

    doc = evaluate(env_id, OpenLoopPolicy(), split=split, perturbation=perturbation,
                   seeds=[int(s) for s in seeds], env_kwargs=kwargs,
                   progress=(lambda _: progress()) if progress is not None else None)
    def row(eps: list[dict], variant: str | None) -> OpenLoopRow:
        return OpenLoopRow(env_id, split, perturbation, len(eps),
                           sum(e["success"] for e in eps), sum(e["invalid"] for e in eps),
                           variant)

    eps = doc["episodes"]
    variants = sorted({e["variant"] for e in eps if "variant" in e})
    return [row(eps, None)] + [row([e for e in eps if e.get("variant") == v], v)
                               for v in variants]


__all__ = ["REFERENCE_ID", "OpenLoopRow", "Throughput", "measure", "open_loop", "throughput"]
