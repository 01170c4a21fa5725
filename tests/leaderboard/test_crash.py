"""Crash safety: SIGKILL the server mid-stream and mid-verification, restart it, check the store.

The server runs as a process of its own (``leaderboard serve``), once on
each backend. Every submission answered 2xx before the kill must be stored,
whole; nothing may be half-stored; the verification the kill interrupted
must be marked failed on restart (not left pending), and nothing it started
may outlive the killed server.
"""

from __future__ import annotations

import tempfile
import threading
import time
from pathlib import Path

import httpx
from sqlalchemy import text

from contactbench.leaderboard.packages import zip_package
from contactbench.leaderboard.protocol import SMOKE
from contactbench.leaderboard.store import NewSubmission, Store
from tests.leaderboard.lb_helpers import (
    INSERT,
    PIVOT,
    ServerProcess,
    alive,
    cmdline,
    make_payload,
)

STREAMS = 4
KILL_AFTER = 10


def _wait_for(what: str, cond, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.1)


def test_sigkill_mid_stream_and_mid_verification_loses_nothing_acknowledged(
        store_url, tmp_path, policy_package):
    args = ("--protocol", SMOKE.version, "--memory-mb", "1024")
    server = ServerProcess(store_url, tmp_path / "server-1.log", *args).start()
    acked: list[tuple[str, int]] = []
    sent: list[str] = []
    try:
        # A verification whose policy is running when the server dies.
        r = httpx.post(f"{server.url}/api/verifications", timeout=30,
                       data={"env": PIVOT, "method": "interrupted"},
                       files={"package": ("p.zip", zip_package(policy_package("slow")),
                                          "application/zip")})
        assert r.status_code == 202, r.text
        verification = r.json()["entry"]["id"]
        _wait_for("the policy process", lambda: any(
            "leaderboard.verify child" in cmdline(p) for p in server.descendants()), 60)
        started = server.descendants()
        assert any("leaderboard.verify worker" in cmdline(p) for p in started)

        stop = threading.Event()
        lock = threading.Lock()

        def stream(k: int) -> None:
            with httpx.Client(base_url=server.url, timeout=30) as client:
                for i in range(1000):
                    if stop.is_set():
                        return
                    method = f"stream-{k}-{i:03d}"
                    payload = make_payload(method, [(i + k + b) % 2 for b in range(6)],
                                           policy_name=f"s{k}-{i}")
                    with lock:
                        sent.append(method)
                    try:
                        r = client.post("/api/submissions", json=payload)
                    except httpx.HTTPError:
                        return          # the server died with this request unanswered
                    if r.status_code == 201:
                        with lock:
                            acked.append((method, r.json()["entry"]["id"]))

        threads = [threading.Thread(target=stream, args=(k,)) for k in range(STREAMS)]
        for t in threads:
            t.start()
        _wait_for(f"{KILL_AFTER} acknowledged submissions", lambda: len(acked) >= KILL_AFTER,
                  120)
        server.kill()                   # while requests are in flight
        stop.set()
        for t in threads:
            t.join(timeout=60)
    finally:
        server.kill()
    assert len(sent) > len(acked) >= KILL_AFTER

    # Nothing the killed server started outlives it: worker, sandbox, policy.
    _wait_for("the killed server's verification processes to end",
              lambda: not [p for p in started if alive(p)], 20)

    killed_pid = server.proc.pid
    with ServerProcess(store_url, tmp_path / "server-2.log", *args) as again:
        # The dead server's unpacked uploads are swept on start.
        assert not list(Path(tempfile.gettempdir()).glob(
            f"cb-leaderboard-jobs-{killed_pid}-*"))
        listed = httpx.get(f"{again.url}/api/entries", timeout=30,
                           params={"env": INSERT}).json()["entries"]
        by_method = {e["method"]: e for e in listed}
        for method, entry_id in acked:
            assert method in by_method, f"acknowledged {method} (entry {entry_id}) was lost"
            assert by_method[method]["id"] == entry_id
            assert by_method[method]["status"] == "scored"
        # Stored rows are the acknowledged ones plus at most the requests in flight.
        assert set(by_method) <= set(sent)
        assert len(by_method) - len(acked) <= STREAMS
        # Interrupted, so failed with a reason, never left pending.
        e = httpx.get(f"{again.url}/api/entries/{verification}", timeout=30).json()
        assert e["status"] == "failed" and "restarted" in e["failure_reason"], e
        # Still serving: pages and new submissions.
        assert httpx.get(f"{again.url}/env/Insert-v0", timeout=30).status_code == 200
        r = httpx.post(f"{again.url}/api/submissions", timeout=30,
                       json=make_payload("after-restart", [1, 0, 1, 0, 1, 0],
                                         policy_name="after"))
        assert r.status_code == 201, r.text

    # None half-stored: every stored submission has all of its results.
    store = Store(store_url)
    try:
        for e in store.entries(INSERT, SMOKE.version):
            docs = store.results_docs(e.id)
            assert len(docs) == len(SMOKE.conditions), (e.method, len(docs))
            assert {d["policy"]["name"] for d in docs} == \
                {"after" if e.method == "after-restart" else
                 "s{}-{}".format(*(int(x) for x in e.method.split("-")[1:]))}
        n = len(store.entries(INSERT, SMOKE.version))
        assert store.counts()["lb_results"] == n * len(SMOKE.conditions)
    finally:
        store.close()


def test_a_dead_servers_pending_verifications_are_failed_by_a_live_one(store_url):
    """Servers sharing a store (no restart sweep): heartbeats tell live jobs from dead ones."""
    import warnings

    from contactbench.leaderboard.server import create_app

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from fastapi.testclient import TestClient

    store = Store(store_url)

    def pending(method: str) -> int:
        return store.add(NewSubmission(env_id=PIVOT, protocol_version=SMOKE.version,
                                       method=method, url=None, kind="verified",
                                       status="pending", content_sha256=method))

    app = create_app(store_url, protocols=(SMOKE.version,), recover_pending=False,
                     heartbeat_s=0.2, stale_after_s=3.0)
    dead, dying, mine = pending("dead-long-ago"), pending("dies-now"), pending("still-mine")
    with store.engine.begin() as conn:   # its server stopped beating long ago
        conn.execute(text("UPDATE lb_submissions SET heartbeat_at = :t WHERE id = :i"),
                     {"t": store.get(dead).created_at.replace(year=2000), "i": dead})
    app.state.verifying.add(mine)        # as if this app had queued it
    try:
        with TestClient(app):
            _wait_for("the dead server's entry to fail",
                      lambda: store.get(dead).status == "failed", 10)
            assert store.get(dying).status == "pending"      # its server may still be alive
            _wait_for("the newly orphaned entry to fail",
                      lambda: store.get(dying).status == "failed", 10)
            time.sleep(0.5)
            assert store.get(mine).status == "pending"       # vouched for all along
        for i in (dead, dying):
            assert "no heartbeat for 3 s" in store.get(i).failure_reason
    finally:
        app.state.store.close()
        store.close()
