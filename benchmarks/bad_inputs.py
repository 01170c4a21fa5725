"""The bad-input table of the README: every case of ``tests/bad_inputs.py``, run.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bad_inputs.py --readme

Runs each case (one bad value to one public entry point: ``gym.make``, the env's
``step`` / ``reset``, the Python API, every ``contactbench`` command) in a
temporary folder, prints the table (entry point, bad input, exception or exit
code, message), and with ``--readme`` writes it between the README's
``bad-inputs`` markers. Exits 1 when a case is not a clear error
(``tests/bad_inputs.py``'s ``judge``, which ``tests/test_bad_inputs.py`` asserts).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # tests.bad_inputs: the cases and the judge

from tests.bad_inputs import (  # noqa: E402
    CASES,
    README_BEGIN,
    README_END,
    judge,
    scratch,
    table,
)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--readme", action="store_true", help="write the table into README.md")
    args = ap.parse_args()
    cwd = os.getcwd()
    with tempfile.TemporaryDirectory() as tmp:
        scratch(Path(tmp))
        os.chdir(tmp)
        try:
            outcomes = [(c, c.run()) for c in CASES]
        finally:
            os.chdir(cwd)
    text = table(outcomes)
    print(text)
    unclear = [(c, out, why) for c, out in outcomes if (why := judge(c, out))]
    for c, out, why in unclear:
        print(f"NOT CLEAR: {c.entry} {c.bad}: {why}: {out}", file=sys.stderr)
    if args.readme:
        path = ROOT / "README.md"
        readme = path.read_text()
        if README_BEGIN not in readme or README_END not in readme:
            print(f"README.md has no {README_BEGIN} ... {README_END} markers", file=sys.stderr)
            return 1
        head, rest = readme.split(README_BEGIN, 1)
        tail = rest.split(README_END, 1)[1]
        path.write_text(f"{head}{README_BEGIN}\n{text}\n{README_END}{tail}")
    return 1 if unclear else 0


if __name__ == "__main__":
    sys.exit(main())
