"""Datasets: planner-generated nominal banks and policy rollouts in the LeRobot v3.0 layout.

``load(path)`` reads one; ``generate(GenerateSpec(...), out)`` writes one
(``contactbench dataset generate``); ``verify(path)`` checks one; envs draw
their nominals from a bank with ``nominal="bank:PATH"`` (or a named default
bank, ``"bank:default"``). The layout is described in :mod:`.schema`. A
damaged dataset raises :class:`DatasetCorrupt` (a :class:`DatasetError`,
itself a ``ValueError``) naming the file; see :mod:`.reader` for what is
checked when.
"""

from contactbench.datasets.errors import DatasetCorrupt, DatasetError
from contactbench.datasets.generate import GenerateResult, GenerateSpec, generate
from contactbench.datasets.reader import Dataset, DatasetInfo, Episode, load
from contactbench.datasets.record import PlannerRecord
from contactbench.datasets.verify import summary, verify

__all__ = ["Dataset", "DatasetCorrupt", "DatasetError", "DatasetInfo", "Episode",
           "GenerateResult", "GenerateSpec", "PlannerRecord", "generate", "load", "summary",
           "verify"]
