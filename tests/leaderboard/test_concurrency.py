"""Concurrent writers: 20 parallel submissions to a live server, all stored, all distinct.

Once on each backend (a SQLite file, a PostgreSQL database).
"""

from __future__ import annotations

import threading

import httpx
import pytest

from contactbench.leaderboard.protocol import SMOKE
from tests.leaderboard.lb_helpers import INSERT, LiveServer, make_payload

N = 20


@pytest.fixture
def backend_server(store_url):
    from contactbench.leaderboard.server import create_app

    app = create_app(store_url, protocols=(SMOKE.version,))
    with LiveServer(app) as srv:
        yield srv
    app.state.store.close()


def test_twenty_parallel_submissions_are_all_stored_and_distinct(backend_server):
    live_server = backend_server
    url = live_server.url
    # Distinct contents (the policy name is part of a run's identity) and names.
    payloads = [make_payload(f"parallel-{i:02d}", [(i >> b) & 1 for b in range(6)],
                             policy_name=f"p{i}") for i in range(N)]
    barrier = threading.Barrier(N)
    results: list[httpx.Response | BaseException] = [None] * N  # type: ignore[list-item]

    def post(i: int) -> None:
        try:
            with httpx.Client(timeout=60) as client:
                barrier.wait()          # all twenty at once
                results[i] = client.post(f"{url}/api/submissions", json=payloads[i])
        except BaseException as exc:  # reported below, not lost in the thread
            results[i] = exc

    threads = [threading.Thread(target=post, args=(i,)) for i in range(N)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert all(isinstance(r, httpx.Response) for r in results), results
    assert [r.status_code for r in results] == [201] * N, [r.text for r in results
                                                          if r.status_code != 201]
    ids = [r.json()["entry"]["id"] for r in results]
    assert len(set(ids)) == N

    listed = httpx.get(f"{url}/api/entries", params={"env": INSERT}).json()["entries"]
    assert sorted(e["method"] for e in listed) == sorted(p["method"] for p in payloads)
    assert sorted(e["id"] for e in listed) == sorted(ids)
    assert [e["rank"] for e in listed] == list(range(1, N + 1))
    # Every entry's results came along (six conditions each), none crossed over.
    store = live_server.server.config.app.state.store
    assert store.counts()["lb_results"] == 6 * N
    for r, p in zip(results, payloads, strict=True):
        docs = store.results_docs(r.json()["entry"]["id"])
        assert {d["policy"]["name"] for d in docs} == {p["results"][0]["policy"]["name"]}
