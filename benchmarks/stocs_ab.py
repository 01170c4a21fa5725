"""STOCS on the same tasks with two commits, one after the other, in one run: time ratios.

Each commit is checked out into its own ``git worktree`` under ``build/stocs_ab/``
and each task is planned once per commit in a fresh process (order alternating
by task, so a load change hits both alike), with the tasks file and
``run_task`` of that commit. Prints and writes per task the status, outer
iterations and planner time of both, and the ratio.

    OMP_NUM_THREADS=1 python benchmarks/stocs_ab.py --base c505c74 --head HEAD \
        --tasks plane_box_push,plane_mustard_pivot --assets-dir ../shared/assets/stocs3d \
        --json benchmarks/results/stocs_ab_structure.json
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

from _ab import worktree

# Runs inside the checked-out commit: one task, one JSON line.
_CHILD = """
import json, sys
from contactbench.reproduce.stocs import load_tasks, select_tasks
from contactbench.reproduce.stocs.run import run_task
(task,) = select_tasks(load_tasks(), sys.argv[1])
row = run_task(task, time_limit=float(sys.argv[2]), assets_dir=sys.argv[3] or None)
print(json.dumps({k: row.get(k) for k in ("task", "status", "outer_iters", "time_s",
                                           "inner_iterations")}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="the reference commit")
    ap.add_argument("--head", default="HEAD", help="the commit measured against it")
    ap.add_argument("--tasks", required=True, help="comma-separated task names")
    ap.add_argument("--assets-dir", default="", help="STOCS-3D meshes (else stand-ins)")
    ap.add_argument("--time-limit", type=float, default=300.0)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    trees = {tag: worktree(rev, "stocs_ab") for tag, rev in (("base", args.base),
                                                            ("head", args.head))}
    assets = str(Path(args.assets_dir).resolve()) if args.assets_dir else ""
    rows = []
    for i, name in enumerate(args.tasks.split(",")):
        for tag in (("base", "head") if i % 2 == 0 else ("head", "base")):
            path, sha = trees[tag]
            env = {**os.environ, "PYTHONPATH": str(path), "OMP_NUM_THREADS": "1"}
            out = subprocess.run([sys.executable, "-c", _CHILD, name, str(args.time_limit),
                                  assets], cwd=path, env=env, capture_output=True, text=True)
            lines = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
            row = json.loads(lines[-1]) if lines else {"task": name,
                                                        "error": out.stderr[-500:]}
            row.update(code=tag, commit=sha[:12])
            rows.append(row)
            print(json.dumps(row), flush=True)
    by: dict[str, dict] = {}
    for r in rows:
        by.setdefault(r["task"], {})[r["code"]] = r
    for name, pair in by.items():
        b, h = pair["base"], pair["head"]
        if b.get("time_s") and h.get("time_s"):
            print(f"{name:24s} base {b['status']:13s} {b['outer_iters']:3d} it {b['time_s']:7.1f} s"
                  f" | head {h['status']:13s} {h['outer_iters']:3d} it {h['time_s']:7.1f} s"
                  f" | ratio {b['time_s'] / h['time_s']:.2f}")
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
