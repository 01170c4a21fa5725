"""Verification heartbeats: when the server running a pending verification last vouched for it.

A pending entry whose heartbeat is older than the servers' stale limit
belongs to a server that died; any server sharing the database marks it
failed. Rows written before this revision have none, so a pending one is
stale at once.

Revision ID: 0003
Revises: 0002
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("lb_submissions") as batch:
        batch.add_column(sa.Column("heartbeat_at", sa.DateTime(timezone=True), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("lb_submissions") as batch:
        batch.drop_column("heartbeat_at")
