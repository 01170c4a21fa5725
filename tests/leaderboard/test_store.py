"""The store on SQLite and on PostgreSQL: migrations, the secret, ranking, concurrent writers.

Tests taking ``store_url`` run once per backend (see conftest.py: a real
SQLite file, and a real PostgreSQL database).
"""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
import textwrap
import threading
import time
from datetime import datetime, timezone
from pathlib import Path

import pytest
from sqlalchemy import inspect, text

from contactbench.leaderboard.store import (
    SECRET_ENV,
    DuplicateSubmission,
    NewSubmission,
    ScoredResult,
    Store,
    current_revision,
    head_revision,
    make_engine,
    upgrade,
)

INSERT = "contactbench/Insert-v0"
OLD_DATE = datetime(2024, 5, 1, 12, tzinfo=timezone.utc)


def _sub(method: str, sha: str, iqm: float = 0.5, **kw) -> NewSubmission:
    return NewSubmission(env_id=INSERT, protocol_version="1", method=method, url=None,
                         kind="self-reported", content_sha256=sha, iqm=iqm, ci_low=iqm - 0.1,
                         ci_high=iqm + 0.1, ci_method="runs", n_runs=1,
                         per_condition={"train/none": iqm},
                         results=[ScoredResult(0, "train/none", 1, 2, 2, {"k": 1})], **kw)


def test_fresh_database_is_created_at_the_newest_revision(store_url):
    store = Store(store_url)
    assert store.engine.dialect.name == store_url.split(":", 1)[0].split("+", 1)[0]
    assert current_revision(store.engine) == head_revision() == "0003"
    tables = set(inspect(store.engine).get_table_names())
    assert {"lb_submissions", "lb_results", "lb_secrets", "lb_alembic_version"} <= tables
    cols = {c["name"] for c in inspect(store.engine).get_columns("lb_submissions")}
    assert {"status", "failure_reason", "ci_method", "heartbeat_at"} <= cols
    uniques = {u["name"] for u in inspect(store.engine).get_unique_constraints("lb_submissions")}
    assert {"uq_lb_method", "uq_lb_content"} <= uniques
    if store_url.startswith("sqlite"):
        # WAL, so readers do not block the writer.
        path = store_url.split("///", 1)[1]
        assert sqlite3.connect(path).execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    store.close()


def test_older_database_upgrades_and_keeps_its_rows(store_url):
    engine = make_engine(store_url)
    upgrade(engine, "0001")
    assert current_revision(engine) == "0001"
    with engine.begin() as conn:
        conn.execute(text(
            "INSERT INTO lb_submissions (env_id, protocol_version, method, method_key, url, kind,"
            " content_sha256, iqm, ci_low, ci_high, n_runs, per_condition_json, created_at) "
            "VALUES (:e, '1', 'old-method', 'old-method', NULL, 'self-reported', 'aa', 0.7, 0.6,"
            " 0.8, 3, '{}', :t)"), {"e": INSERT, "t": OLD_DATE})
    engine.dispose()

    store = Store(store_url)                   # upgrades on open
    assert current_revision(store.engine) == head_revision()
    (old,) = store.entries(INSERT, "1")
    assert (old.method, old.status, old.ci_method, old.iqm, old.rank) == \
        ("old-method", "scored", "runs", 0.7, 1)
    assert old.created_at == OLD_DATE
    store.add(_sub("new-method", "bb", iqm=0.9))
    assert [e.method for e in store.entries(INSERT, "1")] == ["new-method", "old-method"]
    Store(store_url).close()                   # re-opening at head is a no-op
    assert len(store.entries(INSERT, "1")) == 2
    store.close()


def test_previous_schema_upgrades_and_its_pending_rows_count_as_stale(store_url):
    engine = make_engine(store_url)
    upgrade(engine, "0002")
    with engine.begin() as conn:
        conn.execute(text(
            "INSERT INTO lb_submissions (env_id, protocol_version, method, method_key, kind, "
            "status, content_sha256, n_runs, per_condition_json, created_at) VALUES "
            "(:e, '1', 'was-running', 'was-running', 'verified', 'pending', 'v', 0, '{}', :t)"),
            {"e": INSERT, "t": OLD_DATE})
    engine.dispose()
    store = Store(store_url)
    assert current_revision(store.engine) == head_revision()
    (old,) = store.entries(INSERT, "1")
    assert old.status == "pending"
    fresh = store.add(NewSubmission(env_id=INSERT, protocol_version="1", method="queued",
                                    url=None, kind="verified", status="pending",
                                    content_sha256="q"))
    # No heartbeat was ever recorded for the old row: stale at once; the new one is fresh.
    assert store.fail_stale(60, "no heartbeat") == 1
    assert (store.get(old.id).status, store.get(old.id).failure_reason) == \
        ("failed", "no heartbeat")
    assert store.get(fresh).status == "pending"
    assert store.heartbeat([fresh, old.id]) == 1          # a failed entry is not revived
    # A verification run outside any server vouches for itself while it runs.
    with store.vouching([fresh], every_s=0.2):
        time.sleep(2.0)                                   # older than 1.5 s, but vouched for
        assert store.fail_stale(1.5, "no heartbeat") == 0
    time.sleep(1.6)
    assert store.fail_stale(1.5, "no heartbeat") == 1
    store.close()


def test_secret_is_made_once_per_store_and_env_var_overrides(store_url, monkeypatch):
    monkeypatch.delenv(SECRET_ENV, raising=False)
    a = Store(store_url).secret()
    assert len(a) == 32 and Store(store_url).secret() == a
    monkeypatch.setenv(SECRET_ENV, "ab" * 32)
    assert Store(store_url).secret() == bytes.fromhex("ab" * 32)
    monkeypatch.setenv(SECRET_ENV, "not hex")
    with pytest.raises(ValueError, match="hex"):
        Store(store_url).secret()


def test_duplicates_are_refused_case_insensitively_and_write_nothing(store_url):
    store = Store(store_url)
    store.add(_sub("PPO v2", "aa"))
    before = store.counts()
    with pytest.raises(DuplicateSubmission, match="already on the"):
        store.add(_sub("ppo V2", "bb"))
    with pytest.raises(DuplicateSubmission, match="duplicate submission"):
        store.add(_sub("other", "aa"))
    assert store.counts() == before


def test_ranking_puts_higher_iqm_first_then_the_surer_one(store_url):
    store = Store(store_url)
    store.add(_sub("low", "1", iqm=0.2))
    store.add(_sub("high", "2", iqm=0.8))
    store.add(NewSubmission(env_id=INSERT, protocol_version="1", method="tie-wide", url=None,
                            kind="self-reported", content_sha256="3", iqm=0.5, ci_low=0.1,
                            ci_high=0.9, ci_method="runs", n_runs=1))
    store.add(_sub("tie-narrow", "4", iqm=0.5))
    pend = store.add(NewSubmission(env_id=INSERT, protocol_version="1", method="pending",
                                   url=None, kind="verified", status="pending",
                                   content_sha256="5"))
    ranked = store.entries(INSERT, "1")
    assert [(e.method, e.rank) for e in ranked] == [
        ("high", 1), ("tie-narrow", 2), ("tie-wide", 3), ("low", 4), ("pending", None)]
    store.finish_verification(pend, failure_reason="crashed")
    assert store.get(pend).status == "failed" and store.get(pend).failure_reason == "crashed"
    with pytest.raises(ValueError, match="not a pending"):
        store.finish_verification(pend, failure_reason="again")


WRITER = textwrap.dedent("""
    import sys
    from contactbench.leaderboard.store import NewSubmission, Store
    url, who = sys.argv[1], sys.argv[2]
    store = Store(url)          # several processes open (and migrate) the new file at once
    for i in range(5):
        store.add(NewSubmission(env_id="contactbench/Insert-v0", protocol_version="1",
                                method=f"proc{who}-{i}", url=None, kind="self-reported",
                                content_sha256=f"{who}-{i}", iqm=0.5, ci_low=0.4, ci_high=0.6,
                                ci_method="runs", n_runs=1))
    print("ok")
""")


def test_concurrent_writer_processes_lose_nothing(store_url, tmp_path: Path):
    script = tmp_path / "writer.py"
    script.write_text(WRITER)
    procs = [subprocess.Popen([sys.executable, str(script), store_url, str(k)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for k in range(4)]
    outs = [p.communicate(timeout=120) for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[1][-800:] for o in outs]
    store = Store(store_url)
    entries = store.entries(INSERT, "1")
    assert sorted(e.method for e in entries) == sorted(f"proc{k}-{i}" for k in range(4)
                                                       for i in range(5))
    assert len({e.id for e in entries}) == 20
    store.close()


def _all_at_once(n: int, fn) -> list:
    """Run ``fn(i)`` for i < n in n threads released together; results or exceptions."""
    barrier = threading.Barrier(n)
    out: list = [None] * n

    def run(i: int) -> None:
        try:
            barrier.wait()
            out[i] = fn(i)
        except BaseException as exc:  # reported by the caller, not lost in the thread
            out[i] = exc

    threads = [threading.Thread(target=run, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    return out


def test_twenty_concurrent_submissions_are_all_kept(store_url):
    Store(store_url).close()                   # migrated once; each writer opens its own
    stores = [Store(store_url) for _ in range(20)]
    ids = _all_at_once(20, lambda i: stores[i].add(_sub(f"conc-{i:02d}", f"c{i}", iqm=i / 20)))
    assert all(isinstance(i, int) for i in ids), ids
    store = Store(store_url)
    entries = store.entries(INSERT, "1")
    assert sorted(e.id for e in entries) == sorted(ids)
    assert [e.method for e in entries] == [f"conc-{i:02d}" for i in reversed(range(20))]
    assert store.counts()["lb_results"] == 20
    for s in (*stores, store):
        s.close()


def test_a_name_race_has_one_winner(store_url):
    Store(store_url).close()
    stores = [Store(store_url) for _ in range(10)]

    def racer(i: int) -> str:
        try:
            stores[i].add(_sub("same-name", f"sha-{i}"))
            return "stored"
        except DuplicateSubmission:
            return "duplicate"

    outcomes = _all_at_once(10, racer)
    assert sorted(outcomes) == ["duplicate"] * 9 + ["stored"], outcomes
    assert len(stores[0].entries(INSERT, "1")) == 1
    assert stores[0].counts()["lb_results"] == 1
    for s in stores:
        s.close()


def _fill(store: Store) -> None:
    """The same board on any backend: ties on IQM and on the CI, pending and failed rows."""
    for i, (iqm, lo) in enumerate([(0.5, 0.4), (0.9, 0.7), (0.5, 0.45), (0.5, 0.4),
                                   (0.125, 0.0), (0.9, 0.7), (1.0, 0.95), (0.0, 0.0)]):
        store.add(NewSubmission(env_id=INSERT, protocol_version="1", method=f"m{i}", url=None,
                                kind=("self-reported", "verified")[i % 2],
                                content_sha256=f"r{i}", iqm=iqm, ci_low=lo, ci_high=iqm + 0.05,
                                ci_method="runs", n_runs=i + 1,
                                per_condition={"train/none": iqm / 3, "test/wide": 1 / 7}))
    pending = store.add(NewSubmission(env_id=INSERT, protocol_version="1", method="pend",
                                      url=None, kind="verified", status="pending",
                                      content_sha256="p"))
    failed = store.add(NewSubmission(env_id=INSERT, protocol_version="1", method="fail",
                                     url=None, kind="verified", status="pending",
                                     content_sha256="f"))
    store.finish_verification(failed, failure_reason="policy raised")
    store.finish_verification(pending, results=[ScoredResult(0, "train/none", 1, 1, 1, {})],
                              iqm=0.5, ci=(0.4, 0.6), ci_method="episodes", n_runs=1,
                              per_condition={"train/none": 0.5})
    store.add(NewSubmission(env_id=INSERT, protocol_version="1", method="still-pending",
                            url=None, kind="verified", status="pending", content_sha256="q"))


def test_postgresql_ranks_exactly_as_sqlite_does(db_url, pg_url):
    boards = []
    for url in (db_url, pg_url):
        store = Store(url)
        _fill(store)
        boards.append([(e.method, e.rank, e.status, e.kind, e.iqm, e.ci_low, e.ci_high,
                        e.n_runs, dict(e.per_condition), e.failure_reason)
                       for e in store.entries(INSERT, "1")])
        store.close()
    sqlite_board, pg_board = boards
    assert pg_board == sqlite_board
    assert [m for m, *_ in sqlite_board] == ["m6", "m1", "m5", "m2", "m0", "m3", "pend", "m4",
                                             "m7", "still-pending", "fail"]
    assert [r for _, r, *_ in sqlite_board] == [1, 2, 3, 4, 5, 6, 7, 8, 9, None, None]


def test_bad_url_says_what_to_pass():
    with pytest.raises(ValueError, match="sqlite:///"):
        Store("leaderboard.db")


def test_results_docs_round_trip(store_url):
    store = Store(store_url)
    i = store.add(_sub("m", "x"))
    assert store.results_docs(i) == [{"k": 1}]
    assert json.loads(json.dumps(store.get(i).to_json()))["method"] == "m"
    store.close()


def test_a_failed_evaluation_gives_way_to_a_retry_and_restarts_fail_pending(store_url):
    from contactbench.leaderboard.server import create_app

    store = Store(store_url)
    i = store.add(NewSubmission(env_id=INSERT, protocol_version="1", method="retry-me",
                                url=None, kind="verified", status="pending",
                                content_sha256="p1"))
    create_app(store=store)                    # a restart: the job of entry i is gone
    assert store.get(i).status == "failed" and "restarted" in store.get(i).failure_reason
    j = store.add(_sub("retry-me", "p1"))      # same name and content: replaces the failure
    (only,) = store.entries(INSERT, "1")
    assert (only.id, only.status, only.kind) == (j, "scored", "self-reported")
    with pytest.raises(DuplicateSubmission):  # a scored entry is never replaced
        store.add(_sub("retry-me", "p2"))
    store.close()
