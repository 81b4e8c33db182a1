"""`nacrelab user add NAME [--admin]`: create a user in the registry and print its token once.

The token is stored only as its SHA-256 digest; the same `--data` / `--database-url` (or
`NACRELAB_DATA_DIR` / `DATABASE_URL`) as `nacrelab serve` selects the same registry.
"""

from __future__ import annotations

import argparse
import sys

from backend.core.config import Settings
from backend.crud import UserExists, create_user
from backend.db import Database


def main(args: argparse.Namespace) -> int:
    settings = Settings.from_overrides(data=getattr(args, "data", None),
                                       redis_url=getattr(args, "redis_url", None),
                                       database_url=getattr(args, "database_url", None))
    if args.user_command != "add":
        print(f"nacrelab user: unknown command {args.user_command!r}", file=sys.stderr)
        return 2
    name = args.name.strip()
    if not name or len(name) > 100:
        print("nacrelab user add: NAME must be 1 to 100 characters", file=sys.stderr)
        return 2
    db = Database(settings)
    try:
        db.migrate()
        with db.session() as session:
            try:
                _, token = create_user(session, name, admin=bool(args.admin))
            except UserExists as exc:
                print(f"nacrelab user add: {exc}", file=sys.stderr)
                return 1
    finally:
        db.dispose()
    print(token)
    return 0
