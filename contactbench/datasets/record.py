"""Record one episode: a planned nominal (bank) or a policy rollout, as arrays plus metadata.

Pure with respect to files: :func:`record_nominal` and :func:`record_rollout`
take an env made by :func:`make_env` and a seed and return an
:class:`EpisodeRecord`; the writer turns it into bytes.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import contactbench
from contactbench.datasets.schema import (
    NOMINAL_FIELDS,
    Feature,
    canonical_json,
    context_key,
    env_version,
    nominal_features,
    rollout_features,
)
from contactbench.envs.nominal import NominalTrajectory
from contactbench.evaluation import run_episode
from contactbench.policies.base import Policy


@dataclass(frozen=True)
class PlannerRecord:
    """Who made an episode's nominal, with what, and how it went.

    Attributes
    ----------
    name, version
        e.g. ``"stocs-pivot-2d"``, the contactbench version.
    params
        The planner's parameters (JSON values).
    status
        ``PlanStatus`` value (``"SUCCESS"``, ``"INFEASIBLE"``, ``"NOT_CONVERGED"``,
        ``"TIMEOUT"``).
    iterations
        Outer iterations, or None for a planner that does not iterate.
    stats
        The planner's run-independent figures (penetration, residuals, ...).
    time_s
        Planning time, s (from the non-checksummed timings file; None when unknown).
    """

    name: str
    version: str
    params: dict[str, Any]
    status: str
    iterations: int | None
    stats: dict[str, Any]
    time_s: float | None = None

    @property
    def ok(self) -> bool:
        return self.status == "SUCCESS"


@dataclass(frozen=True)
class EpisodeRecord:
    """One episode before it is written.

    Attributes
    ----------
    meta
        Run-independent per-episode metadata, the keys of
        :data:`~contactbench.datasets.schema.CB_EPISODE_SCHEMA` except
        ``episode_index`` and ``final_observation``.
    frames
        Feature name -> (T, *shape) array.
    final_observation : (D,) float32, the flattened observation after the
        last step (rollouts), or empty
    timings
        Wall times (s), kept out of the checksummed bytes.
    """

    meta: dict[str, Any]
    frames: dict[str, np.ndarray]
    final_observation: np.ndarray
    timings: dict[str, float]

    @property
    def length(self) -> int:
        return int(self.meta["length"])


def _is_time(key: str) -> bool:
    return "time" in key


def planner_record(env: gym.Env, reset_s: float) -> PlannerRecord:
    """The :class:`PlannerRecord` of the nominal ``env`` got at its last reset (its provenance)."""
    base = env.unwrapped
    version = contactbench.__version__
    prov = base.nominal.provenance
    if prov is None:
        return PlannerRecord(f"{type(base).__name__}.plan_nominal", version, {}, "SUCCESS", None,
                             {}, reset_s)
    return PlannerRecord(prov.planner, version, dict(prov.params), prov.status, prov.iterations,
                         dict(prov.stats), reset_s if prov.time_s is None else prov.time_s)


def nominal_frames(nom: NominalTrajectory, knots: np.ndarray | None = None
                   ) -> dict[str, np.ndarray]:
    """The nominal features at ``knots`` (all K knots by default): name -> (T, *shape)."""
    idx = np.arange(len(nom)) if knots is None else np.asarray(knots)
    out = {name: getattr(nom, attr)[idx] for name, attr in NOMINAL_FIELDS.items()}
    out["nominal.goal"] = np.broadcast_to(nom.goal, (len(idx), 7))
    return out


def _episode_meta(env: gym.Env, kind: str, seed: int, length: int, planner: PlannerRecord,
                  outcome: dict[str, Any] | None, rng_state: dict[str, Any]) -> dict[str, Any]:
    base = env.unwrapped
    env_id = base.spec.id if base.spec is not None else type(base).__name__
    return {
        "seed": int(seed), "length": int(length), "kind": kind, "env_id": env_id,
        "env_version": env_version(env_id) if base.spec is not None else 0,
        "split": base.split, "perturbation": base.perturbation,
        "context": canonical_json(base.context), "context_hat": canonical_json(base.context_hat),
        "context_key": context_key(base.context, base.context_hat),
        "planner_name": planner.name, "planner_version": planner.version,
        "planner_params": canonical_json(planner.params), "planner_status": planner.status,
        "planner_iterations": planner.iterations,
        "planner_stats": canonical_json(planner.stats),
        # Restored by the bank provider, so a bank reset leaves the env's rng exactly as an
        # online reset would, whatever the planner drew from it.
        "rng_state": json.dumps(rng_state, sort_keys=True),
        "outcome": None if outcome is None else canonical_json(outcome),
    }


def features_for(env: gym.Env, kind: str) -> tuple[Feature, ...]:
    """The per-frame features of ``kind`` episodes recorded from ``env``."""
    base = env.unwrapped
    c = base.fcfg.contact_points
    if kind == "nominal":
        return nominal_features(c)
    shapes = {k: tuple(space.shape) for k, space in env.observation_space.spaces.items()}
    return rollout_features(shapes, c)


def record_nominal(env: gym.Env, seed: int) -> EpisodeRecord:
    """Reset ``env`` (``nominal="online"``) with ``seed`` and record the planned nominal.

    Returns
    -------
    EpisodeRecord
        ``len(nominal)`` frames of the nominal features.
    """
    t0 = time.perf_counter()
    env.reset(seed=int(seed))
    reset_s = time.perf_counter() - t0
    nom = env.unwrapped.nominal
    planner = planner_record(env, reset_s)
    frames = nominal_frames(nom)
    meta = _episode_meta(env, "nominal", seed, len(nom), planner, None,
                         env.unwrapped.np_random.bit_generator.state)
    return EpisodeRecord(meta, frames, np.zeros(0, np.float32),
                         {"reset_s": reset_s, "planner_time_s": planner.time_s or reset_s})


class _Recorder(gym.Wrapper):
    """Keeps every step's (observation before, action, reward, info) for :func:`record_rollout`."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.rows: list[tuple[dict, np.ndarray, float, bool, dict]] = []
        self.last_obs: dict | None = None
        self.reset_s = 0.0
        self.rng_state: dict[str, Any] = {}

    def reset(self, **kwargs):
        t0 = time.perf_counter()
        obs, info = self.env.reset(**kwargs)
        self.reset_s = time.perf_counter() - t0
        self.rows, self.last_obs = [], obs
        self.rng_state = self.env.unwrapped.np_random.bit_generator.state
        return obs, info

    def step(self, action):
        obs, reward, term, trunc, info = self.env.step(action)
        self.rows.append((self.last_obs, np.asarray(action, np.float32), float(reward),
                          bool(term or trunc), info))
        self.last_obs = obs
        return obs, reward, term, trunc, info


def record_rollout(env: gym.Env, policy: Policy, seed: int) -> EpisodeRecord:
    """Roll ``policy`` out from ``env.reset(seed=seed)`` and record every step.

    Returns
    -------
    EpisodeRecord
        One frame per env step; the outcome (success, return, steps, max
        penetration, invalid) in ``meta["outcome"]``.
    """
    rec = _Recorder(env)
    t0 = time.perf_counter()
    result = run_episode(rec, policy, int(seed))
    wall = time.perf_counter() - t0
    base = env.unwrapped
    nom = base.nominal
    keys = list(env.observation_space.spaces)
    t = len(rec.rows)
    frames: dict[str, np.ndarray] = {
        f"observation.{k}": np.stack([r[0][k] for r in rec.rows]) for k in keys}
    frames["action"] = np.stack([r[1] for r in rec.rows])
    frames["next.reward"] = np.array([r[2] for r in rec.rows], np.float32)
    frames["next.done"] = np.array([r[3] for r in rec.rows], bool)
    frames["next.success"] = np.array([bool(r[4]["success"]) for r in rec.rows], bool)
    frames["info.k_star"] = np.array([int(r[4]["k_star"]) for r in rec.rows], np.int64)
    frames["info.penetration_m"] = np.array(
        [float(r[4].get("penetration_m", 0.0)) for r in rec.rows], np.float32)
    frames.update(nominal_frames(nom, np.minimum(np.arange(t), len(nom) - 1)))
    final = np.concatenate([np.asarray(rec.last_obs[k], np.float32).reshape(-1) for k in keys])
    planner = planner_record(env, rec.reset_s)
    outcome = {"success": result.success, "return": result.ret, "steps": result.steps,
               "max_penetration_m": result.max_penetration_m, "invalid": result.invalid,
               "policy": str(policy.name)}
    meta = _episode_meta(env, "rollout", seed, t, planner, outcome, rec.rng_state)
    return EpisodeRecord(meta, frames, final,
                         {"reset_s": rec.reset_s, "planner_time_s": planner.time_s or 0.0,
                          "wall_s": wall})


__all__ = ["EpisodeRecord", "PlannerRecord", "features_for", "nominal_frames",
           "planner_record", "record_nominal", "record_rollout"]
