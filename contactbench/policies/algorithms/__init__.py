"""The rsl-rl algorithm subclasses the runner trains with, one module each."""

from contactbench.policies.algorithms.ppo import ReturnNormalizer, SimAwarePPO

__all__ = ["ReturnNormalizer", "SimAwarePPO"]
