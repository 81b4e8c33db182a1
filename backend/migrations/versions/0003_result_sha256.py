"""Result integrity: the SHA-256 of each job's result file, as the worker recorded it.

Revision ID: 0003_result_sha256
Revises: 0002_accounts
Create Date: 2026-12-18

`jobs.result_sha256` (null: no result, or a result written before this revision, which
`nacrelab verify` reports as unrecorded). One added column: no table copy on SQLite.
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0003_result_sha256"
down_revision = "0002_accounts"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.add_column(sa.Column("result_sha256", sa.String(length=64), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.drop_column("result_sha256")
