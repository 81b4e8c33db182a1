"""Purge: when a job's result files were removed (DELETE /api/v1/jobs/{id}/result).

Revision ID: 0004_result_purged
Revises: 0003_result_sha256
Create Date: 2026-12-18

`jobs.purged` (null: not purged). One added column: no table copy on SQLite.
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0004_result_purged"
down_revision = "0003_result_sha256"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.add_column(sa.Column("purged", sa.DateTime(timezone=True), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.drop_column("purged")
