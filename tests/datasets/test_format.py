"""Writer / reader / verify on synthetic episodes (no simulator): round trip and corruption."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from contactbench.datasets import DatasetError, load
from contactbench.datasets.record import EpisodeRecord
from contactbench.datasets.schema import (
    DATA_PATH,
    EPISODES_PATH,
    MANIFEST_PATH,
    TIMINGS_PATH,
    WORK_DIR,
    nominal_features,
)
from contactbench.datasets.verify import verify
from contactbench.datasets.writer import (
    DatasetHeader,
    atomic_write_bytes,
    checksums,
    finalize,
    shard_bytes,
    shard_path,
)

C = 4
FEATURES = nominal_features(C)


def _record(i: int) -> EpisodeRecord:
    rng = np.random.default_rng(i)
    t = 3 + i
    frames = {f.name: rng.normal(size=(t, *f.shape)).astype(f.dtype) for f in FEATURES}
    frames["nominal.contact_mask"] = (rng.random((t, C)) < 0.5).astype(np.float32)
    frames["nominal.goal"] = np.broadcast_to(rng.normal(size=7), (t, 7)).copy()
    meta = {"seed": 100 + i, "length": t, "kind": "nominal", "env_id": "contactbench/Insert-v0",
            "env_version": 0, "split": "train", "perturbation": "narrow",
            "context": json.dumps({"x": [0.1 * i, 1 / 3]}), "context_hat": json.dumps({"x": i}),
            "context_key": f"key{i}", "planner_name": "synthetic", "planner_version": "0",
            "planner_params": json.dumps({"a": 1}),
            "planner_status": "SUCCESS" if i != 1 else "INFEASIBLE",
            "planner_iterations": i, "planner_stats": json.dumps({"penetration_m": 1e-4}),
            "rng_state": json.dumps({"bit_generator": "PCG64"}), "outcome": None}
    return EpisodeRecord(meta, frames, np.zeros(0, np.float32), {"planner_time_s": 0.5 + i})


def _write(root: Path, n: int = 3) -> list[EpisodeRecord]:
    recs = _shards(root, n)
    finalize(root, _header(n), n)
    return recs


def _shards(root: Path, n: int) -> list[EpisodeRecord]:
    recs = [_record(i) for i in range(n)]
    for i, r in enumerate(recs):
        atomic_write_bytes(shard_path(root, i), shard_bytes(r, FEATURES, 50.0))
        (shard_path(root, i).with_suffix(".timing.json")).write_text(json.dumps(r.timings))
    return recs


def _header(n: int) -> DatasetHeader:
    return DatasetHeader("nominal", {"id": "contactbench/Insert-v0", "version": 0,
                                     "split": "train", "perturbation": "narrow",
                                     "kwargs": {}},
                         {"spec": {"episodes": n}, "policy": None}, 50.0, FEATURES,
                         "contactbench/Insert-v0 nominal", {"numpy": np.__version__})


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> tuple[Path, list[EpisodeRecord]]:
    root = tmp_path_factory.mktemp("synthetic")
    return root, _write(root)


def test_round_trip_exact(written) -> None:
    root, recs = written
    ds = load(root)
    assert len(ds) == 3 and ds.info.total_frames == sum(r.length for r in recs)
    assert ds.info.features["nominal.contact_points"].shape == (C, 3)
    for ep, rec in zip(ds, recs, strict=True):
        assert ep.seed == rec.meta["seed"] and ep.length == rec.length
        assert ep.planner.status == rec.meta["planner_status"]
        assert ep.planner.iterations == rec.meta["planner_iterations"]
        assert ep.planner.time_s == rec.timings["planner_time_s"]
        assert ep.context == json.loads(rec.meta["context"])
        for name, want in rec.frames.items():
            got = ep.frames[name]
            assert got.dtype == want.dtype and got.shape == want.shape, name
            np.testing.assert_array_equal(got, want, err_msg=name)
        nom = ep.nominal()
        np.testing.assert_array_equal(nom.wrenches, rec.frames["nominal.wrenches"])
        np.testing.assert_array_equal(nom.goal, rec.frames["nominal.goal"][0])
    assert not (root / WORK_DIR).exists(), "finalize removes the shards"


def test_layout_is_lerobot_v3(written) -> None:
    root, recs = written
    info = json.loads((root / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["splits"] == {"train": "0:3"}
    assert info["features"]["nominal.contact_points"]["shape"] == [C * 3]
    data = pq.read_table(root / DATA_PATH.format(chunk_index=0, file_index=0))
    assert data.column("index").to_pylist() == list(range(sum(r.length for r in recs)))
    assert data.schema.field("nominal.contact_points").type == pa.list_(pa.float32(), C * 3)
    eps = pq.read_table(root / EPISODES_PATH.format(chunk_index=0, file_index=0)).to_pylist()
    assert [e["dataset_to_index"] - e["dataset_from_index"] for e in eps] == \
        [r.length for r in recs]
    tasks = pq.read_table(root / "meta/tasks.parquet").to_pandas()
    assert tasks.index.tolist() == ["contactbench/Insert-v0 nominal"]
    assert verify(root) == []


def test_finalize_is_deterministic(tmp_path, written) -> None:
    root, _ = written
    _write(tmp_path)
    assert checksums(tmp_path) == checksums(root)
    assert (tmp_path / MANIFEST_PATH).read_bytes() == (root / MANIFEST_PATH).read_bytes()


@pytest.fixture
def copy(tmp_path, written) -> Path:
    dst = tmp_path / "ds"
    shutil.copytree(written[0], dst)
    return dst


def _reseal(root: Path) -> None:
    """Recompute the manifest's checksums, so that only the deeper checks can fire."""
    m = json.loads((root / MANIFEST_PATH).read_text())
    m["checksums"] = checksums(root)
    (root / MANIFEST_PATH).write_text(json.dumps(m))


def test_verify_catches_corrupted_file(copy) -> None:
    path = copy / DATA_PATH.format(chunk_index=0, file_index=0)
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    path.write_bytes(bytes(raw))
    problems = verify(copy)
    assert any("checksum mismatch" in p and "data/chunk-000" in p for p in problems), problems


def test_verify_catches_missing_episode(copy) -> None:
    ep_path = copy / EPISODES_PATH.format(chunk_index=0, file_index=0)
    t = pq.read_table(ep_path)
    pq.write_table(t.filter(pa.compute.not_equal(t.column("episode_index"), 1)), ep_path)
    _reseal(copy)
    problems = verify(copy)
    assert any("episodes [1] missing" in p for p in problems), problems


def test_verify_catches_bad_schema(copy) -> None:
    path = copy / DATA_PATH.format(chunk_index=0, file_index=0)
    t = pq.read_table(path)
    i = t.schema.get_field_index("nominal.goal")
    t = t.set_column(i, "nominal.goal", pa.array(
        [str(x) for x in t.column("nominal.goal").to_pylist()]))
    pq.write_table(t, path)
    _reseal(copy)
    problems = verify(copy)
    assert any("schema differs" in p and "nominal.goal" in p for p in problems), problems


def test_verify_catches_missing_file_and_stray_file(copy) -> None:
    (copy / "meta/stats.json").unlink()
    (copy / "data/chunk-000/file-001.parquet").write_bytes(b"x")
    problems = verify(copy)
    assert any("meta/stats.json: missing" in p for p in problems), problems
    assert any("file-001.parquet: not listed" in p for p in problems), problems


def test_finalize_refuses_an_unreadable_shard(tmp_path) -> None:
    _shards(tmp_path, 2)
    path = shard_path(tmp_path, 1)
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(DatasetError, match=r"episode-000001\.parquet is unreadable .*rerun the "
                                           "same `contactbench dataset generate`"):
        finalize(tmp_path, _header(2), 2)
    assert not (tmp_path / MANIFEST_PATH).exists() and path.is_file()


def test_timings_are_not_checksummed(copy) -> None:
    (copy / TIMINGS_PATH).write_text("{}")
    assert verify(copy) == []


def test_unfinished_and_foreign_folders(tmp_path) -> None:
    (tmp_path / WORK_DIR / "shards").mkdir(parents=True)
    assert "unfinished" in verify(tmp_path)[0]
    with pytest.raises(DatasetError, match="unfinished generation"):
        load(tmp_path)
    with pytest.raises(DatasetError, match="not a folder"):
        load(tmp_path / "nope")
