"""Initial schema: self-reported submissions, their results and the hidden-seed secret.

Revision ID: 0001
Revises:
Create Date: 2025-01-01
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "lb_secrets",
        sa.Column("name", sa.String(32), primary_key=True),
        sa.Column("value_hex", sa.String(128), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
    )
    op.create_table(
        "lb_submissions",
        sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
        sa.Column("env_id", sa.String(100), nullable=False),
        sa.Column("protocol_version", sa.String(32), nullable=False),
        sa.Column("method", sa.String(64), nullable=False),
        sa.Column("method_key", sa.String(64), nullable=False),
        sa.Column("url", sa.String(300), nullable=True),
        sa.Column("kind", sa.String(16), nullable=False),
        sa.Column("content_sha256", sa.String(64), nullable=False),
        sa.Column("iqm", sa.Float, nullable=True),
        sa.Column("ci_low", sa.Float, nullable=True),
        sa.Column("ci_high", sa.Float, nullable=True),
        sa.Column("n_runs", sa.Integer, nullable=False),
        sa.Column("per_condition_json", sa.Text, nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.UniqueConstraint("env_id", "protocol_version", "method_key", name="uq_lb_method"),
        sa.UniqueConstraint("env_id", "protocol_version", "content_sha256",
                            name="uq_lb_content"),
    )
    op.create_index("ix_lb_submissions_env_id", "lb_submissions", ["env_id"])
    op.create_table(
        "lb_results",
        sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
        sa.Column("submission_id", sa.Integer,
                  sa.ForeignKey("lb_submissions.id", ondelete="CASCADE"), nullable=False),
        sa.Column("training_seed", sa.Integer, nullable=False),
        sa.Column("condition", sa.String(32), nullable=False),
        sa.Column("successes", sa.Integer, nullable=False),
        sa.Column("valid_episodes", sa.Integer, nullable=False),
        sa.Column("episodes", sa.Integer, nullable=False),
        sa.Column("doc_json", sa.Text, nullable=False),
    )
    op.create_index("ix_lb_results_submission_id", "lb_results", ["submission_id"])


def downgrade() -> None:
    op.drop_table("lb_results")
    op.drop_table("lb_submissions")
    op.drop_table("lb_secrets")
