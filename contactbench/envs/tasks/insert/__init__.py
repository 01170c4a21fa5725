"""The insertion family: ``contactbench/Insert-v0`` (thesis chapter 7).

``spec`` (the family's TaskSpec), ``context`` (Tables 7.4 / 7.5), ``scene``
(bodies and the grasp), ``env`` (the task hooks).
"""

from contactbench.envs.tasks.insert.context import DISTRIBUTIONS, InsertContext, InsertDistributions
from contactbench.envs.tasks.insert.env import SDF_EPS, InsertEnv
from contactbench.envs.tasks.insert.scene import peg_sdf
from contactbench.envs.tasks.insert.spec import GEOMETRIES, SPEC

__all__ = ["DISTRIBUTIONS", "GEOMETRIES", "SDF_EPS", "SPEC", "InsertContext",
           "InsertDistributions", "InsertEnv", "peg_sdf"]
