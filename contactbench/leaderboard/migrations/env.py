"""Alembic environment of the leaderboard store, run programmatically by ``Store``.

The caller passes an open connection in ``config.attributes["connection"]``
(already inside a write transaction), so a migration and the version stamp
commit together or not at all.
"""

from __future__ import annotations

from alembic import context

from contactbench.leaderboard.store import VERSION_TABLE

connection = context.config.attributes.get("connection")
if connection is None:
    raise RuntimeError("run the leaderboard migrations through contactbench.leaderboard.store"
                       ".Store(url) (it passes the connection); offline mode is not supported")
# render_as_batch: SQLite alters tables by copy-and-move.
context.configure(connection=connection, version_table=VERSION_TABLE, render_as_batch=True,
                  transactional_ddl=True)
with context.begin_transaction():
    context.run_migrations()
