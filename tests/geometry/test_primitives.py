"""Closed-form primitive SDFs and the one-pass mean outside distance."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from contactbench.geometry.primitives import box_sdf, cylinder_sdf, mean_outside_distance


def _transform(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.eye(4)
    t[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    t[:3, 3] = rng.normal(0, 0.01, 3)
    return t


def test_box_and_cylinder_sdf_known_values():
    pts = np.array([[0.0, 0.0, 0.0], [0.02, 0.0, 0.0], [0.0, 0.0, 0.03], [0.02, 0.02, 0.0]])
    box = box_sdf(pts, (0.02, 0.02, 0.04))
    assert np.allclose(box, [-0.01, 0.01, 0.01, np.hypot(0.01, 0.01)])
    cyl = cylinder_sdf(pts, 0.01, 0.04)
    assert np.allclose(cyl, [-0.01, 0.01, 0.01, np.hypot(0.02, 0.02) - 0.01])


@pytest.mark.parametrize("kind,size", [("box", (0.016, 0.016, 0.05)), ("cylinder", (0.008, 0.05))])
def test_mean_outside_distance_matches_the_vectorised_sdf(kind, size):
    pts = np.random.default_rng(1).normal(0, 0.02, (500, 3))
    for seed in range(3):
        t = _transform(seed)
        moved = pts @ t[:3, :3].T + t[:3, 3]
        sdf = box_sdf(moved, size) if kind == "box" else cylinder_sdf(moved, *size)
        want = np.maximum(sdf, 0.0).mean()
        assert mean_outside_distance(pts, t, kind, size) == pytest.approx(want, rel=1e-12)


def test_mean_outside_distance_rejects_bad_input():
    with pytest.raises(ValueError, match="kind"):
        mean_outside_distance(np.zeros((2, 3)), np.eye(4), "sphere", (1.0,))
    with pytest.raises(ValueError, match=r"\(4, 4\)"):
        mean_outside_distance(np.zeros((2, 3)), np.eye(3), "box", (1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="NaN"):
        mean_outside_distance(np.full((2, 3), np.nan), np.eye(4), "box", (1.0, 1.0, 1.0))
