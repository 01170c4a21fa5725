"""Insert-v0 with Bullet's friction cone vs its two-direction friction: step cost and open loop.

Reproduces the figures behind ``InsertEnv.default_physics`` (BENCHMARKS.md,
"Throughput"): the median physics-step time over episodes of seeded random
actions, both settings in one process, and open-loop success on seeds 0..N-1.

    python benchmarks/insert_friction.py --episodes 6 --seeds 40 \
        --json benchmarks/results/insert_friction.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import contactbench  # noqa: F401
from contactbench.bench import open_loop
from contactbench.envs.sim.backend import PhysicsConfig


def physics_step_us(cone: bool, episodes: int) -> list[float]:
    """Median us per ``PybulletWorld.step`` in each of ``episodes`` random-action episodes."""
    env = gym.make("contactbench/Insert-v0", physics=PhysicsConfig(cone_friction=cone))
    rng = np.random.default_rng(0)
    world = env.unwrapped.world
    out = []
    for ep in range(episodes):
        env.reset(seed=ep)
        times: list[float] = []
        step = world.step

        def timed(step=step, times=times) -> None:
            t0 = time.perf_counter()
            step()
            times.append(time.perf_counter() - t0)

        world.step = timed
        done = False
        while not done:
            _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 6).astype(np.float32))
            done = term or trunc
        world.step = step
        out.append(float(np.median(times)) * 1e6)
    env.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=6)
    ap.add_argument("--seeds", type=int, default=40)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    res = {}
    for cone in (True, False):
        key = "cone" if cone else "two_direction"
        us = physics_step_us(cone, args.episodes)
        rows = {lvl: open_loop("contactbench/Insert-v0", range(args.seeds), lvl,
                               physics=PhysicsConfig(cone_friction=cone))[0]
                for lvl in ("none", "narrow")}
        res[key] = {"physics_step_us_median": float(np.median(us)), "per_episode_us": us,
                    **{f"open_loop_{k}": f"{r.successes}/{r.seeds - r.invalid}"
                       for k, r in rows.items()}}
        print(key, json.dumps(res[key]), flush=True)
    res["ratio_two_direction_over_cone"] = (res["two_direction"]["physics_step_us_median"]
                                            / res["cone"]["physics_step_us_median"])
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
