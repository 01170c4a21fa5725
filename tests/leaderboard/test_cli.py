"""``contactbench leaderboard``: submit, verify, show and seed, against --db and --server."""

from __future__ import annotations

import json
from pathlib import Path

import httpx
import pytest
from typer.testing import CliRunner

from contactbench.leaderboard.cli import leaderboard_app
from contactbench.leaderboard.store import Store
from tests.leaderboard.lb_helpers import INSERT, PIVOT, make_docs

runner = CliRunner()


def _files(tmp_path: Path, rates, env_id: str = INSERT, **kw) -> list[str]:
    out = []
    for i, doc in enumerate(make_docs(env_id, rates, **kw)):
        p = tmp_path / f"{env_id.split('/')[1]}-{i}-{kw.get('policy_name', 'x')}.json"
        p.write_text(json.dumps(doc))
        out.append(str(p))
    return out


def _run(*args: str):
    return runner.invoke(leaderboard_app, list(args))


def test_submit_and_show_with_db(tmp_path, db_url):
    r = _run("submit", *_files(tmp_path, [1, 1, 1, 1, 0, 0]), "--method", "cli-method",
             "--url", "https://example.org/c", "--protocol", "smoke-1", "--db", db_url)
    assert r.exit_code == 0, r.output
    assert "stored 'cli-method'" in r.output and "IQM 0.750" in r.output and "rank 1" in r.output
    r = _run("show", "--env", INSERT, "--protocol", "smoke-1", "--db", db_url)
    assert r.exit_code == 0 and "cli-method" in r.output and "0.750" in r.output
    # Duplicate and bad input: exit code 2, one clear line, nothing written.
    before = Store(db_url).counts()
    r = _run("submit", *_files(tmp_path, [1, 1, 1, 1, 0, 0]), "--method", "again",
             "--protocol", "smoke-1", "--db", db_url)
    assert r.exit_code == 2 and "duplicate submission" in r.output
    bad = tmp_path / "bad.json"
    bad.write_text("{nope")
    r = _run("submit", str(bad), "--method", "x", "--db", db_url)
    assert r.exit_code == 2 and "not valid JSON" in r.output
    assert Store(db_url).counts() == before


def test_submit_needs_exactly_one_target(tmp_path, db_url):
    files = _files(tmp_path, [1] * 6)
    r = _run("submit", *files, "--method", "x")
    assert r.exit_code == 2 and "exactly one of --server" in r.output
    r = _run("submit", *files, "--method", "x", "--db", db_url, "--server", "http://x")
    assert r.exit_code == 2


def test_submit_and_show_with_server(tmp_path, live_server):
    r = _run("submit", *_files(tmp_path, [1, 0, 1, 0, 1, 0]), "--method", "over-http",
             "--server", live_server.url)
    assert r.exit_code == 0, r.output
    assert f"{live_server.url}/env/Insert-v0#entry-" in r.output
    listed = httpx.get(f"{live_server.url}/api/entries", params={"env": INSERT}).json()
    assert [e["method"] for e in listed["entries"]] == ["over-http"]
    r = _run("show", "--env", INSERT, "--server", live_server.url)
    assert r.exit_code == 0 and "over-http" in r.output
    r = _run("submit", *_files(tmp_path, [1] * 6, policy_name="y"), "--method", "<b>x</b>",
             "--server", live_server.url)
    assert r.exit_code == 2 and "422" in r.output and "not allowed" in r.output


def test_verify_with_db_records_a_crashing_policy_as_failed(policy_package, db_url):
    # Sandboxed where bubblewrap runs; the flag only matters where it does not.
    r = _run("verify", str(policy_package("crash_at_load")), "--env", PIVOT, "--method",
             "aborts", "--protocol", "smoke-1", "--memory-mb", "1024", "--db", db_url,
             "--allow-unsandboxed")
    assert r.exit_code == 1, r.output
    assert "failed evaluation" in r.output and "SIGABRT" in r.output
    (e,) = Store(db_url).entries(PIVOT, "smoke-1")
    assert (e.method, e.kind, e.status) == ("aborts", "verified", "failed")
    r = _run("verify", "/nonexistent", "--env", PIVOT, "--method", "x", "--db", db_url)
    assert r.exit_code == 2 and "no policy.json" in r.output


def test_verify_with_db_refuses_without_the_sandbox_unless_allowed(policy_package, db_url,
                                                                  tmp_path, monkeypatch):
    Store(db_url)
    before = Store(db_url).counts()
    package = policy_package("crash_at_load")
    monkeypatch.setenv("PATH", str(tmp_path / "no-bwrap-here"))   # no bwrap on PATH
    r = _run("verify", str(package), "--env", PIVOT, "--method", "m", "--protocol",
             "smoke-1", "--memory-mb", "1024", "--db", db_url)
    assert r.exit_code == 2, r.output
    assert "sandbox cannot run" in r.output and "--allow-unsandboxed" in r.output
    assert Store(db_url).counts() == before
    r = _run("verify", str(package), "--env", PIVOT, "--method", "m", "--protocol",
             "smoke-1", "--memory-mb", "1024", "--db", db_url, "--allow-unsandboxed")
    assert r.exit_code == 1 and "WITHOUT the sandbox" in r.output and "SIGABRT" in r.output
    (e,) = Store(db_url).entries(PIVOT, "smoke-1")
    assert (e.method, e.status) == ("m", "failed")


def test_seed_puts_the_open_loop_baseline_in_through_the_submission_path(tmp_path, db_url):
    cache = tmp_path / "results"
    r = _run("seed", "--env", PIVOT, "--protocol", "smoke-1", "--results-dir", str(cache),
             "--db", db_url)
    assert r.exit_code == 0, r.output
    (e,) = Store(db_url).entries(PIVOT, "smoke-1")
    assert (e.method, e.kind, e.status, e.n_runs) == ("open-loop", "self-reported", "scored", 1)
    # Real `evaluate` output, on the development seeds, with the protocol's env arguments.
    docs = sorted(cache.glob("*.json"))
    assert len(docs) == 6
    d = json.loads(docs[0].read_text())
    assert d["env_spec"]["kwargs"]["objects"] == ["peg"] and d["seed"] == 0
    # Seeding again (cached results) is a duplicate, refused like any user's.
    r = _run("seed", "--env", PIVOT, "--protocol", "smoke-1", "--results-dir", str(cache),
             "--db", db_url)
    assert r.exit_code == 2 and "already on the" in r.output


@pytest.mark.parametrize("command", ["serve", "submit", "verify", "show", "seed"])
def test_help_of_every_command(command):
    r = _run(command, "--help")
    assert r.exit_code == 0
    if command == "serve":
        assert "127.0.0.1" in r.output
