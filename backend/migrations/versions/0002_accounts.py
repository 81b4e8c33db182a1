"""Accounts: users can be disabled and show when they were last seen; tokens can expire and carry a label.

Revision ID: 0002_accounts
Revises: 0001_baseline
Create Date: 2026-12-18

- `users.disabled` (not null; existing users are enabled: server default false),
  `users.last_used` (null: not seen since this revision).
- `tokens.expires` (null: never, which every existing token keeps), `tokens.label` ("serve" marks
  `nacrelab serve`'s login token, replaced at each start; existing tokens have none, so the tokens
  that earlier `serve` starts issued stay valid until revoked: `nacrelab user revoke NAME`).

Only columns are added, so SQLite needs no table copy (its ALTER TABLE ADD COLUMN takes a constant
default); batch operations keep it that way on SQLite and are plain ALTERs on PostgreSQL.
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0002_accounts"
down_revision = "0001_baseline"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("users") as batch:
        batch.add_column(sa.Column("disabled", sa.Boolean(), server_default=sa.false(), nullable=False))
        batch.add_column(sa.Column("last_used", sa.DateTime(timezone=True), nullable=True))
    with op.batch_alter_table("tokens") as batch:
        batch.add_column(sa.Column("expires", sa.DateTime(timezone=True), nullable=True))
        batch.add_column(sa.Column("label", sa.String(length=32), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("tokens") as batch:
        batch.drop_column("label")
        batch.drop_column("expires")
    with op.batch_alter_table("users") as batch:
        batch.drop_column("last_used")
        batch.drop_column("disabled")
