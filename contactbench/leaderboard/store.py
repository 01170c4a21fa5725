"""The leaderboard store: SQLAlchemy over SQLite by default, schema under Alembic.

``Store(url)`` opens (and creates) the database and upgrades its schema to
the newest migration of ``contactbench/leaderboard/migrations`` before it
returns, so a fresh file and a file written by an older contactbench both
work. Any SQLAlchemy URL works (``postgresql+psycopg://...`` for a shared
deployment); SQLite needs no set-up.

Concurrent writers: every write is one transaction that checks the unique
keys and inserts. On SQLite the transaction starts with ``BEGIN IMMEDIATE``
(write lock first, then read), with WAL journalling and a 30 s busy timeout,
so parallel writers queue instead of failing with "database is locked" on a
lock upgrade. On any database the unique constraints are the last word: a
race that slips past the check ends in an ``IntegrityError``, reported as
the same :class:`DuplicateSubmission`.

Crashes: a submission is one transaction, so it is stored whole or not at
all, and stored before the server answers. A pending verification carries a
heartbeat (``heartbeat_at``) that the server running it refreshes
(:meth:`Store.heartbeat`); one whose server died is marked failed, by that
server's restart (:meth:`Store.fail_pending`) or by any server sharing the
database once the heartbeat is stale (:meth:`Store.fail_stale`).

The hidden-seed secret lives in ``lb_secrets``, a table no API reads.
"""

from __future__ import annotations

import json
import os
import secrets as _secrets
import threading
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from sqlalchemy import (
    DateTime,
    Float,
    ForeignKey,
    Integer,
    String,
    Text,
    UniqueConstraint,
    create_engine,
    event,
    func,
    select,
    text,
)
from sqlalchemy.engine import Engine, make_url
from sqlalchemy.exc import ArgumentError, IntegrityError, OperationalError
from sqlalchemy.orm import DeclarativeBase, Mapped, Session, mapped_column, relationship

MIGRATIONS = Path(__file__).resolve().parent / "migrations"
VERSION_TABLE = "lb_alembic_version"
SECRET_ENV = "CONTACTBENCH_LEADERBOARD_SECRET"
DEFAULT_DB = "sqlite:///leaderboard.db"

KINDS = ("self-reported", "verified")
STATUSES = ("scored", "pending", "failed")


class DuplicateSubmission(ValueError):
    """The method name or the exact content is already on the board."""


class Base(DeclarativeBase):
    pass


class SecretRow(Base):
    __tablename__ = "lb_secrets"
    name: Mapped[str] = mapped_column(String(32), primary_key=True)
    value_hex: Mapped[str] = mapped_column(String(128))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


class SubmissionRow(Base):
    __tablename__ = "lb_submissions"
    __table_args__ = (
        UniqueConstraint("env_id", "protocol_version", "method_key", name="uq_lb_method"),
        UniqueConstraint("env_id", "protocol_version", "content_sha256", name="uq_lb_content"),
    )
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    env_id: Mapped[str] = mapped_column(String(100), index=True)
    protocol_version: Mapped[str] = mapped_column(String(32))
    method: Mapped[str] = mapped_column(String(64))
    method_key: Mapped[str] = mapped_column(String(64))
    url: Mapped[str | None] = mapped_column(String(300), nullable=True)
    kind: Mapped[str] = mapped_column(String(16))
    status: Mapped[str] = mapped_column(String(16), server_default="scored")
    content_sha256: Mapped[str] = mapped_column(String(64))
    policy_name: Mapped[str | None] = mapped_column(String(200), nullable=True)
    iqm: Mapped[float | None] = mapped_column(Float, nullable=True)
    ci_low: Mapped[float | None] = mapped_column(Float, nullable=True)
    ci_high: Mapped[float | None] = mapped_column(Float, nullable=True)
    ci_method: Mapped[str | None] = mapped_column(String(16), nullable=True)
    n_runs: Mapped[int] = mapped_column(Integer, default=0)
    per_condition_json: Mapped[str] = mapped_column(Text, default="{}")
    failure_reason: Mapped[str | None] = mapped_column(Text, nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    scored_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    # Refreshed by the server running a pending verification (see Store.heartbeat).
    heartbeat_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True),
                                                          nullable=True)
    results: Mapped[list[ResultRow]] = relationship(back_populates="submission",
                                                    cascade="all, delete-orphan")


class ResultRow(Base):
    __tablename__ = "lb_results"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    submission_id: Mapped[int] = mapped_column(ForeignKey("lb_submissions.id",
                                                          ondelete="CASCADE"), index=True)
    training_seed: Mapped[int] = mapped_column(Integer)
    condition: Mapped[str] = mapped_column(String(32))
    successes: Mapped[int] = mapped_column(Integer)
    valid_episodes: Mapped[int] = mapped_column(Integer)
    episodes: Mapped[int] = mapped_column(Integer)
    # The whole results document; for verified entries it holds the hidden
    # seeds, so no API returns it.
    doc_json: Mapped[str] = mapped_column(Text)
    submission: Mapped[SubmissionRow] = relationship(back_populates="results")


@dataclass(frozen=True)
class Entry:
    """One row of the board, as the page, the API and ``show`` see it."""

    id: int
    env_id: str
    protocol_version: str
    method: str
    url: str | None
    kind: str
    status: str
    iqm: float | None
    ci_low: float | None
    ci_high: float | None
    ci_method: str | None
    n_runs: int
    per_condition: Mapping[str, float]
    created_at: datetime
    failure_reason: str | None = None
    rank: int | None = None

    def to_json(self) -> dict[str, Any]:
        return {"id": self.id, "rank": self.rank, "env_id": self.env_id,
                "protocol_version": self.protocol_version, "method": self.method,
                "url": self.url, "kind": self.kind, "status": self.status,
                "iqm": self.iqm,
                "ci95": None if self.ci_low is None else [self.ci_low, self.ci_high],
                "ci_method": self.ci_method, "training_seeds": self.n_runs,
                "per_condition": dict(self.per_condition),
                "created_at": self.created_at.isoformat(),
                "failure_reason": self.failure_reason}


@dataclass(frozen=True)
class ScoredResult:
    """One results document with its recomputed counts, ready to store."""

    training_seed: int
    condition: str
    successes: int
    valid_episodes: int
    episodes: int
    doc: Mapping[str, Any]


@dataclass(frozen=True)
class NewSubmission:
    """What :meth:`Store.add` writes (scores may be absent for a pending verification)."""

    env_id: str
    protocol_version: str
    method: str
    url: str | None
    kind: str
    content_sha256: str
    policy_name: str | None = None
    status: str = "scored"
    iqm: float | None = None
    ci_low: float | None = None
    ci_high: float | None = None
    ci_method: str | None = None
    n_runs: int = 0
    per_condition: Mapping[str, float] = field(default_factory=dict)
    results: Sequence[ScoredResult] = ()
    failure_reason: str | None = None


def method_key(method: str) -> str:
    """Case- and space-insensitive identity of a method name ("PPO v2" == "ppo  V2")."""
    return " ".join(method.lower().split())


def _now() -> datetime:
    return datetime.now(timezone.utc)


def _utc(dt: datetime) -> datetime:
    # SQLite hands timestamps back naive; they were written in UTC.
    return dt if dt.tzinfo else dt.replace(tzinfo=timezone.utc)


def _configure_sqlite(engine: Engine) -> None:
    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_conn, _record) -> None:
        # Let SQLAlchemy's "begin" event below issue BEGIN, not pysqlite.
        dbapi_conn.isolation_level = None
        cur = dbapi_conn.cursor()
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute("PRAGMA busy_timeout=30000")
        cur.execute("PRAGMA foreign_keys=ON")
        cur.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn) -> None:
        write = conn.get_execution_options().get("lb_write", False)
        conn.exec_driver_sql("BEGIN IMMEDIATE" if write else "BEGIN")


def _alembic_config(connection):
    from alembic.config import Config

    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    cfg.attributes["connection"] = connection
    return cfg


# alembic's ``context`` is a module-level proxy: two threads migrating at once
# would step on each other, so migrations in one process take turns.
_MIGRATE_LOCK = threading.Lock()
# Any 64-bit constant: PostgreSQL's advisory lock key of the leaderboard migrations.
_PG_LOCK_KEY = 0x6C62_6D69_6772_6174


def upgrade(engine: Engine, revision: str = "head") -> None:
    """Run the migrations up to ``revision`` in one write transaction.

    Processes opening the same database at once take turns: SQLite's
    ``BEGIN IMMEDIATE`` or PostgreSQL's transaction-scoped advisory lock is
    taken before alembic reads the current revision.
    """
    from alembic import command

    with _MIGRATE_LOCK, engine.execution_options(lb_write=True).begin() as conn:
        if conn.dialect.name == "postgresql":
            conn.execute(text("SELECT pg_advisory_xact_lock(:k)"), {"k": _PG_LOCK_KEY})
        command.upgrade(_alembic_config(conn), revision)


def current_revision(engine: Engine) -> str | None:
    from alembic.migration import MigrationContext

    with engine.connect() as conn:
        ctx = MigrationContext.configure(conn, opts={"version_table": VERSION_TABLE})
        return ctx.get_current_revision()


def head_revision() -> str:
    from alembic.script import ScriptDirectory

    cfg = _alembic_config(None)
    head = ScriptDirectory.from_config(cfg).get_current_head()
    assert head is not None
    return head


def _safe_url(url: str) -> str:
    """``url`` with any password hidden (it goes into error messages)."""
    try:
        return make_url(url).render_as_string(hide_password=True)
    except ArgumentError:
        return url


def make_engine(url: str) -> Engine:
    """An engine for ``url``; SQLite files get WAL, a busy timeout and immediate writes."""
    if url.startswith("sqlite"):
        path = url.split(":///", 1)[1] if ":///" in url else ""
        if path and path != ":memory:":
            Path(path).parent.mkdir(parents=True, exist_ok=True)
        engine = create_engine(url, connect_args={"timeout": 30, "check_same_thread": False})
        _configure_sqlite(engine)
        return engine
    return create_engine(url, pool_pre_ping=True)


class Store:
    """The leaderboard database.

    Parameters
    ----------
    url
        Any SQLAlchemy URL; ``sqlite:///PATH`` by default.
    secret
        The hidden-seed secret; by default ``$CONTACTBENCH_LEADERBOARD_SECRET``
        (hex) or the one generated for this database on first use.
    migrate
        Upgrade the schema on open (leave on, except in migration tests).
    """

    def __init__(self, url: str = DEFAULT_DB, *, secret: bytes | None = None,
                 migrate: bool = True) -> None:
        if "://" not in url:
            raise ValueError(f"--db must be a SQLAlchemy URL such as sqlite:///leaderboard.db; "
                             f"got {url!r}")
        self.url = url
        try:
            self.engine = make_engine(url)
        except (ImportError, ArgumentError, OSError) as exc:  # an unknown dialect: ArgumentError
            raise ValueError(f"--db {_safe_url(url)!r} cannot be used ({exc}); pass "
                             "sqlite:///PATH or postgresql+psycopg://USER@HOST/DB") from None
        self._write = self.engine.execution_options(lb_write=True)
        self._secret = secret
        self._boards: dict[tuple[str, str], tuple[tuple, tuple[Entry, ...]]] = {}
        if migrate:
            try:
                upgrade(self.engine)
            except OperationalError as exc:
                self.engine.dispose()
                raise ValueError(f"cannot open the database {_safe_url(url)!r}: "
                                 f"{str(exc.orig).strip().splitlines()[0]}; check that it "
                                 "runs and that the URL's user may create tables") from None

    def close(self) -> None:
        self.engine.dispose()

    # -- secret -----------------------------------------------------------------------

    def secret(self) -> bytes:
        """The hidden-seed secret (created once per store, race-free)."""
        if self._secret is not None:
            return self._secret
        env = os.environ.get(SECRET_ENV)
        if env:
            try:
                self._secret = bytes.fromhex(env)
            except ValueError:
                raise ValueError(f"${SECRET_ENV} must be hex (e.g. from "
                                 "`python -c 'import secrets; print(secrets.token_hex(32))'`)"
                                 ) from None
            return self._secret
        with Session(self._write) as s, s.begin():
            row = s.get(SecretRow, "hidden_seeds")
            if row is None:
                row = SecretRow(name="hidden_seeds", value_hex=_secrets.token_bytes(32).hex(),
                                created_at=_now())
                s.add(row)
            self._secret = bytes.fromhex(row.value_hex)
        return self._secret

    # -- writes -----------------------------------------------------------------------

    def _check_unique(self, s: Session, sub: NewSubmission) -> None:
        """Refuse a taken name or content; a *failed* evaluation in the way is replaced.

        A failed verification keeps its name only until its submitter tries
        again (with the fixed package, or the same one after an outage).
        """
        q = select(SubmissionRow).where(SubmissionRow.env_id == sub.env_id,
                                        SubmissionRow.protocol_version == sub.protocol_version)
        for clause, what in ((SubmissionRow.method_key == method_key(sub.method), "name"),
                             (SubmissionRow.content_sha256 == sub.content_sha256, "content")):
            row = s.scalars(q.where(clause)).first()
            if row is None:
                continue
            if row.status == "failed":
                s.delete(row)
                s.flush()
                continue
            if what == "name":
                raise DuplicateSubmission(
                    f"method name {sub.method!r} is already on the {sub.env_id} board (entry "
                    f"{row.id}, {row.method!r}); pick another name, e.g. "
                    f"{sub.method + '-2'!r}")
            raise DuplicateSubmission(
                f"duplicate submission: the same results are already on the board as entry "
                f"{row.id} ({row.method!r})")

    def add(self, sub: NewSubmission) -> int:
        """Write one submission and its results atomically; its id.

        Raises
        ------
        DuplicateSubmission
            The method name (case-insensitively) or the content is already
            stored for this env and protocol version; nothing is written.
        """
        if sub.kind not in KINDS or sub.status not in STATUSES:
            raise ValueError(f"kind must be one of {KINDS} and status one of {STATUSES}")
        try:
            with Session(self._write) as s, s.begin():
                self._check_unique(s, sub)
                row = SubmissionRow(
                    env_id=sub.env_id, protocol_version=sub.protocol_version,
                    method=sub.method, method_key=method_key(sub.method), url=sub.url,
                    kind=sub.kind, status=sub.status, content_sha256=sub.content_sha256,
                    policy_name=sub.policy_name, iqm=sub.iqm, ci_low=sub.ci_low,
                    ci_high=sub.ci_high, ci_method=sub.ci_method, n_runs=sub.n_runs,
                    per_condition_json=json.dumps(dict(sub.per_condition)),
                    failure_reason=sub.failure_reason, created_at=_now(),
                    scored_at=_now() if sub.status != "pending" else None,
                    heartbeat_at=_now() if sub.status == "pending" else None,
                    results=[ResultRow(training_seed=r.training_seed, condition=r.condition,
                                       successes=r.successes, valid_episodes=r.valid_episodes,
                                       episodes=r.episodes, doc_json=json.dumps(r.doc))
                             for r in sub.results])
                s.add(row)
                s.flush()
                return int(row.id)
        except IntegrityError:
            # Lost a race another writer won between our check and our insert
            # (possible on databases without SQLite's immediate write lock).
            with Session(self.engine) as s:
                self._check_unique(s, sub)
                s.rollback()
            raise

    def finish_verification(self, entry_id: int, *, results: Sequence[ScoredResult] = (),
                            iqm: float | None = None, ci: tuple[float, float] | None = None,
                            ci_method: str | None = None, n_runs: int = 0,
                            per_condition: Mapping[str, float] | None = None,
                            policy_name: str | None = None,
                            failure_reason: str | None = None) -> None:
        """Record the outcome of a pending verified entry: scored, or failed with a reason."""
        with Session(self._write) as s, s.begin():
            row = s.get(SubmissionRow, entry_id)
            if row is None or row.status != "pending":
                raise ValueError(f"entry {entry_id} is not a pending verification")
            row.scored_at = _now()
            if policy_name:
                row.policy_name = policy_name[:200]
            if failure_reason is not None:
                row.status, row.failure_reason = "failed", failure_reason[:4000]
                return
            assert ci is not None and per_condition is not None
            row.status, row.iqm, row.ci_low, row.ci_high = "scored", iqm, ci[0], ci[1]
            row.ci_method, row.n_runs = ci_method, n_runs
            row.per_condition_json = json.dumps(dict(per_condition))
            row.results = [ResultRow(training_seed=r.training_seed, condition=r.condition,
                                     successes=r.successes, valid_episodes=r.valid_episodes,
                                     episodes=r.episodes, doc_json=json.dumps(r.doc))
                           for r in results]

    def fail_pending(self, reason: str) -> int:
        """Mark every pending verification failed (after a restart lost their jobs)."""
        return self._fail_where(reason, SubmissionRow.status == "pending")

    def heartbeat(self, entry_ids: Sequence[int]) -> int:
        """Vouch that these pending verifications are still queued or running; how many."""
        if not entry_ids:
            return 0
        with Session(self._write) as s, s.begin():
            rows = s.scalars(select(SubmissionRow).where(
                SubmissionRow.id.in_(list(entry_ids)), SubmissionRow.status == "pending"))
            n = 0
            for row in rows:
                row.heartbeat_at = _now()
                n += 1
            return n

    @contextmanager
    def vouching(self, entry_ids: Sequence[int], every_s: float = 10.0) -> Iterator[None]:
        """Heartbeat ``entry_ids`` from a thread every ``every_s`` while the block runs.

        For a verification run outside a server (``leaderboard verify
        --db``), so that servers sharing the database do not take it for
        an orphan.
        """
        stop = threading.Event()

        def beat() -> None:
            while not stop.wait(every_s):
                try:
                    self.heartbeat(entry_ids)
                except Exception:  # a database hiccup: the next beat tries again
                    pass

        thread = threading.Thread(target=beat, name="lb-vouch", daemon=True)
        thread.start()
        try:
            yield
        finally:
            stop.set()
            thread.join(timeout=every_s + 5)

    def fail_stale(self, older_than_s: float, reason: str) -> int:
        """Mark failed the pending verifications no server has vouched for lately; how many.

        Parameters
        ----------
        older_than_s
            A pending entry whose heartbeat is older than this (or missing)
            belongs to a server that died.
        """
        from datetime import timedelta

        cutoff = _now() - timedelta(seconds=older_than_s)
        return self._fail_where(reason, SubmissionRow.status == "pending",
                                (SubmissionRow.heartbeat_at.is_(None)) |
                                (SubmissionRow.heartbeat_at < cutoff))

    def _fail_where(self, reason: str, *where) -> int:
        with Session(self._write) as s, s.begin():
            rows = s.scalars(select(SubmissionRow).where(*where))
            n = 0
            for row in rows:
                row.status, row.failure_reason, row.scored_at = "failed", reason, _now()
                n += 1
            return n

    # -- reads ------------------------------------------------------------------------

    @staticmethod
    def _entry(row: SubmissionRow) -> Entry:
        return Entry(id=row.id, env_id=row.env_id, protocol_version=row.protocol_version,
                     method=row.method, url=row.url, kind=row.kind, status=row.status,
                     iqm=row.iqm, ci_low=row.ci_low, ci_high=row.ci_high,
                     ci_method=row.ci_method, n_runs=row.n_runs,
                     per_condition=json.loads(row.per_condition_json or "{}"),
                     created_at=_utc(row.created_at), failure_reason=row.failure_reason)

    def get(self, entry_id: int) -> Entry | None:
        with Session(self.engine) as s:
            row = s.get(SubmissionRow, entry_id)
            return None if row is None else self._entry(row)

    def entries(self, env_id: str, protocol_version: str) -> list[Entry]:
        """Every entry of one board: scored ones ranked first, then pending, then failed.

        Ranking: IQM descending, then the CI's lower end descending (the
        surer of two equal scores first), then submission order.
        """
        return list(self.board(env_id, protocol_version)[1])

    def board(self, env_id: str, protocol_version: str) -> tuple[tuple, tuple[Entry, ...]]:
        """``(fingerprint, ranked entries)``; the fingerprint changes whenever the board does.

        A board changes only by an insert, a delete or a (re)scoring, each of
        which moves the fingerprint (count, max id, max scoring time, id sum);
        reading it is far cheaper than loading the board, and it sees other
        processes' writes, so the loaded board is cached on it.
        """
        where = (SubmissionRow.env_id == env_id,
                 SubmissionRow.protocol_version == protocol_version)
        with Session(self.engine) as s:
            fingerprint = tuple(s.execute(select(
                func.count(), func.max(SubmissionRow.id), func.max(SubmissionRow.scored_at),
                func.sum(SubmissionRow.id)).where(*where)).one())
            cached = self._boards.get((env_id, protocol_version))
            if cached is not None and cached[0] == fingerprint:
                return cached
            rows = s.scalars(select(SubmissionRow).where(*where)).all()
            entries = tuple(rank_entries([self._entry(r) for r in rows]))
        self._boards[(env_id, protocol_version)] = (fingerprint, entries)
        return fingerprint, entries

    def results_docs(self, entry_id: int) -> list[dict[str, Any]]:
        """The stored results documents of an entry (operator use only: hidden seeds)."""
        with Session(self.engine) as s:
            rows = s.scalars(select(ResultRow).where(ResultRow.submission_id == entry_id)
                             .order_by(ResultRow.id)).all()
            return [json.loads(r.doc_json) for r in rows]

    def counts(self) -> dict[str, int]:
        """Rows per table (what the bad-input tests compare before and after)."""
        with Session(self.engine) as s:
            return {t.__tablename__: int(s.scalar(select(func.count()).select_from(t)) or 0)
                    for t in (SubmissionRow, ResultRow, SecretRow)}


def rank_entries(entries: Sequence[Entry]) -> list[Entry]:
    """Sort (see :meth:`Store.entries`) and number the scored entries 1, 2, ..."""
    from dataclasses import replace

    scored = sorted((e for e in entries if e.status == "scored"),
                    key=lambda e: (-(e.iqm or 0.0), -(e.ci_low or 0.0), e.created_at, e.id))
    rest = sorted((e for e in entries if e.status != "scored"),
                  key=lambda e: (e.status != "pending", e.created_at, e.id))
    return [replace(e, rank=i + 1) for i, e in enumerate(scored)] + list(rest)


__all__ = ["DEFAULT_DB", "KINDS", "SECRET_ENV", "DuplicateSubmission", "Entry", "NewSubmission",
           "ScoredResult", "Store", "current_revision", "head_revision", "method_key",
           "rank_entries", "upgrade"]
