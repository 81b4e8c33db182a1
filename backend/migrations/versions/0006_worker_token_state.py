"""Worker tokens can expire and be disabled (`nacrelab worker-token add --expires-in DAYS`, `disable`).

Revision ID: 0006_worker_token_state
Revises: 0005_worker_tokens
Create Date: 2027-01-08

- `worker_tokens.expires` (null: never expires; so every existing worker token keeps working),
- `worker_tokens.disabled` (not null; existing tokens are enabled: server default false).

Two added columns; batch operations keep SQLite's table as it is and are plain ALTERs on PostgreSQL.
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0006_worker_token_state"
down_revision = "0005_worker_tokens"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("worker_tokens") as batch:
        batch.add_column(sa.Column("expires", sa.DateTime(timezone=True), nullable=True))
        batch.add_column(sa.Column("disabled", sa.Boolean(), server_default=sa.false(), nullable=False))


def downgrade() -> None:
    with op.batch_alter_table("worker_tokens") as batch:
        batch.drop_column("disabled")
        batch.drop_column("expires")
