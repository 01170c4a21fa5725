"""IPCC: stable grasps by infinite programming with complementarity constraints (thesis ch. 3).

A grasp is a robot configuration q and a force field z on the object's
surface cloud Y (eq. 3.2): no cloud point inside a robot link (g >= 0),
forces only where the robot touches (g z = 0, on the normal force only),
inside friction pyramids, and balancing the object's weight. Alg. 3.1 solves
it with the exchange method of :mod:`contactbench.planners.sip`: an oracle
(:mod:`.oracle`: MVO, LSO, GSO) adds index points, the MPCC Q_k over them
(:mod:`.nlp`, eq. 3.3; CasADi + IPOPT, derived once per slot count) gives a
step, a line search on the l1 merit of eq. 3.5 with the penalty of eq. 3.6
takes it, and points whose force and distance say they are idle are deleted
(Alg. 3.1 l. 6). :func:`plan` ends with the independent check of
:mod:`.check` on the whole cloud.
"""

from contactbench.planners.ipcc.check import IpccCheckReport, check_grasp
from contactbench.planners.ipcc.nlp import IpccNLP
from contactbench.planners.ipcc.oracle import IpccOracle
from contactbench.planners.ipcc.planner import plan
from contactbench.planners.ipcc.problem import (
    GRAVITY,
    ORACLES,
    IpccCheckTolerances,
    IpccConfig,
    IpccGrasp,
    IpccProblem,
)

__all__ = ["GRAVITY", "ORACLES", "IpccCheckReport", "IpccCheckTolerances", "IpccConfig",
           "IpccGrasp", "IpccNLP", "IpccOracle", "IpccProblem", "check_grasp", "plan"]
