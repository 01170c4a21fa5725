"""Verified evaluation: untrusted policies in a sandbox; crash, hang, memory, time limits.

The limits are tested in the bubblewrap sandbox where it runs (always in
CI), else without it; test_redteam.py tests the sandbox itself.
"""

from __future__ import annotations

import io
import os
import time
import zipfile

import httpx
import pytest

from contactbench.leaderboard.packages import zip_package
from contactbench.leaderboard.protocol import SMOKE
from contactbench.leaderboard.verify import (
    SandboxLimits,
    SandboxUnavailable,
    sandbox_problem,
    verify_policy,
)
from tests.leaderboard.lb_helpers import PIVOT

SECRET = b"k" * 32
ISOLATION = "bwrap" if sandbox_problem() is None or \
    os.environ.get("CONTACTBENCH_REQUIRE_BWRAP", "") not in ("", "0") else "none"
FAST = SandboxLimits(memory_mb=1024, load_timeout_s=30, step_timeout_s=2.0,
                     isolation=ISOLATION)


def test_policy_that_crashes_in_act_is_a_failed_evaluation(policy_package):
    out = verify_policy(policy_package("crash_in_act"), PIVOT, SMOKE, SECRET, limits=FAST)
    assert out.failure is not None and "RuntimeError" in out.failure and "boom" in out.failure
    assert "act()" in out.failure and out.docs == () and out.episodes == 0
    assert out.policy_name == "crash"          # the name the policy object gives itself


def test_policy_that_hangs_is_stopped_at_the_step_limit(policy_package):
    t0 = time.monotonic()
    out = verify_policy(policy_package("hang"), PIVOT, SMOKE, SECRET, limits=FAST)
    assert out.failure is not None and "did not act() within its time limit (2 s)" in out.failure
    assert time.monotonic() - t0 < 30


def test_policy_that_eats_memory_is_stopped_at_the_memory_limit(policy_package):
    out = verify_policy(policy_package("eat_memory"), PIVOT, SMOKE, SECRET, limits=FAST)
    assert out.failure is not None and "ran out of memory" in out.failure
    assert "1024 MiB" in out.failure


def test_policy_that_aborts_at_import_is_a_failed_evaluation(policy_package):
    out = verify_policy(policy_package("crash_at_load"), PIVOT, SMOKE, SECRET, limits=FAST)
    assert out.failure is not None and "SIGABRT" in out.failure
    assert "load the policy" in out.failure


def test_total_time_limit_stops_a_slow_but_responsive_policy(policy_package):
    limits = SandboxLimits(memory_mb=1024, step_timeout_s=5.0, total_timeout_s=2.5,
                           isolation=ISOLATION)
    t0 = time.monotonic()
    out = verify_policy(policy_package("zero"), PIVOT, SMOKE, SECRET, limits=limits)
    assert out.failure is not None and "time limit" in out.failure
    assert time.monotonic() - t0 < 15


def test_not_a_package_is_refused_without_running_anything(tmp_path):
    out = verify_policy(tmp_path, PIVOT, SMOKE, SECRET, limits=FAST)
    assert out.failure is not None and "no policy.json" in out.failure


def _upload(url: str, package, method: str) -> dict:
    r = httpx.post(f"{url}/api/verifications", data={"env": PIVOT, "method": method},
                   files={"package": ("p.zip", zip_package(package), "application/zip")},
                   timeout=30)
    assert r.status_code == 202, r.text
    return r.json()["entry"]


def _wait(url: str, entry_id: int, timeout: float = 90.0) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        e = httpx.get(f"{url}/api/entries/{entry_id}", timeout=10).json()
        if e["status"] != "pending":
            return e
        # The server keeps serving pages while the verification runs.
        assert httpx.get(f"{url}/env/Pivot-v0", timeout=10).status_code == 200
        time.sleep(1.0)
    raise AssertionError(f"entry {entry_id} still pending after {timeout} s")


@pytest.fixture
def verifying_server(db_url):
    """A live server that runs two verifications at once (this test submits two)."""
    from contactbench.leaderboard.server import create_app
    from tests.leaderboard.lb_helpers import LiveServer

    app = create_app(db_url, protocols=(SMOKE.version,), verify_limits=FAST, verify_workers=2)
    with LiveServer(app) as srv:
        yield srv


def test_server_verifies_on_hidden_seeds_and_survives_a_crashing_policy(verifying_server,
                                                                        policy_package):
    live_server = verifying_server
    url = live_server.url
    crashed = _upload(url, policy_package("crash_at_load"), "aborts")
    zero = policy_package("zero")
    good = _upload(url, zero, "zero-residual")
    assert crashed["status"] == good["status"] == "pending" and crashed["kind"] == "verified"

    crashed = _wait(url, crashed["id"])
    assert crashed["status"] == "failed" and "SIGABRT" in crashed["failure_reason"]
    good = _wait(url, good["id"])
    assert good["status"] == "scored", good
    assert good["kind"] == "verified" and good["rank"] == 1 and good["ci_method"] == "episodes"

    # Scored on the hidden seeds of this store's secret, not the public ones.
    store = live_server.server.config.app.state.store
    docs = store.results_docs(good["id"])
    assert [d["split"] + "/" + d["perturbation"] for d in docs] == \
        [c.key for c in SMOKE.conditions]
    secret = store.secret()
    for doc, c in zip(docs, SMOKE.conditions, strict=True):
        seeds = [e["seed"] for e in doc["episodes"]]
        assert seeds == SMOKE.hidden_seeds(secret, PIVOT, c)
        assert seeds != SMOKE.env(PIVOT).dev_seeds()

    page = httpx.get(f"{url}/env/Pivot-v0", timeout=10).text
    assert "kind-verified" in page and "Failed evaluations" in page and "SIGABRT" in page
    # The same package again, under another name, is a duplicate refused before it runs.
    r = httpx.post(f"{url}/api/verifications", data={"env": PIVOT, "method": "again"},
                   files={"package": ("p.zip", zip_package(zero), "application/zip")},
                   timeout=30)
    assert r.status_code == 409 and "duplicate" in r.json()["detail"]


def test_zip_package_round_trips(policy_package):
    data = zip_package(policy_package("zero"))
    names = zipfile.ZipFile(io.BytesIO(data)).namelist()
    assert sorted(names) == ["policy.json", "policy.py"]


@pytest.mark.parametrize("bad", [dict(memory_mb=10), dict(step_timeout_s=0)])
def test_limits_are_checked(bad):
    with pytest.raises(ValueError):
        SandboxLimits(**bad)


def test_without_the_sandbox_verification_is_refused_unless_allowed(db_url, tmp_path,
                                                                    monkeypatch,
                                                                    policy_package):
    import warnings

    from contactbench.leaderboard.server import create_app

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from fastapi.testclient import TestClient

    monkeypatch.setenv("PATH", str(tmp_path / "no-bwrap-here"))
    with pytest.raises(SandboxUnavailable, match="--allow-unsandboxed"):
        verify_policy(policy_package("zero"), PIVOT, SMOKE, SECRET,
                      limits=SandboxLimits(memory_mb=1024))
    app = create_app(db_url, protocols=(SMOKE.version,))
    with TestClient(app) as client:
        before = app.state.store.counts()
        r = client.post("/api/verifications", data={"env": PIVOT, "method": "m"},
                        files={"package": ("p.zip", zip_package(policy_package("crash_in_act")),
                                           "application/zip")})
        assert r.status_code == 503 and "sandbox cannot run" in r.json()["detail"]
        assert app.state.store.counts() == before
        assert client.get("/healthz").status_code == 200
    allowed = create_app(db_url, protocols=(SMOKE.version,), allow_unsandboxed=True)
    assert allowed.state.verify_limits.isolation == "none"
    assert allowed.state.verify_refusal is None


@pytest.mark.parametrize("bad", [dict(isolation="docker"), dict(scratch_mb=0)])
def test_sandbox_options_are_checked(bad):
    with pytest.raises(ValueError):
        SandboxLimits(**bad)
