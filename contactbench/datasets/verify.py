"""``contactbench dataset verify`` and ``info``: check a dataset, summarise it.

:func:`verify` returns the list of problems (empty when the dataset is
sound): the manifest and the LeRobot files are present, every checksum
matches, no unlisted file sits in ``meta/`` or ``data/``, ``info.json``'s
features are the manifest's, every data file has the expected arrow
schema, episodes 0..N-1 are all there, each once, with contiguous frame
ranges whose row counts match, the totals agree, and the (unchecksummed)
timings file is a JSON object. It never raises on a damaged file: a file
that cannot be read is one more problem, named by its path relative to
the dataset folder.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq

from contactbench.datasets.errors import why
from contactbench.datasets.reader import Dataset, load
from contactbench.datasets.schema import (
    AUTO_FEATURES,
    CB_EPISODE_SCHEMA,
    CB_EPISODES_PATH,
    CODEBASE_VERSION,
    DATA_PATH,
    EPISODES_PATH,
    FORMAT,
    INFO_PATH,
    MANIFEST_PATH,
    TIMINGS_PATH,
    UNCHECKED,
    WORK_DIR,
    Feature,
    frame_schema,
)
from contactbench.datasets.writer import READ_ERRORS, dataset_files, sha256_file


def verify(path: str | Path) -> list[str]:
    """Problems found in the dataset at ``path`` (an empty list: it verifies).

    Each problem is one line naming the file (relative to ``path``) and what is wrong.
    """
    root = Path(path)
    if not root.is_dir():
        return [f"{path} is not a folder"]
    if (root / WORK_DIR).is_dir() and not (root / MANIFEST_PATH).is_file():
        return [f"{root} is unfinished: generation was interrupted; rerun the same "
                "`contactbench dataset generate` command"]
    try:
        manifest = json.loads((root / MANIFEST_PATH).read_text())
    except FileNotFoundError:
        return [f"{MANIFEST_PATH} is missing: not a contactbench dataset, or unfinished"]
    except (OSError, ValueError) as exc:
        return [f"{MANIFEST_PATH} is not valid JSON ({why(exc, root)})"]
    if not isinstance(manifest, dict):
        return [f"{MANIFEST_PATH}: holds a JSON {type(manifest).__name__}, not an object"]
    if manifest.get("format") != FORMAT:
        return [f"{MANIFEST_PATH}: format is {manifest.get('format')!r}, not {FORMAT!r}"]
    problems: list[str] = []
    _checksums(root, manifest, problems)
    _timings(root, problems)
    try:
        features = tuple(Feature.from_json(k, v) for k, v in manifest["features"].items())
        counts = dict(manifest.get("counts", {}))
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        return [*problems, f"{MANIFEST_PATH}: bad feature list or counts ({why(exc, root)})"]
    for check in (_info, _episodes_and_data, _cb_episodes):
        try:
            check(root, features, counts, problems)
        except _Stop:
            break
    return problems


class _Stop(Exception):
    """The file a later check needs is unreadable (already a problem): stop there."""


def _unreadable(problems: list[str], rel: str, exc: BaseException, root: Path) -> None:
    """Add that ``rel`` cannot be read, unless it is missing and already said to be."""
    if isinstance(exc, FileNotFoundError):
        if not any(p.startswith(f"{rel}: missing") for p in problems):
            problems.append(f"{rel}: missing")
        return
    problems.append(f"{rel}: unreadable ({why(exc, root)})")


def _checksums(root: Path, manifest: dict[str, Any], problems: list[str]) -> None:
    """1. checksums and the file list."""
    listed = manifest.get("checksums")
    if not isinstance(listed, dict):
        problems.append(f"{MANIFEST_PATH}: no checksums mapping")
        listed = {}
    present = set(dataset_files(root)) - {MANIFEST_PATH, *UNCHECKED}
    for rel in sorted(set(listed) - present):
        problems.append(f"{rel}: missing (listed in the manifest)")
    for rel in sorted(present - set(listed)):
        problems.append(f"{rel}: not listed in the manifest (a stray or renamed file)")
    for rel in sorted(set(listed) & present):
        try:
            ok = sha256_file(root / rel) == listed[rel]
        except OSError as exc:
            problems.append(f"{rel}: unreadable ({why(exc, root)})")
            continue
        if not ok:
            problems.append(f"{rel}: checksum mismatch (the file was changed or corrupted)")


def _timings(root: Path, problems: list[str]) -> None:
    """Wall times vary between runs, so only their shape is checked."""
    try:
        doc = json.loads((root / TIMINGS_PATH).read_text())
    except FileNotFoundError:
        problems.append(f"{TIMINGS_PATH}: missing")
        return
    except (OSError, ValueError) as exc:
        problems.append(f"{TIMINGS_PATH}: not valid JSON ({why(exc, root)})")
        return
    if not isinstance(doc, dict) or not isinstance(doc.get("episodes", {}), dict):
        problems.append(f"{TIMINGS_PATH}: not a JSON object with an episodes mapping")


def _info(root: Path, features: tuple[Feature, ...], counts: dict[str, Any],
          problems: list[str]) -> None:
    """2. info.json against the manifest."""
    try:
        info = json.loads((root / INFO_PATH).read_text())
        if not isinstance(info, dict):
            raise ValueError(f"a JSON {type(info).__name__}, not an object")
    except (OSError, ValueError) as exc:
        _unreadable(problems, INFO_PATH, exc, root)
        raise _Stop from None
    if info.get("codebase_version") != CODEBASE_VERSION:
        problems.append(f"{INFO_PATH}: codebase_version {info.get('codebase_version')!r}, "
                        f"expected {CODEBASE_VERSION!r}")
    want = {f.name: f.lerobot() for f in (*features, *AUTO_FEATURES)}
    if info.get("features") != want:
        have = info.get("features")
        have = have if isinstance(have, dict) else {}
        diff = sorted(set(have) ^ set(want)) or sorted(k for k in want if have.get(k) != want[k])
        problems.append(f"{INFO_PATH}: features differ from the manifest's ({diff[:5]})")
    for key, name in (("total_episodes", "episodes"), ("total_frames", "frames")):
        if info.get(key) != counts.get(name):
            problems.append(f"{INFO_PATH}: {key} {info.get(key)} but the manifest counts "
                            f"{counts.get(name)}")


def _episodes_and_data(root: Path, features: tuple[Feature, ...], counts: dict[str, Any],
                       problems: list[str]) -> None:
    """3. episodes index and data files."""
    ep_rel = EPISODES_PATH.format(chunk_index=0, file_index=0)
    try:
        eps = pq.read_table(root / ep_rel).to_pylist()
        for r in eps:  # the fields used below, with their types
            for k in ("episode_index", "length", "data/chunk_index", "data/file_index",
                      "dataset_from_index", "dataset_to_index"):
                if not isinstance(r[k], int):
                    raise TypeError(f"{k} is {r[k]!r}, not an integer")
    except READ_ERRORS as exc:
        _unreadable(problems, ep_rel, exc, root)
        raise _Stop from None
    n = counts.get("episodes") if isinstance(counts.get("episodes"), int) else 0
    seen = Counter(r["episode_index"] for r in eps)
    missing = sorted(set(range(n)) - set(seen))
    if missing:
        problems.append(f"episodes {missing[:10]} missing of 0..{n - 1} "
                        f"(meta/episodes has {len(eps)} rows)")
    dup = sorted(k for k, c in seen.items() if c > 1)
    if dup:
        problems.append(f"episodes {dup[:10]} appear more than once in meta/episodes")
    expected = frame_schema(features)
    rows_by_file: dict[tuple[int, int], Any] = {}
    for key in sorted({(r["data/chunk_index"], r["data/file_index"]) for r in eps}):
        rel = DATA_PATH.format(chunk_index=key[0], file_index=key[1])
        try:
            table = pq.read_table(root / rel, columns=["episode_index", "index"])
            schema = pq.read_schema(root / rel)
        except READ_ERRORS as exc:
            _unreadable(problems, rel, exc, root)
            continue
        if not schema.remove_metadata().equals(expected):
            bad = [f.name for f in expected if f.name not in schema.names
                   or schema.field(f.name).type != f.type]
            extra = [x for x in schema.names if x not in expected.names]
            problems.append(f"{rel}: schema differs from the features (columns {bad + extra})")
        rows_by_file[key] = table
    index = 0
    for r in sorted(eps, key=lambda r: r["episode_index"]):
        i, length = r["episode_index"], r["length"]
        if r["dataset_from_index"] != index or r["dataset_to_index"] != index + length:
            problems.append(f"episode {i}: frames [{r['dataset_from_index']}, "
                            f"{r['dataset_to_index']}) where [{index}, {index + length}) "
                            "was expected")
        index = r["dataset_to_index"]
        table = rows_by_file.get((r["data/chunk_index"], r["data/file_index"]))
        if table is not None:
            got = sum(1 for e in table.column("episode_index").to_pylist() if e == i)
            if got != length:
                problems.append(f"episode {i}: {got} rows in its data file, length {length}")
    total_rows = sum(t.num_rows for t in rows_by_file.values())
    if total_rows != counts.get("frames"):
        problems.append(f"data files hold {total_rows} frames, the manifest counts "
                        f"{counts.get('frames')}")


def _cb_episodes(root: Path, features: tuple[Feature, ...], counts: dict[str, Any],
                 problems: list[str]) -> None:
    """4. contactbench's per-episode metadata."""
    n = counts.get("episodes") if isinstance(counts.get("episodes"), int) else 0
    try:
        cb = pq.read_table(root / CB_EPISODES_PATH)
    except READ_ERRORS as exc:
        _unreadable(problems, CB_EPISODES_PATH, exc, root)
        return
    if not cb.schema.remove_metadata().equals(CB_EPISODE_SCHEMA):
        problems.append(f"{CB_EPISODES_PATH}: schema differs from contactbench's")
    else:
        # A permutation of 0..n-1 (set and length: a None or a duplicate breaks it, never raises).
        idx = cb.column("episode_index").to_pylist()
        if len(idx) != n or set(idx) != set(range(n)):
            problems.append(f"{CB_EPISODES_PATH}: episode indices are not 0..{n - 1}")


def summary(path: str | Path | Dataset) -> dict[str, Any]:
    """What ``contactbench dataset info`` prints: counts, features, planner outcomes.

    Every file is hashed first, so a damaged dataset is refused rather than summarised.

    Raises
    ------
    DatasetCorrupt
        When a file is missing, unreadable or differs from its checksum.
    DatasetError
        When ``path`` is not a finished contactbench dataset.
    """
    ds = path if isinstance(path, Dataset) else load(path)
    ds.check()
    i = ds.info
    statuses = Counter(e.planner.status for e in ds)
    times = [e.planner.time_s for e in ds if e.planner.time_s is not None]
    out: dict[str, Any] = {
        "root": str(i.root), "kind": i.kind, "env_id": i.env_id, "split": i.split,
        "perturbation": i.perturbation, "env_kwargs": i.env_kwargs, "fps": i.fps,
        "episodes": i.total_episodes, "frames": i.total_frames,
        "frames_per_episode": {"min": min(e.length for e in ds),
                               "max": max(e.length for e in ds)} if len(ds) else None,
        "features": {k: {"dtype": f.dtype, "shape": list(f.shape)}
                     for k, f in i.features.items()},
        "planner": sorted({e.planner.name for e in ds}),
        "planner_status": dict(sorted(statuses.items())),
        "planner_success_rate": statuses.get("SUCCESS", 0) / len(ds) if len(ds) else None,
        "planner_time_s_mean": sum(times) / len(times) if times else None,
        "bytes": sum((i.root / rel).stat().st_size for rel in dataset_files(i.root)),
    }
    if i.kind == "rollout":
        valid = [e for e in ds if not e.outcome["invalid"]]
        out["success_rate"] = (sum(e.outcome["success"] for e in valid) / len(valid)
                               if valid else None)
        out["policy"] = (i.generation.get("policy") or {}).get("name")
    return out


__all__ = ["summary", "verify"]
