"""The command line's one console and error helper, shared by every subcommand."""

from __future__ import annotations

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


__all__ = ["fail", "make_console"]
