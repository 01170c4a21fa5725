"""The pivoting family: ``contactbench/Pivot-v0`` (thesis chapters 4 and 7).

``spec`` (the family's TaskSpec), ``context`` (Tables 7.4 / 7.5), ``scene``
(bodies, object models, the STOCS plan cache), ``nominal`` (plan -> robot),
``env`` (the task hooks).
"""

from contactbench.envs.tasks.pivot.context import DISTRIBUTIONS, PivotContext, PivotDistributions
from contactbench.envs.tasks.pivot.env import PivotEnv
from contactbench.envs.tasks.pivot.nominal import hold_nominal, nominal_from_plan
from contactbench.envs.tasks.pivot.scene import TIME_SCALE, cached_plan, pusher_frame
from contactbench.envs.tasks.pivot.spec import OBJECTS, SPEC

__all__ = [
           "DISTRIBUTIONS",
           "OBJECTS",
           "SPEC",
           "TIME_SCALE",
           "PivotContext",
           "PivotDistributions",
           "PivotEnv",
           "cached_plan",
           "hold_nominal",
           "nominal_from_plan",
           "pusher_frame",
]
