"""Fixtures of the planner tests."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from contactbench.geometry import build_sdf


@pytest.fixture(scope="session")
def floor_sdf():
    """The floor z = 0 (the top of a 0.6 m slab), 5 mm cells, over |x|, |y| < 0.2 m."""
    slab = trimesh.creation.box(extents=[0.6, 0.6, 0.1])
    slab.apply_translation([0, 0, -0.05])
    return build_sdf(slab, 5e-3, bounds=np.array([[-0.2, -0.2, -0.04], [0.2, 0.2, 0.12]]),
                     cache=False)
