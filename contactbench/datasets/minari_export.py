"""``contactbench dataset export-minari``: a rollout dataset as a Minari dataset.

Minari (an optional extra: ``pip install 'contactbench[minari]'``) stores
episodes as (T + 1) observations, T actions, rewards, terminations and
truncations; the (T + 1)-th observation is the rollout's final
observation, which contactbench keeps per episode for this. A nominal
bank has no actions or rewards, so only rollouts export.
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from contactbench.datasets.errors import DatasetError
from contactbench.datasets.reader import load


def _require_minari():
    try:
        import minari
    except ImportError:
        raise DatasetError("export-minari needs Minari: pip install 'contactbench[minari]' "
                           "(or pip install minari)") from None
    return minari


def export_minari(path: str | Path, dataset_id: str, *, root: str | Path | None = None,
                  overwrite: bool = False) -> Path:
    """Write the rollout dataset at ``path`` as the Minari dataset ``dataset_id``.

    Parameters
    ----------
    path
        A rollout dataset (``contactbench dataset generate ... --policy P``).
    dataset_id
        Minari's id, ``namespace/name-v0`` style (e.g. ``contactbench/insert-open-loop-v0``).
    root
        Minari's datasets folder (sets ``MINARI_DATASETS_PATH``); default Minari's own.
    overwrite
        Replace an existing local Minari dataset of that id.

    Returns
    -------
    Path
        The Minari dataset folder; ``minari.load_dataset(dataset_id)`` reads it.

    Raises
    ------
    DatasetCorrupt
        When a file of the rollout dataset is damaged; every episode is read (and its data
        file hashed) before an existing Minari dataset is replaced, so nothing is lost.
    DatasetError
        When ``path`` is not a rollout dataset, or ``dataset_id`` exists without ``overwrite``.
    """
    minari = _require_minari()
    if root is not None:
        os.environ["MINARI_DATASETS_PATH"] = str(Path(root).resolve())
    ds = load(path)
    info = ds.info
    if info.kind != "rollout":
        raise DatasetError(f"{info.root} is a nominal bank (no actions or rewards); "
                           "export-minari takes a rollout dataset, generated with --policy")
    policy = info.generation.get("policy") or {}
    kwargs: dict[str, Any] = {"split": info.split, "perturbation": info.perturbation,
                              "obs_features": policy.get("obs_features", "pcip"),
                              "action_mode": policy.get("action_mode", "residual"),
                              **info.env_kwargs}
    spec = dataclasses.replace(gym.spec(info.env_id), kwargs=kwargs)
    from minari.data_collector import EpisodeBuffer
    from minari.storage import get_dataset_path

    existing = get_dataset_path(dataset_id)
    if existing.exists() and not overwrite:
        raise DatasetError(f"a Minari dataset {dataset_id!r} exists at {existing}; pass "
                           "--overwrite or another --dataset-id")
    obs_keys = [k for k in info.features if k.startswith("observation.")]
    shapes = [info.features[k].shape for k in obs_keys]
    sizes = [int(np.prod(s)) for s in shapes]
    buffers = []
    for ep in ds:
        fr = ep.frames
        final = np.split(ep.final_observation, np.cumsum(sizes)[:-1])
        obs = {k.removeprefix("observation."): np.concatenate(
            [fr[k], f.reshape(1, *s)]).astype(np.float32)
            for k, f, s in zip(obs_keys, final, shapes, strict=True)}
        done = fr["next.done"].astype(bool)
        buffers.append(EpisodeBuffer(
            id=ep.index, seed=ep.seed, observations=obs,
            actions=fr["action"].astype(np.float32), rewards=fr["next.reward"].tolist(),
            # contactbench episodes end only at the time limit: truncated, never terminated.
            terminations=[False] * ep.length, truncations=done.tolist()))
    if existing.exists():  # only now that every episode has been read
        minari.delete_dataset(dataset_id)
    with warnings.catch_warnings():
        # Minari nags about unset author / permalink / eval env, which are optional.
        warnings.simplefilter("ignore", UserWarning)
        minari.create_dataset_from_buffers(
            dataset_id=dataset_id, buffer=buffers, env=spec,
            algorithm_name=str(policy.get("name", "policy")), author="contactbench",
            description=f"contactbench {info.env_id} rollouts ({info.split}, "
                        f"{info.perturbation}) exported from {info.root}",
            data_format="arrow")
    return get_dataset_path(dataset_id)


__all__ = ["export_minari"]
