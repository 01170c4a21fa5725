"""Bad input at every public entry point, and what the user is told.

Shared by ``tests/test_bad_inputs.py`` (every case gives one clear error, and
the README's table is the one these cases produce) and
``benchmarks/bad_inputs.py`` (which writes that table into the README).
Each :class:`Case` feeds one bad value to one entry point, run in a scratch
folder (:func:`scratch`) so that paths in messages are the relative names
below; :func:`judge` says whether what came back is a clear error.
"""

from __future__ import annotations

import re
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
from typer.testing import CliRunner

import contactbench  # noqa: F401  (registers the envs)

INSERT = "contactbench/Insert-v0"
PIVOT = "contactbench/Pivot-v0"
#: Longest message shown in the README (the rest is cut at a word).
SHOWN_CHARS = 220
README_BEGIN = "<!-- bad-inputs:begin (benchmarks/bad_inputs.py writes this table) -->"
README_END = "<!-- bad-inputs:end -->"


@dataclass(frozen=True)
class Outcome:
    """What one bad input got: the error kind, its message on one line, a traceback or not."""

    kind: str
    message: str
    traceback: bool = False


@dataclass(frozen=True)
class Case:
    """One bad input to one entry point.

    Attributes
    ----------
    entry
        The entry point, as the README names it (``gym.make``, ``contactbench eval``).
    bad
        The bad input, as a user would type it.
    run
        Runs it in the scratch folder and returns the :class:`Outcome`.
    expect
        Words the message must hold: the rule broken or what to pass instead.
    """

    entry: str
    bad: str
    run: Callable[[], Outcome]
    expect: str


def scratch(directory: Path) -> None:
    """The files the cases read, in ``directory`` (the cases run with it as cwd)."""
    (directory / "bad.json").write_text("{nope")
    (directory / "tasks.yaml").write_text("version: 2\ntasks: [{name: 1}]\n")


def _one_line(text: str) -> str:
    # Typer's usage errors come in a box; the words are what matters.
    text = re.sub(r"[\u2500-\u257f]", " ", text)
    return " ".join(text.split())


def _python(call: Callable[[], object]) -> Callable[[], Outcome]:
    def run() -> Outcome:
        try:
            call()
        except Exception as exc:  # the kind is what is judged
            return Outcome(type(exc).__name__, _one_line(str(exc)))
        return Outcome("no error", "")

    return run


def _cli(*argv: str) -> Callable[[], Outcome]:
    def run() -> Outcome:
        from contactbench.cli import app

        res = CliRunner().invoke(app, list(argv))
        crashed = res.exception is not None and not isinstance(res.exception, SystemExit)
        text = res.output
        if crashed:
            text += "".join(traceback.format_exception(res.exception))
        text = re.sub(r"^(error: |Usage: .*?--help' for help\. Error )", "", _one_line(text))
        return Outcome(f"exit {res.exit_code}", text.strip(), crashed)

    return run


def _env(env_id: str = INSERT, **kwargs) -> gym.Env:
    return gym.make(env_id, **kwargs)


def _reset_then(act: Callable[[gym.Env], object]) -> Callable[[], object]:
    def call() -> object:
        env = _env()
        try:
            env.reset(seed=0)
            return act(env)
        finally:
            env.close()

    return call


def _unwrapped_step() -> None:
    env = _env()
    try:
        env.unwrapped.step(np.zeros(6))
    finally:
        env.close()


def _with_env(act: Callable[[gym.Env], object]) -> Callable[[], object]:
    def call() -> object:
        env = _env()
        try:
            return act(env)
        finally:
            env.close()

    return call


def _load_policy(arg: str):
    from contactbench.policies import load_policy

    return lambda: load_policy(arg)


def _load_dataset(arg: str):
    from contactbench.datasets import load

    return lambda: load(arg)


def _evaluate_no_seeds() -> None:
    from contactbench.evaluation import evaluate
    from contactbench.policies import OpenLoopPolicy

    evaluate(INSERT, OpenLoopPolicy(), seeds=[])


def _store(url: str):
    from contactbench.leaderboard.store import Store

    return lambda: Store(url)


def _sdf_query_2d() -> None:
    import trimesh

    from contactbench.geometry import build_sdf

    build_sdf(trimesh.creation.box((0.1, 0.1, 0.1)), 0.01).query(np.zeros((4, 2)))


def _build_sdf(resolution: float):
    import trimesh

    from contactbench.geometry import build_sdf

    return lambda: build_sdf(trimesh.creation.box((0.1, 0.1, 0.1)), resolution)


def _load_mesh(path: str):
    from contactbench.geometry import load_mesh

    return lambda: load_mesh(path)


def _hold_bad_q() -> None:
    import trimesh

    from contactbench.envs.sim.grasp_hold import hold_test
    from contactbench.geometry.robots import panda_hand

    hold_test(panda_hand(), np.zeros(3), trimesh.creation.icosphere(2, 0.03), 0.1, 0.7)


CASES: tuple[Case, ...] = (
    # -- the envs ------------------------------------------------------------------------
    Case("gym.make", 'split="val"', _python(lambda: _env(split="val")),
         "split must be one of ('train', 'test')"),
    Case("gym.make", 'perturbation="huge"', _python(lambda: _env(perturbation="huge")),
         "perturbation must be one of"),
    Case("gym.make", 'obs_features="bogus"', _python(lambda: _env(obs_features="bogus")),
         "obs_features must be a preset in"),
    Case("gym.make", 'action_mode="bogus"', _python(lambda: _env(action_mode="bogus")),
         "action_mode must be one of"),
    Case("gym.make", 'Insert-v0 geometries=["nope"]', _python(lambda: _env(geometries=["nope"])),
         "geometries must be a non-empty subset of"),
    Case("gym.make", 'Pivot-v0 objects=["nope"]', _python(lambda: _env(PIVOT, objects=["nope"])),
         "objects must be a non-empty subset of"),
    Case("gym.make", "bogus=1", _python(lambda: _env(bogus=1)),
         "unexpected keyword argument 'bogus'"),
    Case("gym.make", "action_scale=[1, 2]", _python(lambda: _env(action_scale=[1, 2])),
         "action_scale must be 6 positive numbers"),
    Case("gym.make", 'reward_weights={"bogus": 1}',
         _python(lambda: _env(reward_weights={"bogus": 1})),
         "reward_weights must have exactly the keys"),
    Case("gym.make", 'nominal="bogus"', _python(lambda: _env(nominal="bogus")),
         "nominal must be 'online', 'bank:PATH'"),
    Case("gym.make + reset", 'nominal="bank:missing-dir"',
         _python(lambda: _env(nominal="bank:missing-dir").reset(seed=0)),
         "not a folder and not a bank name"),
    Case("env.unwrapped.step", "before reset()", _python(_unwrapped_step), "call reset() first"),
    Case("env.step", "an action of shape (5,)",
         _python(_reset_then(lambda e: e.step(np.zeros(5)))), "action must have shape (6,)"),
    Case("env.step", "a NaN action", _python(_reset_then(lambda e: e.step(np.full(6, np.nan)))),
         "pass finite numbers in [-1, 1]"),
    Case("env.reset", "seed=-1", _python(_with_env(lambda e: e.reset(seed=-1))),
         "Seed must be greater or equal to zero"),
    Case("env.reset", 'options={"x": 1}', _python(_with_env(lambda e: e.reset(options={"x": 1}))),
         "takes no options"),
    # -- the Python API ------------------------------------------------------------------
    Case("contactbench.policies.load_policy", '"missing-dir"', _python(_load_policy("missing-dir")),
         "policy must be 'open-loop' or a policy-package directory"),
    Case("contactbench.datasets.load", '"missing-dir"', _python(_load_dataset("missing-dir")),
         "pass a dataset folder written by `contactbench dataset generate`"),
    Case("contactbench.evaluation.evaluate", "seeds=[]", _python(_evaluate_no_seeds),
         "pass at least one seed"),
    Case("contactbench.leaderboard.store.Store", '"nope://x"', _python(_store("nope://x")),
         "pass sqlite:///PATH or postgresql+psycopg://"),
    Case("contactbench.geometry.load_mesh", '"missing.obj"', _python(_load_mesh("missing.obj")),
         "pass the path of an existing mesh file"),
    Case("contactbench.geometry.build_sdf", "resolution=0", _python(_build_sdf(0.0)),
         "resolution must be a positive number of metres"),
    Case("contactbench.geometry.build_sdf", "resolution=1e-6", _python(_build_sdf(1e-6)),
         "pass a coarser resolution"),
    Case("SDFGrid.query", "points of shape (4, 2)", _python(_sdf_query_2d),
         "points must have shape (N, 3)"),
    # -- the command line ----------------------------------------------------------------
    Case("contactbench eval", "--env contactbench/Fly-v0",
         _cli("eval", "--env", "contactbench/Fly-v0"), "unknown env ids"),
    Case("contactbench eval", "--split val", _cli("eval", "--env", INSERT, "--split", "val"),
         "--split must be one of"),
    Case("contactbench eval", "--policy missing-dir",
         _cli("eval", "--env", INSERT, "--policy", "missing-dir"), "policy-package directory"),
    Case("contactbench eval", "--episodes 0", _cli("eval", "--env", INSERT, "--episodes", "0"),
         "Invalid value for '--episodes'"),
    Case("contactbench eval", "--ray-address auto (local executor)",
         _cli("eval", "--env", INSERT, "--ray-address", "auto"),
         "--ray-address needs --executor ray"),
    Case("contactbench eval", "--env-kwargs '{nope'",
         _cli("eval", "--env", INSERT, "--env-kwargs", "{nope"),
         "--env-kwargs must be a JSON object"),
    Case("contactbench eval", "--env-kwargs '{\"bogus\": 1}'",
         _cli("eval", "--env", INSERT, "--env-kwargs", '{"bogus": 1}'),
         "takes no keyword arguments"),
    Case("contactbench eval", "--env-kwargs '{\"split\": \"test\"}'",
         _cli("eval", "--env", INSERT, "--env-kwargs", '{"split": "test"}'), "(--split) instead"),
    Case("contactbench train", "--method bogus",
         _cli("train", "--env", INSERT, "--method", "bogus"), "method must be one of"),
    Case("contactbench train", "--budget bogus",
         _cli("train", "--env", INSERT, "--method", "rl", "--budget", "bogus"),
         "budget must be one of"),
    Case("contactbench train", "--env-kwargs '{\"bogus\": 1}'",
         _cli("train", "--env", INSERT, "--method", "rl", "--env-kwargs", '{"bogus": 1}',
              "--out", "run-never-made"), "takes no keyword arguments"),
    Case("contactbench train", "--env-kwargs '{\"geometries\": [\"nope\"]}'",
         _cli("train", "--env", INSERT, "--method", "rl", "--env-kwargs",
              '{"geometries": ["nope"]}', "--out", "run-never-made"),
         "geometries must be a non-empty subset of"),
    Case("contactbench dataset info", "missing-dir", _cli("dataset", "info", "missing-dir"),
         "is not a folder; pass a dataset folder"),
    Case("contactbench dataset verify", "missing-dir", _cli("dataset", "verify", "missing-dir"),
         "is not a folder; pass a dataset folder"),
    Case("contactbench dataset generate", "--episodes 0",
         _cli("dataset", "generate", "--env", INSERT, "--out", "ds-never-made", "--episodes", "0"),
         "episodes must be an integer >= 1"),
    Case("contactbench dataset generate", "--env-kwargs '{\"nominal\": \"online\"}'",
         _cli("dataset", "generate", "--env", INSERT, "--out", "ds-never-made", "--env-kwargs",
              '{"nominal": "online"}'), "are set for you"),
    Case("contactbench dataset export-minari", "missing-dir",
         _cli("dataset", "export-minari", "missing-dir", "--dataset-id", "cb/insert-v0"),
         "is not a folder"),
    Case("contactbench leaderboard submit", "bad.json (not JSON)",
         _cli("leaderboard", "submit", "bad.json", "--method", "m", "--db", "sqlite:///lb.db"),
         "bad.json is not valid JSON"),
    Case("contactbench leaderboard submit", "missing.json",
         _cli("leaderboard", "submit", "missing.json", "--method", "m", "--db", "sqlite:///lb.db"),
         "cannot read missing.json"),
    Case("contactbench leaderboard verify", "missing-dir",
         _cli("leaderboard", "verify", "missing-dir", "--env", INSERT, "--method", "m", "--db",
              "sqlite:///lb.db"), "no policy.json"),
    Case("contactbench leaderboard show", "--env bogus",
         _cli("leaderboard", "show", "--env", "bogus", "--db", "sqlite:///lb.db"),
         "unknown env id 'bogus'"),
    Case("contactbench leaderboard show", "--protocol 9",
         _cli("leaderboard", "show", "--env", INSERT, "--protocol", "9", "--db", "sqlite:///lb.db"),
         "unknown protocol version '9'"),
    Case("contactbench leaderboard show", "--db nope://x",
         _cli("leaderboard", "show", "--env", INSERT, "--db", "nope://x"),
         "pass sqlite:///PATH or postgresql+psycopg://"),
    Case("contactbench reproduce stocs", "--tasks no_such_task",
         _cli("reproduce", "stocs", "--tasks", "no_such_task"), "unknown task 'no_such_task'"),
    Case("contactbench reproduce stocs", "--tasks tasks.yaml",
         _cli("reproduce", "stocs", "--tasks", "tasks.yaml"), "passed with --tasks-file"),
    Case("contactbench reproduce stocs", "--tasks-file tasks.yaml (a task without a mesh)",
         _cli("reproduce", "stocs", "--tasks-file", "tasks.yaml"), "tasks.yaml"),
    Case("contactbench reproduce stocs", "--assets-dir missing-dir",
         _cli("reproduce", "stocs", "--assets-dir", "missing-dir"), "is not a directory"),
    Case("contactbench reproduce ipcc", "--cases teapot",
         _cli("reproduce", "ipcc", "--cases", "teapot"), "--cases must be a comma-separated"),
    Case("contactbench reproduce ipcc", "--oracles gso",
         _cli("reproduce", "ipcc", "--oracles", "gso"), "--oracles must be a comma-separated"),
    Case("contactbench reproduce ipcc", "--distances 6cm",
         _cli("reproduce", "ipcc", "--distances", "6cm"), "comma-separated numbers of metres"),
    Case("contactbench bench grasps", "--planners graspit",
         _cli("bench", "grasps", "--planners", "graspit"), "planners must be among"),
    Case("grasp_hold.hold_test", "q of the wrong length",
         _python(_hold_bad_q), "q must be"),
    Case("contactbench reproduce pcip", "--methods bogus",
         _cli("reproduce", "pcip", "--methods", "bogus"), "methods must come from"),
    Case("contactbench bench geometry", "--assets nosuchthing",
         _cli("bench", "geometry", "--no-speed", "--assets", "nosuchthing"),
         "unknown asset 'nosuchthing'"),
    Case("contactbench bench envs", "--ids contactbench/Fly-v0",
         _cli("bench", "envs", "--ids", "contactbench/Fly-v0"), "unknown env ids"),
)

#: Errors a Python entry point may raise for bad input (gymnasium's own for its checks).
PYTHON_KINDS = ("ValueError", "DatasetError", "MeshError", "ResetNeeded", "Error", "TypeError")


def judge(case: Case, out: Outcome) -> str | None:
    """Why ``out`` is not a clear error for ``case`` (None: it is)."""
    if out.traceback:
        return "a traceback"
    if out.kind == "no error":
        return "no error"
    if out.kind.startswith("exit"):
        if out.kind != "exit 2":
            return f"{out.kind}, not exit 2 (bad input)"
    elif out.kind not in PYTHON_KINDS:
        return f"{out.kind}, not one of {PYTHON_KINDS}"
    if case.expect not in out.message:
        return f"the message lacks {case.expect!r}"
    return None


def shown(message: str) -> str:
    """The message as the README shows it (cut at a word past SHOWN_CHARS)."""
    if len(message) <= SHOWN_CHARS:
        return message
    return message[:SHOWN_CHARS].rsplit(" ", 1)[0] + " ..."


def table(outcomes: list[tuple[Case, Outcome]]) -> str:
    """The README table: entry point, bad input, what comes back, the message."""

    def cell(text: str) -> str:
        return text.replace("|", "\\|")

    rows = ["| entry point | bad input | result | message |", "|---|---|---|---|"]
    for case, out in outcomes:
        rows.append(f"| `{cell(case.entry)}` | `{cell(case.bad)}` | {cell(out.kind)} | "
                    f"{cell(shown(out.message))} |")
    return "\n".join(rows)


def readme_table(readme: str) -> str:
    """The table between the markers of the README ('' when they are missing)."""
    if README_BEGIN not in readme or README_END not in readme:
        return ""
    return readme.split(README_BEGIN, 1)[1].split(README_END, 1)[0].strip()
