"""Training throughput of two commits, one after the other, in one run: ``bench train`` A/B.

Each commit is checked out into its own ``git worktree`` under ``build/train_ab/``
and :func:`~contactbench.policies.throughput.train_throughput` runs there in a
fresh process per (method, repeat, commit), the two commits alternating, so
a load change hits both alike. Prints and writes, per run, training and raw
vector-env steps per second and the time per phase, then per method the
ratio of the two commits' training rates (mean over repeats).

    python benchmarks/train_ab.py --base 4ad283c --head HEAD --methods pcip,rl \
        --repeats 2 --json benchmarks/results/train_ab_compact.json
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from _ab import worktree

# Runs inside the checked-out commit: one measurement, one JSON line.
_CHILD = """
import json, sys
from contactbench.policies.throughput import train_throughput
if __name__ == "__main__":
    r = train_throughput(sys.argv[1], sys.argv[2], iterations=int(sys.argv[3]))
    print(json.dumps(r))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="the reference commit")
    ap.add_argument("--head", default="HEAD", help="the commit measured against it")
    ap.add_argument("--env", default="contactbench/Insert-v0")
    ap.add_argument("--methods", default="pcip", help="comma-separated training methods")
    ap.add_argument("--iterations", type=int, default=3, help="PPO iterations timed per run")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    trees = {tag: worktree(rev, "train_ab") for tag, rev in (("base", args.base),
                                                            ("head", args.head))}
    rows = []
    k = 0
    for method in args.methods.split(","):
        for rep in range(args.repeats):
            for tag in (("base", "head") if k % 2 == 0 else ("head", "base")):
                path, sha = trees[tag]
                child = path / "build" / "train_ab_child.py"
                child.parent.mkdir(exist_ok=True)
                child.write_text(_CHILD)
                env = {**os.environ, "PYTHONPATH": str(path)}
                out = subprocess.run([sys.executable, str(child), args.env, method,
                                      str(args.iterations)], cwd=path, env=env,
                                     capture_output=True, text=True)
                lines = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
                row = json.loads(lines[-1]) if lines else {"method": method,
                                                            "error": out.stderr[-800:]}
                row.update(code=tag, commit=sha[:12], repeat=rep)
                rows.append(row)
                print(json.dumps({x: row.get(x) for x in (
                    "method", "code", "repeat", "train_steps_per_s", "raw_steps_per_s",
                    "ratio", "phases_s", "error")}), flush=True)
            k += 1
    def mean(method: str, tag: str, key: str) -> float | None:
        vals = [r[key] for r in rows if r.get("method") == method and r["code"] == tag
                and key in r]
        return float(np.mean(vals)) if vals else None

    summary = {}
    for method in args.methods.split(","):
        b, h = mean(method, "base", "train_steps_per_s"), mean(method, "head", "train_steps_per_s")
        if b is None or h is None:
            continue
        summary[method] = {"base_train_steps_per_s": b, "head_train_steps_per_s": h,
                           "head_over_base": h / b,
                           "base_train_over_raw": b / mean(method, "base", "raw_steps_per_s"),
                           "head_train_over_raw": h / mean(method, "head", "raw_steps_per_s")}
        print(f"{method:8s} base {b:6.1f} steps/s | head {h:6.1f} steps/s | "
              f"head / base {h / b:.2f} | train / raw: base "
              f"{summary[method]['base_train_over_raw']:.0%}, head "
              f"{summary[method]['head_train_over_raw']:.0%}")
    if args.json is not None:
        args.json.write_text(json.dumps({"env_id": args.env, "runs": rows, "summary": summary},
                                        indent=1))


if __name__ == "__main__":
    main()
