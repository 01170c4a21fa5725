"""The dataset fault-injection matrix: file x fault x command -> exit code and first line.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/dataset_faults.py \\
        --out benchmarks/results/dataset_faults.md

Generates a one-episode Insert-v0 nominal bank and a one-episode open-loop
rollout dataset (``geometries=["rect_12"]``) in a temporary folder; then,
for every file of a dataset and every fault (truncate to half its bytes,
invert 4 bytes in the middle, delete), damages a fresh copy and runs each
command on it: ``contactbench dataset info`` / ``verify`` (on the bank),
``contactbench.datasets.load`` plus every episode's frames (the bank), a
``gym.make(..., nominal="bank:DIR")`` reset (the bank) and ``contactbench
dataset export-minari`` (the rollouts). Each cell is judged by
``tests/datasets/faults.py``'s ``judge`` (the rule
``tests/datasets/test_faults.py`` asserts): a non-zero exit or a
``DatasetCorrupt``, no traceback, and one line naming the file and the
``contactbench dataset verify DIR`` command (``verify``: a listed problem
naming the file). The table gives paths relative to the dataset root and
the root itself as ``DIR``. Exits 1 when a cell is not clear.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # tests.datasets.faults: the faults and the judge

from tests.datasets.faults import (  # noqa: E402
    COMMANDS,
    ENV,
    FAULTS,
    FILES,
    FLIPPED,
    KWARGS,
    damaged_copy,
    judge,
    make_datasets,
    message,
    run,
)


def still_parses(src: Path, rel: str, fault: str, scratch: Path) -> str:
    """Whether the damaged file still reads as parquet / JSON ("-" when it is gone)."""
    if fault == "delete":
        return "-"
    root = damaged_copy(src, scratch / "probe", rel, fault)
    try:
        if rel.endswith(".parquet"):
            pq.read_table(root / rel)
        else:
            json.loads((root / rel).read_text())
    except (OSError, ValueError, pa.ArrowException):
        return "no"
    return "yes"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="Markdown file to write.")
    args = ap.parse_args()
    rows, unclear = [], []
    with tempfile.TemporaryDirectory(prefix="cb-faults-") as d:
        tmp = Path(d)
        ds = make_datasets(tmp / "src")
        for rel in FILES:
            for fault in FAULTS:
                parses = {}
                for which in ("bank", "rollouts"):
                    with tempfile.TemporaryDirectory(dir=tmp) as s:
                        parses[which] = still_parses(getattr(ds, which), rel, fault, Path(s))
                for command, (which, _) in COMMANDS.items():
                    with tempfile.TemporaryDirectory(dir=tmp) as s:
                        scratch = Path(s)
                        root = scratch / "ds"
                        outcome = run(ds, command, rel, fault, scratch)
                        problems = judge(outcome, command, rel, root)
                        first = message(outcome, command, rel)
                        for prefix in (str(root), d):  # no machine paths in the table
                            first = first.replace(prefix, "DIR")
                    api = command in ("load", "bank reset")
                    exit_ = (outcome.raised or "none raised") if api else str(outcome.exit_code)
                    rows.append((rel, fault, parses[which], command, exit_, first,
                                 "yes" if not problems else "NO: " + "; ".join(problems)))
                    if problems:
                        unclear.append((rel, fault, command, problems))
                    print(f"{'ok ' if not problems else 'BAD'} {rel} {fault} {command}: "
                          f"{exit_} {first[:100]}", flush=True)
    cells = len(rows)
    lines = [
        "# Dataset fault injection",
        "",
        "Written by `OMP_NUM_THREADS=1 .venv/bin/python benchmarks/dataset_faults.py --out "
        "benchmarks/results/dataset_faults.md` (see its docstring); "
        f"Python {platform.python_version()}, pyarrow {pa.__version__}.",
        "",
        f"Datasets: a one-episode {ENV} nominal bank and a one-episode open-loop rollout "
        f"dataset, env kwargs `{json.dumps(KWARGS)}`. Faults: `truncate` keeps the first half "
        f"of the file's bytes, `flip` inverts {FLIPPED} bytes in its middle, `delete` removes "
        "it; each cell damages a fresh copy. Commands: `info`, `verify` and `export-minari` "
        "are `contactbench dataset ...` (exit code); `load` is `contactbench.datasets.load(DIR)`"
        " and every episode's frames, `bank reset` is `gym.make(..., nominal=\"bank:DIR\")` "
        "then `reset` (the exception raised). `export-minari` runs on the rollouts, the "
        "others on the bank. *Parses* says whether the damaged file (of the dataset the "
        "command runs on) still reads as parquet / JSON: where it does, only the manifest's "
        "checksums tell. The first line is "
        "`verify`'s first problem naming the file, else the first line printed or raised; "
        "DIR is the dataset folder.",
        "",
        f"**{cells} cells ({len(FILES)} files x {len(FAULTS)} faults x {len(COMMANDS)} "
        f"commands): {cells - len(unclear)} clear, {len(unclear)} not.**",
        "",
        "| file | fault | parses | command | exit / raised | first line | clear |",
        "|---|---|---|---|---|---|---|",
    ]
    lines += ["| " + " | ".join(_cell(x) for x in r) + " |" for r in rows]
    text = "\n".join(lines) + "\n"
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    print(f"{cells} cells, {cells - len(unclear)} clear", flush=True)
    return 1 if unclear else 0


if __name__ == "__main__":
    sys.exit(main())
