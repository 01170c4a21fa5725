"""Fault injection: every file of a dataset, truncated, bit-flipped or deleted, under every command.

Each of ``dataset info``, ``dataset verify``, ``load`` (with every
episode's frames), ``dataset export-minari`` and a ``nominal="bank:DIR"``
reset must answer one clear error naming the file (``verify``: a listed
problem naming it), with a non-zero exit and no traceback; see
``faults.judge``. ``benchmarks/dataset_faults.py`` writes the same matrix
as a table.
"""

from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from contactbench.datasets import DatasetCorrupt, DatasetError, bank, load
from contactbench.datasets.cli import dataset_app
from contactbench.datasets.schema import (
    CB_EPISODES_PATH,
    DATA_PATH,
    MANIFEST_PATH,
    TIMINGS_PATH,
)
from contactbench.datasets.verify import verify
from contactbench.datasets.writer import PARQUET_OPTIONS, checksums, dataset_files

from .faults import COMMANDS, ENV, FAULTS, FILES, KWARGS, flip, judge, make_datasets, run, truncate

DATA = DATA_PATH.format(chunk_index=0, file_index=0)


@pytest.fixture(scope="session")
def datasets(tmp_path_factory):
    """A one-episode bank and a one-episode rollout dataset; tests damage copies only."""
    return make_datasets(tmp_path_factory.mktemp("faults"))


def test_the_matrix_covers_every_file_of_a_dataset(datasets) -> None:
    for root in (datasets.bank, datasets.rollouts):
        assert sorted(dataset_files(root)) == sorted(FILES)
        assert verify(root) == []


@pytest.mark.parametrize("command", list(COMMANDS))
@pytest.mark.parametrize("fault", list(FAULTS))
@pytest.mark.parametrize("rel", FILES)
def test_a_damaged_file_is_one_clear_error(datasets, tmp_path, rel, fault, command) -> None:
    if command == "export-minari":
        pytest.importorskip("minari")
    outcome = run(datasets, command, rel, fault, tmp_path)
    assert judge(outcome, command, rel, tmp_path / "ds") == [], outcome.output
    assert outcome.exit_code == 1, outcome.output  # a damaged dataset, as verify exits


def test_the_error_type(tmp_path) -> None:
    exc = DatasetCorrupt(tmp_path / "my bank", "meta/info.json", "is missing")
    assert isinstance(exc, DatasetError) and isinstance(exc, ValueError)
    assert exc.path == tmp_path / "my bank" / "meta/info.json" and exc.rel == "meta/info.json"
    assert "\n" not in str(exc)
    assert f"`contactbench dataset verify '{tmp_path / 'my bank'}'`" in str(exc)  # quoted
    again = pickle.loads(pickle.dumps(exc))  # crosses process pools
    assert type(again) is DatasetCorrupt and str(again) == str(exc)


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def _rewrite(path: Path, column: str, fn) -> None:
    """Rewrite a parquet file with ``fn`` applied to one column: readable, other values."""
    t = pq.read_table(path)
    i = t.schema.get_field_index(column)
    t = t.set_column(i, t.schema.field(i), pa.array(fn(t.column(column).to_pylist()),
                                                    t.schema.field(i).type))
    pq.write_table(t, path, **PARQUET_OPTIONS)


def test_a_readable_file_with_other_values_is_caught_by_its_checksum(datasets, tmp_path) -> None:
    root = _copy(datasets.bank, tmp_path / "ds")
    before = load(root)[0].frames["nominal.ee_pose"]
    _rewrite(root / DATA, "nominal.ee_pose", lambda v: [[x + 1e-3 for x in r] for r in v])
    assert not np.array_equal(pq.read_table(root / DATA).column("nominal.ee_pose")[0].as_py(),
                              before[0]), "the edit changed a value and left the file readable"
    assert verify(root) == [f"{DATA}: checksum mismatch (the file was changed or corrupted)"]
    ds = load(root)  # meta/ is sound; the data file is hashed when first read
    with pytest.raises(DatasetCorrupt, match=f"{DATA} does not match its checksum") as err:
        _ = ds[0].frames
    assert err.value.path == root / DATA
    env = gym.make(ENV, nominal=f"bank:{root}", geometries=tuple(KWARGS["geometries"]))
    for seed in (datasets.bank_seed, 0):  # the bank's seed, and one it lacks
        with pytest.raises(DatasetCorrupt, match=f"{DATA} does not match its checksum.*"
                                                 "contactbench dataset verify"):
            env.reset(seed=seed)
    res = CliRunner().invoke(dataset_app, ["info", str(root)])
    assert res.exit_code == 1 and f"{DATA} does not match its checksum" in res.output


def test_other_episode_metadata_is_caught_at_load(datasets, tmp_path) -> None:
    root = _copy(datasets.bank, tmp_path / "ds")
    _rewrite(root / CB_EPISODES_PATH, "seed", lambda v: [s + 1 for s in v])
    with pytest.raises(DatasetCorrupt, match=f"{CB_EPISODES_PATH} does not match"):
        load(root)


def _reseal(root: Path) -> None:
    """Recompute the manifest's checksums, so that only the reader's parsing can fire."""
    m = json.loads((root / MANIFEST_PATH).read_text())
    m["checksums"] = checksums(root)
    (root / MANIFEST_PATH).write_text(json.dumps(m))


def test_an_unreadable_file_behind_a_matching_checksum(datasets, tmp_path) -> None:
    root = _copy(datasets.bank, tmp_path / "cb")
    truncate(root / CB_EPISODES_PATH)
    _reseal(root)
    with pytest.raises(DatasetCorrupt, match=f"{CB_EPISODES_PATH} is unreadable "
                                             r"\(.*Parquet magic bytes"):
        load(root)
    assert any(p.startswith(f"{CB_EPISODES_PATH}: unreadable") for p in verify(root))
    root = _copy(datasets.bank, tmp_path / "data")
    truncate(root / DATA)
    _reseal(root)
    ds = load(root)
    with pytest.raises(DatasetCorrupt, match=f"{DATA} is unreadable"):
        _ = ds[0].frames


def test_a_manifest_without_its_fields(datasets, tmp_path) -> None:
    root = _copy(datasets.bank, tmp_path / "ds")
    m = json.loads((root / MANIFEST_PATH).read_text())
    del m["env"]
    (root / MANIFEST_PATH).write_text(json.dumps(m))
    with pytest.raises(DatasetCorrupt, match=f"{MANIFEST_PATH} lacks an expected field"):
        load(root)
    (root / MANIFEST_PATH).write_text("[]")
    with pytest.raises(DatasetCorrupt, match="holds a JSON list, not an object"):
        load(root)
    assert verify(root) == [f"{MANIFEST_PATH}: holds a JSON list, not an object"]


def test_timings_need_only_be_a_json_object(datasets, tmp_path) -> None:
    root = _copy(datasets.bank, tmp_path / "ds")
    (root / TIMINGS_PATH).write_text('{"episodes": {}}')
    assert verify(root) == [] and load(root)[0].planner.time_s is None
    (root / TIMINGS_PATH).write_text('{"episodes": []}')
    assert verify(root) == [f"{TIMINGS_PATH}: not a JSON object with an episodes mapping"]
    with pytest.raises(DatasetCorrupt, match="with an episodes mapping"):
        load(root)


def test_a_foreign_folder_is_bad_input_not_damage(tmp_path) -> None:
    (tmp_path / "meta").mkdir()
    (tmp_path / "meta" / "info.json").write_text('{"codebase_version": "v3.0"}')  # LeRobot's
    with pytest.raises(DatasetError, match="not a contactbench dataset") as err:
        load(tmp_path)
    assert not isinstance(err.value, DatasetCorrupt)
    res = CliRunner().invoke(dataset_app, ["info", str(tmp_path)])
    assert res.exit_code == 2 and "not a contactbench dataset" in res.output


def test_a_damaged_named_bank_is_reported_not_regenerated(datasets, tmp_path,
                                                          monkeypatch) -> None:
    monkeypatch.setenv("CONTACTBENCH_HOME", str(tmp_path))
    monkeypatch.setattr(bank, "NAMED_BANK_EPISODES", 1)  # the fixture bank's settings
    env = gym.make(ENV, nominal="bank:default", geometries=tuple(KWARGS["geometries"]))
    root = bank.named_bank_dir(env.unwrapped, "default")
    _copy(datasets.bank, root)
    flip(root / DATA)
    damaged = {rel: (root / rel).read_bytes() for rel in dataset_files(root)}
    with pytest.raises(DatasetCorrupt, match=f"{DATA} does not match its checksum"):
        env.reset(seed=datasets.bank_seed)
    assert {rel: (root / rel).read_bytes() for rel in dataset_files(root)} == damaged


def test_export_over_an_existing_minari_dataset_keeps_it_when_the_source_is_damaged(
        datasets, tmp_path) -> None:
    minari = pytest.importorskip("minari")
    runner = CliRunner()
    args = ["--dataset-id", "contactbench/keep-v0", "--minari-root", str(tmp_path / "m")]
    ok = runner.invoke(dataset_app, ["export-minari", str(datasets.rollouts), *args])
    assert ok.exit_code == 0, ok.output
    root = _copy(datasets.rollouts, tmp_path / "ds")
    flip(root / DATA)
    bad = runner.invoke(dataset_app, ["export-minari", str(root), *args, "--overwrite"])
    assert bad.exit_code == 1 and f"{DATA} does not match its checksum" in bad.output
    assert minari.load_dataset("contactbench/keep-v0").total_steps == 300
