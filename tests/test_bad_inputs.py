"""Every public entry point answers bad input with one clear error; the README shows them."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.bad_inputs import CASES, Case, Outcome, judge, readme_table, scratch, table

README = Path(__file__).resolve().parent.parent / "README.md"


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory) -> dict[int, Outcome]:
    import os

    d = tmp_path_factory.mktemp("bad-inputs")
    scratch(d)
    cwd = os.getcwd()
    os.chdir(d)
    try:
        got = {i: c.run() for i, c in enumerate(CASES)}
        made = sorted(p.name for p in d.iterdir())
    finally:
        os.chdir(cwd)
    # Bad input writes nothing (lb.db: the store a --db command opens is created).
    assert set(made) <= {"bad.json", "tasks.yaml", "lb.db"}, made
    return got


@pytest.mark.parametrize("i", range(len(CASES)), ids=[f"{c.entry} {c.bad}" for c in CASES])
def test_bad_input_gets_one_clear_error(outcomes, i):
    case: Case = CASES[i]
    why = judge(case, outcomes[i])
    assert why is None, f"{case.entry} {case.bad}: {why}: {outcomes[i]}"


def test_judge_rejects_a_traceback_a_silent_pass_and_a_vague_message():
    case = CASES[0]
    assert judge(case, Outcome("exit 1", case.expect, traceback=True)) == "a traceback"
    assert judge(case, Outcome("no error", "")) == "no error"
    assert judge(case, Outcome("KeyError", case.expect)).startswith("KeyError")
    assert judge(case, Outcome("exit 1", case.expect)).startswith("exit 1")
    assert judge(case, Outcome("ValueError", "bad")).startswith("the message lacks")
    assert judge(case, Outcome("ValueError", f"x {case.expect} y")) is None


def test_the_readme_table_is_what_the_cases_get(outcomes):
    want = table([(c, outcomes[i]) for i, c in enumerate(CASES)])
    assert readme_table(README.read_text()) == want, (
        "README's bad-input table is out of date: run "
        "`.venv/bin/python benchmarks/bad_inputs.py --readme`")
