"""Env benchmarks: throughput (``bench envs``) and open-loop nominal success (``bench nominal``).

Above the envs in the layers: the nominal benchmark runs policies through the evaluation.
"""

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


class _Timed:
    """One env stepped with seeded uniform random actions, timed in resumable chunks."""

    def __init__(self, make: Callable[[], gym.Env], seed: int) -> None:
        self.env = make()
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.t_step = self.t_reset = 0.0
        self.steps = self.resets = 0
        self._reset()

    def _reset(self) -> None:
        t0 = time.perf_counter()
        self.env.reset(seed=self.seed + self.resets)
        self.t_reset += time.perf_counter() - t0
        self.resets += 1

    def run(self, steps: int, progress: Callable[[int], None] | None = None) -> None:
        space = self.env.action_space
        for _ in range(steps):
            a = self.rng.uniform(space.low, space.high).astype(space.dtype)
            t0 = time.perf_counter()
            _, _, term, trunc, _ = self.env.step(a)
            self.t_step += time.perf_counter() - t0
            self.steps += 1
            if term or trunc:
                self._reset()
            if progress is not None:
                progress(self.steps - 1)

    def result(self) -> Throughput:
        return Throughput(self.steps / self.t_step, self.steps / (self.t_step + self.t_reset),
                          self.t_reset / self.resets, self.steps, self.resets)


def throughput(env_ids: Iterable[str], steps: int = 2000, seed: int = 0,
               reference: bool = True, rounds: int = 4,
               progress: Callable[[str, int], None] | None = None) -> dict:
    """``{"envs": {id: {...}}, "reference": {"PandaPush-v3": {...}}}`` (reference if installed).

    Every contactbench id runs with all features on (``obs_features="pcip"``).
    The ids and the reference take turns in ``rounds`` chunks of
    ``steps / rounds`` steps, so a change in the machine's load during the
    run reaches all of them alike and their ratio stays fair.
    """
    if rounds < 1 or steps < rounds:
        raise ValueError(f"need 1 <= rounds <= steps; got rounds={rounds}, steps={steps}")
    out: dict = {"envs": {}, "reference": {}, "rounds": rounds}
    timed = {e: _Timed(lambda e=e: gym.make(e, obs_features="pcip"), seed) for e in env_ids}
    if reference:
        try:
            import panda_gym  # noqa: F401
        except ImportError:
            out["reference_missing"] = "panda-gym is not installed (pip install panda-gym)"
        else:
            timed[REFERENCE_ID] = _Timed(lambda: gym.make(REFERENCE_ID), seed)
    chunks = [steps // rounds + (1 if r < steps % rounds else 0) for r in range(rounds)]
    for n in chunks:
        for env_id, t in timed.items():
            cb = (lambda i, e=env_id: progress(e, i)) if progress else None
            t.run(n, cb)
    for env_id, t in timed.items():
        t.env.close()
        key = "reference" if env_id == REFERENCE_ID else "envs"
        out[key][env_id] = asdict(t.result())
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
    guard marks invalid are left out of the success rate (their physics is
    not trusted).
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


__all__ = ["REFERENCE_ID", "OpenLoopRow", "Throughput", "open_loop", "throughput"]
