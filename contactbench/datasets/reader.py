"""Read a contactbench dataset: :func:`load` -> :class:`Dataset` of typed :class:`Episode`\\ s.

Frames are read lazily, one parquet row group (one episode) at a time, so
a bank provider pays only for the episode it draws.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from contactbench.datasets.record import PlannerRecord
from contactbench.datasets.schema import (
    CB_EPISODES_PATH,
    DATA_PATH,
    EPISODES_PATH,
    FORMAT,
    INFO_PATH,
    MANIFEST_PATH,
    TIMINGS_PATH,
    WORK_DIR,
    Feature,
)
from contactbench.envs.nominal import NominalTrajectory


class DatasetError(ValueError):
    """A path that is not a (finished) contactbench dataset; the message says what to do."""


@dataclass(frozen=True)
class DatasetInfo:
    """A dataset's header (from ``meta/contactbench.json``).

    Attributes
    ----------
    root
        The dataset folder.
    kind
        ``"nominal"`` (a bank: frames are the nominal's knots) or ``"rollout"``
        (frames are env steps).
    env_id, env_version, split, perturbation, env_kwargs
        The env the episodes come from.
    fps
        Frames per second.
    features
        Feature name -> :class:`~contactbench.datasets.schema.Feature` (logical shapes).
    total_episodes, total_frames
        Counts.
    generation
        The generation spec (seed, episodes, seeds, policy).
    versions
        Package versions at generation.
    manifest
        The whole manifest.
    """

    root: Path
    kind: str
    env_id: str
    env_version: int
    split: str
    perturbation: str
    env_kwargs: dict[str, Any]
    fps: float
    features: dict[str, Feature]
    total_episodes: int
    total_frames: int
    generation: dict[str, Any]
    versions: dict[str, Any]
    manifest: dict[str, Any] = field(repr=False)

    @property
    def contact_points(self) -> int:
        """C, the rows of the padded nominal contact cloud."""
        return self.features["nominal.contact_mask"].shape[0]


@dataclass(frozen=True, eq=False)
class Episode:
    """One episode with typed fields; :attr:`frames` loads on first access.

    Attributes
    ----------
    index
        Episode index in the dataset (0..N-1).
    seed
        The env seed of its reset.
    kind
        ``"nominal"`` or ``"rollout"``.
    length
        Frames.
    env_id, env_version, split, perturbation
        Its env.
    context, context_hat
        The true context c and the observed c-hat (JSON values; arrays as lists).
    context_key
        The bank lookup key (:func:`~contactbench.datasets.schema.context_key`).
    planner
        Name, version, parameters, status, iterations, stats and time of the nominal's plan.
    rng_state
        ``env.np_random.bit_generator.state`` at the end of the reset.
    outcome
        Rollouts: success, return, steps, max penetration, invalid, policy; else None.
    final_observation : (D,) float32, rollouts: the flattened observation after the
        last step (empty for banks)
    """

    index: int
    seed: int
    kind: str
    length: int
    env_id: str
    env_version: int
    split: str
    perturbation: str
    context: dict[str, Any]
    context_hat: dict[str, Any]
    context_key: str
    planner: PlannerRecord
    rng_state: dict[str, Any]
    outcome: dict[str, Any] | None
    final_observation: np.ndarray
    _dataset: Dataset = field(repr=False)

    @cached_property
    def frames(self) -> dict[str, np.ndarray]:
        """Feature name -> (T, *shape) array; scalars (T,)."""
        return self._dataset._frames(self.index)

    def nominal(self) -> NominalTrajectory:
        """The episode's nominal trajectory (for a bank: exactly what the planner returned)."""
        fr = self.frames
        if self.kind != "nominal":
            raise ValueError("nominal() rebuilds a bank episode; a rollout's frames hold the "
                             "nominal only at knot min(t, K-1). Load a nominal bank instead")
        return NominalTrajectory(
            dt=1.0 / self._dataset.info.fps, ee_poses=fr["nominal.ee_pose"],
            command_poses=fr["nominal.command_pose"],
            command_twists=fr["nominal.command_twist"],
            object_poses=fr["nominal.object_pose"],
            contact_points=fr["nominal.contact_points"],
            contact_mask=fr["nominal.contact_mask"], wrenches=fr["nominal.wrenches"],
            goal=fr["nominal.goal"][0])


class Dataset(Sequence[Episode]):
    """A loaded dataset: a sequence of episodes in index order, plus :attr:`info`."""

    def __init__(self, root: Path) -> None:
        self.root = root
        manifest = _read_json(root / MANIFEST_PATH, root)
        if manifest.get("format") != FORMAT:
            raise DatasetError(f"{root / MANIFEST_PATH} is not a contactbench manifest")
        info = _read_json(root / INFO_PATH, root)
        env = manifest["env"]
        self.info = DatasetInfo(
            root=root, kind=manifest["kind"], env_id=env["id"], env_version=env["version"],
            split=env["split"], perturbation=env["perturbation"],
            env_kwargs=dict(env.get("kwargs") or {}), fps=float(info["fps"]),
            features={k: Feature.from_json(k, v) for k, v in manifest["features"].items()},
            total_episodes=int(info["total_episodes"]), total_frames=int(info["total_frames"]),
            generation=manifest["generation"], versions=manifest["versions"],
            manifest=manifest)
        self._lerobot_info = info
        self._episodes = self._read_episodes()
        self._files: dict[tuple[int, int], pq.ParquetFile] = {}

    def _read_episodes(self) -> list[Episode]:
        cb = pq.read_table(self.root / CB_EPISODES_PATH).to_pylist()
        idx = pq.read_table(self.root / EPISODES_PATH.format(chunk_index=0, file_index=0))
        self._index = {r["episode_index"]: r for r in idx.to_pylist()}
        try:
            timings = json.loads((self.root / TIMINGS_PATH).read_text())["episodes"]
        except (OSError, ValueError, KeyError):
            timings = {}
        out = []
        for r in cb:
            t = timings.get(str(r["episode_index"])) or {}
            planner = PlannerRecord(
                r["planner_name"], r["planner_version"], json.loads(r["planner_params"]),
                r["planner_status"], r["planner_iterations"], json.loads(r["planner_stats"]),
                t.get("planner_time_s"))
            out.append(Episode(
                index=r["episode_index"], seed=r["seed"], kind=r["kind"], length=r["length"],
                env_id=r["env_id"], env_version=r["env_version"], split=r["split"],
                perturbation=r["perturbation"], context=json.loads(r["context"]),
                context_hat=json.loads(r["context_hat"]), context_key=r["context_key"],
                planner=planner, rng_state=json.loads(r["rng_state"]),
                outcome=None if r["outcome"] is None else json.loads(r["outcome"]),
                final_observation=np.asarray(r["final_observation"] or [], np.float32),
                _dataset=self))
        return out

    def __len__(self) -> int:
        return len(self._episodes)

    def __getitem__(self, i):  # type: ignore[override]
        return self._episodes[i]

    def __iter__(self) -> Iterator[Episode]:
        return iter(self._episodes)

    @property
    def seeds(self) -> list[int]:
        return [e.seed for e in self._episodes]

    @cached_property
    def by_context_key(self) -> Mapping[str, Episode]:
        """Bank lookup: context key -> episode (the first, should two resets coincide)."""
        out: dict[str, Episode] = {}
        for e in self._episodes:
            out.setdefault(e.context_key, e)
        return out

    def _file(self, chunk: int, file: int) -> pq.ParquetFile:
        key = (chunk, file)
        if key not in self._files:
            self._files[key] = pq.ParquetFile(
                self.root / DATA_PATH.format(chunk_index=chunk, file_index=file))
        return self._files[key]

    def _frames(self, i: int) -> dict[str, np.ndarray]:
        row = self._index[i]
        key = (row["data/chunk_index"], row["data/file_index"])
        pf = self._file(*key)
        file_first = min(r["dataset_from_index"] for r in self._index.values()
                         if (r["data/chunk_index"], r["data/file_index"]) == key)
        start = row["dataset_from_index"] - file_first
        n = row["dataset_to_index"] - row["dataset_from_index"]
        # Our writer puts one episode per row group: read only that one (offsets from the
        # footer, no data read); another writer's grouping falls back to a slice.
        offsets = np.cumsum([0] + [pf.metadata.row_group(g).num_rows
                                   for g in range(pf.num_row_groups)])
        hit = np.flatnonzero((offsets[:-1] == start) & (np.diff(offsets) == n))
        table = pf.read_row_group(int(hit[0])) if len(hit) else pf.read().slice(start, n)
        return {name: f.values(table.column(name)) for name, f in self.info.features.items()}

    def __repr__(self) -> str:
        i = self.info
        return (f"Dataset({str(self.root)!r}, kind={i.kind!r}, env={i.env_id!r}, "
                f"episodes={i.total_episodes}, frames={i.total_frames})")


def _read_json(path: Path, root: Path) -> dict[str, Any]:
    if not path.is_file():
        if (root / WORK_DIR).is_dir():
            raise DatasetError(f"{root} is an unfinished generation (no {MANIFEST_PATH} yet); "
                               "rerun the same `contactbench dataset generate` command to "
                               "finish it")
        raise DatasetError(f"{root} is not a contactbench dataset: {path.relative_to(root)} is "
                           "missing (pass a folder written by `contactbench dataset generate`)")
    try:
        return json.loads(path.read_text())
    except ValueError as exc:
        raise DatasetError(f"{path} is not valid JSON: {exc}") from None


def load(path: str | Path) -> Dataset:
    """Load the dataset in ``path`` (a folder written by ``contactbench dataset generate``).

    Raises
    ------
    DatasetError
        When ``path`` is not a finished contactbench dataset (the message says what to pass).
    """
    root = Path(path)
    if not root.is_dir():
        raise DatasetError(f"{str(path)!r} is not a folder; pass a dataset folder written by "
                           "`contactbench dataset generate`")
    return Dataset(root)


__all__ = ["Dataset", "DatasetError", "DatasetInfo", "Episode", "load"]
