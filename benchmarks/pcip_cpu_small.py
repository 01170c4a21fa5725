"""Collect cpu-small training runs and their evaluations into one table.

The runs come from (one per env and method, seed 0)::

    contactbench train --env contactbench/<Env>-v0 --method <m> --budget cpu-small \\
        --seed 0 --out RUNS/<Env>/<m>-s0
    contactbench eval --env contactbench/<Env>-v0 --policy RUNS/<Env>/<m>-s0 \\
        --perturbation narrow --split train --episodes 30 --seed 100 \\
        --out RUNS/eval_<Env>_<m>.json

and the open loop is evaluated on the same seeds (``--policy open-loop``).

    python benchmarks/pcip_cpu_small.py --runs RUNS --json benchmarks/results/pcip_cpu_small.json
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

METHODS = ("open-loop", "rl", "rrl", "pcip", "pcip-np", "pcip-nc", "pcip-nw")


def collect(runs: Path, extra: tuple[str, ...] = ()) -> list[dict]:
    rows = []
    for env in ("Insert", "Pivot"):
        for m in (*METHODS, *extra):
            ev = runs / f"eval_{env}_{m}.json"
            if not ev.exists():
                continue
            doc = json.loads(ev.read_text())
            row = {"env": f"contactbench/{env}-v0", "method": m,
                   "successes": sum(e["success"] for e in doc["episodes"]),
                   "episodes": doc["summary"]["valid_episodes"],
                   "success_rate": doc["summary"]["success_rate"],
                   "ci95": doc["summary"]["ci95"], "eval_seed": doc["seed"],
                   "eval_wall_s": doc["timing"]["wall_s"]}
            curve = runs / env / f"{m}-s0" / "curve.csv"
            if m != "open-loop" and curve.exists():
                with open(curve, newline="") as f:
                    last = list(csv.DictReader(f))[-1]
                row.update(train_wall_s=float(last["wall_s"]),
                           env_steps=int(last["env_steps"]),
                           iterations=int(last["iteration"]))
            rows.append(row)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=Path, required=True)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--extra", default="", help="Comma-separated extra run names.")
    ap.add_argument("--markdown", action="store_true", help="Print a markdown table.")
    args = ap.parse_args()
    rows = collect(args.runs, tuple(x for x in args.extra.split(",") if x))
    for r in rows:
        lo, hi = r["ci95"]
        print(f"{r['env']:24s} {r['method']:22s} {r['successes']:3d}/{r['episodes']:<3d} "
              f"[{100 * lo:3.0f}, {100 * hi:3.0f}]  train {r.get('train_wall_s', 0):6.0f} s  "
              f"{r.get('env_steps', 0):6d} steps")
    if args.markdown:
        print("| env | method | success (narrow, ID) | 95% CI | training wall s | env steps |")
        print("|---|---|---:|---|---:|---:|")
        for r in rows:
            lo, hi = r["ci95"]
            wall = f"{r['train_wall_s']:.0f}" if "train_wall_s" in r else "-"
            steps = f"{r['env_steps']:,}" if "env_steps" in r else "-"
            print(f"| {r['env'].split('/')[1]} | {r['method']} | {r['successes']}/{r['episodes']} "
                  f"| [{100 * lo:.0f}%, {100 * hi:.0f}%] | {wall} | {steps} |")
    if args.json:
        args.json.write_text(json.dumps({"rows": rows}, indent=2))


if __name__ == "__main__":
    main()
