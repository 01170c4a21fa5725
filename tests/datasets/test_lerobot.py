"""LeRobot reads a generated dataset, frame for frame (skipped when lerobot is absent).

``make test-lerobot`` runs it in a separate virtual environment with lerobot
installed (lerobot pins torch < 2.11, so it never goes into the main one).
"""

from __future__ import annotations

import os
import tempfile

import numpy as np
import pytest

# Offline, and HF's dataset cache out of the user's home (set before lerobot imports datasets).
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_CACHE", tempfile.mkdtemp(prefix="cb-hf-"))
lerobot_dataset = pytest.importorskip("lerobot.datasets.lerobot_dataset")

from contactbench.datasets import load  # noqa: E402
from contactbench.datasets.generate import GenerateSpec, generate  # noqa: E402

KWARGS = {"geometries": ["rect_12"]}


@pytest.mark.parametrize("policy", [None, "open-loop"], ids=["bank", "rollout"])
def test_lerobot_loads_the_same_frames(tmp_path, policy) -> None:
    root = tmp_path / "ds"
    generate(GenerateSpec("contactbench/Insert-v0", episodes=2, policy=policy,
                          env_kwargs=KWARGS), root, progress=False)
    ours = load(root)
    lr = lerobot_dataset.LeRobotDataset("contactbench/insert-test", root=root)
    assert lr.num_episodes == len(ours) and lr.num_frames == ours.info.total_frames
    assert lr.fps == ours.info.fps
    i = 0
    for ep in ours:
        frames = ep.frames
        for t in (0, ep.length // 2, ep.length - 1):
            item = lr[i + t]
            assert int(item["episode_index"]) == ep.index and int(item["frame_index"]) == t
            assert int(item["index"]) == i + t
            assert item["task"] == f"contactbench/Insert-v0 {ours.info.kind}"
            for name in ours.info.features:
                got = item[name].numpy().reshape(-1)
                want = np.asarray(frames[name][t]).reshape(-1)
                # LeRobot hands every float out as float32.
                np.testing.assert_array_equal(got, want.astype(got.dtype), err_msg=name)
        i += ep.length
    assert "nominal.contact_points" in lr.meta.stats
