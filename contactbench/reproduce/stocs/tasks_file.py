"""Reading a STOCS tasks file: versions, the typed loader, and selecting tasks.

A file is a top-level ``tasks:`` list and ``version:``
(:data:`~contactbench.reproduce.stocs.tasks.TASKS_FILE_VERSION`; a file without
it is read as version 1, whose ``start_tol`` / ``goal_tol`` become
``relaxation``); each task is one :class:`~contactbench.reproduce.stocs.tasks.StocsTask`.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from contactbench.reproduce.stocs.tasks import (
    DEFAULT_TASKS_FILE,
    TABLES,
    USER_TABLE,
    StocsTask,
)
from contactbench.typed import load_dataclass


@dataclass(frozen=True)
class _TasksFile:
    tasks: tuple[Any, ...]  # each loaded on its own, so its errors name the task
    version: Literal[1, 2] = 1  # no version: a file written before versions were


_V1_RELAXATION = {"start_tol": "start", "goal_tol": "goal"}


def _upgrade_task(raw: Any, version: int, where: str) -> Any:
    """A task of a ``version`` file as a version 2 mapping (the v1 names moved)."""
    if not isinstance(raw, Mapping):
        return raw  # the typed loader says what is wrong with it
    old = [k for k in _V1_RELAXATION if k in raw]
    if not old:
        return raw
    if version >= 2:
        given = ", ".join(f"{_V1_RELAXATION[k]}: {raw[k]!r}" for k in old)
        raise ValueError(f"{where}, field {old[0]!r}: a version 1 name; version 2 writes "
                         f"relaxation: {{{given}}} (or declare version: 1)")
    if "relaxation" in raw:
        raise ValueError(f"{where}, field {old[0]!r}: give the tolerances once, as "
                         f"relaxation: {{start: ..., goal: ...}} or as start_tol / goal_tol")
    task = {k: v for k, v in raw.items() if k not in _V1_RELAXATION}
    task["relaxation"] = {_V1_RELAXATION[k]: raw[k] for k in old}
    return task


_SELECTORS = ("all", *TABLES, USER_TABLE)


def load_tasks(path: str | Path | None = None) -> list[StocsTask]:
    """Read and validate a tasks file (default: the shipped ``stocs_tasks.yaml``).

    Parameters
    ----------
    path
        YAML file with a top-level ``tasks:`` list and ``version:`` (2; a file
        without it is read as version 1). README.md, "STOCS tasks file",
        documents the schema.

    Returns
    -------
    list of StocsTask
        In file order.

    Raises
    ------
    ValueError
        Missing or unreadable file, YAML syntax error, or a malformed task;
        the message names the file, the task and the field, e.g. ``tasks file
        stocs_tasks.yaml, task 'plane_box_push', field 'mu_env': expected a
        number >= 0; got 'abc'``.
    """
    import yaml

    p = Path(path) if path is not None else DEFAULT_TASKS_FILE
    where = f"tasks file {p.name if path is None else str(path)}"
    if not p.is_file():
        raise ValueError(f"{where} does not exist; pass the path of a YAML file with a "
                         "'tasks:' list (default: the shipped stocs_tasks.yaml)")
    try:
        data = yaml.safe_load(p.read_text())
    except (yaml.YAMLError, OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{where} is not valid YAML: {exc}") from None
    tasks: list[StocsTask] = []
    seen: dict[str, int] = {}
    tasks_file = load_dataclass(_TasksFile, data, where=where)
    for i, raw in enumerate(tasks_file.tasks):
        name = raw.get("name") if isinstance(raw, Mapping) else None
        label = repr(name) if isinstance(name, str) and name.strip() else f"#{i + 1}"
        at = f"{where}, task {label}"
        task = load_dataclass(StocsTask, _upgrade_task(raw, tasks_file.version, at), where=at)
        if task.name in _SELECTORS:
            raise ValueError(f"{at}, field 'name': expected a name other than "
                             f"{', '.join(_SELECTORS)} (they select groups of tasks); got "
                             f"{task.name!r}")
        if task.name in seen:
            raise ValueError(f"{where}, task {label}, field 'name': expected a name no other "
                             f"task has; got {task.name!r}, also task #{seen[task.name] + 1}")
        seen[task.name] = i
        tasks.append(task)
    return tasks


def select_tasks(tasks: Sequence[StocsTask], names: str | Sequence[str] | None
                 ) -> list[StocsTask]:
    """The tasks named in ``names`` (comma-separated string or list), in that order.

    ``None`` or ``"all"`` selects every task; ``"4.1"`` / ``"4.2"`` one table;
    ``"user"`` the tasks of no table.
    """
    if names is None:
        return list(tasks)
    items = [n.strip() for n in (names.split(",") if isinstance(names, str) else names)]
    items = [n for n in items if n]
    by_name = {t.name: t for t in tasks}
    out: list[StocsTask] = []
    for n in items:
        if n == "all":
            out += list(tasks)
        elif n in TABLES:
            out += [t for t in tasks if t.table == n]
        elif n == USER_TABLE:
            out += [t for t in tasks if t.is_user_task]
        elif n in by_name:
            out.append(by_name[n])
        else:
            close = difflib.get_close_matches(n, list(by_name), n=3)
            hint = f" (did you mean {', '.join(map(repr, close))}?)" if close else ""
            if n.endswith((".yaml", ".yml", ".json")):
                hint = " (a tasks file is passed with --tasks-file)"
            raise ValueError(f"unknown task {n!r}{hint}; pass names from: "
                             f"{', '.join(by_name)} (or 'all', '4.1', '4.2', "
                             f"'{USER_TABLE}')")
    if not out:
        raise ValueError("no tasks selected; pass at least one task name")
    return list(dict.fromkeys(out))  # drop repeats, keep order
