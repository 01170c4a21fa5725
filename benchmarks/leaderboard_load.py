"""Leaderboard speed: requests per second under a bounded local load; time to verify a policy.

``load``: starts ``contactbench leaderboard serve`` as a separate process on
a fresh store filled with N synthetic self-reported entries (through the
API, like any client), then this process (the load generator) keeps C
requests in flight for D seconds against each endpoint in turn and reports
requests per second and latency percentiles::

    python benchmarks/leaderboard_load.py load --entries 50 --concurrency 8 --duration 10 \\
        --json benchmarks/results/leaderboard_load.json

The store is a fresh SQLite file by default; ``--backend postgresql`` starts
a throwaway PostgreSQL cluster (Debian's ``postgresql`` binaries, on a Unix
socket in a temp dir) for the run, and ``--db URL`` uses an existing empty
database instead.

``verify``: times one verification of the open-loop policy package on
Insert-v0 under a protocol (default the real one: 6 conditions x 50
episodes), sandbox included::

    python benchmarks/leaderboard_load.py verify --protocol 1 \\
        --json benchmarks/results/leaderboard_verify.json
"""

from __future__ import annotations

import argparse
import asyncio
import itertools
import json
import os
import platform
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "leaderboard"))  # the synthetic results files


def machine() -> dict[str, Any]:
    return {"platform": platform.platform(), "python": platform.python_version(),
            "cpus": os.cpu_count(), "loadavg_1m_at_start": os.getloadavg()[0]}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(db_url: str, port: int, protocol: str) -> subprocess.Popen:
    code = ("from contactbench.leaderboard.cli import leaderboard_app; leaderboard_app()")
    proc = subprocess.Popen([sys.executable, "-c", code, "serve", "--db", db_url, "--port",
                             str(port), "--protocol", protocol],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=1).status_code == 200:
                return proc
        except httpx.HTTPError:
            time.sleep(0.2)
    proc.kill()
    raise RuntimeError(f"server did not start: {proc.stderr.read().decode()[-2000:]}")


# Unique across warm-up and measured runs, so every write is a new submission.
_REQUEST_IDS = itertools.count()


async def hammer(url: str, concurrency: int, duration: float, make_request) -> dict[str, Any]:
    """Keep ``concurrency`` requests in flight for ``duration`` s; RPS and latencies."""
    latencies: list[float] = []
    errors = 0
    limits = httpx.Limits(max_connections=concurrency, max_keepalive_connections=concurrency)
    async with httpx.AsyncClient(base_url=url, timeout=30, limits=limits) as client:
        stop = time.perf_counter() + duration

        async def worker() -> None:
            nonlocal errors
            while time.perf_counter() < stop:
                t0 = time.perf_counter()
                r = await make_request(client, next(_REQUEST_IDS))
                latencies.append(time.perf_counter() - t0)
                if r.status_code >= 400:
                    errors += 1

        t0 = time.perf_counter()
        await asyncio.gather(*(worker() for _ in range(concurrency)))
        wall = time.perf_counter() - t0
    q = statistics.quantiles(latencies, n=100)
    return {"requests": len(latencies), "errors": errors, "wall_s": wall,
            "rps": len(latencies) / wall, "p50_ms": 1e3 * q[49], "p95_ms": 1e3 * q[94],
            "p99_ms": 1e3 * q[98]}


def cmd_load(args: argparse.Namespace) -> dict[str, Any]:
    from lb_helpers import INSERT, make_payload

    from contactbench.leaderboard.protocol import get_protocol

    protocol = get_protocol(args.protocol)
    tmp = Path(tempfile.mkdtemp(prefix="cb-lb-bench-"))
    cluster = None
    if args.db:
        db_url = args.db
    elif args.backend == "postgresql":
        import pg_cluster

        # Its own temp dir: under root the cluster runs as postgres, which must reach it.
        cluster = Path(tempfile.mkdtemp(prefix="cb-lb-bench-pg-"))
        db_url = pg_cluster.start(cluster)
    else:
        db_url = f"sqlite:///{tmp / 'bench.db'}"
    backend = db_url.split(":", 1)[0]
    port = free_port()
    try:
        server = start_server(db_url, port, protocol.version)
    except BaseException:
        if cluster is not None:
            pg_cluster.stop(cluster)
        raise
    url = f"http://127.0.0.1:{port}"
    n = protocol.env(INSERT).episodes_per_condition
    rng_rates = [[((i * 7 + c * 3) % (n + 1)) / n for c in range(6)] for i in range(args.entries)]
    try:
        for i, rates in enumerate(rng_rates):
            r = httpx.post(f"{url}/api/submissions", timeout=30,
                           json=make_payload(f"method-{i:03d}", rates, protocol=protocol,
                                             policy_name=f"p{i}"))
            r.raise_for_status()
        # A submission body for the write benchmark: distinct name and content each time.
        base = make_payload("w", [0.5] * 6, protocol=protocol)

        async def page(client, _i):
            return await client.get("/env/Insert-v0")

        async def api(client, _i):
            return await client.get("/api/entries", params={"env": INSERT})

        async def plot(client, _i):
            return await client.get("/env/Insert-v0/plot.png")

        async def post(client, i):
            body = json.loads(json.dumps(base))
            body["method"] = f"write-{i:05d}"
            for d in body["results"]:
                d["policy"]["name"] = f"w{i}"
            return await client.post("/api/submissions", json=body)

        out: dict[str, Any] = {}
        for name, fn in (("page", page), ("api_entries", api), ("plot_png", plot),
                         ("api_submit", post)):
            asyncio.run(hammer(url, args.concurrency, 1.0, fn))  # warm-up (caches, pools)
            out[name] = asyncio.run(hammer(url, args.concurrency, args.duration, fn))
            print(f"{name:12s} {out[name]['rps']:8.1f} req/s  p50 {out[name]['p50_ms']:6.1f} ms"
                  f"  p95 {out[name]['p95_ms']:6.1f} ms  errors {out[name]['errors']}")
    finally:
        server.terminate()
        server.wait(timeout=10)
        if cluster is not None:
            pg_cluster.stop(cluster)
    store = "SQLite (WAL)" if backend.startswith("sqlite") else \
        "PostgreSQL (Unix socket)" if backend.startswith("postgresql") else backend
    return {"kind": "load", "protocol": protocol.version, "entries": args.entries,
            "concurrency": args.concurrency, "duration_s": args.duration, "results": out,
            "backend": backend, "server": f"uvicorn, 1 process, {store}",
            "machine": machine()}


def cmd_verify(args: argparse.Namespace) -> dict[str, Any]:
    from contactbench.leaderboard.cli import write_open_loop_package
    from contactbench.leaderboard.protocol import get_protocol
    from contactbench.leaderboard.verify import SandboxLimits, verify_policy

    protocol = get_protocol(args.protocol)
    env_id = args.env
    package = write_open_loop_package(Path(tempfile.mkdtemp()) / "open-loop")
    e = protocol.env(env_id)
    total = e.episodes_per_condition * len(protocol.conditions)
    last = [time.monotonic()]

    def progress(done: int, n: int, ok: int) -> None:
        if time.monotonic() - last[0] > 30 or done == n:
            last[0] = time.monotonic()
            print(f"  {done}/{n} episodes, {ok} successes", flush=True)

    t0 = time.perf_counter()
    out = verify_policy(package, env_id, protocol, os.urandom(32),
                        limits=SandboxLimits(), progress=progress)
    wall = time.perf_counter() - t0
    if out.failure:
        raise SystemExit(f"verification failed: {out.failure}")
    rates = {f"{d['split']}/{d['perturbation']}": d["summary"]["success_rate"] for d in out.docs}
    print(f"verify {env_id} (protocol {protocol.version}, {total} episodes): {wall:.1f} s, "
          f"{wall / total:.2f} s/episode")
    return {"kind": "verify", "env_id": env_id, "protocol": protocol.version,
            "episodes": total, "wall_s": wall, "s_per_episode": wall / total,
            "open_loop_success_by_condition": rates, "machine": machine()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    load = sub.add_parser("load", help="requests per second under a bounded local load")
    load.add_argument("--entries", type=int, default=50)
    load.add_argument("--concurrency", type=int, default=8)
    load.add_argument("--duration", type=float, default=10.0)
    load.add_argument("--protocol", default="1")
    load.add_argument("--backend", choices=("sqlite", "postgresql"), default="sqlite",
                      help="store: a fresh SQLite file, or a throwaway PostgreSQL cluster")
    load.add_argument("--db", help="an existing empty database's SQLAlchemy URL instead")
    load.add_argument("--json", type=Path)
    ver = sub.add_parser("verify", help="time one verification of the open-loop package")
    ver.add_argument("--env", default="contactbench/Insert-v0")
    ver.add_argument("--protocol", default="1")
    ver.add_argument("--json", type=Path)
    args = ap.parse_args()
    result = cmd_load(args) if args.cmd == "load" else cmd_verify(args)
    result["command"] = " ".join(["python", "benchmarks/leaderboard_load.py", *sys.argv[1:]])
    result["date"] = time.strftime("%Y-%m-%d %H:%M:%S %Z")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
