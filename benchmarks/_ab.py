"""What the commit A/B scripts share: a commit checked out in its own ``git worktree``."""

from __future__ import annotations

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def worktree(rev: str, folder: str) -> tuple[Path, str]:
    """``rev`` checked out (detached) under ``build/<folder>/<sha>``; (path, full sha)."""
    sha = subprocess.run(["git", "rev-parse", rev], cwd=ROOT, check=True, capture_output=True,
                         text=True).stdout.strip()
    path = ROOT / "build" / folder / sha[:12]
    if not path.exists():
        subprocess.run(["git", "worktree", "add", "-q", "--detach", str(path), sha], cwd=ROOT,
                       check=True)
    return path, sha
