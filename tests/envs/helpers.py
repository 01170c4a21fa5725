"""Shared helpers of the env tests."""

from __future__ import annotations

import numpy as np

from contactbench.geometry.transforms import pose_compose, pose_inverse, quat_to_rotvec


def run_open_loop(env, seed: int) -> dict:
    """Reset with ``seed`` and execute the nominal (zero residual); the last info."""
    _, info = env.reset(seed=seed)
    for _ in range(info["nominal_length"] + 5):
        _, _, _, _, info = env.step(np.zeros(env.action_space.shape))
    return info


def relative_vector(frame: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Table 7.1's vectorised ``frame^-1 pose`` (6,): rotation vector, then translation.

    Computed with the checked pose functions, independently of the env's kernels.

    Parameters
    ----------
    frame, pose : (7,) world poses
    """
    rel = pose_compose(pose_inverse(frame), pose)
    return np.r_[quat_to_rotvec(rel[3:]), rel[:3]]
