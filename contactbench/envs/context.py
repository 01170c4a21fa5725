"""Context and perturbation distributions (thesis Tables 7.4 and 7.5).

A context c fixes one episode's setup; the policy's nominal trajectory is
planned for a perturbed copy c^ = psi(c). Every draw takes an explicit
``numpy.random.Generator``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SPLITS = ("train", "test")
PERTURBATIONS = ("none", "narrow", "wide")


@dataclass(frozen=True)
class Uniform:
    """U[low, high] per component."""

    low: tuple[float, ...]
    high: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.low) != len(self.high) or any(
                h < lo for lo, h in zip(self.low, self.high, strict=True)):
            raise ValueError(f"Uniform needs low <= high of equal length; got {self.low}, "
                             f"{self.high}")

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(np.asarray(self.low), np.asarray(self.high))

    def contains(self, x: np.ndarray) -> bool:
        return bool(np.all(x >= np.asarray(self.low)) and np.all(x <= np.asarray(self.high)))


@dataclass(frozen=True)
class Normal:
    """N(mean, std) per component; its support, for test-set rejection, is 1 std."""

    mean: tuple[float, ...]
    std: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.mean) != len(self.std) or min(self.std) < 0:
            raise ValueError(f"Normal needs mean and std (>= 0) of equal length; got "
                             f"{self.mean}, {self.std}")

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        return rng.normal(np.asarray(self.mean), np.asarray(self.std))

    def contains(self, x: np.ndarray) -> bool:
        return bool(np.all(np.abs(x - np.asarray(self.mean)) <= np.asarray(self.std)))


Distribution = Uniform | Normal


def sample_outside(test: Distribution, train: Distribution, rng: np.random.Generator,
                   max_tries: int = 1000) -> np.ndarray:
    """Table 7.4's test draw: reject samples inside the training support."""
    for _ in range(max_tries):
        x = test.sample(rng)
        if not train.contains(x):
            return x
    raise RuntimeError("could not draw a test context outside the training support in "
                       f"{max_tries} tries; the test distribution lies inside the training one")


def uniform(*intervals: tuple[float, float]) -> Uniform:
    """U over a box given as one (low, high) pair per component."""
    return Uniform(tuple(lo for lo, _ in intervals), tuple(hi for _, hi in intervals))


def draw(dists: dict[str, Distribution], split: str, rng: np.random.Generator) -> np.ndarray:
    """A Table 7.4 draw: ``dists["train"]``, or ``dists["test"]`` outside the training support."""
    if split == "train":
        return dists["train"].sample(rng)
    return sample_outside(dists["test"], dists["train"], rng)


def check_choice(name: str, value: str, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise ValueError(f"{name} must be one of {allowed}; got {value!r}")
    return value


__all__ = ["PERTURBATIONS", "SPLITS", "Distribution", "Normal", "Uniform", "check_choice",
           "draw", "sample_outside", "uniform"]
