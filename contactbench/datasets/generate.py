"""``contactbench dataset generate``: parallel, deterministic, atomic and resumable.

Episode i is reset with seed ``episode_seeds(seed, episodes)[i]`` and its
shard's bytes depend only on that seed, so any number of workers, in any
order, gives the same shards. Workers only compute: they return a shard's
bytes and the driver writes it (temp name + ``os.replace``), so a remote
Ray cluster needs no shared disk and a kill leaves complete shards only.
A rerun of the same command skips the episodes whose shards exist and
match the SHA-256 written beside them (one without a digest must read
back whole); a damaged shard is generated again, to the same bytes. The
finalize step then packs the shards in episode order (writer.finalize).
A rerun over a finished dataset checks its checksums and, when a file is
damaged, raises :class:`~contactbench.datasets.errors.DatasetCorrupt`
rather than reporting it complete.
"""

from __future__ import annotations

import contextlib
import fcntl
import inspect
import json
import time
from collections.abc import Iterator, Mapping
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import gymnasium as gym
from tqdm.auto import tqdm

from contactbench.datasets.errors import DatasetCorrupt, DatasetError, why
from contactbench.datasets.reader import load
from contactbench.datasets.record import features_for, record_nominal, record_rollout
from contactbench.datasets.schema import (
    MANIFEST_PATH,
    WORK_DIR,
    canonical_json,
    env_version,
    to_jsonable,
)
from contactbench.datasets.writer import (
    DatasetHeader,
    atomic_write_json,
    finalize,
    shard_bytes,
    shard_header,
    shard_path,
    shard_problem,
    timing_path,
    write_shard,
)
from contactbench.envs.context import PERTURBATIONS, SPLITS, check_choice
from contactbench.envs.registry import REGISTRY
from contactbench.evaluation import episode_seeds, make_env, package_versions

EXECUTORS = ("local", "ray")
# Keyword arguments generate sets itself, so --env-kwargs may not.
RESERVED_KWARGS = ("split", "perturbation", "nominal", "obs_features", "action_mode",
                   "render_mode")


@dataclass(frozen=True)
class GenerateSpec:
    """What to generate; two runs with equal specs write the same bytes.

    Attributes
    ----------
    env_id
        A registered id, e.g. ``"contactbench/Pivot-v0"``.
    split, perturbation
        Table 7.4 / 7.5.
    episodes
        N; episode i uses seed ``episode_seeds(seed, N)[i]``.
    seed
        The seed the episode seeds derive from (as ``contactbench eval --seed``).
    policy
        None: a nominal bank (one episode per reset, frames = knots); or
        ``"open-loop"`` / a policy-package directory: rollouts of that policy.
    env_kwargs
        Extra env keyword arguments (JSON values), e.g. ``{"objects": ["peg"]}``.
    """

    env_id: str
    split: str = "train"
    perturbation: str = "narrow"
    episodes: int = 10
    seed: int = 0
    policy: str | None = None
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.env_id not in REGISTRY:
            raise ValueError(f"unknown env id {self.env_id!r}; registered: {sorted(REGISTRY)}")
        check_choice("split", self.split, SPLITS)
        check_choice("perturbation", self.perturbation, PERTURBATIONS)
        if isinstance(self.episodes, bool) or not isinstance(self.episodes, int) \
                or self.episodes < 1:
            raise ValueError(f"episodes must be an integer >= 1; got {self.episodes!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0; got {self.seed!r}")
        kwargs = to_jsonable(dict(self.env_kwargs))
        bad = [k for k in kwargs if k in RESERVED_KWARGS]
        if bad:
            raise ValueError(f"env kwargs {bad} are set by generate; use --split, "
                             "--perturbation and --policy instead")
        unknown = [k for k in kwargs if k not in env_parameters(self.env_id)]
        if unknown:
            raise ValueError(f"{self.env_id} takes no keyword arguments {unknown}; it takes "
                             f"{sorted(env_parameters(self.env_id))}")
        object.__setattr__(self, "env_kwargs", kwargs)

    @property
    def kind(self) -> str:
        return "nominal" if self.policy is None else "rollout"

    @property
    def seeds(self) -> list[int]:
        return episode_seeds(self.seed, self.episodes)

    def to_json(self) -> dict[str, Any]:
        """The run-defining fields (workers and executor are not among them)."""
        return {"env_id": self.env_id, "split": self.split, "perturbation": self.perturbation,
                "episodes": self.episodes, "seed": self.seed, "policy": self.policy,
                "env_kwargs": dict(self.env_kwargs), "seeds": self.seeds}


@dataclass(frozen=True)
class GenerateResult:
    """What a :func:`generate` call did.

    Attributes
    ----------
    root
        The dataset folder.
    manifest
        Its manifest.
    generated
        Episodes generated by this call (``repaired`` included).
    skipped
        Episodes whose shards a previous run had already written.
    wall_s
        Wall time of the call.
    repaired
        Episodes whose shard was there but damaged, and was generated again.
    """

    root: Path
    manifest: dict[str, Any]
    generated: int
    skipped: int
    wall_s: float
    repaired: int = 0


def env_parameters(env_id: str) -> set[str]:
    """Keyword arguments the env class of ``env_id`` accepts (its own and its bases')."""
    entry = REGISTRY[env_id].entry_point
    module, _, name = entry.partition(":")
    cls = getattr(__import__(module, fromlist=[name]), name)
    out: set[str] = set()
    for klass in cls.__mro__:
        init = klass.__dict__.get("__init__")
        if init is not None:
            out |= {p.name for p in inspect.signature(init).parameters.values()
                    if p.kind is p.KEYWORD_ONLY}
    return out


# -- workers ---------------------------------------------------------------------------------

_CACHE: dict[str, tuple[gym.Env, Any]] = {}


def _env_for(spec: GenerateSpec) -> tuple[gym.Env, Any]:
    key = canonical_json(spec.to_json())
    if key not in _CACHE:
        if spec.policy is None:
            # Observation features do not change the nominal; "rl" is the cheapest.
            env = gym.make(spec.env_id, split=spec.split, perturbation=spec.perturbation,
                           nominal="online", obs_features="rl", **spec.env_kwargs)
            policy = None
        else:
            from contactbench.policies.base import load_policy

            policy = load_policy(spec.policy)
            env = make_env(spec.env_id, policy, spec.split, spec.perturbation,
                           dict(spec.env_kwargs))
        _CACHE[key] = (env, policy)
    return _CACHE[key]


def episode_task(spec_json: str, index: int, seed: int) -> tuple[int, bytes, dict[str, Any]]:
    """Worker: record episode ``index`` (reset seed ``seed``) -> (index, shard bytes, timings).

    Importable by name, so process pools and Ray workers can run it.
    """
    spec = GenerateSpec(**{k: v for k, v in json.loads(spec_json).items() if k != "seeds"})
    env, policy = _env_for(spec)
    try:
        rec = record_nominal(env, seed) if policy is None else record_rollout(env, policy, seed)
    except Exception as exc:  # a bug, not a planner failure (those are statuses)
        raise RuntimeError(f"episode {index} (seed {seed}) of {spec.env_id} failed: "
                           f"{type(exc).__name__}: {exc}") from exc
    features = features_for(env, spec.kind)
    fps = 1.0 / env.unwrapped.dt
    return index, shard_bytes(rec, features, fps), {**rec.timings,
                                                    "status": rec.meta["planner_status"]}


def _run_local(spec_json: str, items: list[tuple[int, int]], workers: int
               ) -> Iterator[tuple[int, bytes, dict[str, Any]]]:
    if workers == 1:
        for i, s in items:
            yield episode_task(spec_json, i, s)
        return
    # spawn: pybullet and BLAS state are never shared with a forked parent.
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        futures = [pool.submit(episode_task, spec_json, i, s) for i, s in items]
        try:
            for fut in as_completed(futures):
                yield fut.result()
        except BaseException:
            for f in futures:
                f.cancel()
            raise


def _run_ray(spec_json: str, items: list[tuple[int, int]], workers: int,
             address: str | None) -> Iterator[tuple[int, bytes, dict[str, Any]]]:
    try:
        import ray
    except ImportError:
        raise DatasetError("--executor ray needs Ray (pip install 'ray[default]'), or use "
                           "--executor local") from None
    if address is None:
        ray.init(num_cpus=workers, ignore_reinit_error=True, log_to_driver=False)
    else:
        ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
    task = ray.remote(num_cpus=1)(episode_task)
    refs = [task.remote(spec_json, i, s) for i, s in items]
    while refs:
        done, refs = ray.wait(refs, num_returns=1)
        yield ray.get(done[0])


@contextlib.contextmanager
def _locked(root: Path) -> Iterator[None]:
    """One generator per folder at a time (a second one would race the finalize)."""
    root.mkdir(parents=True, exist_ok=True)
    with open(root / ".lock", "w") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise DatasetError(f"another `contactbench dataset generate` is writing {root}; "
                               "wait for it or pass another --out") from None
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _check_folder(root: Path, spec: GenerateSpec) -> bool:
    """True when ``root`` already holds this finished dataset; raise when it holds another."""
    want = spec.to_json()
    manifest = root / MANIFEST_PATH
    if manifest.is_file():
        try:
            have = json.loads(manifest.read_text()).get("generation", {}).get("spec")
        except (OSError, ValueError, AttributeError) as exc:
            raise DatasetCorrupt(root, MANIFEST_PATH,
                                 f"is not valid JSON ({why(exc, root)})") from None
        if have != want:
            raise DatasetError(f"{root} holds a dataset generated with other settings "
                               f"({_diff(have, want)}); pass another --out or delete it")
        load(root).check()  # a damaged dataset is not reported complete
        return True
    run = root / WORK_DIR / "run.json"
    if run.is_file():
        try:
            have = json.loads(run.read_text())
        except (OSError, ValueError) as exc:
            raise DatasetError(
                f"{root}: {WORK_DIR}/run.json, the settings of an unfinished generation, is "
                f"unreadable ({why(exc, root)}); delete the folder and generate again, or "
                "pass another --out") from None
        if have != want:
            raise DatasetError(f"{root} holds an unfinished generation with other settings "
                               f"({_diff(have, want)}); rerun that command, pass another "
                               "--out, or delete the folder")
        return False
    others = [p.name for p in root.iterdir() if p.name != ".lock"]
    if others:
        raise DatasetError(f"{root} is not empty and is not a contactbench dataset "
                           f"({sorted(others)[:5]}); pass a new or empty --out folder")
    atomic_write_json(run, want)
    return False


def _diff(have: Any, want: dict[str, Any]) -> str:
    if not isinstance(have, dict):
        return "unreadable settings"
    keys = [k for k in want if k != "seeds" and have.get(k) != want[k]]
    return ", ".join(f"{k}: {have.get(k)!r} there, {want[k]!r} now" for k in keys) or "seeds"


def generate(spec: GenerateSpec, out: str | Path, *, workers: int = 1,
             executor: str = "local", ray_address: str | None = None,
             progress: bool = True) -> GenerateResult:
    """Generate (or finish) the dataset of ``spec`` in ``out``.

    Parameters
    ----------
    spec
        What to generate.
    out
        The dataset folder (created; an unfinished one of the same spec is resumed).
    workers
        Parallel workers (processes for ``"local"``; CPUs asked of a local Ray).
    executor
        ``"local"`` (a process pool; in-process for one worker) or ``"ray"``.
    ray_address
        With ``"ray"``: an existing cluster's address (``ray://host:10001``,
        ``auto``); None starts a local Ray.
    progress
        Show a progress bar (stderr).

    Raises
    ------
    DatasetError
        ``out`` holds something else, or Ray is missing.
    """
    check_choice("executor", executor, EXECUTORS)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1; got {workers!r}")
    if ray_address is not None and executor != "ray":
        raise ValueError("--ray-address needs --executor ray")
    root = Path(out)
    t0 = time.perf_counter()
    with _locked(root):
        if _check_folder(root, spec):
            import shutil

            shutil.rmtree(root / WORK_DIR, ignore_errors=True)  # a kill after the manifest
            manifest = json.loads((root / MANIFEST_PATH).read_text())
            return GenerateResult(root, manifest, 0, spec.episodes, time.perf_counter() - t0)
        shards = root / WORK_DIR / "shards"
        shards.mkdir(parents=True, exist_ok=True)
        for stray in shards.glob(".*.tmp-*"):  # a killed run's unfinished temp files
            stray.unlink(missing_ok=True)
        seeds = spec.seeds
        items = [(i, s) for i, s in enumerate(seeds) if shard_problem(root, i) is not None]
        # Shards that are there but damaged: generated again, to the bytes they should hold.
        repaired = sum(shard_path(root, i).is_file() for i, _ in items)
        spec_json = json.dumps(spec.to_json())
        if spec.policy is not None and not spec.policy == "open-loop":
            # Workers may run elsewhere: hand them an absolute policy path.
            d = spec.to_json()
            d["policy"] = str(Path(spec.policy).resolve())
            spec_json = json.dumps(d)
        ok = done = 0
        bar = tqdm(total=spec.episodes, initial=spec.episodes - len(items),
                   desc=f"{spec.kind} {spec.env_id}", unit="ep", disable=not progress,
                   dynamic_ncols=True)
        try:
            runner = (_run_local(spec_json, items, workers) if executor == "local"
                      else _run_ray(spec_json, items, workers, ray_address))
            for index, data, timing in runner:
                write_shard(root, index, data)
                atomic_write_json(timing_path(root, index), timing)
                ok += timing.get("status") == "SUCCESS"
                done += 1
                bar.set_postfix_str(f"planner ok {ok}/{done}", refresh=False)
                bar.update(1)
        finally:
            bar.close()
        features, fps = shard_header(shard_path(root, 0))
        header = DatasetHeader(
            kind=spec.kind,
            env={"id": spec.env_id, "version": env_version(spec.env_id), "split": spec.split,
                 "perturbation": spec.perturbation, "kwargs": dict(spec.env_kwargs)},
            generation={"spec": spec.to_json(), "policy": _policy_json(spec)},
            fps=fps, features=features, task=f"{spec.env_id} {spec.kind}",
            versions=package_versions())
        manifest = finalize(root, header, spec.episodes)
    return GenerateResult(root, manifest, len(items), spec.episodes - len(items),
                          time.perf_counter() - t0, repaired)


def _policy_json(spec: GenerateSpec) -> dict[str, Any] | None:
    if spec.policy is None:
        return None
    from contactbench.policies.base import load_policy

    p = load_policy(spec.policy)
    return {"spec": spec.policy, "name": str(p.name), "obs_features": p.obs_features,
            "action_mode": p.action_mode}


__all__ = ["EXECUTORS", "GenerateResult", "GenerateSpec", "episode_task", "generate"]

