"""The registry as the admin commands (`nacrelab user`, `nacrelab verify`) open it: the settings of
their --data/--redis-url/--database-url flags and a session on the database, migrated first."""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any


@contextmanager
def registry_session(args: argparse.Namespace) -> Iterator[tuple[Any, Any]]:
    """(settings, session) for the command line's configuration; the engine is disposed on exit."""
    from backend.core.config import Settings
    from backend.db import Database

    settings = Settings.from_overrides(data=getattr(args, "data", None),
                                       redis_url=getattr(args, "redis_url", None),
                                       database_url=getattr(args, "database_url", None))
    db = Database(settings)
    try:
        db.migrate()
        with db.session() as session:
            yield settings, session
    finally:
        db.dispose()
