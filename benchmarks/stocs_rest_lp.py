"""Can a STOCS task's start (or goal) pose be held at rest? An LP over the friction cones.

Reproduces the figure behind ``curve_sphere_roll``'s 0.1 pose relaxation
(``contactbench/reproduce/stocs/stocs_tasks.yaml``, BENCHMARKS.md "STOCS"): the
least L1 wrench residual (N, N m) with which gravity can be balanced by the
manipulator patch (its cone, mu_mnp) and the ``--ground`` cloud points
nearest the environment (their SDF normals, mu_env), cones with 16 edges.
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
from scipy.optimize import linprog

from contactbench.geometry.transforms import quat_to_matrix
from contactbench.planners.stocs import GRAVITY
from contactbench.reproduce.stocs import load_tasks, select_tasks


def _cone(n: np.ndarray, mu: float, k: int = 16) -> np.ndarray:
    """(k, 3) edge directions of the friction cone around unit normal n."""
    n = n / np.linalg.norm(n)
    a = np.cross(n, np.eye(3)[int(np.argmin(np.abs(n)))])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    t = np.linspace(0.0, 2 * np.pi, k, endpoint=False)
    return n[None] + mu * (np.cos(t)[:, None] * a + np.sin(t)[:, None] * b)


def rest_residual(problem, pose7: np.ndarray, ground: int) -> tuple[float, float]:
    """(least L1 wrench residual, largest gap of the ground points used in m)."""
    rot = quat_to_matrix(pose7[3:])
    pw = problem.cloud.points @ rot.T + pose7[:3]
    phi, grad = problem.env_sdf.query(pw)
    com = rot @ problem.com + pose7[:3]
    cols = []
    nearest = np.argsort(phi)[:ground]
    for i in nearest:
        for e in _cone(grad[i], problem.mu_env):
            cols.append(np.r_[e, np.cross(pw[i] - com, e)])
    for p, n in zip(problem.contact.points, problem.contact.normals, strict=True):
        pm, nm = rot @ p + pose7[:3], rot @ n
        for e in _cone(nm, problem.mu_mnp):
            cols.append(np.r_[e, np.cross(pm - com, e)])
    a = np.array(cols).T
    m = a.shape[1]
    b = np.r_[0.0, 0.0, problem.mass * GRAVITY, 0.0, 0.0, 0.0]
    res = linprog(np.r_[np.zeros(m), np.ones(12)], A_eq=np.hstack([a, -np.eye(6), np.eye(6)]),
                  b_eq=b, bounds=[(0, None)] * (m + 12), method="highs")
    return float(res.fun), float(phi[nearest].max())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", required=True)
    ap.add_argument("--assets-dir", type=Path)
    ap.add_argument("--ground", default="1,5,20", help="Comma-separated ground-point counts.")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    (task,) = select_tasks(load_tasks(), args.task)
    if task.planar:
        raise SystemExit("planar tasks are not supported; pass a 3-D task")
    problem, _ = task.build(args.assets_dir)
    rows = []
    for which, pose in (("start", problem.start), ("goal", problem.goal)):
        for g in (int(x) for x in args.ground.split(",")):
            resid, gap = rest_residual(problem, np.asarray(pose, dtype=float), g)
            rows.append({"pose": which, "ground_points": g, "residual": resid,
                         "max_gap_m": gap})
            print(f"{which:5s} ground points {g:3d} (gap <= {gap * 1e3:.2f} mm): "
                  f"least L1 wrench residual {resid:.2e}")
    if args.json:
        args.json.write_text(json.dumps({"task": task.name, "rows": rows,
                                         "command": "python benchmarks/stocs_rest_lp.py "
                                         f"--task {task.name}"}, indent=1))


if __name__ == "__main__":
    main()
