"""Open-loop Insert with Gaussian noise on the residual: why PPOConfig caps exploration.

    python benchmarks/insert_residual_noise.py  # -> benchmarks/results/insert_residual_noise.json
"""

import json
from datetime import date
from pathlib import Path

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import contactbench  # noqa: F401
from contactbench.evaluation import episode_seeds

STDS = (0.0, 0.05, 0.1, 0.2, 0.3)
EPISODES = 12


def main() -> None:
    env = gym.make("contactbench/Insert-v0", obs_features="rl", perturbation="narrow")
    out = {}
    for std in tqdm(STDS, desc="std"):
        rng = np.random.default_rng(0)
        ok = 0
        for s in episode_seeds(0, EPISODES):
            env.reset(seed=s)
            while True:
                a = np.clip(rng.normal(0, std, 6), -1, 1).astype(np.float32)
                _, _, term, trunc, info = env.step(a)
                if term or trunc:
                    break
            ok += int(info["success"])
        out[str(std)] = ok
    env.close()
    doc = {"command": "python benchmarks/insert_residual_noise.py", "date": str(date.today()),
           "env": "contactbench/Insert-v0, narrow, train split, open loop + N(0, std) residual",
           "episodes": EPISODES, "success_by_std": out}
    path = Path(__file__).parent / "results" / "insert_residual_noise.json"
    path.write_text(json.dumps(doc, indent=2))
    print(json.dumps(doc, indent=2))


if __name__ == "__main__":
    main()
