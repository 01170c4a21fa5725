"""Fault injection for datasets: damage one file, run one command, judge what the user sees.

Shared by ``tests/datasets/test_faults.py`` and ``benchmarks/dataset_faults.py``
(which writes the whole file x fault x command matrix as a markdown table).
A *fault* damages one file of a finished dataset in place; a *command* runs
one way a user meets the dataset (``dataset info`` / ``verify`` /
``export-minari`` through the CLI, :func:`contactbench.datasets.load` plus
every episode's frames, an env reset drawing from ``nominal="bank:DIR"``)
and returns an :class:`Outcome`; :func:`judge` says whether the outcome is
one clear error naming the file.
"""

from __future__ import annotations

import shutil
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
from typer.testing import CliRunner

import contactbench  # noqa: F401  (registers the envs)
from contactbench.datasets import DatasetCorrupt, load
from contactbench.datasets.cli import dataset_app
from contactbench.datasets.generate import GenerateSpec, generate
from contactbench.datasets.schema import (
    CB_EPISODES_PATH,
    DATA_PATH,
    EPISODES_PATH,
    INFO_PATH,
    MANIFEST_PATH,
    STATS_PATH,
    TASKS_PATH,
    TIMINGS_PATH,
)

ENV = "contactbench/Insert-v0"
KWARGS = {"geometries": ["rect_12"]}
# Every file of a finished dataset (a test checks the list against a generated one).
FILES = (
    DATA_PATH.format(chunk_index=0, file_index=0),
    EPISODES_PATH.format(chunk_index=0, file_index=0),
    CB_EPISODES_PATH,
    TASKS_PATH,
    INFO_PATH,
    STATS_PATH,
    TIMINGS_PATH,
    MANIFEST_PATH,
)
FLIPPED = 4  # bytes inverted in the middle of the file


def truncate(path: Path) -> None:
    """Keep the first half of the file's bytes (a copy cut short)."""
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def flip(path: Path) -> None:
    """Invert :data:`FLIPPED` bytes in the middle of the file (bit rot)."""
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    for k in range(mid, min(mid + FLIPPED, len(data))):
        data[k] ^= 0xFF
    path.write_bytes(bytes(data))


def delete(path: Path) -> None:
    """Remove the file."""
    path.unlink()


FAULTS: dict[str, Callable[[Path], None]] = {"truncate": truncate, "flip": flip,
                                             "delete": delete}


@dataclass(frozen=True)
class Datasets:
    """The two tiny datasets the faults are applied to (copies of them, never these)."""

    bank: Path
    rollouts: Path
    bank_seed: int


def make_datasets(folder: Path) -> Datasets:
    """A one-episode Insert-v0 bank and a one-episode open-loop rollout dataset in ``folder``."""
    bank, rollouts = folder / "bank", folder / "rollouts"
    generate(GenerateSpec(ENV, episodes=1, env_kwargs=KWARGS), bank, progress=False)
    generate(GenerateSpec(ENV, episodes=1, policy="open-loop", env_kwargs=KWARGS), rollouts,
             progress=False)
    return Datasets(bank, rollouts, load(bank).seeds[0])


def damaged_copy(src: Path, dst: Path, rel: str, fault: str) -> Path:
    """A copy of the dataset ``src`` at ``dst`` with ``fault`` applied to its file ``rel``."""
    shutil.copytree(src, dst)
    FAULTS[fault](dst / rel)
    return dst


@dataclass(frozen=True)
class Outcome:
    """What a command gave.

    Attributes
    ----------
    exit_code
        The CLI's exit code; for the Python API and the env reset, 1 when it raised
        :class:`DatasetCorrupt`, 3 for any other exception, 0 when it raised nothing.
    output
        Everything printed (CLI), or the exception's type and message (API).
    error
        The exception the command let through (CLI: one that is not an exit), else None.
    raised
        API: the name of the exception it raised (None when it raised none); CLI: None.
    """

    exit_code: int
    output: str
    error: BaseException | None = None
    raised: str | None = None

    @property
    def lines(self) -> list[str]:
        return [x for x in self.output.splitlines() if x.strip()]


def _cli(args: list[str]) -> Outcome:
    res = CliRunner().invoke(dataset_app, args)
    error = None if res.exception is None or isinstance(res.exception, SystemExit) \
        else res.exception
    out = res.output
    if error is not None:  # what a user would see: the traceback
        out += "".join(traceback.format_exception(error))
    return Outcome(res.exit_code, out, error)


def _api(fn: Callable[[], object]) -> Outcome:
    try:
        fn()
    except DatasetCorrupt as exc:
        return Outcome(1, f"{type(exc).__name__}: {exc}", raised=type(exc).__name__)
    except Exception as exc:  # the outcome the matrix is there to catch
        return Outcome(3, "".join(traceback.format_exception(exc)), exc, type(exc).__name__)
    return Outcome(0, "")


def run_info(ds: Datasets, root: Path, scratch: Path) -> Outcome:
    return _cli(["info", str(root)])


def run_verify(ds: Datasets, root: Path, scratch: Path) -> Outcome:
    return _cli(["verify", str(root)])


def run_load(ds: Datasets, root: Path, scratch: Path) -> Outcome:
    """``load(root)``, then every episode's frames (what a training script does)."""
    return _api(lambda: [e.frames for e in load(root)])


def run_export(ds: Datasets, root: Path, scratch: Path) -> Outcome:
    return _cli(["export-minari", str(root), "--dataset-id", "contactbench/faults-v0",
                 "--minari-root", str(scratch / "minari")])


def run_bank_reset(ds: Datasets, root: Path, scratch: Path) -> Outcome:
    """``gym.make(ENV, nominal="bank:root")``, then a reset with the bank's seed."""
    def reset() -> None:
        env = gym.make(ENV, nominal=f"bank:{root}", geometries=tuple(KWARGS["geometries"]))
        try:
            env.reset(seed=ds.bank_seed)
        finally:
            env.close()
    return _api(reset)


# command -> (which dataset it runs on, how); export-minari takes rollouts, a reset a bank.
COMMANDS: dict[str, tuple[str, Callable[[Datasets, Path, Path], Outcome]]] = {
    "info": ("bank", run_info),
    "verify": ("bank", run_verify),
    "load": ("bank", run_load),
    "bank reset": ("bank", run_bank_reset),
    "export-minari": ("rollouts", run_export),
}


def run(ds: Datasets, command: str, rel: str, fault: str, scratch: Path) -> Outcome:
    """Damage ``rel`` of a fresh copy of the command's dataset with ``fault``, run ``command``."""
    which, fn = COMMANDS[command]
    root = damaged_copy(getattr(ds, which), scratch / "ds", rel, fault)
    return fn(ds, root, scratch)


def message(outcome: Outcome, command: str, rel: str) -> str:
    """The line a user reads first: verify's first problem naming ``rel``, else the first line."""
    lines = outcome.lines
    if command == "verify":
        named = [x.strip() for x in lines[1:] if rel in x]
        return named[0] if named else (lines[0] if lines else "")
    return lines[0] if lines else ""


def judge(outcome: Outcome, command: str, rel: str, root: Path) -> list[str]:
    """What is wrong with ``outcome`` as the answer to a damaged ``rel`` (empty: it is clear).

    Clear means: a non-zero exit (the API: :class:`DatasetCorrupt`), no traceback, and
    for ``verify`` a listed problem naming the file; for every other command one line
    that names the file and the ``contactbench dataset verify DIR`` command.
    """
    out = []
    if outcome.exit_code == 0:
        out.append("exit code 0")
    if outcome.error is not None or "Traceback" in outcome.output:
        out.append("a traceback")
    if command == "verify":
        if not any(rel in x for x in outcome.lines[1:]):
            out.append(f"no problem names {rel}")
        return out
    if len(outcome.lines) != 1:
        out.append(f"{len(outcome.lines)} lines, not one")
    first = message(outcome, command, rel)
    if rel not in first:
        out.append(f"does not name {rel}")
    if f"contactbench dataset verify {root}" not in first:
        out.append("does not say to run `contactbench dataset verify DIR`")
    return out


__all__ = ["COMMANDS", "FAULTS", "FILES", "Datasets", "Outcome", "damaged_copy", "judge",
           "make_datasets", "message", "run"]
