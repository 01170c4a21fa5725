"""Where contactbench keeps what it computes once: SDFs, URDFs, nominal banks."""

from __future__ import annotations

import os
from pathlib import Path


def home() -> Path:
    """``$CONTACTBENCH_HOME``, default ``~/.cache/contactbench``.

    ``$CONTACTBENCH_CACHE``, the name of earlier versions, is still read
    when ``CONTACTBENCH_HOME`` is unset.
    """
    root = os.environ.get("CONTACTBENCH_HOME") or os.environ.get("CONTACTBENCH_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "contactbench"


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so no reader ever sees a partial file."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    tmp.replace(path)


__all__ = ["atomic_write_text", "home"]
