"""The template family's spec: every field a family declares (see TaskSpec)."""

from __future__ import annotations

from contactbench.envs.spec import ActionLayout, ProtocolSpec, TaskSpec, table_7_1_features

SIZES = ("small", "large")  # cube edge 4 cm or 5 cm

SPEC = TaskSpec(
    family="_template",
    variant_kwarg="sizes",
    variants=SIZES,
    robot="panda",
    # A gripper command as well as the twist, to show (and test) that layout.
    action=ActionLayout(arms=1, gripper=True),
    features=table_7_1_features(dof=9),
    planner="straight-line-push",
    protocol=ProtocolSpec(episodes_per_condition=10, smoke_kwargs={"sizes": ("small",)}),
)

__all__ = ["SIZES", "SPEC"]
