"""The Pivot-v0 family's spec (see :class:`contactbench.envs.spec.TaskSpec`)."""

from __future__ import annotations

from contactbench.envs.spec import (
    ActionLayout,
    ProtocolSpec,
    TaskSpec,
    TrainSpec,
    table_7_1_features,
)

OBJECTS = ("peg", "box", "bottle")
PANDA_DOF = 9  # 7 arm joints and 2 fingers

SPEC = TaskSpec(
    family="pivot",
    variant_kwarg="objects",
    variants=OBJECTS,
    robot="panda",
    action=ActionLayout(arms=1, gripper=False),
    features=table_7_1_features(PANDA_DOF),
    planner="stocs-pivot-2d",
    train=TrainSpec(entropy_coef=0.0),  # Table 7.6: Pivot uses no entropy bonus
    protocol=ProtocolSpec(episodes_per_condition=50, smoke_kwargs={"objects": ("peg",)},
                          reproduce=("7.7", "7.8")),
    assets=("peg_rect_16", "bottle"),  # and a 6 x 10 x 20 cm box built by planners.pivot
)

__all__ = ["OBJECTS", "SPEC"]
