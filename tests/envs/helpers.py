"""Shared helpers of the env tests."""

from __future__ import annotations

import numpy as np


def run_open_loop(env, seed: int) -> dict:
    """Reset with ``seed`` and execute the nominal (zero residual); the last info."""
    _, info = env.reset(seed=seed)
    for _ in range(info["nominal_length"] + 5):
        _, _, _, _, info = env.step(np.zeros(6))
    return info
