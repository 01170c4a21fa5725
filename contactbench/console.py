"""The command line's one console and error helper, shared by every subcommand."""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import NoReturn

import typer
from rich.console import Console
from rich.markup import escape


def make_console(width: int = 120) -> Console:
    """Standard output: the terminal's width, or ``width`` columns when piped (logs, tests)."""
    return Console(width=None if Console().is_terminal else width)


def fail(message: str, code: int = 2) -> NoReturn:
    """Bad input: one clear line on stderr and exit ``code`` (2), no traceback.

    The message is printed as text: brackets in it (``got [1]``) are not markup.
    """
    Console(stderr=True).print(f"[red]error:[/red] {escape(message)}", highlight=False,
                               soft_wrap=True)
    raise typer.Exit(code)


# The optional extras (pyproject.toml) and the top-level modules each brings.
EXTRAS: dict[str, tuple[str, ...]] = {
    "train": ("torch", "rsl_rl", "tensordict"),
    "server": ("fastapi", "starlette", "uvicorn", "jinja2", "multipart"),
}


@contextmanager
def requires_extra(extra: str) -> Iterator[None]:
    """Turn a missing module of ``extra`` into one line saying what to install."""
    try:
        yield
    except ModuleNotFoundError as exc:
        if (exc.name or "").split(".")[0] not in EXTRAS[extra]:
            raise
        fail(f"this command needs contactbench's {extra!r} extra ({exc.name} is not "
             f"installed); pip install 'contactbench[{extra}]'")


__all__ = ["EXTRAS", "fail", "make_console", "requires_extra"]


# Exit codes of the batch commands (reproduce stocs, bench stocs-suite; see their help).
EXIT_TASK_FAILED = 3  # the batch ran, but a task could not be built or planned
EXIT_INTERRUPTED = 130  # Ctrl-C: the rows done so far were written


def write_json(console: Console, path: Path | None, payload, quiet: bool = False) -> None:
    """Write ``payload`` to ``path`` (if given) whole: a reader never sees half a file."""
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(json.dumps(payload, indent=2))
        tmp.replace(path)
        if not quiet:
            console.print(f"wrote {path}")
