"""Retention and quota: pinned jobs, each job's stored bytes, a per-user quota.

Revision ID: 0007_retention_quota
Revises: 0006_worker_token_state
Create Date: 2027-01-15

- `jobs.pinned` (not null; existing jobs are unpinned: server default false): the retention sweep
  skips a pinned job (PUT /api/v1/jobs/{id}/pin);
- `jobs.stored_bytes` (null: not measured; the first retention sweep after the upgrade measures the
  finished jobs of before this revision): what a job's result takes on disk, summed for the quota;
- `users.quota_bytes` (null: the service default, NACRELAB_USER_QUOTA_BYTES).

Added columns only; batch operations keep SQLite's tables and are plain ALTERs on PostgreSQL.
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0007_retention_quota"
down_revision = "0006_worker_token_state"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.add_column(sa.Column("pinned", sa.Boolean(), server_default=sa.false(), nullable=False))
        batch.add_column(sa.Column("stored_bytes", sa.BigInteger(), nullable=True))
    with op.batch_alter_table("users") as batch:
        batch.add_column(sa.Column("quota_bytes", sa.BigInteger(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("users") as batch:
        batch.drop_column("quota_bytes")
    with op.batch_alter_table("jobs") as batch:
        batch.drop_column("stored_bytes")
        batch.drop_column("pinned")
