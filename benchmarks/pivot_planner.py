"""Success rate and time of the Pivot-v0 nominal planner (STOCS, ``plan_pivot``), sampled.

Per object, ``--n`` problems with the standard mass and friction times
U[0.8, 1.2] (seeded), each planned with the default attempts; prints the
successes, median / max time and the statuses, and writes them as JSON.

    OMP_NUM_THREADS=1 python benchmarks/pivot_planner.py --n 10 --seed 0 \
        --json benchmarks/results/pivot_planner.json
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

import numpy as np
from tqdm import tqdm

from contactbench.envs.tasks.pivot.scene import problem_for
from contactbench.planners.pivot import STANDARD_MASS, STANDARD_MU_ENV, plan_pivot


def cpu_model() -> str:
    """The CPU's model name (Linux), else what platform knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10, help="problems per object")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    rows = []
    jobs = [(name, float(STANDARD_MASS[name] * rng.uniform(0.8, 1.2)),
             float(STANDARD_MU_ENV * rng.uniform(0.8, 1.2)))
            for name in ("peg", "box", "bottle") for _ in range(args.n)]
    for name, mass, mu in tqdm(jobs, desc="pivot plans"):
        res = plan_pivot(problem_for(name, mass, mu))
        rows.append({"object": name, "mass": mass, "mu_env": mu, "status": str(res.status),
                     "time_s": float(res.stats.get("time_s", float("nan"))),
                     "attempts": res.stats.get("attempts"),
                     "diagnostics": [d for d in res.diagnostics if d][-1:]})
    summary = {}
    for name in ("peg", "box", "bottle"):
        sub = [r for r in rows if r["object"] == name]
        t = [r["time_s"] for r in sub]
        summary[name] = {"success": sum(r["status"] == "SUCCESS" for r in sub), "n": len(sub),
                         "time_median_s": float(np.median(t)), "time_max_s": float(max(t))}
        print(f"{name:7s} {summary[name]['success']}/{len(sub)} SUCCESS, time median "
              f"{summary[name]['time_median_s']:.2f} s, max {summary[name]['time_max_s']:.2f} s")
    if args.json is not None:
        args.json.write_text(json.dumps({"seed": args.seed, "n": args.n, "cpu": cpu_model(),
                                         "summary": summary,
                                         "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
