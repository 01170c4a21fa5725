"""Insert-v0 and Pivot-v0 still behave as when the golden rollouts were recorded.

The tolerance lets CPU rounding through (a 1e-12 nudge of every action moved
Insert's rollouts by at most 3e-9, measured) but no behaviour change; the
bit-exact comparison on one machine is ``python -m tests.envs.golden.rollouts --check``.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.envs.golden.rollouts import ADDED_KEYS, CASES, Case, load, rollout

ATOL, RTOL = 1e-6, 1e-6


def _differences(want: dict[str, np.ndarray], got: dict[str, np.ndarray], case: Case
                 ) -> list[str]:
    out = []
    for key in sorted(set(want) | (set(got) - ADDED_KEYS)):
        if key == "obs_sha":
            continue  # bit-exact only; see the module docstring
        if key not in want or key not in got:
            out.append(f"{key}: only in {'golden' if key in want else 'this run'}")
            continue
        a, b = want[key], got[key]
        if a.shape != b.shape:
            out.append(f"{key}: shape {a.shape} -> {b.shape}")
            continue
        if case.tolerance_steps is not None and (key.startswith("info.") or key == "reward"):
            a, b = a[: case.tolerance_steps + 1], b[: case.tolerance_steps + 1]
        elif case.tolerance_steps is not None and key.startswith("obs."):
            a, b = a[:1], b[:1]  # the reset observation (the kept ones lie past the contact)
        if a.dtype.kind in "fc":
            if not np.allclose(a, b, atol=ATOL, rtol=RTOL, equal_nan=True):
                worst = float(np.nanmax(np.abs(a.astype(float) - b.astype(float))))
                out.append(f"{key}: max |diff| {worst:.3g}")
        elif not np.array_equal(a, b):
            out.append(f"{key}: {a!r} -> {b!r}")
    return out


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_golden_rollout(case):
    assert not _differences(load(case), rollout(case), case)


def test_the_comparison_catches_a_small_behaviour_change():
    case = CASES[0]
    want = load(case)
    got = {k: v.copy() for k, v in want.items()}
    got["info.tip_height_m"][50] += 1e-5  # 10 um: far above rounding, far below a bug's size
    diffs = _differences(want, got, case)
    assert len(diffs) == 1 and diffs[0].startswith("info.tip_height_m: max |diff| 1e-05")
