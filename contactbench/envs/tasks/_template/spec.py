"""The template family's specs: every field a family declares (see TaskSpec).

``SPEC`` is the one-arm push (a twist and a gripper command); ``BIMANUAL_SPEC``
the same push with two arms, which is all a two-arm family changes in its
spec: ``robot``, ``ActionLayout(arms=2)`` and the features of the two-arm
robot (18 joints, two end effectors).
"""

from __future__ import annotations

from contactbench.envs.spec import ActionLayout, ProtocolSpec, TaskSpec, table_7_1_features

SIZES = ("small", "large")  # cube edge 4 cm or 5 cm; the bimanual box 28 cm or 32 cm wide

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

BIMANUAL_SPEC = TaskSpec(
    family="_template",
    variant_kwarg="sizes",
    variants=SIZES,
    robot="bimanual_panda",
    # One twist per arm, left arm first; the fingers stay closed.
    action=ActionLayout(arms=2, gripper=False),
    features=table_7_1_features(dof=18, arms=2),
    planner="straight-line-push",
    protocol=ProtocolSpec(episodes_per_condition=10, smoke_kwargs={"sizes": ("small",)}),
)

__all__ = ["BIMANUAL_SPEC", "SIZES", "SPEC"]
