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


__all__ = ["home"]
