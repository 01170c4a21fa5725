"""The store: migrations (fresh and older databases), the secret, concurrent writers."""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pytest
from sqlalchemy import inspect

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


def _sub(method: str, sha: str, iqm: float = 0.5, **kw) -> NewSubmission:
    return NewSubmission(env_id=INSERT, protocol_version="1", method=method, url=None,
                         kind="self-reported", content_sha256=sha, iqm=iqm, ci_low=iqm - 0.1,
                         ci_high=iqm + 0.1, ci_method="runs", n_runs=1,
                         per_condition={"train/none": iqm},
                         results=[ScoredResult(0, "train/none", 1, 2, 2, {"k": 1})], **kw)


def test_fresh_database_is_created_at_the_newest_revision(db_url):
    store = Store(db_url)
    assert current_revision(store.engine) == head_revision() == "0002"
    tables = set(inspect(store.engine).get_table_names())
    assert {"lb_submissions", "lb_results", "lb_secrets", "lb_alembic_version"} <= tables
    cols = {c["name"] for c in inspect(store.engine).get_columns("lb_submissions")}
    assert {"status", "failure_reason", "ci_method"} <= cols
    # WAL, so readers do not block the writer.
    path = db_url.split("///", 1)[1]
    assert sqlite3.connect(path).execute("PRAGMA journal_mode").fetchone()[0] == "wal"


def test_older_database_upgrades_and_keeps_its_rows(db_url):
    engine = make_engine(db_url)
    upgrade(engine, "0001")
    assert current_revision(engine) == "0001"
    with engine.begin() as conn:
        conn.exec_driver_sql(
            "INSERT INTO lb_submissions (env_id, protocol_version, method, method_key, url, kind,"
            " content_sha256, iqm, ci_low, ci_high, n_runs, per_condition_json, created_at) "
            "VALUES (?, '1', 'old-method', 'old-method', NULL, 'self-reported', 'aa', 0.7, 0.6,"
            " 0.8, 3, '{}', '2024-05-01 12:00:00')", (INSERT,))
    engine.dispose()

    store = Store(db_url)                      # upgrades on open
    assert current_revision(store.engine) == head_revision()
    (old,) = store.entries(INSERT, "1")
    assert (old.method, old.status, old.ci_method, old.iqm, old.rank) == \
        ("old-method", "scored", "runs", 0.7, 1)
    store.add(_sub("new-method", "bb", iqm=0.9))
    assert [e.method for e in store.entries(INSERT, "1")] == ["new-method", "old-method"]
    Store(db_url)                              # re-opening at head is a no-op
    assert len(store.entries(INSERT, "1")) == 2


def test_secret_is_made_once_per_store_and_env_var_overrides(db_url, monkeypatch):
    monkeypatch.delenv(SECRET_ENV, raising=False)
    a = Store(db_url).secret()
    assert len(a) == 32 and Store(db_url).secret() == a
    monkeypatch.setenv(SECRET_ENV, "ab" * 32)
    assert Store(db_url).secret() == bytes.fromhex("ab" * 32)
    monkeypatch.setenv(SECRET_ENV, "not hex")
    with pytest.raises(ValueError, match="hex"):
        Store(db_url).secret()


def test_duplicates_are_refused_case_insensitively_and_write_nothing(db_url):
    store = Store(db_url)
    store.add(_sub("PPO v2", "aa"))
    before = store.counts()
    with pytest.raises(DuplicateSubmission, match="already on the"):
        store.add(_sub("ppo V2", "bb"))
    with pytest.raises(DuplicateSubmission, match="duplicate submission"):
        store.add(_sub("other", "aa"))
    assert store.counts() == before


def test_ranking_puts_higher_iqm_first_then_the_surer_one(db_url):
    store = Store(db_url)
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


def test_concurrent_writer_processes_lose_nothing(db_url, tmp_path: Path):
    script = tmp_path / "writer.py"
    script.write_text(WRITER)
    procs = [subprocess.Popen([sys.executable, str(script), db_url, str(k)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for k in range(4)]
    outs = [p.communicate(timeout=120) for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[1][-800:] for o in outs]
    entries = Store(db_url).entries(INSERT, "1")
    assert sorted(e.method for e in entries) == sorted(f"proc{k}-{i}" for k in range(4)
                                                       for i in range(5))
    assert len({e.id for e in entries}) == 20


def test_bad_url_says_what_to_pass():
    with pytest.raises(ValueError, match="sqlite:///"):
        Store("leaderboard.db")


def test_results_docs_round_trip(db_url):
    store = Store(db_url)
    i = store.add(_sub("m", "x"))
    assert store.results_docs(i) == [{"k": 1}]
    assert json.loads(json.dumps(store.get(i).to_json()))["method"] == "m"


PG_URL = os.environ.get("CONTACTBENCH_TEST_PG_URL")


@pytest.mark.skipif(not PG_URL, reason="set CONTACTBENCH_TEST_PG_URL=postgresql+psycopg://... "
                                      "(an empty database) to run the PostgreSQL store test")
def test_postgresql_store_migrates_and_a_name_race_has_one_winner():
    from sqlalchemy import text

    engine = make_engine(PG_URL)
    with engine.begin() as conn:
        conn.execute(text("DROP TABLE IF EXISTS lb_results, lb_submissions, lb_secrets, "
                          "lb_alembic_version CASCADE"))
    upgrade(engine, "0001")
    with engine.begin() as conn:
        conn.execute(text(
            "INSERT INTO lb_submissions (env_id, protocol_version, method, method_key, kind, "
            "content_sha256, iqm, n_runs, per_condition_json, created_at) VALUES "
            "(:e, '1', 'old', 'old', 'self-reported', 'aa', 0.7, 1, '{}', now())"), {"e": INSERT})
    store = Store(PG_URL)
    assert current_revision(store.engine) == head_revision()
    assert store.entries(INSERT, "1")[0].status == "scored"
    outcomes: list[str] = []

    def racer(i: int) -> None:
        try:
            Store(PG_URL).add(_sub("same-name", f"sha-{i}"))
            outcomes.append("stored")
        except DuplicateSubmission:
            outcomes.append("duplicate")

    threads = [threading.Thread(target=racer, args=(i,)) for i in range(10)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(outcomes) == ["duplicate"] * 9 + ["stored"]
    assert len(store.entries(INSERT, "1")) == 2


def test_a_failed_evaluation_gives_way_to_a_retry_and_restarts_fail_pending(db_url):
    from contactbench.leaderboard.server import create_app

    store = Store(db_url)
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
