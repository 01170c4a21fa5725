"""``verify`` rule by rule, and ``summary``: one small bank, copied and damaged per test.

Each test damages a copy of a one-episode Insert-v0 bank (generated once for the
module, as ``tests/datasets/faults.py`` does) and asserts the exact list of problem
lines :func:`contactbench.datasets.verify.verify` reports: the file named and the rule
broken. Edits to checksummed files are resealed (the manifest's checksums recomputed)
where the test is about a later rule, so that only that rule can fire. Counts are
tried one above and one below; several-episode datasets are built from the one
episode by :func:`_replicate` (a copy of its frames per episode, index ranges shifted).
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from contactbench.datasets import DatasetCorrupt, load
from contactbench.datasets.generate import GenerateSpec, generate
from contactbench.datasets.schema import (
    CB_EPISODES_PATH,
    DATA_PATH,
    EPISODES_PATH,
    INFO_PATH,
    MANIFEST_PATH,
    STATS_PATH,
    TASKS_PATH,
    TIMINGS_PATH,
    WORK_DIR,
)
from contactbench.datasets.verify import summary, verify
from contactbench.datasets.writer import PARQUET_OPTIONS, checksums

from .faults import ENV, FILES, KWARGS, truncate

DATA = DATA_PATH.format(chunk_index=0, file_index=0)
DATA_1 = DATA_PATH.format(chunk_index=0, file_index=1)
EPS = EPISODES_PATH.format(chunk_index=0, file_index=0)
LENGTH = 201  # frames of the bank's one episode (a nominal's knots)
MAGIC = ("Parquet magic bytes not found in footer. Either the file is corrupted or this is "
         "not a parquet file.")
CHECKSUMMED = sorted(set(FILES) - {MANIFEST_PATH, TIMINGS_PATH})
NOT_LISTED = "not listed in the manifest (a stray or renamed file)"
MISMATCH = "checksum mismatch (the file was changed or corrupted)"
# the module (``contactbench.datasets.verify`` the attribute is the function)
verify_module = importlib.import_module("contactbench.datasets.verify")


@pytest.fixture(scope="module")
def bank(tmp_path_factory) -> Path:
    """The one-episode bank; tests damage copies of it only."""
    root = tmp_path_factory.mktemp("verify-rules") / "bank"
    generate(GenerateSpec(ENV, episodes=1, env_kwargs=KWARGS), root, progress=False)
    return root


@pytest.fixture(scope="module")
def rollouts(tmp_path_factory) -> Path:
    """A one-episode open-loop rollout dataset (for ``summary``)."""
    root = tmp_path_factory.mktemp("verify-rules") / "rollouts"
    generate(GenerateSpec(ENV, episodes=1, policy="open-loop", env_kwargs=KWARGS), root,
             progress=False)
    return root


@pytest.fixture
def ds(bank, tmp_path) -> Path:
    """A fresh copy of the bank."""
    return Path(shutil.copytree(bank, tmp_path / "ds"))


# -- editing helpers --------------------------------------------------------------------------

def _json(root: Path, rel: str) -> Any:
    return json.loads((root / rel).read_text())


def _edit_json(root: Path, rel: str, fn: Callable[[Any], Any]) -> None:
    """Edit the JSON document ``rel`` in place with ``fn`` (its return value is ignored)."""
    doc = _json(root, rel)
    fn(doc)
    (root / rel).write_text(json.dumps(doc))


def _reseal(root: Path) -> None:
    """Recompute the manifest's checksums, so that only a later rule can fire."""
    _edit_json(root, MANIFEST_PATH, lambda m: m.update(checksums=checksums(root)))


def _table(root: Path, rel: str) -> pa.Table:
    return pq.read_table(root / rel)


def _write(root: Path, rel: str, table: pa.Table) -> None:
    (root / rel).parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, root / rel, **PARQUET_OPTIONS)


def _rows(root: Path, rel: str, rows: list[dict[str, Any]]) -> None:
    """Rewrite the parquet file ``rel`` with ``rows``, in its own schema."""
    _write(root, rel, pa.Table.from_pylist(rows, schema=_table(root, rel).schema))


def _set_column(table: pa.Table, name: str, values: list[Any],
                type_: pa.DataType | None = None) -> pa.Table:
    i = table.schema.get_field_index(name)
    field = table.schema.field(i) if type_ is None else table.schema.field(i).with_type(type_)
    return table.set_column(i, field, pa.array(values, field.type))


def _counts(root: Path, episodes: Any = None, frames: Any = None) -> None:
    """Set the manifest's counts (None: leave that count alone)."""
    def edit(m: dict) -> None:
        if episodes is not None:
            m["counts"]["episodes"] = episodes
        if frames is not None:
            m["counts"]["frames"] = frames
    _edit_json(root, MANIFEST_PATH, edit)


def _replicate(root: Path, n: int, split: bool = False) -> None:
    """Make the one-episode dataset ``root`` an ``n``-episode one (each a copy of episode 0).

    ``split``: episode 1 on in a second data file, ``data/chunk-000/file-001.parquet``.
    """
    data = _table(root, DATA)
    parts = []
    for k in range(n):
        t = _set_column(data, "episode_index", [k] * LENGTH)
        parts.append(_set_column(t, "index", list(range(k * LENGTH, (k + 1) * LENGTH))))
    if split:
        _write(root, DATA, parts[0])
        _write(root, DATA_1, pa.concat_tables(parts[1:]))
    else:
        _write(root, DATA, pa.concat_tables(parts))
    ep = _table(root, EPS).to_pylist()[0]
    _rows(root, EPS, [{**ep, "episode_index": k, "dataset_from_index": k * LENGTH,
                       "dataset_to_index": (k + 1) * LENGTH,
                       "data/file_index": int(split and k > 0)} for k in range(n)])
    cb = _table(root, CB_EPISODES_PATH).to_pylist()[0]
    _rows(root, CB_EPISODES_PATH, [{**cb, "episode_index": k} for k in range(n)])
    _edit_json(root, INFO_PATH, lambda i: i.update(total_episodes=n, total_frames=n * LENGTH))
    _counts(root, n, n * LENGTH)
    _reseal(root)


def _flip_one_byte(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))


# -- the dataset as generated -----------------------------------------------------------------

def test_the_bank_verifies(bank) -> None:
    assert verify(bank) == []
    assert verify(str(bank)) == []


@pytest.mark.parametrize("n", [2, 3])
def test_a_replicated_bank_verifies(ds, n) -> None:
    _replicate(ds, n)
    assert verify(ds) == []


def test_a_bank_split_over_two_data_files_verifies(bank, tmp_path) -> None:
    root = Path(shutil.copytree(bank, tmp_path / "two"))
    _replicate(root, 2, split=True)
    assert sorted(_table(root, EPS).column("data/file_index").to_pylist()) == [0, 1]
    assert verify(root) == []


def test_eleven_episodes_verify(ds) -> None:
    # Indices sorted as text (0, 1, 10, 2, ...) once failed every dataset of 11 or more.
    _replicate(ds, 11)
    assert verify(ds) == []


# -- the folder and the manifest --------------------------------------------------------------

def test_a_path_that_is_not_a_folder(tmp_path) -> None:
    (tmp_path / "file").write_text("x")
    assert verify(tmp_path / "file") == [f"{tmp_path / 'file'} is not a folder"]
    assert verify(str(tmp_path / "nothing")) == [f"{tmp_path / 'nothing'} is not a folder"]


def test_an_interrupted_generation(ds) -> None:
    (ds / WORK_DIR).mkdir()
    assert verify(ds) == []  # a work folder beside a manifest: finished
    (ds / MANIFEST_PATH).unlink()
    assert verify(str(ds)) == [f"{ds} is unfinished: generation was interrupted; rerun the "
                               "same `contactbench dataset generate` command"]
    (ds / WORK_DIR).rmdir()
    (ds / WORK_DIR).write_text("")  # a file of that name is no work folder
    assert verify(ds) == [f"{MANIFEST_PATH} is missing: not a contactbench dataset, or "
                          "unfinished"]


def test_a_missing_manifest(ds) -> None:
    (ds / MANIFEST_PATH).unlink()
    assert verify(ds) == [f"{MANIFEST_PATH} is missing: not a contactbench dataset, or "
                          "unfinished"]


def test_a_manifest_that_is_not_json(ds) -> None:
    (ds / MANIFEST_PATH).write_text('{"format": ')
    assert verify(ds) == [f"{MANIFEST_PATH} is not valid JSON (Expecting value: line 1 "
                          "column 12 (char 11))"]
    (ds / MANIFEST_PATH).write_bytes(b'{"format": "\xff"}')
    assert verify(ds) == [f"{MANIFEST_PATH} is not valid JSON ('utf-8' codec can't decode "
                          "byte 0xff in position 12: invalid start byte)"]
    (ds / MANIFEST_PATH).unlink()
    (ds / MANIFEST_PATH).mkdir()
    assert verify(ds) == [f"{MANIFEST_PATH} is not valid JSON ([Errno 21] Is a directory: "
                          f"'{MANIFEST_PATH}')"]


@pytest.mark.parametrize(("doc", "kind"), [("[]", "list"), ('"x"', "str"), ("3", "int"),
                                           ("null", "NoneType")])
def test_a_manifest_that_is_not_an_object(ds, doc, kind) -> None:
    (ds / MANIFEST_PATH).write_text(doc)
    assert verify(ds) == [f"{MANIFEST_PATH}: holds a JSON {kind}, not an object"]


def test_a_manifest_of_another_format(ds) -> None:
    _edit_json(ds, MANIFEST_PATH, lambda m: m.update(format="contactbench-dataset2"))
    assert verify(ds) == [f"{MANIFEST_PATH}: format is 'contactbench-dataset2', not "
                          "'contactbench-dataset'"]
    _edit_json(ds, MANIFEST_PATH, lambda m: m.pop("format"))
    assert verify(ds) == [f"{MANIFEST_PATH}: format is None, not 'contactbench-dataset'"]


@pytest.mark.parametrize(("edit", "why"), [
    (lambda m: m.pop("features"), "'features'"),
    (lambda m: m.update(features=[]), "'list' object has no attribute 'items'"),
    (lambda m: m["features"]["nominal.goal"].pop("dtype"), "'dtype'"),
    (lambda m: m["features"]["nominal.goal"].update(dtype="int8"),
     "feature nominal.goal: dtype must be one of ('float32', 'float64', 'int64', 'bool'); "
     "got 'int8'"),
    (lambda m: m["features"]["nominal.goal"].update(shape=None),
     "'NoneType' object is not iterable"),
    (lambda m: m.update(counts=5), "'int' object is not iterable"),
    (lambda m: m.update(counts="ab"),
     "dictionary update sequence element #0 has length 1; 2 is required"),
])
def test_a_manifest_with_bad_features_or_counts(ds, edit, why) -> None:
    _edit_json(ds, MANIFEST_PATH, edit)
    assert verify(ds) == [f"{MANIFEST_PATH}: bad feature list or counts ({why})"]


def test_bad_features_come_after_the_file_problems(ds) -> None:
    _flip_one_byte(ds / STATS_PATH)
    (ds / TIMINGS_PATH).write_text("[]")
    _edit_json(ds, MANIFEST_PATH, lambda m: m.pop("features"))
    assert verify(ds) == [f"{STATS_PATH}: {MISMATCH}",
                          f"{TIMINGS_PATH}: not a JSON object with an episodes mapping",
                          f"{MANIFEST_PATH}: bad feature list or counts ('features')"]


def test_a_manifest_without_counts(ds) -> None:
    _edit_json(ds, MANIFEST_PATH, lambda m: m.pop("counts"))
    assert verify(ds) == [f"{INFO_PATH}: total_episodes 1 but the manifest counts None",
                          f"{INFO_PATH}: total_frames {LENGTH} but the manifest counts None",
                          f"data files hold {LENGTH} frames, the manifest counts None",
                          f"{CB_EPISODES_PATH}: episode indices are not 0..-1"]


# -- 1. checksums and the file list -----------------------------------------------------------

@pytest.mark.parametrize("listed", [None, [], "x"])
def test_no_checksums_mapping(ds, listed) -> None:
    _edit_json(ds, MANIFEST_PATH,
               lambda m: m.pop("checksums") if listed is None else m.update(checksums=listed))
    assert verify(ds) == [f"{MANIFEST_PATH}: no checksums mapping",
                          *(f"{rel}: {NOT_LISTED}" for rel in CHECKSUMMED)]


def test_a_listed_file_that_is_missing(ds) -> None:
    (ds / STATS_PATH).unlink()
    assert verify(ds) == [f"{STATS_PATH}: missing (listed in the manifest)"]
    (ds / TASKS_PATH).unlink()
    assert verify(ds) == [f"{STATS_PATH}: missing (listed in the manifest)",
                          f"{TASKS_PATH}: missing (listed in the manifest)"]


def test_a_listed_name_with_no_file(ds) -> None:
    _edit_json(ds, MANIFEST_PATH, lambda m: m["checksums"].update({"meta/gone.json": "00"}))
    assert verify(ds) == ["meta/gone.json: missing (listed in the manifest)"]


def test_stray_files(ds) -> None:
    (ds / "meta" / "notes.txt").write_text("hello")
    shutil.copy(ds / DATA, ds / DATA_1)
    assert verify(ds) == [f"{DATA_1}: {NOT_LISTED}", f"meta/notes.txt: {NOT_LISTED}"]


def test_files_outside_meta_and_data_and_hidden_ones_are_not_strays(ds) -> None:
    (ds / "README.md").write_text("hello")
    (ds / "meta" / ".DS_Store").write_text("x")
    assert verify(ds) == []


def test_a_renamed_file(ds) -> None:
    (ds / STATS_PATH).rename(ds / "meta" / "stats-old.json")
    assert verify(ds) == [f"{STATS_PATH}: missing (listed in the manifest)",
                          f"meta/stats-old.json: {NOT_LISTED}"]


@pytest.mark.parametrize("rel", CHECKSUMMED)
def test_a_file_changed_in_one_byte(ds, rel) -> None:
    _flip_one_byte(ds / rel)
    assert f"{rel}: {MISMATCH}" == verify(ds)[0]


def test_a_text_file_changed_in_one_byte_is_only_a_checksum_mismatch(ds) -> None:
    text = (ds / STATS_PATH).read_text()
    (ds / STATS_PATH).write_text(text.replace("1", "2", 1))
    assert verify(ds) == [f"{STATS_PATH}: {MISMATCH}"]


def test_a_checksum_differing_in_one_digit(ds) -> None:
    m = _json(ds, MANIFEST_PATH)
    good = m["checksums"][TASKS_PATH]
    bad = good[:-1] + ("0" if good[-1] != "0" else "1")
    _edit_json(ds, MANIFEST_PATH, lambda m: m["checksums"].update({TASKS_PATH: bad}))
    assert verify(ds) == [f"{TASKS_PATH}: {MISMATCH}"]
    _edit_json(ds, MANIFEST_PATH, lambda m: m["checksums"].update({TASKS_PATH: good.upper()}))
    assert verify(ds) == [f"{TASKS_PATH}: {MISMATCH}"]


def test_the_timings_are_not_checksummed(ds) -> None:
    _edit_json(ds, TIMINGS_PATH, lambda t: t["episodes"]["0"].update(planner_time_s=99.0))
    assert verify(ds) == []


def test_a_file_that_cannot_be_hashed(ds, monkeypatch) -> None:
    real = verify_module.sha256_file

    def sha256_file(path: Path) -> str:
        if path == ds / DATA:
            raise PermissionError(13, "Permission denied", str(path))
        return real(path)

    monkeypatch.setattr(verify_module, "sha256_file", sha256_file)
    _flip_one_byte(ds / TASKS_PATH)  # sorted after DATA: the check goes on past DATA
    assert verify(ds) == [f"{DATA}: unreadable ([Errno 13] Permission denied: '{DATA}')",
                          f"{TASKS_PATH}: {MISMATCH}"]


# -- the timings ------------------------------------------------------------------------------

def test_missing_timings(ds) -> None:
    (ds / TIMINGS_PATH).unlink()
    assert verify(ds) == [f"{TIMINGS_PATH}: missing"]


@pytest.mark.parametrize(("text", "why"), [
    ("", "Expecting value: line 1 column 1 (char 0)"),
    ('{"episodes": {}', "Expecting ',' delimiter: line 1 column 16 (char 15)"),
])
def test_timings_that_are_not_json(ds, text, why) -> None:
    (ds / TIMINGS_PATH).write_text(text)
    assert verify(ds) == [f"{TIMINGS_PATH}: not valid JSON ({why})"]


def test_timings_that_are_a_folder(ds) -> None:
    (ds / TIMINGS_PATH).unlink()
    (ds / TIMINGS_PATH).mkdir()
    assert verify(ds) == [f"{TIMINGS_PATH}: not valid JSON ([Errno 21] Is a directory: "
                          f"'{TIMINGS_PATH}')"]


@pytest.mark.parametrize("doc", ["[]", '"episodes"', '{"episodes": []}',
                                 '{"episodes": null}', '{"episodes": 0}'])
def test_timings_of_the_wrong_shape(ds, doc) -> None:
    (ds / TIMINGS_PATH).write_text(doc)
    assert verify(ds) == [f"{TIMINGS_PATH}: not a JSON object with an episodes mapping"]


@pytest.mark.parametrize("doc", ["{}", '{"episodes": {}}', '{"episodes": {"0": 1}, "x": 2}'])
def test_timings_of_the_right_shape(ds, doc) -> None:
    (ds / TIMINGS_PATH).write_text(doc)
    assert verify(ds) == []


# -- 2. info.json -----------------------------------------------------------------------------

def test_a_missing_info(ds) -> None:
    (ds / INFO_PATH).unlink()
    assert verify(ds) == [f"{INFO_PATH}: missing (listed in the manifest)"]
    _reseal(ds)  # no longer listed: the info check says it
    assert verify(ds) == [f"{INFO_PATH}: missing"]


def test_an_info_that_is_a_folder(ds) -> None:
    (ds / INFO_PATH).unlink()
    (ds / INFO_PATH).mkdir()
    _reseal(ds)
    assert verify(ds) == [f"{INFO_PATH}: unreadable ([Errno 21] Is a directory: "
                          f"'{INFO_PATH}')"]


@pytest.mark.parametrize(("text", "why"), [
    ("{", "Expecting property name enclosed in double quotes: line 1 column 2 (char 1)"),
    ("[]", "a JSON list, not an object"), ('"v3.0"', "a JSON str, not an object"),
])
def test_an_unreadable_info_stops_the_checks(ds, text, why) -> None:
    (ds / INFO_PATH).write_text(text)
    truncate(ds / EPS)  # not reported: the checks stop at info.json
    truncate(ds / CB_EPISODES_PATH)
    _reseal(ds)
    assert verify(ds) == [f"{INFO_PATH}: unreadable ({why})"]


def _info(ds: Path, fn: Callable[[dict], Any]) -> None:
    _edit_json(ds, INFO_PATH, fn)
    _reseal(ds)


def test_another_codebase_version(ds) -> None:
    _info(ds, lambda i: i.update(codebase_version="v2.1"))
    assert verify(ds) == [f"{INFO_PATH}: codebase_version 'v2.1', expected 'v3.0'"]
    _info(ds, lambda i: i.pop("codebase_version"))
    assert verify(ds) == [f"{INFO_PATH}: codebase_version None, expected 'v3.0'"]


FEATURES = ["episode_index", "frame_index", "index", "nominal.command_pose",
            "nominal.command_twist", "nominal.contact_mask", "nominal.contact_points",
            "nominal.ee_pose", "nominal.goal", "nominal.object_pose", "nominal.wrenches",
            "task_index", "timestamp"]  # info.json's, sorted


def test_info_lists_the_manifests_features(ds) -> None:
    assert sorted(_json(ds, INFO_PATH)["features"]) == FEATURES


@pytest.mark.parametrize(("edit", "diff"), [
    (lambda f: f.pop("nominal.goal"), ["nominal.goal"]),
    (lambda f: f.pop("timestamp"), ["timestamp"]),  # LeRobot's own columns count
    (lambda f: f.update(extra={"dtype": "bool", "shape": [1], "names": None}), ["extra"]),
    (lambda f: f["nominal.wrenches"].update(dtype="float32"), ["nominal.wrenches"]),
    (lambda f: f["nominal.contact_points"].update(shape=[64, 3]), ["nominal.contact_points"]),
    (lambda f: f["nominal.ee_pose"].update(names=None), ["nominal.ee_pose"]),
    (lambda f: [f.pop(k) for k in FEATURES[7:12]], FEATURES[7:12]),
    (lambda f: [f.pop(k) for k in FEATURES[6:12]], FEATURES[6:11]),  # the first five
    (lambda f: [f[k].update(dtype="int64") for k in FEATURES[3:9]], FEATURES[3:8]),
])
def test_info_features_that_differ(ds, edit, diff) -> None:
    _info(ds, lambda i: edit(i["features"]))
    assert verify(ds) == [f"{INFO_PATH}: features differ from the manifest's ({diff})"]


@pytest.mark.parametrize("features", [None, [], "nominal.goal"])
def test_info_features_that_are_not_a_mapping(ds, features) -> None:
    _info(ds, lambda i: i.update(features=features))
    assert verify(ds) == [f"{INFO_PATH}: features differ from the manifest's ({FEATURES[:5]})"]


@pytest.mark.parametrize("total", [0, 2, None])
def test_info_total_episodes(ds, total) -> None:
    _info(ds, lambda i: i.update(total_episodes=total))
    assert verify(ds) == [f"{INFO_PATH}: total_episodes {total} but the manifest counts 1"]


@pytest.mark.parametrize("total", [LENGTH - 1, LENGTH + 1, float(LENGTH) + 0.5])
def test_info_total_frames(ds, total) -> None:
    _info(ds, lambda i: i.update(total_frames=total))
    assert verify(ds) == [f"{INFO_PATH}: total_frames {total} but the manifest counts "
                          f"{LENGTH}"]


def test_info_totals_both_off(ds) -> None:
    _info(ds, lambda i: i.update(total_episodes=3, total_frames=7))
    assert verify(ds) == [f"{INFO_PATH}: total_episodes 3 but the manifest counts 1",
                          f"{INFO_PATH}: total_frames 7 but the manifest counts {LENGTH}"]


# -- 3. the episodes index and the data files -------------------------------------------------

def test_an_unreadable_episodes_index_stops_the_checks(ds) -> None:
    truncate(ds / EPS)
    truncate(ds / CB_EPISODES_PATH)  # not reported: the checks stop at the episodes index
    _reseal(ds)
    assert verify(ds) == [f"{EPS}: unreadable (Could not open Parquet input source "
                          f"'{EPS}': {MAGIC})"]


def test_a_missing_episodes_index(ds) -> None:
    (ds / EPS).unlink()
    truncate(ds / CB_EPISODES_PATH)
    _reseal(ds)
    truncate(ds / CB_EPISODES_PATH)  # resealed, then changed: only a checksum mismatch
    assert verify(ds) == [f"{CB_EPISODES_PATH}: {MISMATCH}", f"{EPS}: missing"]


def test_a_missing_listed_episodes_index_is_said_once(ds) -> None:
    (ds / EPS).unlink()
    assert verify(ds) == [f"{EPS}: missing (listed in the manifest)"]


@pytest.mark.parametrize("key", ["episode_index", "length", "data/chunk_index",
                                 "data/file_index", "dataset_from_index", "dataset_to_index"])
def test_an_episodes_field_that_is_not_an_integer(ds, key) -> None:
    t = _table(ds, EPS)
    value = t.column(key)[0].as_py()
    _write(ds, EPS, _set_column(t, key, [float(value)], pa.float64()))
    _reseal(ds)
    assert verify(ds) == [f"{EPS}: unreadable ({key} is {float(value)!r}, not an integer)"]
    _write(ds, EPS, t.drop_columns([key]))
    _reseal(ds)
    assert verify(ds) == [f"{EPS}: unreadable ('{key}')"]


def test_a_boolean_is_an_integer_here(ds) -> None:
    """``isinstance(True, int)``: a bool column passes the type check (and is 1)."""
    t = _table(ds, EPS)
    _write(ds, EPS, _set_column(t, "data/file_index", [False], pa.bool_()))
    _reseal(ds)
    assert verify(ds) == []


def test_an_episode_missing_from_the_index(ds) -> None:
    _replicate(ds, 3)
    rows = _table(ds, EPS).to_pylist()
    _rows(ds, EPS, [rows[0], rows[2]])
    _reseal(ds)
    assert verify(ds) == ["episodes [1] missing of 0..2 (meta/episodes has 2 rows)",
                          f"episode 2: frames [{2 * LENGTH}, {3 * LENGTH}) where "
                          f"[{LENGTH}, {2 * LENGTH}) was expected"]


def test_an_empty_episodes_index(ds) -> None:
    _rows(ds, EPS, [])
    _reseal(ds)
    assert verify(ds) == ["episodes [0] missing of 0..0 (meta/episodes has 0 rows)",
                          f"data files hold 0 frames, the manifest counts {LENGTH}"]


@pytest.mark.parametrize(("n", "shown"), [(2, [1]), (10, list(range(1, 10))),
                                          (11, list(range(1, 11))), (12, list(range(1, 11)))])
def test_more_episodes_counted_than_indexed(ds, n, shown) -> None:
    _counts(ds, episodes=n)  # the first ten missing are named
    assert verify(ds) == [f"{INFO_PATH}: total_episodes 1 but the manifest counts {n}",
                          f"episodes {shown} missing of 0..{n - 1} (meta/episodes has 1 rows)",
                          f"{CB_EPISODES_PATH}: episode indices are not 0..{n - 1}"]


@pytest.mark.parametrize("n", [0, -1, "1", 1.0, None])
def test_an_episode_count_that_is_not_a_natural_number(ds, n) -> None:
    """Not an int: N = 0 (nothing missing, and the extra index row is not flagged here)."""
    _counts(ds, episodes=n)
    if n is None:
        _edit_json(ds, MANIFEST_PATH, lambda m: m["counts"].update(episodes=None))
    info = [] if n == 1.0 else [f"{INFO_PATH}: total_episodes 1 but the manifest counts {n}"]
    assert verify(ds) == [*info, f"{CB_EPISODES_PATH}: episode indices are not 0..-1"
                          if n != -1 else f"{CB_EPISODES_PATH}: episode indices are not 0..-2"]


def test_a_non_integer_count_with_episode_zero_absent(ds) -> None:
    """N = 0 when the count is not an int: episode 0 is not asked for."""
    _rows(ds, EPS, [{**_table(ds, EPS).to_pylist()[0], "episode_index": 5}])
    _counts(ds, episodes="1")
    _reseal(ds)
    assert verify(ds) == [f"{INFO_PATH}: total_episodes 1 but the manifest counts 1",
                          f"episode 5: 0 rows in its data file, length {LENGTH}",
                          f"{CB_EPISODES_PATH}: episode indices are not 0..-1"]


def test_an_episode_indexed_twice(ds) -> None:
    row = _table(ds, EPS).to_pylist()[0]
    _rows(ds, EPS, [row, row])
    _reseal(ds)
    assert verify(ds) == ["episodes [0] appear more than once in meta/episodes",
                          f"episode 0: frames [0, {LENGTH}) where [{LENGTH}, {2 * LENGTH}) "
                          "was expected"]


def test_an_episode_indexed_three_times(ds) -> None:
    row = _table(ds, EPS).to_pylist()[0]
    empty = {**row, "length": 0, "dataset_from_index": LENGTH, "dataset_to_index": LENGTH}
    _rows(ds, EPS, [row, empty, empty])
    _reseal(ds)
    assert verify(ds) == ["episodes [0] appear more than once in meta/episodes",
                          f"episode 0: {LENGTH} rows in its data file, length 0",
                          f"episode 0: {LENGTH} rows in its data file, length 0"]


@pytest.mark.parametrize(("dups", "shown"), [(10, list(range(10))), (11, list(range(10)))])
def test_the_first_ten_duplicates_are_named(ds, dups, shown) -> None:
    row = _table(ds, EPS).to_pylist()[0]
    empty = [{**row, "episode_index": k, "length": 0, "dataset_from_index": LENGTH,
              "dataset_to_index": LENGTH} for k in range(1, dups)]
    _rows(ds, EPS, [row, row, *empty, *empty])
    _reseal(ds)
    assert verify(ds) == [f"episodes {shown} appear more than once in meta/episodes",
                          f"episode 0: frames [0, {LENGTH}) where [{LENGTH}, {2 * LENGTH}) "
                          "was expected"]


def test_index_rows_in_any_order(ds) -> None:
    _replicate(ds, 3)
    _rows(ds, EPS, _table(ds, EPS).to_pylist()[::-1])
    _reseal(ds)
    assert verify(ds) == []


@pytest.mark.parametrize(("episode", "key", "delta", "problems"), [
    (1, "dataset_from_index", +1, [f"episode 1: frames [{LENGTH + 1}, {2 * LENGTH}) where "
                                   f"[{LENGTH}, {2 * LENGTH}) was expected"]),
    (1, "dataset_from_index", -1, [f"episode 1: frames [{LENGTH - 1}, {2 * LENGTH}) where "
                                   f"[{LENGTH}, {2 * LENGTH}) was expected"]),
    (1, "dataset_to_index", +1, [f"episode 1: frames [{LENGTH}, {2 * LENGTH + 1}) where "
                                 f"[{LENGTH}, {2 * LENGTH}) was expected"]),
    (1, "dataset_to_index", -1, [f"episode 1: frames [{LENGTH}, {2 * LENGTH - 1}) where "
                                 f"[{LENGTH}, {2 * LENGTH}) was expected"]),
    # the next episode is expected where the last one said it ended
    (0, "dataset_to_index", +1, [f"episode 0: frames [0, {LENGTH + 1}) where [0, {LENGTH}) "
                                 "was expected",
                                 f"episode 1: frames [{LENGTH}, {2 * LENGTH}) where "
                                 f"[{LENGTH + 1}, {2 * LENGTH + 1}) was expected"]),
    (0, "dataset_to_index", -1, [f"episode 0: frames [0, {LENGTH - 1}) where [0, {LENGTH}) "
                                 "was expected",
                                 f"episode 1: frames [{LENGTH}, {2 * LENGTH}) where "
                                 f"[{LENGTH - 1}, {2 * LENGTH - 1}) was expected"]),
    (0, "dataset_from_index", +1, [f"episode 0: frames [1, {LENGTH}) where [0, {LENGTH}) "
                                   "was expected"]),
])
def test_frame_ranges_off_by_one(ds, episode, key, delta, problems) -> None:
    _replicate(ds, 2)
    rows = _table(ds, EPS).to_pylist()
    rows[episode][key] += delta
    _rows(ds, EPS, rows)
    _reseal(ds)
    assert verify(ds) == problems


def test_a_length_off_by_one_in_the_index(ds) -> None:
    _replicate(ds, 2)
    rows = _table(ds, EPS).to_pylist()
    rows[1]["length"] += 1
    _rows(ds, EPS, rows)
    _reseal(ds)
    assert verify(ds) == [f"episode 1: frames [{LENGTH}, {2 * LENGTH}) where "
                          f"[{LENGTH}, {2 * LENGTH + 1}) was expected",
                          f"episode 1: {LENGTH} rows in its data file, length {LENGTH + 1}"]


def _data_rows(ds: Path, keep: Callable[[pa.Table], pa.Table]) -> None:
    _write(ds, DATA, keep(_table(ds, DATA)))
    _reseal(ds)


def test_a_data_file_with_a_row_too_few(ds) -> None:
    _replicate(ds, 2)
    _data_rows(ds, lambda t: t.slice(0, 2 * LENGTH - 1))
    assert verify(ds) == [f"episode 1: {LENGTH - 1} rows in its data file, length {LENGTH}",
                          f"data files hold {2 * LENGTH - 1} frames, the manifest counts "
                          f"{2 * LENGTH}"]


def test_a_data_file_with_a_row_too_many(ds) -> None:
    _replicate(ds, 2)
    _data_rows(ds, lambda t: pa.concat_tables([t, t.slice(0, 1)]))
    assert verify(ds) == [f"episode 0: {LENGTH + 1} rows in its data file, length {LENGTH}",
                          f"data files hold {2 * LENGTH + 1} frames, the manifest counts "
                          f"{2 * LENGTH}"]


def test_a_row_labelled_with_another_episode(ds) -> None:
    t = _table(ds, DATA)
    _data_rows(ds, lambda t: _set_column(t, "episode_index", [0] * (LENGTH - 1) + [1]))
    assert t.num_rows == LENGTH
    assert verify(ds) == [f"episode 0: {LENGTH - 1} rows in its data file, length {LENGTH}"]


@pytest.mark.parametrize("frames", [LENGTH - 1, LENGTH + 1])
def test_a_frame_count_off_by_one(ds, frames) -> None:
    _counts(ds, frames=frames)
    assert verify(ds) == [f"{INFO_PATH}: total_frames {LENGTH} but the manifest counts "
                          f"{frames}",
                          f"data files hold {LENGTH} frames, the manifest counts {frames}"]


def test_an_index_row_pointing_at_an_absent_data_file(ds) -> None:
    _rows(ds, EPS, [{**_table(ds, EPS).to_pylist()[0], "data/file_index": 1}])
    _reseal(ds)
    assert verify(ds) == [f"{DATA_1}: missing",
                          f"data files hold 0 frames, the manifest counts {LENGTH}"]
    _rows(ds, EPS, [{**_table(ds, EPS).to_pylist()[0], "data/chunk_index": 2}])
    _reseal(ds)
    assert verify(ds) == ["data/chunk-002/file-001.parquet: missing",
                          f"data files hold 0 frames, the manifest counts {LENGTH}"]


def test_a_missing_listed_data_file(ds) -> None:
    (ds / DATA).unlink()
    assert verify(ds) == [f"{DATA}: missing (listed in the manifest)",
                          f"data files hold 0 frames, the manifest counts {LENGTH}"]


def test_an_unreadable_data_file_does_not_stop_the_others(ds) -> None:
    _replicate(ds, 3, split=True)
    truncate(ds / DATA)
    _reseal(ds)
    assert verify(ds) == [f"{DATA}: unreadable (Could not open Parquet input source "
                          f"'{DATA}': {MAGIC})",
                          f"data files hold {2 * LENGTH} frames, the manifest counts "
                          f"{3 * LENGTH}"]


def test_a_data_file_without_the_index_column(ds) -> None:
    _data_rows(ds, lambda t: t.drop_columns(["index"]))
    why = ("No match for FieldRef.Name(index) in nominal.ee_pose: fixed_size_list<element: "
           "double>[7] not null nominal.command_pose: fixed_size_list<element: double>[7] not "
           "null nominal.command_twist: fixed_size_")  # pyarrow's, cut at 200 characters
    assert len(why) == 200
    assert verify(ds) == [f"{DATA}: unreadable ({why})",
                          f"data files hold 0 frames, the manifest counts {LENGTH}"]


@pytest.mark.parametrize(("edit", "columns"), [
    (lambda t: t.drop_columns(["nominal.goal"]), ["nominal.goal"]),
    (lambda t: t.drop_columns(["timestamp", "task_index"]), ["timestamp", "task_index"]),
    (lambda t: t.append_column("note", pa.array(["x"] * LENGTH)), ["note"]),
    (lambda t: _set_column(t, "nominal.goal", t.column("nominal.goal").to_pylist(),
                           pa.list_(pa.float32(), 7)), ["nominal.goal"]),
    (lambda t: _set_column(t, "frame_index", t.column("frame_index").to_pylist(),
                           pa.int32()), ["frame_index"]),
    (lambda t: t.drop_columns(["nominal.goal"]).append_column("note", pa.array([1] * LENGTH)),
     ["nominal.goal", "note"]),
    (lambda t: t.select(t.column_names[::-1]), []),  # the same columns in another order
])
def test_a_data_file_of_another_schema(ds, edit, columns) -> None:
    _data_rows(ds, edit)
    assert verify(ds) == [f"{DATA}: schema differs from the features (columns {columns})"]


def test_a_data_file_whose_schema_differs_only_in_metadata(ds) -> None:
    _data_rows(ds, lambda t: t.replace_schema_metadata({"pandas": "{}", "note": "x"}))
    assert pq.read_schema(ds / DATA).metadata[b"note"] == b"x"
    assert verify(ds) == []


# -- 4. contactbench's episode metadata -------------------------------------------------------

def test_an_unreadable_episode_metadata_file(ds) -> None:
    truncate(ds / CB_EPISODES_PATH)
    _reseal(ds)
    assert verify(ds) == [f"{CB_EPISODES_PATH}: unreadable (Could not open Parquet input "
                          f"source '{CB_EPISODES_PATH}': {MAGIC})"]


def test_a_missing_episode_metadata_file(ds) -> None:
    (ds / CB_EPISODES_PATH).unlink()
    assert verify(ds) == [f"{CB_EPISODES_PATH}: missing (listed in the manifest)"]
    _reseal(ds)
    assert verify(ds) == [f"{CB_EPISODES_PATH}: missing"]


@pytest.mark.parametrize("edit", [
    lambda t: t.drop_columns(["seed"]),
    lambda t: t.append_column("note", pa.array(["x"])),
    lambda t: _set_column(t, "seed", t.column("seed").to_pylist(), pa.int32()),
])
def test_episode_metadata_of_another_schema(ds, edit) -> None:
    _write(ds, CB_EPISODES_PATH, edit(_table(ds, CB_EPISODES_PATH)))
    _reseal(ds)
    assert verify(ds) == [f"{CB_EPISODES_PATH}: schema differs from contactbench's"]


def test_episode_metadata_whose_schema_differs_only_in_metadata(ds) -> None:
    t = _table(ds, CB_EPISODES_PATH)
    _write(ds, CB_EPISODES_PATH, t.replace_schema_metadata({"note": "x"}))
    _reseal(ds)
    assert pq.read_schema(ds / CB_EPISODES_PATH).metadata[b"note"] == b"x"
    assert verify(ds) == []


@pytest.mark.parametrize(("indices", "ok"), [([1, 0], True), ([0, 2], False), ([1, 1], False),
                                             ([0], False), ([0, 1, 2], False),
                                             ([None, 0], False)])  # a null: reported, no raise
def test_episode_metadata_indices(ds, indices, ok) -> None:
    _replicate(ds, 2)
    cb = _table(ds, CB_EPISODES_PATH).to_pylist()[0]
    _rows(ds, CB_EPISODES_PATH, [{**cb, "episode_index": k} for k in indices])
    _reseal(ds)
    assert verify(ds) == ([] if ok else [f"{CB_EPISODES_PATH}: episode indices are not 0..1"])


def test_episode_metadata_with_a_null_index(ds) -> None:
    cb = _table(ds, CB_EPISODES_PATH).to_pylist()[0]
    _rows(ds, CB_EPISODES_PATH, [{**cb, "episode_index": None}])
    _reseal(ds)
    assert verify(ds) == [f"{CB_EPISODES_PATH}: episode indices are not 0..0"]


# -- summary ----------------------------------------------------------------------------------

def _bytes(root: Path) -> int:
    return sum((root / rel).stat().st_size for rel in FILES)


def _features(root: Path) -> dict[str, dict[str, Any]]:
    return {k: {"dtype": v["dtype"], "shape": v["shape"]}
            for k, v in _json(root, MANIFEST_PATH)["features"].items()}


def test_the_summary_of_a_bank(bank) -> None:
    time_s = _json(bank, TIMINGS_PATH)["episodes"]["0"]["planner_time_s"]
    expected = {
        "root": str(bank), "kind": "nominal", "env_id": ENV, "split": "train",
        "perturbation": "narrow", "env_kwargs": {"geometries": ["rect_12"]}, "fps": 50.0,
        "episodes": 1, "frames": LENGTH, "frames_per_episode": {"min": LENGTH, "max": LENGTH},
        "features": _features(bank), "planner": ["scripted-insertion"],
        "planner_status": {"SUCCESS": 1}, "planner_success_rate": 1.0,
        "planner_time_s_mean": time_s, "bytes": _bytes(bank)}
    assert summary(bank) == expected
    assert summary(str(bank)) == expected
    assert summary(load(bank)) == expected
    assert expected["features"]["nominal.contact_points"]["shape"][1] == 3  # logical shape


def test_the_summary_of_rollouts(rollouts) -> None:
    time_s = _json(rollouts, TIMINGS_PATH)["episodes"]["0"]["planner_time_s"]
    out = summary(rollouts)
    assert out == {
        "root": str(rollouts), "kind": "rollout", "env_id": ENV, "split": "train",
        "perturbation": "narrow", "env_kwargs": {"geometries": ["rect_12"]}, "fps": 50.0,
        "episodes": 1, "frames": 300, "frames_per_episode": {"min": 300, "max": 300},
        "features": _features(rollouts), "planner": ["scripted-insertion"],
        "planner_status": {"SUCCESS": 1}, "planner_success_rate": 1.0,
        "planner_time_s_mean": time_s, "bytes": _bytes(rollouts),
        "success_rate": 0.0, "policy": "open-loop"}


def _episodes(ds, **changes: list[Any]) -> None:
    """Give the loaded dataset one episode per value (copies of episode 0 with those fields).

    ``length``/``outcome`` set the episode's field; ``status``/``time_s``/``name`` its
    planner's.
    """
    e = ds[0]
    n = max(len(v) for v in changes.values())
    eps = []
    for k in range(n):
        planner = dataclasses.replace(e.planner, **{key: changes[key][k] for key in
                                                    ("status", "time_s", "name")
                                                    if key in changes})
        eps.append(dataclasses.replace(e, index=k, planner=planner,
                                       **{key: changes[key][k] for key in ("length", "outcome")
                                          if key in changes}))
    ds._episodes = eps


def test_the_summary_of_several_bank_episodes(bank) -> None:
    ds = load(bank)
    _episodes(ds, length=[150, 201, 90, 120], status=["SUCCESS", "FAILED", "SUCCESS", "SUCCESS"],
              time_s=[1.0, None, 2.0, 4.5], name=["b", "a", "b", "b"])
    out = summary(ds)
    assert out["frames_per_episode"] == {"min": 90, "max": 201}
    assert out["planner"] == ["a", "b"]
    assert list(out["planner_status"].items()) == [("FAILED", 1), ("SUCCESS", 3)]
    assert out["planner_success_rate"] == 0.75
    assert out["planner_time_s_mean"] == 2.5  # (1 + 2 + 4.5) / 3: None is left out
    assert "success_rate" not in out and "policy" not in out


def test_the_summary_when_no_planner_time_was_kept(bank) -> None:
    ds = load(bank)
    _episodes(ds, time_s=[None, None], status=["FAILED", "TIMEOUT"])
    out = summary(ds)
    assert out["planner_time_s_mean"] is None
    assert out["planner_success_rate"] == 0.0
    assert out["planner_status"] == {"FAILED": 1, "TIMEOUT": 1}
    _episodes(ds, time_s=[0.0, None])
    assert summary(ds)["planner_time_s_mean"] == 0.0


def test_the_summary_of_an_empty_dataset(bank) -> None:
    ds = load(bank)
    ds._episodes = []
    out = summary(ds)
    assert out["frames_per_episode"] is None and out["planner_success_rate"] is None
    assert out["planner"] == [] and out["planner_status"] == {}
    assert out["planner_time_s_mean"] is None


def _outcome(success: bool, invalid: bool) -> dict[str, Any]:
    return {"invalid": invalid, "success": success}


def test_the_summary_success_rate_leaves_invalid_episodes_out(rollouts) -> None:
    ds = load(rollouts)
    _episodes(ds, outcome=[_outcome(True, False), _outcome(True, True), _outcome(False, False),
                           _outcome(False, True), _outcome(True, False)])
    assert summary(ds)["success_rate"] == 2 / 3
    _episodes(ds, outcome=[_outcome(True, True), _outcome(False, True)])
    assert summary(ds)["success_rate"] is None


def test_the_summary_policy_name(rollouts) -> None:
    ds = load(rollouts)
    generation = ds.info.generation
    generation["policy"] = None
    assert summary(ds)["policy"] is None
    generation["policy"] = {"spec": "x"}
    assert summary(ds)["policy"] is None
    generation.pop("policy")
    assert summary(ds)["policy"] is None


def test_the_summary_refuses_a_damaged_dataset(ds) -> None:
    loaded = load(ds)  # before the damage: the data file is hashed by summary
    _flip_one_byte(ds / DATA)
    match = f"{DATA} does not match its checksum"
    with pytest.raises(DatasetCorrupt, match=match):
        summary(ds)
    with pytest.raises(DatasetCorrupt, match=match):
        summary(loaded)
