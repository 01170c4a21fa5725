"""The CLI's one error helper: one line on stderr, the exit code, brackets kept as text."""

from __future__ import annotations

import pytest
import typer

from contactbench.console import fail


def test_fail_prints_one_line_and_exits(capsys):
    with pytest.raises(typer.Exit) as exc:
        fail("objects must be a subset of ('peg',); got [bold]")
    assert exc.value.exit_code == 2
    err = capsys.readouterr().err
    assert err.strip() == "error: objects must be a subset of ('peg',); got [bold]"
    with pytest.raises(typer.Exit) as exc:
        fail("bad", code=1)
    assert exc.value.exit_code == 1
