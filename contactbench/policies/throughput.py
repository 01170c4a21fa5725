"""Training throughput beside the raw vector-env rate: ``contactbench bench train``.

The raw rate is what the same vector env (same env id, method features,
budget's number of processes) steps per second under uniform random actions,
autoresets included; the training rate is env steps per second of the
training loop's iterations (acting, stepping, storing, the PPO update and the
bookkeeping), with the time per phase from :attr:`Trainer.timings`. Env
creation and the first reset are left out of both. The two are measured in
one process, raw first, then training, then raw again, and the raw rate is
the mean of its two runs, so a load change during the run shows as a spread.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from contactbench.policies.config import make_config
from contactbench.policies.runner import TIMING_PHASES, TorchThreads, Trainer, make_vec_env


def raw_rate(cfg, steps: int, seed: int = 0,
             progress: Callable[[int], None] | None = None) -> float:
    """Env steps per second of ``cfg``'s vector env under random actions (``steps`` per env)."""
    vec = make_vec_env(cfg)
    try:
        vec.reset(seed=seed)
        vec.action_space.seed(seed)
        t0 = time.perf_counter()
        for i in range(steps):
            vec.step(vec.action_space.sample())
            if progress is not None:
                progress(i)
        wall = time.perf_counter() - t0
    finally:
        vec.close()
    return steps * cfg.budget.num_envs / wall


def train_throughput(env_id: str, method: str, *, iterations: int = 3, budget: str = "cpu-small",
                     num_envs: int | None = None, seed: int = 0,
                     env_kwargs: dict[str, Any] | None = None,
                     threads: TorchThreads | None = None,
                     progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Training vs raw vector-env steps per second, measured in one run.

    Parameters
    ----------
    env_id, method
        What to train (``contactbench train``'s ``--env`` / ``--method``).
    iterations
        PPO iterations timed (each ``num_envs`` x the task's horizon env steps).
    budget
        The budget whose process count and horizon are used.
    num_envs
        Override the budget's number of env processes.
    env_kwargs
        Extra env keyword arguments, as ``contactbench train --env-kwargs``.
    threads
        Torch threads of the trainer per phase (default: the trainer's).

    Returns
    -------
    dict
        ``{"train_steps_per_s", "raw_steps_per_s", "raw_runs", "ratio", "num_envs",
        "method", "env_id", "iterations", "env_steps", "phases_s", "phase_share"}``.
    """
    if iterations < 1:
        raise ValueError(f"iterations must be >= 1; got {iterations}")
    cfg = make_config(env_id, method, budget, seed, env_kwargs=env_kwargs)
    b = dataclasses.replace(cfg.budget, iterations=iterations, checkpoint_every=iterations,
                            num_envs=num_envs or cfg.budget.num_envs)
    cfg = dataclasses.replace(cfg, budget=b)
    steps = iterations * cfg.horizon

    def tick(label: str) -> Callable[[Any], None]:
        return lambda *_: progress(label) if progress is not None else None

    raw = [raw_rate(cfg, steps, seed, tick("raw"))]
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(cfg, Path(tmp) / "run", progress=tick("train"), threads=threads)
        trainer.run()
    raw.append(raw_rate(cfg, steps, seed + 1, tick("raw")))
    t = trainer.timings
    loop = sum(t[p] for p in TIMING_PHASES)
    train = t["env_steps"] / loop
    raw_mean = float(np.mean(raw))
    return {"env_id": env_id, "method": method, "num_envs": b.num_envs, "iterations": iterations,
            "env_steps": int(t["env_steps"]), "train_steps_per_s": train,
            "raw_steps_per_s": raw_mean, "raw_runs": raw, "ratio": train / raw_mean,
            "threads": {"rollout": trainer.threads.rollout, "update": trainer.threads.update},
            "phases_s": {p: t[p] for p in TIMING_PHASES},
            "phase_share": {p: t[p] / loop for p in TIMING_PHASES}}


__all__ = ["raw_rate", "train_throughput"]
