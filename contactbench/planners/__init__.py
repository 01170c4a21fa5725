"""Planners on dense point clouds and SDFs (thesis ch. 2-5).

Pure: a planner takes a problem and returns a :class:`PlanResult`; it never
steps an environment and never raises for a planning failure.
"""

from contactbench.planners.result import PlanResult, PlanStatus

__all__ = ["PlanResult", "PlanStatus"]
