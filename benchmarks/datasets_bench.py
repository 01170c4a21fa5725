"""Dataset figures for BENCHMARKS.md: generation throughput, bytes per episode, reset times.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/datasets_bench.py \
        --json benchmarks/results/datasets.json

For Insert-v0 and Pivot-v0 (default geometries / objects, train, narrow) it
generates a nominal bank of N episodes with 1 and with 2 workers (the local
process pool; one worker runs in-process) and reports episodes per minute
per worker (wall time of the whole ``generate`` call, finalize included),
checks that both banks have the same bytes, reports bytes per episode
(every file of the dataset), and times ``env.reset`` over the bank's seeds
with ``nominal="online"`` and with ``nominal="bank:DIR"`` (Pivot's
in-process plan cache cleared first, so online resets really plan).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import gymnasium as gym

import contactbench  # noqa: F401  (registers the envs)
from contactbench.datasets import load
from contactbench.datasets.generate import GenerateSpec, generate
from contactbench.datasets.writer import checksums, dataset_files


def _resets(env_id: str, nominal: str, seeds: list[int]) -> list[float]:
    env = gym.make(env_id, nominal=nominal)
    env.reset(seed=seeds[0])  # the first reset also loads the bank index
    if nominal == "online" and env_id.endswith("Pivot-v0"):
        from contactbench.envs.tasks.pivot import cached_plan

        cached_plan.cache_clear()  # same-process plans are cached; time the planner
    out = []
    for s in seeds:
        t0 = time.perf_counter()
        env.reset(seed=s)
        out.append(time.perf_counter() - t0)
    env.close()
    return out


def bench_env(env_id: str, episodes: int, workers: tuple[int, ...], tmp: Path) -> dict:
    spec = GenerateSpec(env_id, split="train", perturbation="narrow", episodes=episodes)
    runs, sums = [], []
    for k in workers:
        out = tmp / f"{env_id.split('/')[1]}-w{k}"
        t0 = time.perf_counter()
        generate(spec, out, workers=k, progress=False)
        wall = time.perf_counter() - t0
        runs.append({"workers": k, "wall_s": wall,
                     "episodes_per_min_per_worker": episodes / (wall / 60.0) / k,
                     "episodes_per_min": episodes / (wall / 60.0)})
        sums.append(checksums(out))
    root = tmp / f"{env_id.split('/')[1]}-w{workers[0]}"
    ds = load(root)
    size = sum((root / rel).stat().st_size for rel in dataset_files(root))
    online = _resets(env_id, "online", ds.seeds)
    banked = _resets(env_id, f"bank:{root}", ds.seeds)
    return {
        "env_id": env_id, "episodes": episodes, "generation": runs,
        "same_bytes_across_workers": all(s == sums[0] for s in sums),
        "frames": ds.info.total_frames, "bytes_total": size, "bytes_per_episode": size / episodes,
        "planner_success": sum(e.planner.ok for e in ds),
        "reset_s": {"online_mean": statistics.mean(online),
                    "online_median": statistics.median(online),
                    "bank_mean": statistics.mean(banked),
                    "bank_median": statistics.median(banked),
                    "speedup_mean": statistics.mean(online) / statistics.mean(banked)},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--insert-episodes", type=int, default=8)
    ap.add_argument("--pivot-episodes", type=int, default=6)
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    workers = tuple(int(w) for w in args.workers.split(","))
    with tempfile.TemporaryDirectory(prefix="cb-ds-bench-") as d:
        results = [bench_env("contactbench/Insert-v0", args.insert_episodes, workers, Path(d)),
                   bench_env("contactbench/Pivot-v0", args.pivot_episodes, workers, Path(d))]
    doc = {"machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
           "results": results}
    for r in results:
        gen = ", ".join(f"{g['workers']} worker(s): {g['episodes_per_min_per_worker']:.1f}"
                        for g in r["generation"])
        rs = r["reset_s"]
        print(f"{r['env_id']}: {r['episodes']} episodes; episodes/min/worker {gen}; same bytes "
              f"{r['same_bytes_across_workers']}; {r['bytes_per_episode'] / 1e3:.1f} kB/episode;"
              f" reset online {rs['online_mean'] * 1e3:.0f} ms, bank {rs['bank_mean'] * 1e3:.1f}"
              f" ms ({rs['speedup_mean']:.0f}x)")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=2) + "\n")


if __name__ == "__main__":
    main()
