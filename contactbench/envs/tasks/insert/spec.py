"""The Insert-v0 family's spec (see :class:`contactbench.envs.spec.TaskSpec`)."""

from __future__ import annotations

from contactbench.envs.spec import (
    ActionLayout,
    CurriculumSpec,
    ProtocolSpec,
    TaskSpec,
    TrainSpec,
    table_7_1_features,
)
from contactbench.geometry.assets import INDUSTREAL

GEOMETRIES = tuple(INDUSTREAL)  # round_8 ... rect_16
PANDA_DOF = 9  # 7 arm joints and 2 fingers

SPEC = TaskSpec(
    family="insert",
    variant_kwarg="geometries",
    variants=GEOMETRIES,
    robot="panda",
    action=ActionLayout(arms=1, gripper=False),
    features=table_7_1_features(PANDA_DOF),
    planner="scripted-insertion",
    train=TrainSpec(
        # Gaussian noise on the open-loop residual (Insert narrow, 12 episodes,
        # benchmarks/results/insert_residual_noise.json): std 0 -> 6/12 inserted,
        # 0.05 -> 3/12, 0.1 -> 1/12. At std 0.05 -> 0.1 the first 25 iterations of
        # cpu-small RRL inserted 1 of 20 training episodes; at 0.01 -> 0.02, 11 of 20
        # (the open loop's rate; runs in BENCHMARKS.md).
        init_std=0.01, max_std=0.02,
        # Section 7.4.2's curriculum (after Tang and Lin et al.): the level is the
        # deepest start inside the hole, m; each episode draws U[-0.01, level].
        curriculum=CurriculumSpec(low=-0.01, start=0.01, harder=-0.005, easier=0.003)),
    protocol=ProtocolSpec(episodes_per_condition=50, smoke_kwargs={"geometries": ("rect_12",)},
                          reproduce=("7.7", "7.8")),
    assets=tuple(f"{part}_{g}" for g in GEOMETRIES for part in ("peg", "socket")),
)

__all__ = ["GEOMETRIES", "SPEC"]
