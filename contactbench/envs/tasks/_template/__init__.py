"""A minimal task family to copy from: push a cube along the table to a goal.

Not registered with the shipped envs; ``register_template()`` adds it under
the test-only id :data:`TEMPLATE_ID`, where the registry harness checks it
like every shipped id. Copy this folder to ``envs/tasks/<family>/``, then
follow README's "Adding a task family".
"""

from contactbench.envs.registry import EnvEntry, register
from contactbench.envs.tasks._template.spec import SPEC

TEMPLATE_ID = "contactbench-test/PushCube-v0"
TEMPLATE_ENTRY = EnvEntry(
    TEMPLATE_ID, "contactbench.envs.tasks._template.env:PushCubeEnv",
    "contactbench.envs.tasks._template.spec:SPEC", 100,
    "Push a 4 cm cube 8 cm along the table with the closed fingertip; straight-line nominal")


def register_template() -> str:
    """Register the template under :data:`TEMPLATE_ID` (idempotent); returns the id."""
    register(TEMPLATE_ENTRY)
    return TEMPLATE_ID


__all__ = ["SPEC", "TEMPLATE_ENTRY", "TEMPLATE_ID", "register_template"]
