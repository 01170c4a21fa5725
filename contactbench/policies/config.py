"""What a training run depends on, as typed frozen dataclasses written to ``config.json``.

:class:`PPOConfig` holds thesis Table 7.6; a task's
:class:`~contactbench.envs.spec.TrainSpec` overrides the fields it sets, and
its curriculum (if any) rides along in :class:`TrainConfig`. No task is named
here: :func:`make_config` reads the registry's spec.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from types import MappingProxyType
from typing import Any

from contactbench.envs.registry import check_env_kwargs, task_spec
from contactbench.envs.spec import CurriculumSpec, TaskSpec
from contactbench.policies.methods import METHODS
from contactbench.policies.networks import PointNetConfig


@dataclass(frozen=True)
class PPOConfig:
    """Table 7.6, with a task's overrides applied by :meth:`for_task`.

    ``init_std``, ``max_std`` and ``small_init`` are not in the thesis.
    rsl-rl's learnable std is unbounded, and the entropy coefficient of 1.0
    drives it to whatever bound it has. Gaussian noise on an open-loop
    residual costs a scripted nominal most of its successes (12 episodes,
    ``benchmarks/results/insert_residual_noise.json``): std 0 -> 6/12,
    0.05 -> 3/12, 0.1 -> 1/12, 0.2 and 0.3 -> 0/12. So exploration starts at
    0.05 and is capped at 0.1 (5 mm/s, 0.05 rad/s) unless the task sets
    tighter values; the actor's output layer starts near zero
    (``small_init``) so a residual policy starts at the open loop, as
    residual RL usually does.

    ``normalize_reward`` divides rewards by the running standard deviation
    of the discounted return (as gymnasium's ``NormalizeReward``). rsl-rl
    does not normalise values, unlike rl_games which IndustReal-style
    training uses; without it the first cpu-small RRL run had value losses
    of 358 to 1e7 (median 8e4) and ended at 0/30 successes against the open
    loop's 47% (``benchmarks/results/pcip_cpu_small.json``).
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
    def for_task(cls, spec: TaskSpec) -> PPOConfig:
        """The defaults with the fields ``spec.train`` sets (the reasons live with the spec)."""
        return replace(cls(), **spec.train.ppo_overrides())

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> PPOConfig:
        """The inverse of ``asdict`` after a JSON round trip (lists back to tuples)."""
        d = dict(d)
        d["pointnet"] = PointNetConfig(**{k: tuple(v) if isinstance(v, list) else v
                                          for k, v in d["pointnet"].items()})
        for k in ("actor_hidden", "critic_hidden"):
            d[k] = tuple(d[k])
        return replace(cls(), **d)


@dataclass(frozen=True)
class Budget:
    """How much training a run gets.

    Attributes
    ----------
    name
        ``cpu-small``, ``cpu-medium``, ``full`` or ``smoke``.
    num_envs
        Parallel envs, one process each.
    iterations
        PPO iterations of ``num_envs * horizon`` env steps.
    checkpoint_every
        Iterations between checkpoints.
    description
        One line for help texts.
    """

    name: str
    num_envs: int
    iterations: int
    checkpoint_every: int
    description: str


BUDGETS: Mapping[str, Budget] = MappingProxyType({
    b.name: b for b in (
        # Fits a 2-core machine: 2 processes, 51,200 env steps, tens of minutes.
        Budget("cpu-small", num_envs=2, iterations=200, checkpoint_every=20,
               description="2 envs x 128 steps x 200 iterations = 51,200 env steps"),
        # Sized for at most 2 h on a 2-core machine with the slowest method: PCIP trained at
        # 110 env steps/s on Insert-v0 (idle) and 130 on Pivot-v0 (one other process running)
        # over 3 iterations, so 640,000 steps should take 1.4-1.6 h (an estimate: no run has
        # gone to the end; BENCHMARKS.md, training throughput). Not millions: Table 7.6's
        # 8-epoch update costs more CPU per env step than the simulator on 2 cores.
        Budget("cpu-medium", num_envs=2, iterations=2500, checkpoint_every=100,
               description="2 envs x 128 steps x 2500 iterations = 640,000 env steps"),
        # The thesis' scale: 64 envs x 128 = one 8192 minibatch per epoch, as Table 7.6 has.
        Budget("full", num_envs=64, iterations=2000, checkpoint_every=50,
               description="64 envs x 128 steps x 2000 iterations = 16.4 M env steps"),
        # For tests only: a few iterations.
        Budget("smoke", num_envs=1, iterations=2, checkpoint_every=1,
               description="1 env x 16 steps x 2 iterations (tests)"),
    )
})

# The smoke budget's rollout length; not a Budget field, so config.json keeps its keys.
SMOKE_HORIZON = 16


@dataclass(frozen=True)
class TrainConfig:
    """Everything a run depends on; written to ``config.json``.

    A rerun resumes only when the JSON is equal, so adding or renaming a
    field here stops old run directories from resuming.
    """

    env_id: str
    method: str
    budget: Budget
    seed: int
    ppo: PPOConfig
    split: str = "train"
    perturbation: str = "narrow"
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    curriculum: CurriculumSpec | None = None
    horizon_override: int | None = None

    @property
    def horizon(self) -> int:
        return self.horizon_override or self.ppo.horizon

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["env_kwargs"] = {k: list(v) if isinstance(v, tuple) else v
                           for k, v in self.env_kwargs.items()}
        return d


#: The env arguments training sets itself, and the option that sets each.
TRAIN_SETS: Mapping[str, str] = MappingProxyType({
    "split": "the train split (always)", "perturbation": "--perturbation",
    "obs_features": "--method", "action_mode": "--method"})


def make_config(env_id: str, method: str, budget: str, seed: int, *,
                env_kwargs: Mapping[str, Any] | None = None,
                perturbation: str = "narrow", horizon: int | None = None) -> TrainConfig:
    """Check the names and resolve Table 7.6 with the task spec of ``env_id``."""
    spec = task_spec(env_id)
    if method not in METHODS:
        raise ValueError(f"method must be one of {sorted(METHODS)}; got {method!r}")
    if budget not in BUDGETS:
        raise ValueError(f"budget must be one of {sorted(BUDGETS)}; got {budget!r}")
    check_env_kwargs(env_id, env_kwargs or {}, TRAIN_SETS)
    if budget == "smoke" and horizon is None:
        horizon = SMOKE_HORIZON
    return TrainConfig(env_id, method, BUDGETS[budget], int(seed), PPOConfig.for_task(spec),
                       perturbation=perturbation, env_kwargs=dict(env_kwargs or {}),
                       curriculum=spec.train.curriculum, horizon_override=horizon)


__all__ = ["BUDGETS", "SMOKE_HORIZON", "Budget", "PPOConfig", "TrainConfig", "make_config"]
