"""Nominal trajectories and their provenance.

A nominal trajectory is planned for the observed context c^ (thesis section
7.3.2) and recorded at the env's control rate; it carries who planned it,
with what, and how it went (:class:`Provenance`), which is what datasets
record. Providers (:mod:`contactbench.envs.providers`) make them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

CONTACT_DISTANCE_M = 1e-3  # d_max of section 7.3.2: points this close are in contact


def to_jsonable(obj: Any) -> Any:
    """Dataclasses, numpy arrays and scalars, tuples -> plain JSON values (floats exact)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                if f.init}
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, float | int | str | bool) or obj is None:
        return obj
    return repr(obj)


PLAN_STATUSES = ("SUCCESS", "INFEASIBLE", "NOT_CONVERGED", "TIMEOUT")


def _set_arrays(obj: Any, shapes: Mapping[str, tuple[int, ...]], layout: str = "") -> None:
    """Each named field of ``obj`` as a finite float64 array of its shape, or ValueError."""
    for name, shape in shapes.items():
        arr = np.asarray(getattr(obj, name), dtype=np.float64)
        if arr.shape != shape or not np.all(np.isfinite(arr)):
            raise ValueError(f"nominal {name} must be finite with shape {shape}{layout}; got "
                             f"{arr.shape}")
        object.__setattr__(obj, name, arr)


@dataclass(frozen=True)
class Provenance:
    """Who planned a nominal, with what, and how it went.

    Attributes
    ----------
    planner
        e.g. ``"stocs-pivot-2d"``, ``"scripted-insertion"``.
    params
        The planner's parameters, JSON values.
    status
        One of :data:`PLAN_STATUSES`.
    iterations
        Outer iterations, or None for a planner that does not iterate.
    stats
        The planner's run-independent figures (penetration, residuals, ...), JSON values.
    time_s
        Planning time, s, or None when unknown (never part of a checksum).
    source
        ``"online"``, or where a provider took it from (e.g. ``"bank PATH"``).
    """

    planner: str
    params: Mapping[str, Any] = field(default_factory=dict)
    status: str = "SUCCESS"
    iterations: int | None = None
    stats: Mapping[str, Any] = field(default_factory=dict)
    time_s: float | None = None
    source: str = "online"

    def __post_init__(self) -> None:
        if self.status not in PLAN_STATUSES:
            raise ValueError(f"provenance status must be one of {PLAN_STATUSES}; got "
                             f"{self.status!r}")
        object.__setattr__(self, "params", MappingProxyType(to_jsonable(dict(self.params))))
        object.__setattr__(self, "stats", MappingProxyType(to_jsonable(dict(self.stats))))


@dataclass(frozen=True, eq=False)
class NominalTrajectory:
    """One planned trajectory, per control step k = 0..K-1.

    Attributes
    ----------
    dt
        Control period, s.
    ee_poses : (K, 7) float64
        Nominal end-effector (grasp frame) poses T^_e[k], world.
    command_poses : (K, 7) float64
        Nominal commanded impedance set-points T^_c[k], world.
    command_twists : (K, 6) float64
        World twist of the set-point over step k (linear, angular), used as
        the nominal twist the residual action is added to.
    object_poses : (K, 7) float64
        Nominal manipuland poses T^_m[k], world.
    contact_points : (K, C, 3) float32
        Points on the manipuland and the end effector within 1 mm of another
        body, in the nominal end-effector frame T^_e[k]^-1 (padded).
    contact_mask : (K, C) float32
        1 where ``contact_points`` holds a point.
    wrenches : (K, 3, 6) float64
        Right finger, left finger, wrist: force (3) then torque (3), N and
        N m, in the nominal end-effector frame, torques about its origin;
        the wrist row is the external load on the hand (the two fingers'
        sum), not counting the hand's own weight.
    goal : (7,) float64
        Manipuland goal pose T_g, world.
    provenance
        Who made it (None: a provider that does not say).
    """

    dt: float
    ee_poses: np.ndarray
    command_poses: np.ndarray
    command_twists: np.ndarray
    object_poses: np.ndarray
    contact_points: np.ndarray
    contact_mask: np.ndarray
    wrenches: np.ndarray
    goal: np.ndarray
    provenance: Provenance | None = None

    def __post_init__(self) -> None:
        k = len(self.ee_poses)
        shapes = {"ee_poses": (k, 7), "command_poses": (k, 7), "command_twists": (k, 6),
                  "object_poses": (k, 7), "wrenches": (k, 3, 6), "goal": (7,)}
        if k < 1:
            raise ValueError("a nominal trajectory needs at least one step")
        _set_arrays(self, shapes)
        cp = np.asarray(self.contact_points, dtype=np.float32)
        cm = np.asarray(self.contact_mask, dtype=np.float32)
        if cp.ndim != 3 or cp.shape[0] != k or cp.shape[2] != 3 or cm.shape != cp.shape[:2]:
            raise ValueError(f"contact_points must be (K, C, 3) and contact_mask (K, C) with "
                             f"K={k}; got {cp.shape} and {cm.shape}")
        object.__setattr__(self, "contact_points", cp)
        object.__setattr__(self, "contact_mask", cm)

    def __len__(self) -> int:
        return len(self.ee_poses)

    def arrays(self) -> dict[str, np.ndarray]:
        """Every field as an array (for datasets and equality checks)."""
        return {"dt": np.asarray(self.dt), "ee_poses": self.ee_poses,
                "command_poses": self.command_poses, "command_twists": self.command_twists,
                "object_poses": self.object_poses, "contact_points": self.contact_points,
                "contact_mask": self.contact_mask, "wrenches": self.wrenches, "goal": self.goal}


@dataclass(frozen=True, eq=False)
class MultiArmNominal(NominalTrajectory):
    """A nominal trajectory of two or more arms: the per-arm fields carry an arm axis.

    The other fields are :class:`~contactbench.envs.nominal.NominalTrajectory`'s,
    shared by the arms; ``contact_points`` are in the first arm's nominal
    end-effector frame.

    Attributes
    ----------
    ee_poses, command_poses : (K, A, 7) float64
        Each arm's nominal end-effector pose and impedance set-point, world.
    command_twists : (K, A, 6) float64
        Each arm's set-point twist over step k, world.
    wrenches : (K, A, 3, 6) float64
        Each arm's right finger, left finger and wrist wrench, in that arm's
        nominal end-effector frame.
    """

    def __post_init__(self) -> None:
        ee = np.asarray(self.ee_poses, dtype=np.float64)
        if ee.ndim != 3 or ee.shape[1] < 2 or ee.shape[2] != 7:
            raise ValueError("a MultiArmNominal's ee_poses are (K, arms, 7) with two or more "
                             f"arms; got {ee.shape} (one arm: NominalTrajectory)")
        k, arms = ee.shape[:2]
        per_arm = {"ee_poses": (k, arms, 7), "command_poses": (k, arms, 7),
                   "command_twists": (k, arms, 6), "wrenches": (k, arms, 3, 6)}
        _set_arrays(self, per_arm, " (K, arms, ...)")
        # The shared fields get NominalTrajectory's own checks and conversions.
        first = self.arm(0)
        for name in ("object_poses", "contact_points", "contact_mask", "goal"):
            object.__setattr__(self, name, getattr(first, name))

    @property
    def arms(self) -> int:
        return int(self.ee_poses.shape[1])

    def arm(self, i: int) -> NominalTrajectory:
        """Arm ``i``'s one-arm view: its own poses, twists and wrenches, the shared rest."""
        return NominalTrajectory(
            dt=self.dt, ee_poses=np.ascontiguousarray(self.ee_poses[:, i]),
            command_poses=np.ascontiguousarray(self.command_poses[:, i]),
            command_twists=np.ascontiguousarray(self.command_twists[:, i]),
            object_poses=self.object_poses, contact_points=self.contact_points,
            contact_mask=self.contact_mask, wrenches=np.ascontiguousarray(self.wrenches[:, i]),
            goal=self.goal, provenance=self.provenance)


def arm_nominal(*, ee_poses: np.ndarray, command_poses: np.ndarray,
                command_twists: np.ndarray, wrenches: np.ndarray,
                **shared: Any) -> NominalTrajectory:
    """A nominal from per-arm fields with an arm axis: one arm's, or a :class:`MultiArmNominal`.

    Parameters
    ----------
    ee_poses, command_poses : (K, A, 7)
    command_twists : (K, A, 6)
    wrenches : (K, A, 3, 6)
    shared
        The other :class:`~contactbench.envs.nominal.NominalTrajectory` fields.
    """
    fields = {"ee_poses": ee_poses, "command_poses": command_poses,
              "command_twists": command_twists, "wrenches": wrenches}
    if np.shape(ee_poses)[1:2] == (1,):
        return NominalTrajectory(**{k: np.asarray(v)[:, 0] for k, v in fields.items()},
                                 **shared)
    return MultiArmNominal(**fields, **shared)


def nominal_arms(nominal: NominalTrajectory) -> int:
    """How many arms a nominal drives."""
    return nominal.arms if isinstance(nominal, MultiArmNominal) else 1


__all__ = ["CONTACT_DISTANCE_M", "PLAN_STATUSES", "MultiArmNominal", "NominalTrajectory",
           "Provenance", "arm_nominal", "nominal_arms", "to_jsonable"]
