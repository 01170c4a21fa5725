"""Outside ``envs/tasks/``, no module branches on a task's name: they read the TaskSpec.

A planner may be named after the task it plans for (``planners/pivot.py``); what is
refused is a comparison or condition that mentions a task (``"Pivot" in env_id``,
``isinstance(env, InsertEnv)``, ``if family == "insert"``).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import contactbench
from contactbench.envs.registry import ENVS

ROOT = Path(contactbench.__file__).resolve().parent


def task_words() -> set[str]:
    """Each shipped task's name and family (``Insert``, ``insert``, ...)."""
    out = set()
    for e in ENVS:
        name = e.id.split("/")[1].rsplit("-v", 1)[0]
        out |= {name, name.lower(), e.task.family}
    return out


def branch_tokens(path: Path) -> list[tuple[int, str]]:
    """Strings and names inside the tests of ``if``, ``elif``, ``while``, conditional
    expressions, comparisons and ``match`` subjects: what code branches on."""
    tree = ast.parse(path.read_text())
    tests = []
    for node in ast.walk(tree):
        if isinstance(node, ast.If | ast.While | ast.IfExp | ast.Assert):
            tests.append(node.test)
        elif isinstance(node, ast.Compare):
            tests.append(node)
        elif isinstance(node, ast.Match):
            tests.append(node.subject)
            tests.extend(c.pattern for c in node.cases)
        elif isinstance(node, ast.comprehension):
            tests.extend(node.ifs)
    out = []
    for t in tests:
        for node in ast.walk(t):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                out.append((node.lineno, node.value))
            elif isinstance(node, ast.Name):
                out.append((node.lineno, node.id))
            elif isinstance(node, ast.Attribute):
                out.append((node.lineno, node.attr))
    return out


def offenders(root: Path, words: set[str]) -> list[str]:
    pattern = re.compile(r"\b(" + "|".join(map(re.escape, sorted(words))) + r")")
    hits = []
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root)
        if rel.parts[:2] == ("envs", "tasks"):  # the tasks' own folders
            continue
        for line, text in branch_tokens(path):
            if pattern.search(text):
                hits.append(f"{rel}:{line}: {text[:60]!r}")
    return sorted(hits)


def test_no_module_outside_the_task_folders_names_a_task():
    assert offenders(ROOT, task_words()) == []


def test_the_check_finds_a_task_name(tmp_path):
    (tmp_path / "m.py").write_text(
        'def f(env_id, env):\n    x = "Pivot" in env_id\n    if isinstance(env, PivotEnv):\n'
        '        return x\n    return "Pivot it"\n')
    assert offenders(tmp_path, {"Pivot"}) == ["m.py:2: 'Pivot'", "m.py:3: 'PivotEnv'"]


def task_imports(root: Path) -> list[str]:
    """Imports of a task's folder from outside ``envs/tasks/`` (the registry names them as
    entry-point strings, loaded on first use)."""
    hits = []
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root)
        if rel.parts[:2] == ("envs", "tasks"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            hits += [f"{rel}:{node.lineno}: {n}" for n in names
                     if n.startswith("contactbench.envs.tasks")]
    return hits


def test_no_module_outside_the_task_folders_imports_one():
    assert task_imports(ROOT) == []


def test_the_import_check_finds_one(tmp_path):
    (tmp_path / "m.py").write_text("def f():\n    from contactbench.envs.tasks.pivot import X\n")
    assert task_imports(tmp_path) == ["m.py:2: contactbench.envs.tasks.pivot"]
