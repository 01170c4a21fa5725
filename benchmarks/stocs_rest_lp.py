"""Can a STOCS task's start (or goal) pose be held at rest? An LP over the friction cones.

Reproduces the figure behind ``curve_sphere_roll``'s 0.1 pose relaxation
(``contactbench/reproduce/stocs/stocs_tasks.yaml``, BENCHMARKS.md "STOCS"): the
least L1 wrench residual (N, N m) with which gravity can be balanced by the
manipulator patch (its cone, mu_mnp) and the ``--ground`` cloud points
nearest the environment (their SDF normals, mu_env), cones with 16 edges
(2 in the x-z plane for a planar task); see
:mod:`contactbench.reproduce.stocs.rest`.
Zero means the pose can be held at rest by those contacts (knot 0 of a
quasi-dynamic plan has v = 0, so its balance is static).

    python benchmarks/stocs_rest_lp.py --task curve_sphere_roll \
        --assets-dir "$CONTACTBENCH_ASSETS_DIR" --json benchmarks/results/stocs_rest_lp.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from contactbench.reproduce.stocs import load_tasks, select_tasks
from contactbench.reproduce.stocs.rest import rest_residual


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", required=True)
    ap.add_argument("--tasks-file", type=Path, help="Tasks YAML (default: the shipped one).")
    ap.add_argument("--assets-dir", type=Path)
    ap.add_argument("--ground", default="1,5,20", help="Comma-separated ground-point counts.")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    (task,) = select_tasks(load_tasks(args.tasks_file), args.task)
    problem, _ = task.build(args.assets_dir)
    rows = []
    for which, pose in (("start", problem.se3(problem.start)),
                        ("goal", problem.se3(problem.goal))):
        for g in (int(x) for x in args.ground.split(",")):
            resid, gap = rest_residual(problem, np.asarray(pose, dtype=float), g)
            rows.append({"pose": which, "ground_points": g, "residual": resid,
                         "max_gap_m": gap})
            print(f"{which:5s} ground points {g:3d} (gap <= {gap * 1e3:.2f} mm): "
                  f"least L1 wrench residual {resid:.2e}")
    if args.json:
        # The tasks file by its name only: results carry no machine paths.
        cmd = f"python benchmarks/stocs_rest_lp.py --task {task.name} --ground {args.ground}"
        if args.tasks_file is not None:
            cmd += f" --tasks-file {args.tasks_file.name}"
        args.json.write_text(json.dumps({"task": task.name, "rows": rows, "command": cmd},
                                        indent=1))


if __name__ == "__main__":
    main()
