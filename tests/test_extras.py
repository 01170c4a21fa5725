"""The core runs without the optional extras, and a command that needs one says which.

Each check runs in a fresh interpreter whose imports of the extras' modules
fail, as on a machine where ``pip install contactbench`` left them out.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

from contactbench.console import EXTRAS

BLOCKER = """
import importlib.abc, sys
BLOCKED = {blocked!r}
class _Missing(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None
sys.meta_path.insert(0, _Missing())
"""


def _run(body: str, blocked: set[str]) -> subprocess.CompletedProcess:
    code = BLOCKER.format(blocked=sorted(blocked)) + textwrap.dedent(body)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)


ALL = {m for mods in EXTRAS.values() for m in mods}


def test_the_core_imports_and_steps_an_env_without_the_extras():
    res = _run("""
        import gymnasium as gym, numpy as np
        import contactbench, contactbench.cli, contactbench.evaluation
        import contactbench.datasets.generate, contactbench.datasets.bank
        import contactbench.leaderboard.cli, contactbench.leaderboard.store
        import contactbench.leaderboard.packages, contactbench.reproduce.stocs
        from contactbench.evaluation import evaluate
        from contactbench.policies import OpenLoopPolicy
        doc = evaluate("contactbench/Insert-v0", OpenLoopPolicy(), perturbation="none",
                       seeds=[0], env_kwargs={"geometries": ("rect_12",)})
        assert len(doc["episodes"]) == 1
        print("OK", sorted(m for m in sys.modules if m.split(".")[0] in BLOCKED))
    """, ALL)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "OK []" in res.stdout


def test_a_command_that_needs_an_extra_names_it():
    res = _run("""
        from typer.testing import CliRunner
        from contactbench.cli import app
        r = CliRunner().invoke(app, ["train", "--env", "contactbench/Insert-v0",
                                     "--method", "rl"])
        print("TRAIN", r.exit_code, " ".join(r.output.split()))
        r = CliRunner().invoke(app, ["leaderboard", "serve"])
        print("SERVE", r.exit_code, " ".join(r.output.split()))
    """, ALL)
    assert res.returncode == 0, res.stderr[-2000:]
    out = res.stdout
    assert "TRAIN 2" in out and "pip install 'contactbench[train]'" in out
    assert "SERVE 2" in out and "pip install 'contactbench[server]'" in out


def test_the_blocker_blocks():
    res = _run("import torch", {"torch"})
    assert res.returncode != 0 and "No module named 'torch'" in res.stderr
