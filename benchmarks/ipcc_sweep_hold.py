"""Do the sphere sweep's grasps hold in physics? The hold test on ``reproduce ipcc`` rows.

Reads the rows of a ``contactbench reproduce ipcc --json`` file, takes the
SUCCESS grasps (every ``--every``-th, in file order) and runs
:func:`contactbench.envs.sim.grasp_hold.hold_test` on each: the 3-finger
gripper at the planned configuration round the 0.063 m sphere (mass and mu
from the file's settings), squeezed through pybullet's closest points (the
rows keep q, not the contacts), lifted, held and shaken.

    python benchmarks/ipcc_sweep_hold.py --sweep benchmarks/results/ipcc_sweep.json \
        --every 4 --json benchmarks/results/ipcc_sweep_hold.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from contactbench.envs.sim.grasp_hold import hold_test
from contactbench.geometry.assets.grasp import make_grasp_sphere
from contactbench.geometry.robots import three_finger_gripper


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep", type=Path, required=True, help="reproduce ipcc --json file")
    ap.add_argument("--every", type=int, default=1, help="test every k-th SUCCESS grasp")
    ap.add_argument("--json", type=Path, default=None, help="write the rows here")
    args = ap.parse_args()
    if args.every < 1:
        ap.error("--every must be >= 1")
    data = json.loads(args.sweep.read_text())
    settings = data["sweep"]["settings"]
    ok = [r for r in data["sweep"]["rows"] if r["status"] == "SUCCESS" and r.get("q")]
    chosen = ok[:: args.every]
    tree = three_finger_gripper()
    ball = make_grasp_sphere()
    ball.apply_translation(-ball.bounds.mean(axis=0))
    rows = []
    for r in tqdm(chosen, desc="hold tests"):
        t0 = time.perf_counter()
        h = hold_test(tree, np.asarray(r["q"]), ball, settings["mass_kg"], settings["mu"])
        rows.append({"oracle": r["oracle"], "distance_m": r["distance_m"],
                     "angle_deg": r["angle_deg"], "held": bool(h.held), "reason": h.reason,
                     "phase": h.failed_phase, "max_displacement_m": h.max_displacement_m,
                     "max_rotation_deg": h.max_rotation_deg, "wall_s": time.perf_counter() - t0})
    held = sum(r["held"] for r in rows)
    summary = {"tested": len(rows), "held": held, "hold_rate": held / max(len(rows), 1),
               "success_rows": len(ok), "every": args.every}
    for o in ("lso", "mvo"):
        mine = [r for r in rows if r["oracle"] == o]
        summary[o] = {"tested": len(mine), "held": sum(r["held"] for r in mine)}
    print(json.dumps(summary, indent=1))
    for r in rows:
        if not r["held"]:
            print(f"not held: {r['oracle']} {r['distance_m']} m {r['angle_deg']} deg: "
                  f"{r['reason']}")
    if args.json is not None:
        args.json.write_text(json.dumps({"summary": summary, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
