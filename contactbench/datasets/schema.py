"""The on-disk schema of contactbench datasets (LeRobot v3.0 layout).

A dataset is one of two kinds:

- ``"nominal"``: a bank of planned nominal trajectories. One episode per
  env reset; its frames are the nominal's knots (``len(nominal)`` frames).
- ``"rollout"``: a policy's episodes. Its frames are env steps: the
  observation before the action, the action, the reward, and the nominal
  at knot ``min(t, K - 1)``.

Files (paths relative to the dataset root)::

    meta/info.json                        LeRobot's, plus a "contactbench" field
    meta/stats.json                       per-feature min/max/mean/std/count/q01..q99
    meta/tasks.parquet                    one task string
    meta/episodes/chunk-000/file-000.parquet   LeRobot's per-episode index
    data/chunk-000/file-000.parquet       frames, one parquet row group per episode
    meta/contactbench/episodes.parquet    contactbench's per-episode metadata
    meta/contactbench/timings.json        wall times (NOT checksummed: they vary)
    meta/contactbench.json                the manifest: kind, env, generation spec,
                                          logical feature shapes, package versions,
                                          counts and a SHA-256 for every other file

The manifest is written last, so a dataset without one is unfinished.
Per-frame arrays of more than one axis (contact points (C, 3), wrenches
(3, 6), observation windows) are flattened to fixed-size list columns;
``info.json`` gives the flat length as LeRobot expects, the manifest the
logical shape the reader restores.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa

from contactbench.envs.nominal import to_jsonable

SCHEMA_VERSION = 1
FORMAT = "contactbench-dataset"
KINDS = ("nominal", "rollout")
CODEBASE_VERSION = "v3.0"  # LeRobot's dataset format version
CHUNKS_SIZE = 1000  # LeRobot's default: files per chunk folder
DATA_FILES_SIZE_MB = 100  # LeRobot's default target size of one data file
ROBOT_TYPE = "panda"

INFO_PATH = "meta/info.json"
STATS_PATH = "meta/stats.json"
TASKS_PATH = "meta/tasks.parquet"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
CB_EPISODES_PATH = "meta/contactbench/episodes.parquet"
TIMINGS_PATH = "meta/contactbench/timings.json"
MANIFEST_PATH = "meta/contactbench.json"
WORK_DIR = ".contactbench-work"  # shards of an unfinished generation (removed at the end)
UNCHECKED = (TIMINGS_PATH,)  # files whose bytes legitimately differ between runs

POSE_NAMES = ("x", "y", "z", "qx", "qy", "qz", "qw")
TWIST_NAMES = ("vx", "vy", "vz", "wx", "wy", "wz")
WRENCH_NAMES = tuple(f"{body}.{c}" for body in ("right_finger", "left_finger", "wrist")
                     for c in ("fx", "fy", "fz", "tx", "ty", "tz"))
DTYPES = {"float32": pa.float32(), "float64": pa.float64(), "int64": pa.int64(),
          "bool": pa.bool_()}


@dataclass(frozen=True)
class Feature:
    """One per-frame column.

    Attributes
    ----------
    name
        Column name, LeRobot style (``observation.robot_config``, ``action``, ...).
    dtype
        ``"float32"``, ``"float64"``, ``"int64"`` or ``"bool"``.
    shape
        Logical per-frame shape, e.g. ``(64, 3)``; stored flat.
    names
        Labels of the flat entries, or None.
    """

    name: str
    dtype: str
    shape: tuple[int, ...]
    names: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if self.dtype not in DTYPES:
            raise ValueError(f"feature {self.name}: dtype must be one of {tuple(DTYPES)}; got "
                             f"{self.dtype!r}")
        if not self.shape or any(int(s) < 1 for s in self.shape):
            raise ValueError(f"feature {self.name}: shape must be positive; got {self.shape}")
        object.__setattr__(self, "shape", tuple(int(s) for s in self.shape))

    @property
    def size(self) -> int:
        return math.prod(self.shape)

    @property
    def scalar(self) -> bool:
        """Shape (1,): a plain column, as LeRobot stores scalars."""
        return self.shape == (1,)

    def arrow_type(self) -> pa.DataType:
        t = DTYPES[self.dtype]
        return t if self.scalar else pa.list_(t, self.size)

    def lerobot(self) -> dict[str, Any]:
        """The ``info.json`` entry: the flat shape LeRobot reads."""
        return {"dtype": self.dtype, "shape": [self.size],
                "names": list(self.names) if self.names else None}

    def to_json(self) -> dict[str, Any]:
        return {"dtype": self.dtype, "shape": list(self.shape),
                "names": list(self.names) if self.names else None}

    @classmethod
    def from_json(cls, name: str, d: Mapping[str, Any]) -> Feature:
        return cls(name, str(d["dtype"]), tuple(d["shape"]),
                   tuple(d["names"]) if d.get("names") else None)

    def column(self, values: np.ndarray) -> pa.Array:
        """(T, *shape) values -> one arrow column of T rows."""
        arr = np.ascontiguousarray(values, dtype=self.dtype)
        if arr.shape[1:] != self.shape and not (self.scalar and arr.ndim == 1):
            raise ValueError(f"feature {self.name}: expected per-frame shape {self.shape}; got "
                             f"{arr.shape[1:]}")
        if self.scalar:
            return pa.array(arr.reshape(-1), type=DTYPES[self.dtype])
        flat = pa.array(arr.reshape(-1), type=DTYPES[self.dtype])
        return pa.FixedSizeListArray.from_arrays(flat, self.size)

    def values(self, column: pa.Array | pa.ChunkedArray) -> np.ndarray:
        """One arrow column -> (T, *shape) numpy (T,) for scalars."""
        if isinstance(column, pa.ChunkedArray):
            column = column.combine_chunks()
        if self.scalar:
            return column.to_numpy(zero_copy_only=False)
        flat = column.flatten().to_numpy(zero_copy_only=False)
        return flat.reshape(len(column), *self.shape)


# LeRobot's automatic per-frame columns, in its order.
AUTO_FEATURES = (Feature("timestamp", "float32", (1,)), Feature("frame_index", "int64", (1,)),
                 Feature("episode_index", "int64", (1,)), Feature("index", "int64", (1,)),
                 Feature("task_index", "int64", (1,)))
# Columns a shard holds that finalize does not add.
SHARD_AUTO = ("timestamp", "frame_index")


def nominal_features(contact_points: int) -> tuple[Feature, ...]:
    """The nominal trajectory's per-knot features, ``contact_points`` = C rows of padding."""
    c = int(contact_points)
    return (
        Feature("nominal.ee_pose", "float64", (7,), POSE_NAMES),
        Feature("nominal.command_pose", "float64", (7,), POSE_NAMES),
        Feature("nominal.command_twist", "float64", (6,), TWIST_NAMES),
        Feature("nominal.object_pose", "float64", (7,), POSE_NAMES),
        Feature("nominal.contact_points", "float32", (c, 3)),
        Feature("nominal.contact_mask", "float32", (c,)),
        Feature("nominal.wrenches", "float64", (3, 6), WRENCH_NAMES),
        Feature("nominal.goal", "float64", (7,), POSE_NAMES),
    )


# NominalTrajectory field of each nominal feature.
NOMINAL_FIELDS = {"nominal.ee_pose": "ee_poses", "nominal.command_pose": "command_poses",
                  "nominal.command_twist": "command_twists",
                  "nominal.object_pose": "object_poses",
                  "nominal.contact_points": "contact_points",
                  "nominal.contact_mask": "contact_mask", "nominal.wrenches": "wrenches"}


def rollout_features(obs_shapes: Mapping[str, tuple[int, ...]],
                     contact_points: int) -> tuple[Feature, ...]:
    """A rollout's per-step features: observation groups, action, outcome, nominal knot.

    Parameters
    ----------
    obs_shapes
        The env's observation keys (in order) and their shapes.
    contact_points
        C, the nominal's contact padding.
    """
    obs = tuple(Feature(f"observation.{k}", "float32", tuple(s)) for k, s in obs_shapes.items())
    return (*obs, Feature("action", "float32", (6,), TWIST_NAMES),
            Feature("next.reward", "float32", (1,)), Feature("next.done", "bool", (1,)),
            Feature("next.success", "bool", (1,)), Feature("info.k_star", "int64", (1,)),
            Feature("info.penetration_m", "float32", (1,)),
            *nominal_features(contact_points))


def frame_schema(features: tuple[Feature, ...], *, shard: bool = False) -> pa.Schema:
    """Arrow schema of the data files (``shard``: of one episode's shard, before finalize)."""
    auto = [f for f in AUTO_FEATURES if not shard or f.name in SHARD_AUTO]
    cols = [*features, *auto]
    return pa.schema([pa.field(f.name, f.arrow_type(), nullable=False) for f in cols])


CB_EPISODE_SCHEMA = pa.schema([
    pa.field("episode_index", pa.int64()),
    pa.field("seed", pa.int64()),
    pa.field("length", pa.int64()),
    pa.field("kind", pa.string()),
    pa.field("env_id", pa.string()),
    pa.field("env_version", pa.int64()),
    pa.field("split", pa.string()),
    pa.field("perturbation", pa.string()),
    pa.field("context", pa.string()),  # JSON of the true context c
    pa.field("context_hat", pa.string()),  # JSON of the observed context c-hat
    pa.field("context_key", pa.string()),  # SHA-256 of both: the bank's lookup key
    pa.field("planner_name", pa.string()),
    pa.field("planner_version", pa.string()),
    pa.field("planner_params", pa.string()),  # JSON
    pa.field("planner_status", pa.string()),
    pa.field("planner_iterations", pa.int64()),  # null when the planner does not iterate
    pa.field("planner_stats", pa.string()),  # JSON, run-independent figures only
    pa.field("rng_state", pa.string()),  # JSON of env.np_random's state at the end of reset
    pa.field("outcome", pa.string()),  # JSON (rollouts: success, return, ...) or null
    pa.field("final_observation", pa.list_(pa.float32())),  # rollouts: obs after the last step
])


def canonical_json(obj: Any) -> str:
    """Deterministic JSON: sorted keys, no spaces; Python's float repr round-trips exactly."""
    return json.dumps(to_jsonable(obj), sort_keys=True, separators=(",", ":"),
                      allow_nan=True)


def context_key(context: Any, context_hat: Any) -> str:
    """The bank lookup key of one reset: SHA-256 of the true and the observed context.

    Both are needed: Insert's nominal starts from the true context's
    end-effector pose, Pivot's only from c-hat. Same floats, same key.
    """
    text = canonical_json({"context": context, "context_hat": context_hat})
    return hashlib.sha256(text.encode()).hexdigest()


def env_version(env_id: str) -> int:
    """``contactbench/Insert-v0`` -> 0."""
    _, sep, v = env_id.rpartition("-v")
    if not sep or not v.isdigit():
        raise ValueError(f"env id must end in -v<N>; got {env_id!r}")
    return int(v)


__all__ = [
    "AUTO_FEATURES",
    "CB_EPISODE_SCHEMA",
    "KINDS",
    "MANIFEST_PATH",
    "SCHEMA_VERSION",
    "Feature",
    "canonical_json",
    "context_key",
    "env_version",
    "frame_schema",
    "nominal_features",
    "rollout_features",
    "to_jsonable",
]
