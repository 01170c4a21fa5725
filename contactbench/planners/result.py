"""What every planner returns: a status, a trajectory and statistics (never an exception)."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

T = TypeVar("T")


class PlanStatus(str, enum.Enum):
    """Outcome of a planner call: a planner that fails returns a status, it does not raise."""

    SUCCESS = "SUCCESS"
    INFEASIBLE = "INFEASIBLE"
    NOT_CONVERGED = "NOT_CONVERGED"
    TIMEOUT = "TIMEOUT"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class PlanResult(Generic[T]):
    """A planner's answer.

    Attributes
    ----------
    status
        SUCCESS only when the planner's independent check passed.
    trajectory
        The planner's trajectory type (``None`` when nothing usable was found).
    stats
        Figures of the run (time, iterations, ...), flat and JSON-friendly.
    diagnostics
        Human-readable reasons, e.g. which check failed and by how much.
    """

    status: PlanStatus
    trajectory: T | None
    stats: dict[str, Any] = field(default_factory=dict)
    diagnostics: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.status is PlanStatus.SUCCESS
