"""The errors of :mod:`contactbench.datasets`: bad input, and a damaged dataset.

:class:`DatasetError` (a ``ValueError``) is a path that is not a finished
contactbench dataset, or settings that do not fit it; its subclass
:class:`DatasetCorrupt` is a dataset with a missing, unreadable or changed
file. The dataset CLI prints either as one line (exit 2 for the first,
1 for the second, as ``verify`` exits 1 for a dataset with problems).
"""

from __future__ import annotations

import shlex
from pathlib import Path


class DatasetError(ValueError):
    """A path that is not a (finished) contactbench dataset; the message says what to do."""


class DatasetCorrupt(DatasetError):
    """A dataset file that is missing, unreadable or not the one the manifest recorded.

    The message is one line: the folder, the file (relative to the folder)
    and what is wrong with it, then the ``contactbench dataset verify``
    command that lists every problem.

    Parameters
    ----------
    root
        The dataset folder.
    rel
        The damaged file, relative to ``root`` (as ``verify`` names it).
    problem
        What is wrong with it, e.g. ``"is missing (listed in the manifest)"``.

    Attributes
    ----------
    root : Path
        The dataset folder.
    rel : str
        The damaged file relative to ``root``.
    path : Path
        The damaged file, ``root / rel``.
    problem : str
        What is wrong with it.
    """

    def __init__(self, root: str | Path, rel: str, problem: str) -> None:
        self.root = Path(root)
        self.rel = rel
        self.path = self.root / rel
        self.problem = problem
        super().__init__(
            f"{root}: {rel} {problem}. The dataset is damaged: run `contactbench dataset "
            f"verify {shlex.quote(str(root))}` to list every problem, then restore the folder "
            "from a copy or generate it again into a new --out")

    def __reduce__(self):  # the three arguments, not the message, rebuild it
        return type(self), (self.root, self.rel, self.problem)


def why(exc: BaseException, root: Path) -> str:
    """``exc`` as one short line without the dataset folder's path in it."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    for prefix in {str(root.resolve()), str(root)}:
        text = text.replace(prefix + "/", "")
    return text[:200]


__all__ = ["DatasetCorrupt", "DatasetError", "why"]
