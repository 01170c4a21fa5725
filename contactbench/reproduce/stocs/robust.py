"""Robustness: the same task re-solved under perturbations at rounding level.

A plan that succeeds or fails by the last digit of its input is not one a
user can rely on. :func:`perturb_problem` and :func:`perturb_config` give,
for a copy index k >= 1, a problem and a solver setting that are the same
problem up to rounding:

- start and goal positions moved by :data:`POSITION_NUDGE_M` (1e-9 m) in a
  random direction (in the x-z plane for a planar task; orientations kept);
- the object cloud's points (with their normals) in another order;
- MUMPS's fill-reducing ordering (``mumps_pivot_order``) cycled through
  AMD, AMF, QAMD and PORD, the orderings every MUMPS build has: another
  factorisation of the same KKT matrices, hence other rounding.

The IPOPT inside CasADi links MUMPS only (no HSL solvers) and runs it
sequentially, so no thread count is left to vary.

Copy 0 is the unperturbed problem and setting. Each copy's random draws
come from its own seed (the copy index), so a copy is the same wherever and
however often it is made.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from contactbench.geometry.pointcloud import PointCloud
from contactbench.planners.stocs import StocsConfig, StocsProblem

__all__ = ["MUMPS_ORDERINGS", "POSITION_NUDGE_M", "perturb_config", "perturb_problem",
           "robust_summary"]

POSITION_NUDGE_M = 1e-9
"""How far copy k >= 1 moves the start and the goal position, m."""

MUMPS_ORDERINGS = (0, 2, 6, 4)
"""``mumps_pivot_order`` of copies 1, 2, 3, 4, 5, ...: AMD, AMF, QAMD, PORD, AMD, ...

IPOPT's default is 7 (MUMPS chooses); METIS (5) and SCOTCH (3) are left
out because a build without them silently falls back to another.
"""

_SEED_SALT = 0x5707C5  # keeps these draws apart from other seeded draws of a copy index


def _check_copy(copy: int) -> None:
    if isinstance(copy, bool) or not isinstance(copy, int | np.integer) or copy < 0:
        raise ValueError(f"copy must be an integer >= 0 (0: unperturbed); got {copy!r}")


def _direction(rng: np.random.Generator, dim: int) -> np.ndarray:
    v = rng.standard_normal(dim)
    return v / np.linalg.norm(v)


def perturb_problem(problem: StocsProblem, copy: int) -> StocsProblem:
    """Copy ``copy`` of ``problem``: the same problem up to rounding.

    Parameters
    ----------
    problem
        The task's problem.
    copy
        0 gives ``problem`` itself; k >= 1 a perturbed copy, the same for the
        same k.

    Returns
    -------
    StocsProblem
        ``problem`` with the start and goal positions moved by
        :data:`POSITION_NUDGE_M` (each its own random direction) and the
        cloud's points in a random order; every other field is ``problem``'s.
    """
    _check_copy(copy)
    if copy == 0:
        return problem
    rng = np.random.default_rng([_SEED_SALT, int(copy)])
    order = rng.permutation(len(problem.cloud))
    cloud = PointCloud(problem.cloud.points[order], problem.cloud.normals[order])
    # Planar poses are [x, z, theta]: the position is the first two numbers.
    n_pos = 2 if problem.planar else 3
    start, goal = problem.start.copy(), problem.goal.copy()
    start[:n_pos] += POSITION_NUDGE_M * _direction(rng, n_pos)
    goal[:n_pos] += POSITION_NUDGE_M * _direction(rng, n_pos)
    return dataclasses.replace(problem, cloud=cloud, start=start, goal=goal)


def perturb_config(config: StocsConfig, copy: int) -> StocsConfig:
    """Copy ``copy`` of the solver setting: another MUMPS ordering (copy 0: ``config``).

    An ``ipopt.mumps_pivot_order`` already in ``config.ipopt_extra`` is
    replaced; the other options are kept.
    """
    _check_copy(copy)
    if copy == 0:
        return config
    order = MUMPS_ORDERINGS[(int(copy) - 1) % len(MUMPS_ORDERINGS)]
    return dataclasses.replace(config, ipopt_extra={**config.ipopt_extra,
                                                    "ipopt.mumps_pivot_order": order})


def robust_summary(statuses: Sequence[str]) -> dict[str, float | list[str] | None]:
    """The robustness keys of a row from its perturbed copies' statuses.

    Returns
    -------
    dict
        ``robust_statuses`` (the list, in copy order) and ``robust_success``
        (the fraction that is ``SUCCESS``; None without copies).
    """
    statuses = [str(s) for s in statuses]
    frac = sum(s == "SUCCESS" for s in statuses) / len(statuses) if statuses else None
    return {"robust_success": frac, "robust_statuses": statuses}
