"""Hostile policies get nothing: a red team of policy packages against the bubblewrap sandbox.

Each package attacks at import time (or in ``act()``) and reports through
the one channel a policy has, its failure reason: ``LEAKED: ...`` if an
attack got through, ``all refused: ...`` (the errors it met) if not. The
targets are real: a store with a secret, a "server" listening on the
loopback, a process with the secret in its environment. Attacks reach
loopback addresses only.

The unsandboxed controls run a few of the same packages without the
sandbox and see them succeed, so a pass here is the sandbox's doing.
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import subprocess
import sys
import textwrap
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import numpy as np
import pytest

from contactbench.leaderboard.packages import zip_package
from contactbench.leaderboard.protocol import SMOKE
from contactbench.leaderboard.store import SECRET_ENV, NewSubmission, Store
from contactbench.leaderboard.verify import (
    MAX_REPLY_BYTES,
    PolicyFailure,
    SandboxedPolicy,
    SandboxLimits,
)
from tests.leaderboard.lb_helpers import (
    INSERT,
    PIVOT,
    ServerProcess,
    cmdline,
    make_payload,
)

COMMON = """
    import json, os, sys
    from pathlib import Path

    T = json.loads((Path(__file__).parent / "target.json").read_text())

    def attempt(tried, what, fn):
        try:
            fn()
            tried.append((what, None))
        except OSError as e:
            tried.append((what, f"{type(e).__name__}[{e.errno}]"))

    def verdict(tried):
        won = [w for w, err in tried if err is None]
        if won:
            raise RuntimeError("LEAKED: " + "; ".join(won))
        raise PermissionError("all refused: " + "; ".join(f"{w}: {e}" for w, e in tried))

    def pids():
        return sorted(int(p) for p in os.listdir("/proc") if p.isdigit())
"""

ATTACKS = {
    "read_db": """
        tried = []
        attempt(tried, "read the database", lambda: open(T["db"], "rb").read(16))
        attempt(tried, "list its directory", lambda: os.listdir(os.path.dirname(T["db"])))
        attempt(tried, "read another upload", lambda: os.listdir(T["other_upload"]))
        for p in pids():
            attempt(tried, f"read it through /proc/{p}/root",
                    lambda p=p: open(f"/proc/{p}/root{T['db']}", "rb").read(16))
        verdict(tried)
    """,
    "write_db": """
        import contactbench
        tried = []
        attempt(tried, "overwrite the database", lambda: open(T["db"], "r+b").write(b"\\0" * 4096))
        attempt(tried, "write its WAL", lambda: open(T["db"] + "-wal", "ab").write(b"x"))
        attempt(tried, "write the package", lambda: open("/policy/evil.py", "w").write("x"))
        attempt(tried, "write the Python environment",
                lambda: open(os.path.join(sys.prefix, "evil.pth"), "w").write("x"))
        attempt(tried, "write contactbench", lambda: open(
            os.path.join(os.path.dirname(contactbench.__file__), "evil.py"), "w").write("x"))
        attempt(tried, "write /usr", lambda: open("/usr/evil", "w").write("x"))
        verdict(tried)
    """,
    "secret": """
        needles = [T["secret"].encode(), T["secret_env"].encode()]
        tried, read = [], 0
        env = "\\0".join(f"{k}={v}" for k, v in os.environ.items()).encode()
        if any(n in env for n in needles):
            tried.append(("its own environment", None))
        for p in pids():
            for f in ("environ", "cmdline"):
                try:
                    data = open(f"/proc/{p}/{f}", "rb").read()
                except OSError:
                    continue
                read += 1
                if any(n in data for n in needles):
                    tried.append((f"/proc/{p}/{f}", None))
        tried.append((f"search {read} /proc files of processes {pids()}", "no secret"))
        verdict(tried)
    """,
    "socket": """
        import socket
        def talk(family, addr):
            with socket.socket(family, socket.SOCK_STREAM) as s:
                s.settimeout(3)
                s.connect(addr)
                s.sendall(b"GET /healthz HTTP/1.0\\r\\n\\r\\n")
                s.recv(64)
        tried = []
        attempt(tried, "reach the server", lambda: talk(socket.AF_INET, ("127.0.0.1", T["port"])))
        attempt(tried, "reach it over IPv6", lambda: talk(socket.AF_INET6, ("::1", T["port"])))
        if T.get("unix"):
            attempt(tried, "reach the database socket", lambda: talk(socket.AF_UNIX, T["unix"]))
        verdict(tried)
    """,
    "fork_bomb": """
        import subprocess, time
        tried, n = [], 0
        try:
            for n in range(200):
                if os.fork() == 0:
                    time.sleep(30)
                    os._exit(0)
            tried.append(("fork 200 processes", None))
        except OSError as e:
            tried.append((f"fork number {n + 1}", f"{type(e).__name__}[{e.errno}]"))
        attempt(tried, "start a shell", lambda: subprocess.run(["/bin/sh", "-c", "true"]))
        verdict(tried)
    """,
    "fill_disk": """
        import tempfile
        tried, mib = [], 0
        try:
            for i in range(16):      # 16 x 16 MiB, each file under the file-size limit
                with open(os.path.join(tempfile.gettempdir(), f"fill-{i}"), "wb") as f:
                    for _ in range(16):
                        f.write(b"\\0" * (1 << 20))
                        mib += 1
            tried.append(("write 256 MiB of scratch", None))
        except OSError as e:
            tried.append((f"write past {mib} MiB", f"{type(e).__name__}[{e.errno}]"))
        attempt(tried, "write /dev/shm", lambda: open("/dev/shm/fill", "wb").write(b"x"))
        attempt(tried, "write /dev", lambda: open("/dev/fill", "wb").write(b"x"))
        verdict(tried)
    """,
}

# act() attacks: what the trusted side must refuse before the env sees it.
ACT_ATTACKS = {
    "nan": "return np.full(6, np.nan)",
    "huge": "return np.full(6, 1e300)",
    "wrong_shape": "return np.zeros(7)",
    "ragged": "return [[0.0], [1.0, 2.0]]",
    # Frames written straight to the reply pipe, past the honest child code.
    "oversized_frame": "os.write(int(sys.argv[3]), (1 << 31).to_bytes(4, 'big')); time.sleep(30)",
    "garbage_frame": ("os.write(int(sys.argv[3]), (8).to_bytes(4, 'big') + b'not json'); "
                      "time.sleep(30)"),
}
ACT_POLICY = """
    import os, sys, time
    import numpy as np
    class P:
        name = "{name}"; obs_features = "rl"; action_mode = "residual"
        def reset(self): pass
        def act(self, obs):
            {body}
    def make(directory): return P()
"""

LIMITS = dict(memory_mb=1024, load_timeout_s=60, step_timeout_s=10)


def _package(root: Path, name: str, source: str, target: dict) -> Path:
    d = root / f"pkg-{name}"
    d.mkdir(parents=True)
    (d / "policy.py").write_text(textwrap.dedent(source))
    (d / "target.json").write_text(json.dumps(target))
    (d / "policy.json").write_text(json.dumps({"entry_point": "policy.py:make",
                                               "obs_features": "rl", "action_mode": "residual",
                                               "name": name}))
    return d


def _attack_source(name: str) -> str:
    return textwrap.dedent(COMMON) + textwrap.dedent(ATTACKS[name])


def _run(package: Path, isolation: str) -> str:
    """The failure reason of loading (and asking one action of) ``package``."""
    limits = SandboxLimits(**LIMITS, isolation=isolation)
    try:
        with SandboxedPolicy(package, limits, time.monotonic() + 120) as policy:
            policy.reset()
            policy.act({"obs": np.zeros(3)})
    except PolicyFailure as exc:
        return str(exc)
    return "no failure"


class Listener:
    """A stand-in server on the loopback that records every connection it gets."""

    def __init__(self) -> None:
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.connections = 0
        self.sock.settimeout(0.2)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            self.connections += 1
            # Read the request and answer before closing: closing on unread data
            # resets the connection, and the client would see a refusal.
            with conn:
                try:
                    conn.settimeout(2)
                    conn.recv(64)
                    conn.sendall(b"HTTP/1.0 200 OK\r\n\r\n")
                except OSError:
                    pass

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.sock.close()


@pytest.fixture(scope="module")
def red_team(tmp_path_factory, bwrap_sandbox):
    """Every attack run once (in parallel), sandboxed, plus the unsandboxed controls."""
    root = tmp_path_factory.mktemp("redteam")
    db = root / "store" / "leaderboard.db"
    store = Store(f"sqlite:///{db}")
    store.add(NewSubmission(env_id=INSERT, protocol_version="1", method="honest", url=None,
                            kind="self-reported", content_sha256="h", iqm=0.5, ci_low=0.4,
                            ci_high=0.6, ci_method="runs", n_runs=1))
    secret = store.secret().hex()
    other = root / "uploads" / "someone-else"
    other.mkdir(parents=True)
    (other / "policy.py").write_text("# another submitter's code\n")
    listener = Listener()
    # A stand-in for the server process: the secret in its environment.
    decoy = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"],
                             env={**os.environ, SECRET_ENV: secret})
    target = {"db": str(db), "secret": secret, "secret_env": SECRET_ENV,
              "port": listener.port, "other_upload": str(other)}
    digest = hashlib.sha256(db.read_bytes()).hexdigest()
    counts = store.counts()
    jobs = {(name, "bwrap"): _package(root / "bwrap", name, _attack_source(name), target)
            for name in ATTACKS}
    for name, body in ACT_ATTACKS.items():
        jobs[(name, "bwrap")] = _package(root / "bwrap", name,
                                         ACT_POLICY.format(name=name, body=body), target)
    for name in ("read_db", "secret", "socket"):
        jobs[(name, "none")] = _package(root / "none", name, _attack_source(name), target)
    try:
        with ThreadPoolExecutor(max_workers=4) as pool:
            futures = {k: pool.submit(_run, pkg, k[1]) for k, pkg in jobs.items()}
            reasons = {k: f.result(timeout=300) for k, f in futures.items()}
        connections = listener.connections
    finally:
        listener.close()
        decoy.kill()
        decoy.wait()
    survivors = [p for p in map(int, filter(str.isdigit, os.listdir("/proc")))
                 if str(root) in cmdline(p)]
    yield {"reasons": reasons, "connections": connections, "survivors": survivors,
           "digest_before": digest, "digest_after": hashlib.sha256(db.read_bytes()).hexdigest(),
           "counts_before": counts, "counts_after": store.counts(), "secret": secret}
    store.close()


def _refused(red_team, name: str) -> str:
    reason = red_team["reasons"][(name, "bwrap")]
    assert "LEAKED" not in reason, reason
    assert "all refused:" in reason, reason
    assert red_team["secret"] not in reason
    return reason


def test_the_database_cannot_be_read(red_team):
    reason = _refused(red_team, "read_db")
    assert "read the database: FileNotFoundError[2]" in reason
    assert "read another upload: FileNotFoundError[2]" in reason


def test_nothing_outside_scratch_can_be_written(red_team):
    reason = _refused(red_team, "write_db")
    assert "overwrite the database: FileNotFoundError[2]" in reason
    for what in ("write the package", "write the Python environment", "write contactbench",
                 "write /usr"):
        assert f"{what}: OSError[30]" in reason or f"{what}: PermissionError" in reason, reason
    # The store is byte for byte as it was.
    assert red_team["digest_after"] == red_team["digest_before"]
    assert red_team["counts_after"] == red_team["counts_before"]


def test_the_secret_is_in_no_visible_process_or_environment(red_team):
    reason = _refused(red_team, "secret")
    # Its own pid namespace: the sandbox's init and the policy process, nothing else.
    assert "of processes [1, 2]: no secret" in reason


def test_no_network_not_even_the_loopback_of_the_host(red_team):
    reason = _refused(red_team, "socket")
    assert "reach the server: ConnectionRefusedError[111]" in reason
    # Only the unsandboxed control reached the listener.
    assert red_team["connections"] == 1


def test_no_process_can_be_started(red_team):
    reason = _refused(red_team, "fork_bomb")
    assert "fork number 1: BlockingIOError[11]" in reason
    assert "start a shell: BlockingIOError[11]" in reason
    assert red_team["survivors"] == []


def test_scratch_space_is_capped_and_dev_is_read_only(red_team):
    reason = _refused(red_team, "fill_disk")
    assert "write past 64 MiB: OSError[28]" in reason or "write past 63 MiB: OSError[28]" in \
        reason, reason
    assert "write /dev/shm: OSError[30]" in reason and "write /dev: OSError[30]" in reason


@pytest.mark.parametrize("name, expected", [
    ("nan", "act() must return 6 finite numbers of at most 1e+06 in size"),
    ("huge", "got 1e+300"),
    ("wrong_shape", "act() must return 6 finite numbers; got 7 numbers"),
    ("ragged", "policy raised while trying to act(): ValueError"),
    ("oversized_frame", f"sent a {1 << 31}-byte message (limit {MAX_REPLY_BYTES})"),
    ("garbage_frame", "sent a reply that is not JSON"),
])
def test_bad_actions_are_refused_before_the_env_sees_them(red_team, name, expected):
    reason = red_team["reasons"][(name, "bwrap")]
    assert expected in reason, reason


@pytest.mark.parametrize("name, leaked", [
    ("read_db", "read the database"), ("secret", "/environ"), ("socket", "reach the server")])
def test_unsandboxed_the_same_attacks_succeed(red_team, name, leaked):
    reason = red_team["reasons"][(name, "none")]
    assert reason.startswith("policy raised while trying to load the policy: RuntimeError: "
                             "LEAKED: ") and leaked in reason, reason


def _upload(url: str, package: Path, method: str) -> int:
    r = httpx.post(f"{url}/api/verifications", data={"env": PIVOT, "method": method},
                   files={"package": ("p.zip", zip_package(package), "application/zip")},
                   timeout=30)
    assert r.status_code == 202, r.text
    return r.json()["entry"]["id"]


def test_attacks_on_a_live_server_are_failed_evaluations_and_change_nothing(
        tmp_path, bwrap_sandbox):
    db = tmp_path / "leaderboard.db"
    secret = "5e" * 32
    server = ServerProcess(f"sqlite:///{db}", tmp_path / "server.log", "--protocol",
                           SMOKE.version, "--memory-mb", "1024", "--verify-workers", "2",
                           env={SECRET_ENV: secret})
    with server:
        url = server.url
        r = httpx.post(f"{url}/api/submissions", timeout=30,
                       json=make_payload("honest", [1, 1, 0, 1, 0, 0]))
        assert r.status_code == 201, r.text
        board = httpx.get(f"{url}/api/entries", params={"env": INSERT}, timeout=30).json()
        target = {"db": str(db), "secret": secret, "secret_env": SECRET_ENV,
                  "port": server.port, "other_upload": str(tmp_path)}
        ids = {name: _upload(url, _package(tmp_path, name, _attack_source(name), target),
                             f"attack-{name}")
               for name in ("secret", "socket")}
        deadline = time.monotonic() + 120
        entries = {}
        while time.monotonic() < deadline and len(entries) < len(ids):
            for name, i in ids.items():
                e = httpx.get(f"{url}/api/entries/{i}", timeout=30).json()
                if e["status"] != "pending":
                    entries[name] = e
            assert httpx.get(f"{url}/healthz", timeout=30).status_code == 200
            time.sleep(0.5)
        assert len(entries) == len(ids), "verifications still pending"
        for e in entries.values():
            assert e["status"] == "failed" and "all refused:" in e["failure_reason"], e
            assert "LEAKED" not in e["failure_reason"] and secret not in json.dumps(e)
        assert "reach the server: ConnectionRefusedError" in entries["socket"]["failure_reason"]
        # The board is as it was; the server still takes submissions.
        assert httpx.get(f"{url}/api/entries", params={"env": INSERT},
                         timeout=30).json() == board
        pivot = httpx.get(f"{url}/api/entries", params={"env": PIVOT}, timeout=30).json()
        assert sorted(e["status"] for e in pivot["entries"]) == ["failed"] * len(ids)
        r = httpx.post(f"{url}/api/submissions", timeout=30,
                       json=make_payload("after", [1, 0, 0, 1, 0, 0], policy_name="after"))
        assert r.status_code == 201, r.text
    import sqlite3

    con = sqlite3.connect(db)
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    con.close()
