"""Fixtures of the leaderboard tests (helpers live in lb_helpers.py)."""

from __future__ import annotations

import json
import textwrap
from collections.abc import Iterator
from pathlib import Path

import pytest

from contactbench.leaderboard.protocol import SMOKE, STANDARD
from tests.leaderboard.lb_helpers import POLICIES, LiveServer


@pytest.fixture
def db_url(tmp_path: Path) -> str:
    """A real SQLite file."""
    return f"sqlite:///{tmp_path / 'leaderboard.db'}"


@pytest.fixture
def policy_package(tmp_path: Path):
    """``policy_package("hang")`` -> a policy-package directory."""

    def build(kind: str) -> Path:
        d = tmp_path / f"pkg-{kind}"
        d.mkdir()
        (d / "policy.py").write_text(textwrap.dedent(POLICIES[kind]))
        (d / "policy.json").write_text(json.dumps({"entry_point": "policy.py:make",
                                                   "obs_features": "rl",
                                                   "action_mode": "residual", "name": kind}))
        return d

    return build


@pytest.fixture
def live_server(db_url: str) -> Iterator[LiveServer]:
    """A running leaderboard on the smoke protocol and a real SQLite file."""
    from contactbench.leaderboard.server import create_app

    with LiveServer(create_app(db_url, protocols=(SMOKE.version, STANDARD.version))) as srv:
        yield srv
