"""STOCS-3D (Drake + SNOPT) beside contactbench's STOCS on the same tasks, one after the other.

The issue's speed goal is relative to STOCS-3D's own solve on this machine.
STOCS-3D (MIT, https://github.com/zmccmzty/STOCS-3D) is run from a checkout the
user fetched, in a Python environment where it runs; none of its code is
copied here. For each task both planners run in a fresh process, STOCS-3D
first; each reports the time of its solve only (STOCS-3D: ``STOCS.solve()``,
as its ``__main__`` times it, after building the SDFs; ours: the planner's
``time_s``, after building the geometry). Only tasks on the same meshes are
compared (:data:`PAIRS`).

    # SIDE_VENV and STOCS3D_DIR are folders of your choice, outside this repository.
    # klampt 0.10 renamed the SDF geometry type STOCS-3D asserts on ('VolumeGrid').
    python -m venv SIDE_VENV && SIDE_VENV/bin/pip install drake "klampt<0.10" open3d \
        trimesh scipy osqp PyOpenGL
    git clone https://github.com/zmccmzty/STOCS-3D STOCS3D_DIR
    OMP_NUM_THREADS=1 python benchmarks/stocs3d_side_by_side.py --stocs3d STOCS3D_DIR \
        --stocs3d-python SIDE_VENV/bin/python --assets-dir "$CONTACTBENCH_ASSETS_DIR" \
        --json benchmarks/results/stocs3d_side_by_side.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

from tqdm import tqdm

#: Our task -> STOCS-3D's (environment, manipuland), its ``cfg/<env>_<manip>.py``.
PAIRS: dict[str, tuple[str, str]] = {
    "plane_box_push": ("plane", "cube"),
    "plane_shoe_push": ("plane", "shoe"),
    "plane_mustard_pivot": ("plane", "mustard"),
    "plane_sphere_roll": ("plane", "sphere"),
    "plane_tool_rotate": ("plane", "tool"),
    "plane_drug_roll": ("plane", "drug"),
    "curve_sphere_roll": ("fractal", "sphere"),
}

# Runs in STOCS-3D's checkout with its Python: its __main__ (TAMVO + SD + TS with
# n_t = 1, N_s = [1e-2]), then one JSON line. Only its public entry points are called.
_DRIVER = """
import importlib, json, sys, time
params = importlib.import_module(f"cfg.{sys.argv[1]}_{sys.argv[2]}").params
params["optimization_params"]["time_smoothing_step"] = 1
params["optimization_params"]["disturbances"] = [1e-2]
from STOCS import STOCS
planner = STOCS(params)
t0 = time.time()
res, index_points = planner.solve()
print("STOCS3D_RESULT " + json.dumps({"success": bool(res["is_success"]),
      "outer_iters": int(res["total_iter"]), "time_s": time.time() - t0,
      "index_points": float(index_points)}))
"""


def run_stocs3d(checkout: Path, python: str, env: str, manip: str, timeout: float) -> dict:
    """One STOCS-3D solve; ``status`` is SUCCESS, FAILED, TIMEOUT or ERROR."""
    try:
        proc = subprocess.run([python, "-c", _DRIVER, env, manip], cwd=checkout,
                              capture_output=True, text=True, timeout=timeout,
                              env=dict(os.environ, PYTHONPATH=str(checkout)))
    except subprocess.TimeoutExpired:
        return {"status": "TIMEOUT", "time_s": None}
    for line in proc.stdout.splitlines():
        if line.startswith("STOCS3D_RESULT "):
            out = json.loads(line.removeprefix("STOCS3D_RESULT "))
            return {"status": "SUCCESS" if out.pop("success") else "FAILED", **out}
    return {"status": "ERROR", "time_s": None, "message": (proc.stderr or proc.stdout)[-800:]}


def run_ours(task: str, assets_dir: Path | None, time_limit: float) -> dict:
    """One contactbench STOCS solve through the CLI, in a fresh process."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "row.json"
        cmd = [sys.executable, "-m", "contactbench.cli", "reproduce", "stocs", "--tasks", task,
               "--time-limit", str(time_limit), "--json", str(out)]
        if assets_dir is not None:
            cmd += ["--assets-dir", str(assets_dir)]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if not out.exists():
            return {"status": "ERROR", "time_s": None, "message": proc.stderr[-800:]}
        data = json.loads(out.read_text())
    row = (data["rows"] if isinstance(data, dict) else data)[0]
    return {k: row[k] for k in ("status", "outer_iters", "time_s", "index_points",
                                "stand_in")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stocs3d", type=Path, required=True, help="STOCS-3D checkout.")
    ap.add_argument("--stocs3d-python", required=True,
                    help="Python of an environment where STOCS-3D runs (see above).")
    ap.add_argument("--assets-dir", type=Path, help="STOCS-3D meshes for our tasks.")
    ap.add_argument("--tasks", default=",".join(PAIRS),
                    help=f"Comma-separated tasks of {', '.join(PAIRS)}.")
    ap.add_argument("--time-limit", type=float, default=900.0, help="Seconds per solve.")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    tasks = [t for t in args.tasks.split(",") if t]
    unknown = [t for t in tasks if t not in PAIRS]
    if unknown:
        raise SystemExit(f"unknown task(s) {', '.join(unknown)}; pass names from "
                         f"{', '.join(PAIRS)}")
    if not (args.stocs3d / "STOCS.py").is_file():
        raise SystemExit(f"{args.stocs3d} has no STOCS.py; pass a STOCS-3D checkout")
    rows = []
    for task in tqdm(tasks, desc="tasks", unit="task"):
        env, manip = PAIRS[task]
        theirs = run_stocs3d(args.stocs3d, args.stocs3d_python, env, manip, args.time_limit)
        ours = run_ours(task, args.assets_dir, args.time_limit)
        ratio = (theirs["time_s"] / ours["time_s"]
                 if theirs.get("time_s") and ours.get("time_s") else None)
        rows.append({"task": task, "stocs3d_cfg": f"{env}_{manip}", "stocs3d": theirs,
                     "ours": ours, "ratio": ratio})
        tqdm.write(f"{task:22s} STOCS-3D {theirs['status']:8s} {theirs.get('outer_iters')} "
                   f"it {theirs.get('time_s') or float('nan'):7.1f} s | ours "
                   f"{ours['status']:13s} {ours.get('outer_iters')} it "
                   f"{ours.get('time_s') or float('nan'):6.1f} s | ratio "
                   f"{ratio or float('nan'):.2f}")
    if args.json:
        args.json.write_text(json.dumps({
            "rows": rows, "machine": platform.processor() or platform.machine(),
            "command": "python benchmarks/stocs3d_side_by_side.py --tasks " + ",".join(tasks)},
            indent=1))


if __name__ == "__main__":
    main()
