"""Read a contactbench dataset: :func:`load` -> :class:`Dataset` of typed :class:`Episode`\\ s.

Frames are read lazily, one parquet row group (one episode) at a time, so
a bank provider pays only for the episode it draws.

Damage is caught where it is read, with the manifest's SHA-256 checksums:
:func:`load` checks that every listed file is there and hashes every
``meta/`` file (all small); a data file is hashed the first time one of
its episodes is read (once per :class:`Dataset`), so a bit flip that
leaves a parquet file readable with other values is refused as surely as
a truncated one. :meth:`Dataset.check` hashes every file at once. Each
refusal is a :class:`DatasetCorrupt` naming the file and pointing to
``contactbench dataset verify``. The manifest itself has no checksum: it
is checked for valid JSON with the expected fields, and an edit that keeps
it valid shows up only where it contradicts the files.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from contactbench.datasets.errors import DatasetCorrupt, DatasetError, why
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
from contactbench.datasets.writer import READ_ERRORS, sha256_file
from contactbench.envs.nominal import NominalTrajectory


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
        try:
            checks = manifest["checksums"]
            if not (isinstance(checks, dict)
                    and all(isinstance(v, str) for v in checks.values())):
                raise TypeError("checksums is not a file -> SHA-256 mapping")
            env = manifest["env"]
            features = {k: Feature.from_json(k, v) for k, v in manifest["features"].items()}
            kind, generation, versions = (manifest["kind"], manifest["generation"],
                                          manifest["versions"])
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise DatasetCorrupt(root, MANIFEST_PATH,
                                 f"lacks an expected field ({why(exc, root)})") from None
        self._checksums: dict[str, str] = checks
        self._checked: set[str] = set()
        # Every listed file must be there; the small meta/ files are hashed now.
        for rel in sorted(checks):
            if not (root / rel).is_file():
                raise DatasetCorrupt(root, rel, "is missing (listed in the manifest)")
        for rel in sorted(checks):
            if not rel.startswith("data/"):
                self._check_file(rel)
        info = _read_json(root / INFO_PATH, root)
        try:
            self.info = DatasetInfo(
                root=root, kind=kind, env_id=env["id"], env_version=env["version"],
                split=env["split"], perturbation=env["perturbation"],
                env_kwargs=dict(env.get("kwargs") or {}), fps=float(info["fps"]),
                features=features, total_episodes=int(info["total_episodes"]),
                total_frames=int(info["total_frames"]), generation=generation,
                versions=versions, manifest=manifest)
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise DatasetCorrupt(root, INFO_PATH, f"lacks an expected field "
                                 f"({why(exc, root)})") from None
        self._lerobot_info = info
        self._episodes = self._read_episodes()
        self._files: dict[tuple[int, int], pq.ParquetFile] = {}

    def _check_file(self, rel: str) -> None:
        """Hash ``rel`` against the manifest (once); DatasetCorrupt when it differs."""
        if rel in self._checked or rel not in self._checksums:
            return
        path = self.root / rel
        try:
            digest = sha256_file(path)
        except FileNotFoundError:
            raise DatasetCorrupt(self.root, rel, "is missing (listed in the manifest)") from None
        except OSError as exc:
            raise DatasetCorrupt(self.root, rel, f"is unreadable ({why(exc, self.root)})"
                                 ) from None
        if digest != self._checksums[rel]:
            raise DatasetCorrupt(self.root, rel, "does not match its checksum in "
                                 f"{MANIFEST_PATH} (changed or corrupted)")
        self._checked.add(rel)

    def check(self) -> None:
        """Hash every checksummed file now, data files included.

        Raises
        ------
        DatasetCorrupt
            For the first file that is missing or differs from the manifest's checksum.
        """
        for rel in sorted(self._checksums):
            self._check_file(rel)

    def _read_table(self, rel: str) -> pa.Table:
        self._check_file(rel)
        try:
            return pq.read_table(self.root / rel)
        except FileNotFoundError:
            raise DatasetCorrupt(self.root, rel, "is missing") from None
        except READ_ERRORS as exc:
            raise DatasetCorrupt(self.root, rel, f"is unreadable ({why(exc, self.root)})"
                                 ) from None

    def _read_episodes(self) -> list[Episode]:
        ep_rel = EPISODES_PATH.format(chunk_index=0, file_index=0)
        cb = self._read_table(CB_EPISODES_PATH).to_pylist()
        idx = self._read_table(ep_rel)
        try:
            self._index = {r["episode_index"]: r for r in idx.to_pylist()}
        except (KeyError, TypeError) as exc:
            raise DatasetCorrupt(self.root, ep_rel, f"has bad rows ({why(exc, self.root)})"
                                 ) from None
        timings = self._read_timings()
        out = []
        try:
            for r in cb:
                t = timings.get(str(r["episode_index"])) or {}
                planner = PlannerRecord(
                    r["planner_name"], r["planner_version"], json.loads(r["planner_params"]),
                    r["planner_status"], r["planner_iterations"],
                    json.loads(r["planner_stats"]), t.get("planner_time_s"))
                out.append(Episode(
                    index=r["episode_index"], seed=r["seed"], kind=r["kind"],
                    length=r["length"], env_id=r["env_id"], env_version=r["env_version"],
                    split=r["split"], perturbation=r["perturbation"],
                    context=json.loads(r["context"]),
                    context_hat=json.loads(r["context_hat"]), context_key=r["context_key"],
                    planner=planner, rng_state=json.loads(r["rng_state"]),
                    outcome=None if r["outcome"] is None else json.loads(r["outcome"]),
                    final_observation=np.asarray(r["final_observation"] or [], np.float32),
                    _dataset=self))
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise DatasetCorrupt(self.root, CB_EPISODES_PATH,
                                 f"has bad rows ({why(exc, self.root)})") from None
        lost = sorted({e.index for e in out} - set(self._index))
        if lost:
            raise DatasetCorrupt(self.root, ep_rel, f"has no rows for episodes {lost[:10]}")
        return out

    def _read_timings(self) -> dict[str, Any]:
        """Episode -> wall times; their values vary between runs and are not checksummed."""
        path = self.root / TIMINGS_PATH
        try:
            doc = json.loads(path.read_text())
        except FileNotFoundError:
            raise DatasetCorrupt(self.root, TIMINGS_PATH, "is missing") from None
        except (OSError, ValueError) as exc:
            raise DatasetCorrupt(self.root, TIMINGS_PATH, "is not valid JSON "
                                 f"({why(exc, self.root)})") from None
        timings = doc.get("episodes", {}) if isinstance(doc, dict) else None
        if not isinstance(timings, dict):
            raise DatasetCorrupt(self.root, TIMINGS_PATH,
                                 "is not a JSON object with an episodes mapping")
        return {k: v if isinstance(v, dict) else {} for k, v in timings.items()}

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
            rel = DATA_PATH.format(chunk_index=chunk, file_index=file)
            self._check_file(rel)
            try:
                self._files[key] = pq.ParquetFile(self.root / rel)
            except FileNotFoundError:
                raise DatasetCorrupt(self.root, rel, "is missing") from None
            except READ_ERRORS as exc:
                raise DatasetCorrupt(self.root, rel, f"is unreadable ({why(exc, self.root)})"
                                     ) from None
        return self._files[key]

    def _frames(self, i: int) -> dict[str, np.ndarray]:
        row = self._index[i]
        key = (row["data/chunk_index"], row["data/file_index"])
        pf = self._file(*key)
        try:
            return self._read_frames(pf, key, row)
        except READ_ERRORS as exc:
            rel = DATA_PATH.format(chunk_index=key[0], file_index=key[1])
            raise DatasetCorrupt(self.root, rel, f"is unreadable at episode {i} "
                                 f"({why(exc, self.root)})") from None

    def _read_frames(self, pf: pq.ParquetFile, key: tuple[int, int], row: dict[str, Any]
                     ) -> dict[str, np.ndarray]:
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
    rel = path.relative_to(root).as_posix()
    if not path.is_file():
        if (root / WORK_DIR).is_dir():
            raise DatasetError(f"{root} is an unfinished generation (no {MANIFEST_PATH} yet); "
                               "rerun the same `contactbench dataset generate` command to "
                               "finish it")
        if rel == MANIFEST_PATH and _is_ours(root):
            raise DatasetCorrupt(root, rel, "is missing (the other dataset files are there)")
        if rel != MANIFEST_PATH:
            raise DatasetCorrupt(root, rel, "is missing")
        raise DatasetError(f"{root} is not a contactbench dataset: {rel} is "
                           "missing (pass a folder written by `contactbench dataset generate`)")
    try:
        out = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise DatasetCorrupt(root, rel, f"is not valid JSON ({why(exc, root)})") from None
    if not isinstance(out, dict):
        raise DatasetCorrupt(root, rel, f"holds a JSON {type(out).__name__}, not an object")
    return out


def _is_ours(root: Path) -> bool:
    """Whether ``meta/info.json`` says contactbench wrote the folder (its "contactbench" field)."""
    try:
        return "contactbench" in json.loads((root / INFO_PATH).read_text())
    except (OSError, ValueError, TypeError):
        return (root / "meta" / "contactbench").is_dir()


def load(path: str | Path) -> Dataset:
    """Load the dataset in ``path`` (a folder written by ``contactbench dataset generate``).

    Raises
    ------
    DatasetCorrupt
        When a file of the dataset is missing, unreadable or differs from its checksum
        (see the module docstring for what is checked when).
    DatasetError
        When ``path`` is not a finished contactbench dataset (the message says what to pass).
    """
    root = Path(path)
    if not root.is_dir():
        raise DatasetError(f"{str(path)!r} is not a folder; pass a dataset folder written by "
                           "`contactbench dataset generate`")
    return Dataset(root)


__all__ = ["Dataset", "DatasetCorrupt", "DatasetError", "DatasetInfo", "Episode", "load"]
