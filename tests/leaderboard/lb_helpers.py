"""Helpers of the leaderboard tests: synthetic results files, policy packages, a live server.

Results files are built by hand (valid under the results schema, on the
protocol's development seeds) so that only the verified-evaluation tests
spend time simulating.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from contactbench.evaluation import EpisodeResult, summarize
from contactbench.leaderboard.protocol import SMOKE, Protocol

INSERT = "contactbench/Insert-v0"
PIVOT = "contactbench/Pivot-v0"


def make_doc(env_id: str, split: str, perturbation: str, successes: Sequence[bool],
             protocol: Protocol = SMOKE, *, policy_name: str = "synthetic",
             seeds: Sequence[int] | None = None, invalid: Sequence[bool] | None = None,
             env_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """A results document as `contactbench eval` writes it, with chosen outcomes."""
    env = protocol.env(env_id)
    seeds = list(seeds if seeds is not None else env.dev_seeds())
    assert len(seeds) == len(successes), "one outcome per development seed"
    invalid = list(invalid or [False] * len(seeds))
    eps = [EpisodeResult(s, bool(ok) and not bad, 10.0 * ok, 300, 1e-4, bool(bad))
           for s, ok, bad in zip(seeds, successes, invalid, strict=True)]
    kwargs = {k: list(v) if isinstance(v, tuple) else v
              for k, v in (env.env_kwargs if env_kwargs is None else env_kwargs).items()}
    return {
        "schema_version": 1, "env_id": env_id,
        "env_spec": {"id": env_id, "entry_point": "x:y", "max_episode_steps": 300,
                     "kwargs": {"split": split, "perturbation": perturbation,
                                "obs_features": "rl", "action_mode": "residual", **kwargs}},
        "policy": {"name": policy_name, "obs_features": "rl", "action_mode": "residual"},
        "split": split, "perturbation": perturbation, "seed": env.dev_seed,
        "episodes": [e.to_json() for e in eps], "summary": summarize(eps),
        "versions": {"contactbench": "0.1.0"}, "git_commit": None,
        "timing": {"wall_s": 1.0},
    }


def make_docs(env_id: str, rates: Sequence[float], protocol: Protocol = SMOKE,
              **kw: Any) -> list[dict[str, Any]]:
    """One doc per protocol condition, each with round(rate * n) successes first."""
    n = protocol.env(env_id).episodes_per_condition
    docs = []
    for c, rate in zip(protocol.conditions, rates, strict=True):
        k = round(rate * n)
        docs.append(make_doc(env_id, c.split, c.perturbation, [True] * k + [False] * (n - k),
                             protocol, **kw))
    return docs


def make_payload(method: str, rates: Sequence[float], env_id: str = INSERT,
                 protocol: Protocol = SMOKE, **kw: Any) -> dict[str, Any]:
    """A self-reported submission payload for one training seed."""
    return {"method": method, "url": "https://example.org/code",
            "protocol_version": protocol.version, "training_seed": 0,
            "results": make_docs(env_id, rates, protocol, **kw)}


POLICIES = {
    "zero": """
        import numpy as np
        class P:
            name = "zero"; obs_features = "rl"; action_mode = "residual"
            def reset(self): pass
            def act(self, obs): return np.zeros(6)
        def make(directory): return P()
    """,
    "crash_in_act": """
        class P:
            name = "crash"; obs_features = "rl"; action_mode = "residual"
            def reset(self): pass
            def act(self, obs): raise RuntimeError("<b>boom</b> in act")
        def make(directory): return P()
    """,
    "crash_at_load": """
        import os
        os.abort()
    """,
    "hang": """
        import time
        class P:
            name = "hang"; obs_features = "rl"; action_mode = "residual"
            def reset(self): pass
            def act(self, obs):
                while True:
                    time.sleep(0.5)
        def make(directory): return P()
    """,
    "slow": """
        import time
        import numpy as np
        class P:
            name = "slow"; obs_features = "rl"; action_mode = "residual"
            def reset(self): pass
            def act(self, obs):
                time.sleep(0.2)
                return np.zeros(6)
        def make(directory): return P()
    """,
    "eat_memory": """
        import numpy as np
        class P:
            name = "hog"; obs_features = "rl"; action_mode = "residual"
            def reset(self): pass
            def act(self, obs):
                hog = np.ones((8 << 30,), dtype=np.uint8)   # 8 GiB, touched
                return hog[:6].astype(float)
        def make(directory): return P()
    """,
}


class LiveServer:
    """A uvicorn server in a thread of the test process, on a free port."""

    def __init__(self, app) -> None:
        import uvicorn

        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.url = f"http://127.0.0.1:{self.sock.getsockname()[1]}"
        self.server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="on"))
        self.thread = threading.Thread(target=self.server.run,
                                       kwargs={"sockets": [self.sock]}, daemon=True)

    def __enter__(self) -> LiveServer:
        self.thread.start()
        deadline = time.monotonic() + 20
        while not self.server.started:
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise RuntimeError("the test server did not start")
            time.sleep(0.05)
        return self

    def __exit__(self, *exc: object) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=10)
        self.sock.close()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _parents() -> dict[int, int]:
    """pid -> parent pid of every process (Linux /proc)."""
    out = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                stat = Path(f"/proc/{d}/stat").read_text()
            except OSError:
                continue
            out[int(d)] = int(stat.rsplit(")", 1)[1].split()[1])
    return out


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie does not)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


class ServerProcess:
    """``contactbench leaderboard serve`` as a process of its own, on a free port.

    Parameters
    ----------
    db_url
        The store.
    log
        Where the server's output goes (read back when it fails to start).
    args
        More ``serve`` options.
    env
        Extra environment variables of the server.
    """

    def __init__(self, db_url: str, log: Path, *args: str,
                 env: dict[str, str] | None = None) -> None:
        self.db_url, self.log, self.args = db_url, Path(log), args
        self.env = {**os.environ, "OMP_NUM_THREADS": "1", **(env or {})}
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.proc: subprocess.Popen | None = None

    def start(self, timeout: float = 90.0) -> ServerProcess:
        import httpx

        code = "from contactbench.leaderboard.cli import leaderboard_app; leaderboard_app()"
        self._out = open(self.log, "ab")
        self.proc = subprocess.Popen(
            [sys.executable, "-c", code, "serve", "--db", self.db_url, "--port", str(self.port),
             *self.args], stdout=self._out, stderr=subprocess.STDOUT, env=self.env)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                break
            try:
                if httpx.get(f"{self.url}/healthz", timeout=2).status_code == 200:
                    return self
            except httpx.HTTPError:
                time.sleep(0.2)
        self.kill()
        raise RuntimeError(f"the server did not start: {self.log.read_text()[-3000:]}")

    def descendants(self) -> list[int]:
        """Every process the server started, and theirs."""
        assert self.proc is not None
        parents, found, todo = _parents(), [], [self.proc.pid]
        while todo:
            pid = todo.pop()
            kids = [c for c, p in parents.items() if p == pid]
            found += kids
            todo += kids
        return found

    def kill(self) -> None:
        """SIGKILL: no shutdown handler runs."""
        if self.proc is not None and self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGKILL)
        self._reap()

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        self._reap()

    def _reap(self) -> None:
        if self.proc is not None:
            self.proc.wait(timeout=30)
        if getattr(self, "_out", None) is not None:
            self._out.close()
            self._out = None

    def __enter__(self) -> ServerProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
