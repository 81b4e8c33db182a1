"""Alembic's environment for the registry: always run through `backend.migrations` (no alembic.ini).

The caller hands over a connection already inside the migration transaction, which holds the
migration lock (see `backend.migrations.migration_transaction`), so every revision, and the stamp
of a registry created by a release before migrations, commits or rolls back as one.
"""

from __future__ import annotations

from alembic import context

from backend.models import Base

connection = context.config.attributes.get("connection")
if connection is None:
    raise RuntimeError("run migrations through backend.migrations (upgrade(), or "
                       "`python -m backend.migrations`): they need the caller's locked connection")

context.configure(
    connection=connection,
    target_metadata=Base.metadata,
    # SQLite alters a table by copying it: autogenerate writes batch operations there.
    render_as_batch=connection.dialect.name == "sqlite",
    compare_type=True,
)
with context.begin_transaction():  # the caller's transaction: a no-op context here
    context.run_migrations()
