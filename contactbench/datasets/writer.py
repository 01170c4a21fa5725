"""Write episodes: per-episode shards, then one deterministic finalize into the LeRobot layout.

Every file appears atomically (written under a hidden temporary name in
the same folder, flushed, then ``os.replace``d), so a reader never sees a
partial file. Parquet bytes depend only on the data: fixed writer options
(zstd, one row group per episode, statistics on) and no timestamps in the
file metadata; wall times go to ``meta/contactbench/timings.json``, the one
file the checksums leave out.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from contactbench.datasets.errors import DatasetError, why
from contactbench.datasets.record import EpisodeRecord
from contactbench.datasets.schema import (
    AUTO_FEATURES,
    CB_EPISODE_SCHEMA,
    CB_EPISODES_PATH,
    CHUNKS_SIZE,
    CODEBASE_VERSION,
    DATA_FILES_SIZE_MB,
    DATA_PATH,
    EPISODES_PATH,
    FORMAT,
    INFO_PATH,
    MANIFEST_PATH,
    ROBOT_TYPE,
    SCHEMA_VERSION,
    STATS_PATH,
    TASKS_PATH,
    TIMINGS_PATH,
    UNCHECKED,
    WORK_DIR,
    Feature,
    frame_schema,
)

PARQUET_OPTIONS: dict[str, Any] = {"compression": "zstd", "write_statistics": True,
                                   "use_dictionary": False}
META_KEY = b"contactbench.episode"
FINAL_OBS_KEY = b"contactbench.final_observation"
FEATURES_KEY = b"contactbench.features"
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
# What json and pyarrow raise for a damaged file (ArrowInvalid is a ValueError; a mangled
# encoding can give ArrowNotImplementedError, which is neither).
READ_ERRORS = (OSError, ValueError, TypeError, KeyError, IndexError, pa.ArrowException)


@dataclass(frozen=True)
class DatasetHeader:
    """What finalize needs besides the shards.

    Attributes
    ----------
    kind
        ``"nominal"`` or ``"rollout"``.
    env
        ``{"id", "version", "split", "perturbation", "kwargs"}``.
    generation
        The generation spec (JSON): seed, episodes, seeds, policy.
    fps
        Frames per second (1 / the env's control period).
    features
        Per-frame features, without LeRobot's automatic ones.
    task
        LeRobot's task string.
    versions
        Package versions.
    """

    kind: str
    env: Mapping[str, Any]
    generation: Mapping[str, Any]
    fps: float
    features: tuple[Feature, ...]
    task: str
    versions: Mapping[str, Any]


# -- atomic files ----------------------------------------------------------------------------

def _tmp_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path``: it then holds nothing, the old or the new bytes, never part."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp_name(path)
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_json(path: Path, obj: Any) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=False) + "\n").encode())


def parquet_bytes(table: pa.Table) -> bytes:
    """``table`` as parquet bytes, one row group, fixed options (same table, same bytes)."""
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, row_group_size=max(1, table.num_rows), **PARQUET_OPTIONS)
    return sink.getvalue().to_pybytes()


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# -- shards ----------------------------------------------------------------------------------

def shard_path(root: Path, index: int) -> Path:
    return root / WORK_DIR / "shards" / f"episode-{index:06d}.parquet"


def timing_path(root: Path, index: int) -> Path:
    return root / WORK_DIR / "shards" / f"episode-{index:06d}.timing.json"


def digest_path(root: Path, index: int) -> Path:
    """The shard's SHA-256 (hex), written before the shard so that a resume can check it."""
    return root / WORK_DIR / "shards" / f"episode-{index:06d}.sha256"


def write_shard(root: Path, index: int, data: bytes) -> None:
    """Write shard ``index``: its digest first, then the bytes (both atomically)."""
    atomic_write_bytes(digest_path(root, index), hashlib.sha256(data).hexdigest().encode())
    atomic_write_bytes(shard_path(root, index), data)


def shard_problem(root: Path, index: int) -> str | None:
    """Why shard ``index`` cannot be used as it is (None when it can).

    A shard with a digest must match it; one without must read back
    whole, with as many rows as its length.
    """
    path = shard_path(root, index)
    if not path.is_file():
        return "missing"
    try:
        want = digest_path(root, index).read_text().strip()
    except OSError:
        want = None
    if want is not None:
        try:
            return None if sha256_file(path) == want else "does not match its digest"
        except OSError as exc:
            return f"unreadable ({why(exc, root)})"
    try:
        table, meta, _ = read_shard(path)
        shard_header(path)
    except READ_ERRORS as exc:
        return f"unreadable ({why(exc, root)})"
    if meta.get("length") != table.num_rows:
        return f"has {table.num_rows} rows but length {meta.get('length')}"
    return None


def shard_bytes(record: EpisodeRecord, features: Sequence[Feature], fps: float) -> bytes:
    """One episode's frames (plus ``timestamp`` and ``frame_index``) and metadata as parquet.

    The bytes depend only on the record's run-independent parts.
    """
    t = record.length
    cols = [f.column(record.frames[f.name]) for f in features]
    frame = np.arange(t, dtype=np.int64)
    cols += [pa.array((frame / fps).astype(np.float32)), pa.array(frame)]
    schema = frame_schema(tuple(features), shard=True).with_metadata({
        META_KEY: json.dumps(record.meta, sort_keys=True).encode(),
        FINAL_OBS_KEY: json.dumps([float(x) for x in record.final_observation]).encode(),
        # The same in every shard; lets finalize run without an env.
        FEATURES_KEY: json.dumps({"fps": fps, "features": [
            {"name": f.name, **f.to_json()} for f in features]}).encode()})
    return parquet_bytes(pa.Table.from_arrays(cols, schema=schema))


def shard_header(path: Path) -> tuple[tuple[Feature, ...], float]:
    """(features, fps) recorded in a shard."""
    d = json.loads((pq.read_schema(path).metadata or {})[FEATURES_KEY])
    return tuple(Feature.from_json(f["name"], f) for f in d["features"]), float(d["fps"])


def read_shard(path: Path) -> tuple[pa.Table, dict[str, Any], np.ndarray]:
    """(frames without the schema metadata, episode metadata, final observation (D,))."""
    table = pq.read_table(path)
    md = table.schema.metadata or {}
    meta = json.loads(md[META_KEY])
    final = np.asarray(json.loads(md[FINAL_OBS_KEY]), dtype=np.float32)
    return table.replace_schema_metadata(None), meta, final


# -- finalize --------------------------------------------------------------------------------

def _stats(values: np.ndarray) -> dict[str, list]:
    """LeRobot's per-feature statistics of (N, D) values."""
    v = values.astype(np.float64).reshape(len(values), -1)
    out = {"min": v.min(0), "max": v.max(0), "mean": v.mean(0), "std": v.std(0),
           "count": np.array([len(v)])}
    for q in QUANTILES:
        out[f"q{round(q * 100):02d}"] = np.quantile(v, q, axis=0)
    return {k: np.asarray(x).tolist() for k, x in out.items()}


def _group_files(sizes: Sequence[int]) -> list[tuple[int, int]]:
    """Episode -> (chunk, file): sequential files of about DATA_FILES_SIZE_MB each."""
    limit = DATA_FILES_SIZE_MB * 1024 * 1024
    out, file_index, acc = [], 0, 0
    for s in sizes:
        if acc and acc + s > limit:
            file_index, acc = file_index + 1, 0
        acc += s
        out.append((file_index // CHUNKS_SIZE, file_index % CHUNKS_SIZE))
    return out


def finalize(root: Path, header: DatasetHeader, episodes: int) -> dict[str, Any]:
    """Pack shards 0..episodes-1 into the LeRobot v3.0 files, then write the manifest last.

    Idempotent: the same shards give the same bytes, so a finalize killed
    half-way is simply run again. The work folder is removed at the end.

    Returns
    -------
    dict
        The manifest.
    """
    for top in ("meta", "data"):  # temp files of a finalize that was killed
        for stray in (root / top).rglob(".*.tmp-*") if (root / top).is_dir() else ():
            stray.unlink(missing_ok=True)
    shards = [shard_path(root, i) for i in range(episodes)]
    missing = [i for i, p in enumerate(shards) if not p.is_file()]
    if missing:
        raise RuntimeError(f"cannot finalize {root}: episodes {missing[:10]} have no shard")
    features = header.features
    schema = frame_schema(features)
    placement = _group_files([p.stat().st_size for p in shards])
    columns: dict[str, list[np.ndarray]] = {f.name: [] for f in (*features, *AUTO_FEATURES)}
    ep_rows: list[dict[str, Any]] = []
    cb_rows: list[dict[str, Any]] = []
    writer: pq.ParquetWriter | None = None
    current: tuple[int, int] | None = None
    tmp: Path | None = None
    pending: list[tuple[Path, Path]] = []
    index = 0
    try:
        for i, path in enumerate(shards):
            try:
                table, meta, final = read_shard(path)
            except READ_ERRORS as exc:
                raise DatasetError(
                    f"{root}: shard {path.relative_to(root).as_posix()} is unreadable "
                    f"({why(exc, root)}); rerun the same `contactbench dataset generate` "
                    "command, which generates damaged shards again") from None
            if meta.get("length") != table.num_rows:
                raise DatasetError(
                    f"{root}: shard {path.relative_to(root).as_posix()} is inconsistent "
                    f"({table.num_rows} rows, length {meta.get('length')}); rerun the same "
                    "`contactbench dataset generate` command, which generates damaged shards "
                    "again")
            if placement[i] != current:
                if writer is not None:
                    writer.close()
                current = placement[i]
                target = root / DATA_PATH.format(chunk_index=current[0], file_index=current[1])
                target.parent.mkdir(parents=True, exist_ok=True)
                tmp = _tmp_name(target)
                pending.append((tmp, target))
                writer = pq.ParquetWriter(tmp, schema, **PARQUET_OPTIONS)
            n = table.num_rows
            full = pa.Table.from_arrays(
                [*(table.column(f.name) for f in features), table.column("timestamp"),
                 table.column("frame_index"), pa.array(np.full(n, i, np.int64)),
                 pa.array(np.arange(index, index + n, dtype=np.int64)),
                 pa.array(np.zeros(n, np.int64))], schema=schema)
            writer.write_table(full, row_group_size=max(1, n))
            for f in (*features, *AUTO_FEATURES):
                columns[f.name].append(f.values(full.column(f.name)).reshape(n, -1))
            ep_rows.append({"episode_index": i, "tasks": [header.task], "length": n,
                            "data/chunk_index": current[0], "data/file_index": current[1],
                            "dataset_from_index": index, "dataset_to_index": index + n,
                            "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0})
            cb_rows.append({**meta, "episode_index": i, "final_observation": final.tolist()})
            index += n
        if writer is not None:
            writer.close()
            writer = None
        for t, target in pending:
            with open(t, "rb") as f:
                os.fsync(f.fileno())
            os.replace(t, target)
    finally:
        if writer is not None:
            writer.close()
        for t, _ in pending:
            t.unlink(missing_ok=True)

    total = index
    # LeRobot writes statistics of its automatic columns too.
    stats = {name: _stats(np.concatenate(v)) for name, v in columns.items()}
    ep_table = pa.Table.from_pylist(ep_rows, schema=pa.schema([
        ("episode_index", pa.int64()), ("tasks", pa.list_(pa.string())), ("length", pa.int64()),
        ("data/chunk_index", pa.int64()), ("data/file_index", pa.int64()),
        ("dataset_from_index", pa.int64()), ("dataset_to_index", pa.int64()),
        ("meta/episodes/chunk_index", pa.int64()), ("meta/episodes/file_index", pa.int64())]))
    atomic_write_bytes(root / EPISODES_PATH.format(chunk_index=0, file_index=0),
                       parquet_bytes(ep_table))
    cb_table = pa.Table.from_pylist(cb_rows, schema=CB_EPISODE_SCHEMA)
    atomic_write_bytes(root / CB_EPISODES_PATH, parquet_bytes(cb_table))
    tasks = pa.table({"task_index": pa.array([0], pa.int64()),
                      "task": pa.array([header.task], pa.string())})
    atomic_write_bytes(root / TASKS_PATH, parquet_bytes(_pandas_indexed(tasks, "task")))
    atomic_write_json(root / STATS_PATH, stats)
    info = {
        "codebase_version": CODEBASE_VERSION, "robot_type": ROBOT_TYPE,
        "total_episodes": episodes, "total_frames": total, "total_tasks": 1,
        "chunks_size": CHUNKS_SIZE, "data_files_size_in_mb": DATA_FILES_SIZE_MB,
        "video_files_size_in_mb": 500, "fps": header.fps,
        "splits": {"train": f"0:{episodes}"}, "data_path": DATA_PATH, "video_path": None,
        "features": {f.name: f.lerobot() for f in (*features, *AUTO_FEATURES)},
        # Ignored by LeRobot; says where contactbench's own metadata is.
        "contactbench": {"format": FORMAT, "schema_version": SCHEMA_VERSION,
                         "kind": header.kind, "manifest": MANIFEST_PATH},
    }
    atomic_write_json(root / INFO_PATH, info)
    timings = {str(i): _read_timing(root, i) for i in range(episodes)}
    atomic_write_json(root / TIMINGS_PATH, {"episodes": timings})
    manifest = {
        "format": FORMAT, "schema_version": SCHEMA_VERSION, "kind": header.kind,
        "env": dict(header.env), "generation": dict(header.generation), "fps": header.fps,
        "task": header.task, "features": {f.name: f.to_json() for f in features},
        "counts": {"episodes": episodes, "frames": total,
                   "planner_success": sum(r["planner_status"] == "SUCCESS" for r in cb_rows)},
        "versions": dict(header.versions),
        "checksums": checksums(root),
        "unchecked": list(UNCHECKED),
    }
    atomic_write_json(root / MANIFEST_PATH, manifest)
    shutil.rmtree(root / WORK_DIR, ignore_errors=True)
    return manifest


def _read_timing(root: Path, i: int) -> dict[str, float] | None:
    try:
        return json.loads(timing_path(root, i).read_text())
    except (OSError, ValueError):
        return None


def _pandas_indexed(table: pa.Table, index: str) -> pa.Table:
    """Mark ``index`` as the pandas index, as ``DataFrame.to_parquet`` does (LeRobot's tasks)."""
    md = {"index_columns": [index], "column_indexes": [], "columns": [
        {"name": c, "field_name": c, "pandas_type": "unicode" if c == index else "int64",
         "numpy_type": "object" if c == index else "int64", "metadata": None}
        for c in table.column_names], "creator": {"library": "pyarrow"},
        "pandas_version": "2.0.0"}
    return table.replace_schema_metadata({b"pandas": json.dumps(md).encode()})


def dataset_files(root: Path) -> list[str]:
    """Every file under ``meta/`` and ``data/``, relative, sorted (hidden ones excluded)."""
    out = []
    for top in ("meta", "data"):
        for p in sorted((root / top).rglob("*")):
            if p.is_file() and not p.name.startswith("."):
                out.append(p.relative_to(root).as_posix())
    return out


def checksums(root: Path) -> dict[str, str]:
    """SHA-256 of every dataset file except the manifest and the timings."""
    skip = {MANIFEST_PATH, *UNCHECKED}
    return {rel: sha256_file(root / rel) for rel in dataset_files(root) if rel not in skip}


__all__ = ["READ_ERRORS", "DatasetHeader", "atomic_write_bytes", "atomic_write_json", "checksums",
           "dataset_files", "digest_path", "finalize", "parquet_bytes", "read_shard",
           "sha256_file", "shard_bytes", "shard_header", "shard_path", "shard_problem",
           "timing_path", "write_shard"]
