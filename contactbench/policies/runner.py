"""The training loop: vector envs, checkpoints, the curve, and the policy package it leaves.

A run directory holds ``config.json`` (the resolved :class:`TrainConfig`),
``model_<it>.pt`` checkpoints, ``curve.csv`` / ``curve.png`` and
``policy.json``, so it is also a policy package: ``contactbench eval
--policy DIR`` loads it through :func:`load_trained`. Envs run one per
process (gymnasium's ``AsyncVectorEnv``), each stepping its own simulator.
The task's curriculum, when its spec has one, is driven through the env's
``set_curriculum_level`` hook.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from rsl_rl.models import MLPModel
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict

from contactbench.paths import atomic_write_text
from contactbench.policies.algorithms import ReturnNormalizer, SimAwarePPO
from contactbench.policies.base import MANIFEST
from contactbench.policies.config import PPOConfig, TrainConfig
from contactbench.policies.methods import METHODS
from contactbench.policies.networks import PCIPActor

ENTRY_POINT = "contactbench.policies.runner:load_trained"
"""What ``policy.json`` of a run directory names."""

CURVE_FIELDS = ("iteration", "env_steps", "wall_s", "episodes", "success_rate", "mean_reward",
                "value_loss", "surrogate_loss", "entropy", "learning_rate", "policy_std",
                "curriculum_level")
#: Where a training iteration's time goes (``Trainer.timings``): action sampling, the
#: vector env's step (with its autoresets and inter-process transfer), building the
#: observation batch and filling the rollout storage, the return computation plus the PPO
#: update, and the curve / checkpoint writing.
TIMING_PHASES = ("policy_s", "env_s", "storage_s", "update_s", "bookkeeping_s")
# The level's key in older checkpoints and curves; resume still reads them.
_OLD_LEVEL_KEY = "curriculum_depth"


def obs_td(obs: Mapping[str, np.ndarray], batch: int) -> TensorDict:
    """A batch of Dict observations as float32 tensors."""
    return TensorDict({k: torch.as_tensor(np.asarray(v), dtype=torch.float32)
                       for k, v in obs.items()}, batch_size=[batch])


def build_models(obs: TensorDict, num_actions: int, ppo: PPOConfig
                 ) -> tuple[PCIPActor, MLPModel, dict[str, list[str]]]:
    """The Table 7.6 actor (PointNets + LSTM + MLP) and critic (MLP on Table 7.7)."""
    groups = {"actor": [k for k in obs.keys() if k != "critic"], "critic": ["critic"]}
    actor = PCIPActor(obs, groups, "actor", num_actions, pointnet=ppo.pointnet,
                      hidden_dims=list(ppo.actor_hidden), activation="elu",
                      rnn_type="lstm", rnn_hidden_dim=ppo.lstm_hidden,
                      rnn_num_layers=ppo.lstm_layers,
                      distribution_cfg={"class_name": "GaussianDistribution",
                                        "init_std": ppo.init_std,
                                        "std_range": (1e-3, ppo.max_std)})
    if ppo.small_init:
        last = [m for m in actor.mlp.modules() if isinstance(m, torch.nn.Linear)][-1]
        with torch.no_grad():
            last.weight.mul_(ppo.small_init)
            last.bias.zero_()
    critic = MLPModel(obs, groups, "critic", 1, hidden_dims=list(ppo.critic_hidden),
                      activation="elu", obs_normalization=True)
    return actor, critic, groups


def env_factory(cfg: TrainConfig) -> Callable[[], gym.Env]:
    """A picklable ``() -> env`` of the training env of ``cfg``."""
    m = METHODS[cfg.method]
    kwargs = dict(cfg.env_kwargs)

    def make() -> gym.Env:
        import contactbench  # noqa: F401  (registers the ids in the worker)

        return gym.make(cfg.env_id, split=cfg.split, perturbation=cfg.perturbation,
                        obs_features=m.obs_features, action_mode=m.action_mode, **kwargs)

    return make


#: Thread-pool variables the env workers start with: one env per process already fills the
#: cores, and idle BLAS / OpenMP threads spinning beside them only take cycles from the others.
WORKER_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                      "NUMBA_NUM_THREADS")


@contextlib.contextmanager
def _single_threaded_children() -> Iterator[None]:
    """Processes spawned inside get one thread per pool (spawn copies ``os.environ``)."""
    saved = {k: os.environ.get(k) for k in WORKER_THREAD_VARS}
    os.environ.update(dict.fromkeys(WORKER_THREAD_VARS, "1"))
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def make_vec_env(cfg: TrainConfig) -> gym.vector.VectorEnv:
    """``num_envs`` copies, one single-threaded process each (in-process for a single env)."""
    fns = [env_factory(cfg)] * cfg.budget.num_envs
    mode = gym.vector.AutoresetMode.SAME_STEP
    if cfg.budget.num_envs == 1:
        return gym.vector.SyncVectorEnv(fns, autoreset_mode=mode)
    with _single_threaded_children():
        return gym.vector.AsyncVectorEnv(fns, autoreset_mode=mode, context="spawn")


def _episode_ends(infos: dict[str, Any], dones: np.ndarray) -> list[tuple[bool, bool]]:
    """(success, invalid) of each env whose episode ended this step."""
    final = infos.get("final_info", {})
    out = []
    for i in np.flatnonzero(dones):
        ok = bool(final.get("success", np.zeros(len(dones), bool))[i])
        bad = bool(final.get("invalid_episode", np.zeros(len(dones), bool))[i])
        out.append((ok and not bad, bad))
    return out


def _drop_flags(infos: dict[str, Any], dones: np.ndarray, n: int) -> np.ndarray:
    flags = np.asarray(infos.get("drop_step", np.zeros(n, bool)), dtype=bool).copy()
    final = infos.get("final_info", {})
    if "drop_step" in final:
        flags[dones] = np.asarray(final["drop_step"], dtype=bool)[dones]
    return flags


@dataclass
class TorchThreads:
    """Torch's intra-op threads in the trainer's process, per phase (None: leave as is).

    During the rollout the env workers fill the cores and the policy acts on a
    batch of ``num_envs`` observations, so the rollout takes one thread: with
    torch's default (one per core) beside two env workers on 2 cores, PCIP on
    Insert-v0 trained at 7 env steps/s against 49 with one thread (``bench
    train``, BENCHMARKS.md). During the update the workers wait, and torch keeps
    its default.
    """

    rollout: int | None = 1
    update: int | None = None
    _initial: int | None = field(default=None, repr=False)

    def apply(self, phase: str) -> None:
        n = self.rollout if phase == "rollout" else self.update
        if n is not None:
            if self._initial is None:
                self._initial = torch.get_num_threads()
            torch.set_num_threads(n)

    def restore(self) -> None:
        if self._initial is not None:
            torch.set_num_threads(self._initial)


class Trainer:
    """One training run in ``out``: resumable from its last checkpoint.

    Parameters
    ----------
    cfg
        The run.
    out
        Output directory; a rerun with the same config resumes there.
    progress
        Called after every iteration with the curve row.
    """

    def __init__(self, cfg: TrainConfig, out: Path,
                 progress: Callable[[dict[str, Any]], None] | None = None,
                 threads: TorchThreads | None = None) -> None:
        self.cfg, self.out, self.progress = cfg, Path(out), progress
        self.threads = threads or TorchThreads()
        #: Seconds spent per phase of the iterations run by this object, and their env steps.
        self.timings: dict[str, float] = dict.fromkeys((*TIMING_PHASES, "env_steps"), 0.0)
        self.out.mkdir(parents=True, exist_ok=True)
        self._check_config()

    def _check_config(self) -> None:
        path = self.out / "config.json"
        new = self.cfg.to_json()
        if path.exists():
            old = json.loads(path.read_text())
            if old != json.loads(json.dumps(new)):
                raise ValueError(f"{self.out} holds a run with a different config; pass a new "
                                 "--out directory (or delete it) to start another run")
        else:
            atomic_write_text(path, json.dumps(new, indent=2))
        method = METHODS[self.cfg.method]
        atomic_write_text(self.out / MANIFEST, json.dumps({
            "entry_point": ENTRY_POINT,
            "obs_features": method.obs_features, "action_mode": method.action_mode,
            "name": f"{method.name} ({self.cfg.budget.name}, seed {self.cfg.seed})"}, indent=2))

    def checkpoints(self) -> list[Path]:
        return checkpoints(self.out)

    @property
    def done_iterations(self) -> int:
        """Iterations of the last checkpoint (0 before the first)."""
        ckpts = self.checkpoints()
        return checkpoint_iteration(ckpts[-1]) if ckpts else 0

    def run(self) -> dict[str, Any]:
        """Train to the budget; returns the last curve row."""
        torch.manual_seed(self.cfg.seed)
        vec = make_vec_env(self.cfg)
        try:
            return self._run(vec)
        finally:
            vec.close()
            self.threads.restore()

    def _run(self, vec: gym.vector.VectorEnv) -> dict[str, Any]:
        cfg, ppo, curriculum = self.cfg, self.cfg.ppo, self.cfg.curriculum
        n, horizon = cfg.budget.num_envs, cfg.horizon
        obs = obs_td(vec.reset(seed=cfg.seed)[0], n)
        num_actions = int(np.prod(vec.single_action_space.shape))
        # Kept in every checkpoint, so loading a policy builds no env.
        self._spaces = {"obs_shapes": {k: list(v.shape[1:]) for k, v in obs.items()},
                        "num_actions": num_actions}
        actor, critic, _ = build_models(obs, num_actions, ppo)
        storage = RolloutStorage("rl", n, horizon, obs, [num_actions], "cpu")
        alg = SimAwarePPO.from_config(actor, critic, storage, ppo, n * horizon)
        start, level, wall0 = 0, (curriculum.start if curriculum else None), 0.0
        norm = ReturnNormalizer(ppo.gamma, n) if ppo.normalize_reward else None
        ckpts = self.checkpoints()
        if ckpts:
            state = torch.load(ckpts[-1], map_location="cpu", weights_only=False)
            alg.load(state["alg"], None, strict=True)
            start, level, wall0 = state["iteration"], checkpoint_level(state), state["wall_s"]
            if norm is not None and state.get("reward_norm"):
                norm.load(state["reward_norm"])
            torch.set_rng_state(state["torch_rng"])
        if level is not None:
            vec.call("set_curriculum_level", level)
        if ckpts or level is not None:
            # The level applies from the next reset on, so the first episodes start here;
            # resumed ones restart at the checkpoint with seeds drawn from it.
            obs = obs_td(vec.reset(seed=cfg.seed + 7919 * start)[0], n)
        alg.train_mode()
        row: dict[str, Any] = {}
        t0 = time.perf_counter() - wall0
        clock = self.timings
        for it in range(start, cfg.budget.iterations):
            self.threads.apply("rollout")
            drop = torch.zeros(horizon, n, dtype=torch.bool)
            ends: list[tuple[bool, bool]] = []
            rewards = []
            with torch.inference_mode():
                for t in range(horizon):
                    t_a = time.perf_counter()
                    actions = alg.act(obs)
                    t_b = time.perf_counter()
                    obs_np, rew, term, trunc, infos = vec.step(actions.numpy())
                    t_c = time.perf_counter()
                    dones = np.logical_or(term, trunc)
                    obs = obs_td(obs_np, n)
                    extras = {"time_outs": torch.as_tensor(trunc & ~term, dtype=torch.float32)}
                    scaled = norm(np.asarray(rew, np.float64), dones) if norm else rew
                    alg.process_env_step(obs, torch.as_tensor(scaled, dtype=torch.float32),
                                         torch.as_tensor(dones, dtype=torch.uint8), extras)
                    drop[t] = torch.as_tensor(_drop_flags(infos, dones, n))
                    ends.extend(_episode_ends(infos, dones))
                    rewards.append(np.asarray(rew, dtype=np.float64))
                    clock["policy_s"] += t_b - t_a
                    clock["env_s"] += t_c - t_b
                    clock["storage_s"] += time.perf_counter() - t_c
                t_u = time.perf_counter()
                alg.compute_returns(obs, drop)
            self.threads.apply("update")
            losses, stats = alg.update()
            clock["update_s"] += time.perf_counter() - t_u
            clock["env_steps"] += n * horizon
            t_k = time.perf_counter()
            valid = [ok for ok, bad in ends if not bad]
            rate = float(np.mean(valid)) if valid else None
            if curriculum is not None and level is not None:
                level = curriculum.update(level, rate)
                vec.call("set_curriculum_level", level)
            row = {"iteration": it + 1, "env_steps": (it + 1) * n * horizon,
                   "wall_s": time.perf_counter() - t0, "episodes": len(ends),
                   "success_rate": rate, "mean_reward": float(np.mean(rewards)),
                   "value_loss": losses["value"], "surrogate_loss": losses["surrogate"],
                   "entropy": losses["entropy"],
                   "learning_rate": stats["Optimizer/learning_rate"],
                   "policy_std": stats["Model/mean_policy_std"], "curriculum_level": level}
            self._append_curve(row)
            last = it + 1 == cfg.budget.iterations
            if last or (it + 1) % cfg.budget.checkpoint_every == 0:
                self._save(alg, it + 1, level, row["wall_s"], norm)
            clock["bookkeeping_s"] += time.perf_counter() - t_k
            if self.progress is not None:
                self.progress(row)
        self.plot()
        return row

    def _save(self, alg: SimAwarePPO, iteration: int, level: float | None, wall: float,
              norm: ReturnNormalizer | None) -> None:
        state = {"alg": alg.save(), "iteration": iteration, "curriculum_level": level,
                 "wall_s": wall, "torch_rng": torch.get_rng_state(),
                 "reward_norm": norm.state() if norm else None, **self._spaces}
        tmp = self.out / f".model_{iteration}.pt.tmp"
        torch.save(state, tmp)
        tmp.replace(self.out / f"model_{iteration}.pt")

    def _append_curve(self, row: dict[str, Any]) -> None:
        path = self.out / "curve.csv"
        rows = read_curve(path) if path.exists() else []
        rows = [r for r in rows if int(r["iteration"]) < row["iteration"]] + [row]
        text = [",".join(CURVE_FIELDS)]
        text += [",".join("" if r.get(k) is None else str(r[k]) for k in CURVE_FIELDS)
                 for r in rows]
        atomic_write_text(path, "\n".join(text) + "\n")

    def plot(self) -> Path:
        """``curve.png``: success rate and mean reward per iteration."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        rows = read_curve(self.out / "curve.csv")
        steps = [float(r["env_steps"]) for r in rows]
        fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.2))
        succ = [float(r["success_rate"]) if r["success_rate"] not in ("", None) else math.nan
                for r in rows]
        a.plot(steps, succ, ".-")
        a.set(xlabel="env steps", ylabel="success (finished episodes)", ylim=(-0.05, 1.05))
        b.plot(steps, [float(r["mean_reward"]) for r in rows])
        b.set(xlabel="env steps", ylabel="mean reward per step")
        fig.suptitle(f"{self.cfg.method} on {self.cfg.env_id} ({self.cfg.budget.name}, "
                     f"seed {self.cfg.seed})")
        fig.tight_layout()
        path = self.out / "curve.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        return path


def checkpoint_level(state: Mapping[str, Any]) -> float | None:
    """The curriculum level a checkpoint resumes at (None: no curriculum)."""
    return state.get("curriculum_level", state.get(_OLD_LEVEL_KEY))


def checkpoint_iteration(path: Path) -> int:
    """``model_<it>.pt`` -> it."""
    return int(path.stem.split("_")[1])


def checkpoints(directory: Path) -> list[Path]:
    """A run directory's ``model_*.pt``, oldest first."""
    return sorted(Path(directory).glob("model_*.pt"), key=checkpoint_iteration)


def read_curve(path: Path) -> list[dict[str, str]]:
    """``curve.csv`` rows, with old column names read as today's."""
    with open(path, newline="") as f:
        return [{"curriculum_level" if k == _OLD_LEVEL_KEY else k: v for k, v in r.items()}
                for r in csv.DictReader(f)]


@dataclass
class TrainedPolicy:
    """A trained actor behind the :class:`~contactbench.policies.Policy` protocol.

    ``act`` returns the mean action (no sampling), so evaluation is
    deterministic.
    """

    actor: PCIPActor
    name: str
    obs_features: str
    action_mode: str
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    """The env kwargs it was trained with (e.g. ``action_scale``); ``eval`` uses them."""

    def reset(self) -> None:
        self.actor.reset()

    @torch.inference_mode()
    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        td = TensorDict({k: torch.as_tensor(np.asarray(obs[k]), dtype=torch.float32)[None]
                         for k in obs}, batch_size=[1])
        return self.actor(td)[0].numpy().astype(np.float32)


def load_trained(directory: str | Path, checkpoint: str | Path | None = None) -> TrainedPolicy:
    """The policy-package entry point of a ``contactbench train`` directory.

    Loads the latest ``model_*.pt`` (or ``checkpoint``) and rebuilds the
    actor from ``config.json`` and the observation shapes the checkpoint
    records.
    """
    directory = Path(directory)
    raw = json.loads((directory / "config.json").read_text())
    manifest = json.loads((directory / MANIFEST).read_text())
    ckpts = checkpoints(directory)
    path = Path(checkpoint) if checkpoint is not None else (ckpts[-1] if ckpts else None)
    if path is None or not path.exists():
        raise ValueError(f"{directory} has no model_*.pt checkpoint yet; train first "
                         "(`contactbench train ... --out DIR`)")
    ppo = PPOConfig.from_json(raw["ppo"])
    method = METHODS[raw["method"]]
    state = torch.load(path, map_location="cpu", weights_only=False)
    sample = {k: np.zeros((1, *shape), np.float32) for k, shape in state["obs_shapes"].items()}
    actor, _, _ = build_models(obs_td(sample, 1), state["num_actions"], ppo)
    actor.load_state_dict(state["alg"]["actor_state_dict"])
    actor.eval()
    return TrainedPolicy(actor, manifest.get("name", method.name), method.obs_features,
                         method.action_mode, dict(raw.get("env_kwargs", {})))


__all__ = ["CURVE_FIELDS", "ENTRY_POINT", "TIMING_PHASES", "TorchThreads", "TrainedPolicy",
           "Trainer", "build_models", "checkpoint_iteration", "checkpoint_level", "checkpoints",
           "env_factory", "load_trained", "make_vec_env", "obs_td", "read_curve"]
