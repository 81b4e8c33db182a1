"""Worker tokens: the credential of a worker that reaches the data directory through the API.

Revision ID: 0005_worker_tokens
Revises: 0004_result_purged
Create Date: 2026-12-18

A new table `worker_tokens` (name, SHA-256 digest of the token, created, last used); nothing else
changes, so every existing user, token and job is kept as it is.
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0005_worker_tokens"
down_revision = "0004_result_purged"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "worker_tokens",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=100), nullable=False),
        sa.Column("token_hash", sa.String(length=64), nullable=False),
        sa.Column("created", sa.DateTime(timezone=True), nullable=False),
        sa.Column("last_used", sa.DateTime(timezone=True), nullable=True),
        sa.PrimaryKeyConstraint("id"),
        sa.UniqueConstraint("name"),
        sa.UniqueConstraint("token_hash"),
    )


def downgrade() -> None:
    op.drop_table("worker_tokens")
