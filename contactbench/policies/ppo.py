"""PPO training of the RL, RRL and PCIP baselines (thesis section 7.4.2, Table 7.6).

The algorithm is rsl-rl-lib's PPO; this module adds what the thesis adds:

- the methods of Table 7.3 as observation presets and action modes
  (:data:`METHODS`);
- the interpenetration-aware update of REFERENCE.md (:class:`SimAwarePPO`);
- the Insert curriculum of section 7.4.2 (:class:`InsertCurriculum`);
- named, typed budgets (:data:`BUDGETS`) and a resumable training loop that
  writes checkpoints, the resolved config and a training curve (CSV + PNG)
  into a directory that is also a policy package (``policy.json``), so
  ``contactbench eval --policy DIR`` loads it.

Envs run one per process (gymnasium's ``AsyncVectorEnv``), each stepping its
own pybullet client.
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium.wrappers.utils import RunningMeanStd
from rsl_rl.algorithms import PPO
from rsl_rl.models import MLPModel
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict

from contactbench.envs.registry import REGISTRY
from contactbench.paths import atomic_write_text
from contactbench.policies.base import MANIFEST
from contactbench.policies.networks import PCIPActor, PointNetConfig


@dataclass(frozen=True)
class Method:
    """A baseline of section 7.4.5: its Table 7.3 features and its action mode."""

    name: str
    obs_features: str
    action_mode: str


METHODS: Mapping[str, Method] = {
    m.name: m for m in (
        Method("rl", "rl", "absolute"),
        Method("rrl", "rrl", "residual"),
        Method("pcip", "pcip", "residual"),
        Method("pcip-np", "pcip_np", "residual"),
        Method("pcip-nc", "pcip_nc", "residual"),
        Method("pcip-nw", "pcip_nw", "residual"),
    )
}


@dataclass(frozen=True)
class PPOConfig:
    """Table 7.6 (the Insert column unless ``for_env`` says otherwise).

    ``init_std``, ``max_std`` and ``small_init`` are not in the thesis.
    rsl-rl's learnable std is unbounded, and Insert's entropy coefficient of
    1.0 drives it to whatever bound it has. Gaussian noise on the open-loop
    residual, Insert narrow, 12 episodes (``benchmarks/results/
    insert_residual_noise.json``): std 0 -> 8/12 inserted, 0.05 -> 3/12,
    0.1 -> 2/12, 0.2 and 0.3 -> 0/12. So exploration starts at 0.05 and is
    capped at 0.1 (5 mm/s, 0.05 rad/s) by default, and at 0.01 / 0.02 for
    Insert (:meth:`for_env`, measured there); the actor's output layer starts
    near zero (``small_init``) so a residual policy starts at the open loop,
    as residual RL usually does.

    ``normalize_reward`` divides rewards by the running standard deviation
    of the discounted return (as gymnasium's ``NormalizeReward``). rsl-rl
    does not normalise values, unlike rl_games which IndustReal-style
    training uses; without it the first cpu-small RRL run on Insert had
    value losses of 358 to 1e7 (median 8e4) and ended at 0/30 successes
    against the open loop's 47% (``benchmarks/results/pcip_cpu_small.json``).
    """

    actor_hidden: tuple[int, ...] = (512, 256, 128)
    critic_hidden: tuple[int, ...] = (256, 128, 64)
    lstm_hidden: int = 256
    lstm_layers: int = 2
    pointnet: PointNetConfig = field(default_factory=PointNetConfig)
    horizon: int = 128
    learning_rate: float = 1e-3
    gamma: float = 0.998
    lam: float = 0.95
    entropy_coef: float = 1.0
    value_coef: float = 2.0
    minibatch_size: int = 8192
    epochs: int = 8
    clip: float = 0.2
    init_std: float = 0.05
    max_std: float = 0.1
    small_init: float = 0.01
    max_grad_norm: float = 1.0
    desired_kl: float = 0.01
    normalize_reward: bool = True

    @classmethod
    def for_env(cls, env_id: str) -> PPOConfig:
        # Table 7.6: Pivot uses no entropy bonus.
        if "Pivot" in env_id:
            return cls(entropy_coef=0.0)
        # Insert: at std 0.05 -> 0.1 the first 25 iterations of cpu-small RRL
        # inserted 1 of 20 training episodes; at 0.01 -> 0.02, 11 of 20 (the
        # open loop's rate). Measured 2026-12-14, runs in BENCHMARKS.md.
        return cls(init_std=0.01, max_std=0.02)


@dataclass(frozen=True)
class Budget:
    """How much training a run gets.

    Attributes
    ----------
    name
        ``cpu-small`` or ``full``.
    num_envs
        Parallel envs, one process each.
    iterations
        PPO iterations of ``num_envs * horizon`` env steps.
    checkpoint_every
        Iterations between checkpoints.
    """

    name: str
    num_envs: int
    iterations: int
    checkpoint_every: int
    description: str


BUDGETS: Mapping[str, Budget] = {
    b.name: b for b in (
        # Fits this 2-core machine: 2 processes, 51,200 env steps, tens of minutes.
        Budget("cpu-small", num_envs=2, iterations=200, checkpoint_every=20,
               description="2 envs x 128 steps x 200 iterations = 51,200 env steps"),
        # The thesis' scale: 64 envs x 128 = one 8192 minibatch per epoch, as Table 7.6 has.
        Budget("full", num_envs=64, iterations=2000, checkpoint_every=50,
               description="64 envs x 128 steps x 2000 iterations = 16.4 M env steps"),
        # For tests only: a few iterations.
        Budget("smoke", num_envs=1, iterations=2, checkpoint_every=1,
               description="1 env x 16 steps x 2 iterations (tests)"),
    )
}


@dataclass(frozen=True)
class InsertCurriculum:
    """REFERENCE.md's Insert curriculum (after Tang and Lin et al., section 7.4.2).

    Each episode's downward offset is drawn from U[low, depth_max]; a
    positive draw starts the peg that deep in the hole. ``depth_max``
    starts at ``start``, moves by ``harder`` after an iteration whose
    finished episodes succeed more than ``up`` of the time, and by
    ``easier`` below ``down``; at ``low`` every episode is the real task.
    """

    low: float = -0.01
    start: float = 0.01
    harder: float = -0.005
    easier: float = 0.003
    up: float = 0.75
    down: float = 0.5

    def update(self, depth_max: float, success_rate: float | None) -> float:
        if success_rate is None:
            return depth_max
        if success_rate > self.up:
            depth_max += self.harder
        elif success_rate < self.down:
            depth_max += self.easier
        return float(min(max(depth_max, self.low), self.start))


@dataclass(frozen=True)
class TrainConfig:
    """Everything a run depends on; written to ``config.json``."""

    env_id: str
    method: str
    budget: Budget
    seed: int
    ppo: PPOConfig
    split: str = "train"
    perturbation: str = "narrow"
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    curriculum: InsertCurriculum | None = None
    horizon_override: int | None = None

    @property
    def horizon(self) -> int:
        return self.horizon_override or self.ppo.horizon

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["env_kwargs"] = {k: list(v) if isinstance(v, tuple) else v
                           for k, v in self.env_kwargs.items()}
        return d


def make_config(env_id: str, method: str, budget: str, seed: int, *,
                env_kwargs: Mapping[str, Any] | None = None,
                perturbation: str = "narrow", horizon: int | None = None) -> TrainConfig:
    """Check the names and resolve the thesis defaults for ``env_id``."""
    if env_id not in REGISTRY:
        raise ValueError(f"unknown env id {env_id!r}; registered: {sorted(REGISTRY)}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {sorted(METHODS)}; got {method!r}")
    if budget not in BUDGETS:
        raise ValueError(f"budget must be one of {sorted(BUDGETS)}; got {budget!r}")
    b = BUDGETS[budget]
    if budget == "smoke" and horizon is None:
        horizon = 16
    curriculum = InsertCurriculum() if "Insert" in env_id else None
    return TrainConfig(env_id, method, b, int(seed), PPOConfig.for_env(env_id),
                       perturbation=perturbation, env_kwargs=dict(env_kwargs or {}),
                       curriculum=curriculum, horizon_override=horizon)


class ReturnNormalizer:
    """Scale rewards by the running std of each env's discounted return.

    gymnasium's ``NormalizeReward`` rule, on its ``RunningMeanStd``, kept
    here (not as a wrapper) so its state is checkpointed with the run.
    """

    def __init__(self, gamma: float, num_envs: int) -> None:
        self.gamma = gamma
        self.rms = RunningMeanStd(shape=())
        self.returns = np.zeros(num_envs)

    def __call__(self, rewards: np.ndarray, dones: np.ndarray) -> np.ndarray:
        self.returns = self.returns * self.gamma + rewards
        self.rms.update(self.returns)
        self.returns = np.where(dones, 0.0, self.returns)
        return rewards / math.sqrt(float(self.rms.var) + 1e-8)

    def state(self) -> dict[str, Any]:
        return {"count": float(self.rms.count), "mean": float(self.rms.mean),
                "var": float(self.rms.var), "returns": self.returns.tolist()}

    def load(self, d: dict[str, Any]) -> None:
        self.rms.count, self.rms.mean, self.rms.var = d["count"], d["mean"], d["var"]
        self.returns = np.asarray(d["returns"], dtype=np.float64)


class SimAwarePPO(PPO):
    """PPO with the interpenetration-aware update of REFERENCE.md.

    Steps whose peg-socket penetration exceeded 1 mm (``info["drop_step"]``)
    get zero advantage after normalisation, so they contribute nothing to
    the policy gradient; the env has already scaled shallower steps' reward
    by 1 - tanh(d / 1 mm).
    """

    def compute_returns(self, obs: TensorDict, drop: torch.Tensor | None = None) -> None:
        super().compute_returns(obs)
        if drop is not None and bool(drop.any()):
            self.storage.advantages[drop.unsqueeze(-1).expand_as(self.storage.advantages)] = 0.0


def _obs_td(obs: Mapping[str, np.ndarray], batch: int) -> TensorDict:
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


def _make_env_fn(cfg: TrainConfig) -> Callable[[], gym.Env]:
    m = METHODS[cfg.method]
    kwargs = dict(cfg.env_kwargs)

    def make() -> gym.Env:
        import contactbench  # noqa: F401  (registers the ids in the worker)

        return gym.make(cfg.env_id, split=cfg.split, perturbation=cfg.perturbation,
                        obs_features=m.obs_features, action_mode=m.action_mode, **kwargs)

    return make


def make_vec_env(cfg: TrainConfig) -> gym.vector.VectorEnv:
    """``num_envs`` copies, one process each (in-process for a single env)."""
    fns = [_make_env_fn(cfg)] * cfg.budget.num_envs
    mode = gym.vector.AutoresetMode.SAME_STEP
    if cfg.budget.num_envs == 1:
        return gym.vector.SyncVectorEnv(fns, autoreset_mode=mode)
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


CURVE_FIELDS = ("iteration", "env_steps", "wall_s", "episodes", "success_rate", "mean_reward",
                "value_loss", "surrogate_loss", "entropy", "learning_rate", "policy_std",
                "curriculum_depth")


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
                 progress: Callable[[dict[str, Any]], None] | None = None) -> None:
        self.cfg, self.out, self.progress = cfg, Path(out), progress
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
            "entry_point": "contactbench.policies.ppo:load_trained",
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
        cfg = self.cfg
        torch.manual_seed(cfg.seed)
        vec = make_vec_env(cfg)
        try:
            return self._run(vec)
        finally:
            vec.close()

    def _run(self, vec: gym.vector.VectorEnv) -> dict[str, Any]:
        cfg, ppo = self.cfg, self.cfg.ppo
        n, horizon = cfg.budget.num_envs, cfg.horizon
        obs_np, _ = vec.reset(seed=cfg.seed)
        obs = _obs_td(obs_np, n)
        num_actions = int(np.prod(vec.single_action_space.shape))
        # Kept in every checkpoint, so loading a policy builds no env.
        self._spaces = {"obs_shapes": {k: list(v.shape[1:]) for k, v in obs.items()},
                        "num_actions": num_actions}
        actor, critic, _ = build_models(obs, num_actions, ppo)
        storage = RolloutStorage("rl", n, horizon, obs, [num_actions], "cpu")
        batch = n * horizon
        alg = SimAwarePPO(actor, critic, storage, num_learning_epochs=ppo.epochs,
                          num_mini_batches=max(1, batch // ppo.minibatch_size),
                          clip_param=ppo.clip, gamma=ppo.gamma, lam=ppo.lam,
                          value_loss_coef=ppo.value_coef, entropy_coef=ppo.entropy_coef,
                          learning_rate=ppo.learning_rate, max_grad_norm=ppo.max_grad_norm,
                          desired_kl=ppo.desired_kl, schedule="adaptive")
        start, depth, wall0 = 0, (cfg.curriculum.start if cfg.curriculum else None), 0.0
        norm = ReturnNormalizer(ppo.gamma, n) if ppo.normalize_reward else None
        ckpts = self.checkpoints()
        if ckpts:
            state = torch.load(ckpts[-1], map_location="cpu", weights_only=False)
            alg.load(state["alg"], None, strict=True)
            start, depth, wall0 = state["iteration"], state["curriculum_depth"], state["wall_s"]
            if norm is not None and state.get("reward_norm"):
                norm.load(state["reward_norm"])
            torch.set_rng_state(state["torch_rng"])
            # Resumed episodes restart at the checkpoint with seeds drawn from it.
            obs = _obs_td(vec.reset(seed=cfg.seed + 7919 * start)[0], n)
        if depth is not None:
            vec.call("set_curriculum_depth", depth)
        alg.train_mode()
        row: dict[str, Any] = {}
        t0 = time.perf_counter() - wall0
        for it in range(start, cfg.budget.iterations):
            drop = torch.zeros(horizon, n, dtype=torch.bool)
            ends: list[tuple[bool, bool]] = []
            rewards = []
            with torch.inference_mode():
                for t in range(horizon):
                    actions = alg.act(obs)
                    obs_np, rew, term, trunc, infos = vec.step(actions.numpy())
                    dones = np.logical_or(term, trunc)
                    obs = _obs_td(obs_np, n)
                    extras = {"time_outs": torch.as_tensor(trunc & ~term, dtype=torch.float32)}
                    scaled = norm(np.asarray(rew, np.float64), dones) if norm else rew
                    alg.process_env_step(obs, torch.as_tensor(scaled, dtype=torch.float32),
                                         torch.as_tensor(dones, dtype=torch.uint8), extras)
                    drop[t] = torch.as_tensor(_drop_flags(infos, dones, n))
                    ends.extend(_episode_ends(infos, dones))
                    rewards.append(np.asarray(rew, dtype=np.float64))
                alg.compute_returns(obs, drop)
            losses, stats = alg.update()
            valid = [ok for ok, bad in ends if not bad]
            rate = float(np.mean(valid)) if valid else None
            if cfg.curriculum is not None and depth is not None:
                depth = cfg.curriculum.update(depth, rate)
                vec.call("set_curriculum_depth", depth)
            row = {"iteration": it + 1, "env_steps": (it + 1) * n * horizon,
                   "wall_s": time.perf_counter() - t0, "episodes": len(ends),
                   "success_rate": rate, "mean_reward": float(np.mean(rewards)),
                   "value_loss": losses["value"], "surrogate_loss": losses["surrogate"],
                   "entropy": losses["entropy"],
                   "learning_rate": stats["Optimizer/learning_rate"],
                   "policy_std": stats["Model/mean_policy_std"], "curriculum_depth": depth}
            self._append_curve(row)
            last = it + 1 == cfg.budget.iterations
            if last or (it + 1) % cfg.budget.checkpoint_every == 0:
                self._save(alg, it + 1, depth, row["wall_s"], norm)
            if self.progress is not None:
                self.progress(row)
        self.plot()
        return row

    def _save(self, alg: PPO, iteration: int, depth: float | None, wall: float,
              norm: ReturnNormalizer | None) -> None:
        state = {"alg": alg.save(), "iteration": iteration, "curriculum_depth": depth,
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


def _drop_flags(infos: dict[str, Any], dones: np.ndarray, n: int) -> np.ndarray:
    flags = np.asarray(infos.get("drop_step", np.zeros(n, bool)), dtype=bool).copy()
    final = infos.get("final_info", {})
    if "drop_step" in final:
        flags[dones] = np.asarray(final["drop_step"], dtype=bool)[dones]
    return flags


def checkpoint_iteration(path: Path) -> int:
    """``model_<it>.pt`` -> it."""
    return int(path.stem.split("_")[1])


def checkpoints(directory: Path) -> list[Path]:
    """A run directory's ``model_*.pt``, oldest first."""
    return sorted(Path(directory).glob("model_*.pt"), key=checkpoint_iteration)


def read_curve(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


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
    ppo = _ppo_from_json(raw["ppo"])
    method = METHODS[raw["method"]]
    state = torch.load(path, map_location="cpu", weights_only=False)
    sample = {k: np.zeros((1, *shape), np.float32) for k, shape in state["obs_shapes"].items()}
    actor, _, _ = build_models(_obs_td(sample, 1), state["num_actions"], ppo)
    actor.load_state_dict(state["alg"]["actor_state_dict"])
    actor.eval()
    return TrainedPolicy(actor, manifest.get("name", method.name), method.obs_features,
                         method.action_mode, dict(raw.get("env_kwargs", {})))


def _ppo_from_json(d: dict[str, Any]) -> PPOConfig:
    d = dict(d)
    d["pointnet"] = PointNetConfig(**{k: tuple(v) if isinstance(v, list) else v
                                      for k, v in d["pointnet"].items()})
    for k in ("actor_hidden", "critic_hidden"):
        d[k] = tuple(d[k])
    return replace(PPOConfig(), **d)


__all__ = [
    "BUDGETS",
    "METHODS",
    "Budget",
    "InsertCurriculum",
    "Method",
    "PPOConfig",
    "ReturnNormalizer",
    "SimAwarePPO",
    "TrainConfig",
    "TrainedPolicy",
    "Trainer",
    "build_models",
    "checkpoint_iteration",
    "checkpoints",
    "load_trained",
    "make_config",
    "make_vec_env",
    "read_curve",
]
