"""Verified entries: a status (scored / pending / failed), the failure reason, the CI method.

Rows written before this revision were all scored self-reports on the
training-seed bootstrap, which the server defaults record.

Revision ID: 0002
Revises: 0001
Create Date: 2025-01-02
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("lb_submissions") as batch:
        batch.add_column(sa.Column("status", sa.String(16), nullable=False,
                                   server_default="scored"))
        batch.add_column(sa.Column("policy_name", sa.String(200), nullable=True))
        batch.add_column(sa.Column("ci_method", sa.String(16), nullable=True,
                                   server_default="runs"))
        batch.add_column(sa.Column("failure_reason", sa.Text, nullable=True))
        batch.add_column(sa.Column("scored_at", sa.DateTime(timezone=True), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("lb_submissions") as batch:
        for name in ("scored_at", "failure_reason", "ci_method", "policy_name", "status"):
            batch.drop_column(name)
