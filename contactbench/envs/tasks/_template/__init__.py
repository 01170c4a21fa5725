"""Minimal task families to copy from: push a cube (one arm) or a wide box (two arms).

Not registered with the shipped envs; ``register_template()`` adds the
one-arm push under the test-only id :data:`TEMPLATE_ID` and
``register_bimanual_template()`` the two-arm push under
:data:`BIMANUAL_TEMPLATE_ID`, where the registry harness checks them like
every shipped id. Copy this folder to ``envs/tasks/<family>/``, then follow
README's "Adding a task family".
"""

from contactbench.envs.registry import EnvEntry, register
from contactbench.envs.tasks._template.spec import BIMANUAL_SPEC, SPEC

TEMPLATE_ID = "contactbench-test/PushCube-v0"
TEMPLATE_ENTRY = EnvEntry(
    TEMPLATE_ID, "contactbench.envs.tasks._template.env:PushCubeEnv",
    "contactbench.envs.tasks._template.spec:SPEC", 100,
    "Push a 4 cm cube 8 cm along the table with the closed fingertip; straight-line nominal")

BIMANUAL_TEMPLATE_ID = "contactbench-test/BiPushBox-v0"
BIMANUAL_TEMPLATE_ENTRY = EnvEntry(
    BIMANUAL_TEMPLATE_ID, "contactbench.envs.tasks._template.env:BiPushBoxEnv",
    "contactbench.envs.tasks._template.spec:BIMANUAL_SPEC", 100,
    "Push a 28 cm box 8 cm along the table with two arms' closed fingertips; straight-line "
    "nominals")


def register_template() -> str:
    """Register the one-arm template under :data:`TEMPLATE_ID` (idempotent); returns the id."""
    register(TEMPLATE_ENTRY)
    return TEMPLATE_ID


def register_bimanual_template() -> str:
    """Register the two-arm template under :data:`BIMANUAL_TEMPLATE_ID` (idempotent); the id."""
    register(BIMANUAL_TEMPLATE_ENTRY)
    return BIMANUAL_TEMPLATE_ID


__all__ = ["BIMANUAL_SPEC", "BIMANUAL_TEMPLATE_ENTRY", "BIMANUAL_TEMPLATE_ID", "SPEC",
           "TEMPLATE_ENTRY", "TEMPLATE_ID", "register_bimanual_template", "register_template"]
