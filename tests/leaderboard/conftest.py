"""Fixtures of the leaderboard tests (helpers live in lb_helpers.py)."""

from __future__ import annotations

import json
import os
import tempfile
import textwrap
from collections.abc import Iterator
from pathlib import Path

import pytest

from contactbench.leaderboard.protocol import SMOKE, STANDARD
from tests.leaderboard import pg_cluster
from tests.leaderboard.lb_helpers import POLICIES, LiveServer

#: An empty PostgreSQL database to test the store on (else a throwaway cluster is started).
PG_URL_ENV = "CONTACTBENCH_TEST_PG_URL"
#: Set (to 1) where PostgreSQL must be tested: CI fails instead of skipping without it.
REQUIRE_PG_ENV = "CONTACTBENCH_REQUIRE_PG"
#: Set (to 1) where the bubblewrap sandbox must be tested (CI).
REQUIRE_BWRAP_ENV = "CONTACTBENCH_REQUIRE_BWRAP"


def _required(var: str) -> bool:
    return os.environ.get(var, "") not in ("", "0")


@pytest.fixture
def db_url(tmp_path: Path) -> str:
    """A real SQLite file."""
    return f"sqlite:///{tmp_path / 'leaderboard.db'}"


@pytest.fixture(scope="session")
def bwrap_sandbox() -> None:
    """Skip (fail where required) unless the bubblewrap policy sandbox runs here."""
    from contactbench.leaderboard.verify import sandbox_problem

    problem = sandbox_problem()
    if problem is None:
        return
    if _required(REQUIRE_BWRAP_ENV):
        pytest.fail(f"${REQUIRE_BWRAP_ENV} is set but the policy sandbox cannot run: "
                    f"{problem}", pytrace=False)
    pytest.skip(f"needs the bubblewrap sandbox, which cannot run here: {problem}")


def _pg_unavailable(reason: str):
    if _required(REQUIRE_PG_ENV):
        pytest.fail(f"${REQUIRE_PG_ENV} is set but PostgreSQL cannot be tested: {reason}",
                    pytrace=False)
    pytest.skip(f"PostgreSQL store tests need PostgreSQL: {reason} (or set {PG_URL_ENV}="
                "postgresql+psycopg://... to an empty database)")


@pytest.fixture(scope="session")
def pg_server_url() -> Iterator[str]:
    """``$CONTACTBENCH_TEST_PG_URL``, or a throwaway cluster started for this session."""
    try:
        import psycopg  # noqa: F401  (the driver of postgresql+psycopg:// URLs)
    except ImportError:
        _pg_unavailable("the psycopg driver is not installed (pip install 'psycopg[binary]')")
    url = os.environ.get(PG_URL_ENV)
    if url:
        yield url
        return
    bin_dir = pg_cluster.find_bin_dir()
    if bin_dir is None:
        _pg_unavailable("no initdb / pg_ctl (apt-get install postgresql)")
    directory = tempfile.mkdtemp(prefix="cb-pg-")
    try:
        url = pg_cluster.start(directory, bin_dir)
    except RuntimeError as exc:
        pg_cluster.stop(directory, bin_dir)
        _pg_unavailable(str(exc))
    try:
        yield url
    finally:
        pg_cluster.stop(directory, bin_dir)


@pytest.fixture
def pg_url(pg_server_url: str) -> str:
    """The PostgreSQL test database, emptied of the leaderboard's tables."""
    from sqlalchemy import create_engine, text
    from sqlalchemy.pool import NullPool

    engine = create_engine(pg_server_url, poolclass=NullPool)
    try:
        with engine.begin() as conn:
            # Engines an earlier test left open would block the DROP.
            conn.execute(text("SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE "
                              "datname = current_database() AND pid <> pg_backend_pid() AND "
                              "usename = current_user"))
            conn.execute(text("SET LOCAL lock_timeout = '20s'"))
            conn.execute(text("DROP TABLE IF EXISTS lb_results, lb_submissions, lb_secrets, "
                              "lb_alembic_version CASCADE"))
    finally:
        engine.dispose()
    return pg_server_url


@pytest.fixture(params=["sqlite", "postgresql"])
def store_url(request: pytest.FixtureRequest) -> str:
    """The store's URL on each backend: a SQLite file, then a PostgreSQL database."""
    if request.param == "sqlite":
        return request.getfixturevalue("db_url")
    return request.getfixturevalue("pg_url")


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
