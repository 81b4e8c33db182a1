"""`nacrelab user ...`: accounts in the registry (the same `--data` / `--database-url`, or
`NACRELAB_DATA_DIR` / `DATABASE_URL`, as `nacrelab serve` selects the same registry).

- `user add NAME [--admin] [--expires-days N]`: create a user and print its first token, once.
- `user token NAME [--expires-days N]`: print one more token for an existing user (e.g. after a revoke).
- `user list [--json]`: name, admin, created, last used, disabled, live tokens, expiry; never a token.
- `user revoke NAME`: delete every token of that user (their jobs and studies stay).
- `user disable NAME` / `user enable NAME`: no token of theirs is accepted until enabled again.
- `user quota NAME [BYTES|unlimited|none]`: set the user's own disk quota on stored results (50G,
  500MiB, an integer of bytes; `none`: back to the service default `NACRELAB_USER_QUOTA_BYTES`), or,
  without a value, show their usage and quota.

Tokens are stored only as SHA-256 digests. Exit codes: 0 done, 1 no such user / already exists,
2 bad arguments.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from datetime import datetime

COMMANDS = ("add", "token", "list", "revoke", "disable", "enable", "quota")


def add_parser(sub: argparse._SubParsersAction, common: Callable[[argparse.ArgumentParser], argparse.ArgumentParser]
               ) -> None:
    """The `user` subcommand and its own subcommands (cli.py calls this; `common` adds the config flags)."""
    # nothing of the backend is imported to build the parser (every subcommand builds it)
    expires = {"type": int, "default": None, "metavar": "N",
               "help": "the token stops working after N days (1 to 3650; default: never)"}
    s = sub.add_parser("user", help="manage users and their tokens")
    us = s.add_subparsers(dest="user_command", required=True)
    a = common(us.add_parser("add", help="create a user and print its token"))
    a.add_argument("name")
    a.add_argument("--admin", action="store_true")
    a.add_argument("--expires-days", **expires)
    t = common(us.add_parser("token", help="print a new token for an existing user"))
    t.add_argument("name")
    t.add_argument("--expires-days", **expires)
    ls = common(us.add_parser("list", help="users, when they were last seen, disabled, token expiry"))
    ls.add_argument("--json", action="store_true", help="one JSON list instead of a table")
    for name, what in (("revoke", "delete every token of the user"),
                       ("disable", "refuse every token of the user until enabled"),
                       ("enable", "accept the user's tokens again")):
        common(us.add_parser(name, help=what)).add_argument("name")
    q = common(us.add_parser("quota", help="set (or show) the user's disk quota on stored results"))
    q.add_argument("name")
    q.add_argument("bytes", nargs="?", default=None, metavar="BYTES|none",
                   help="50G, 500MiB, 1000000 (k/M/G/T: powers of 1000; KiB/MiB/GiB/TiB: of 1024), unlimited, "
                        "or none for the service default (NACRELAB_USER_QUOTA_BYTES); omitted: show usage and quota")


def _when(d: datetime | None, never: str = "never") -> str:
    return d.strftime("%Y-%m-%d %H:%M UTC") if d is not None else never


def _table(users: list) -> str:  # noqa: ANN001 (backend.accounts.UserInfo)
    head = ("name", "admin", "created", "last used", "disabled", "tokens", "expires")
    rows = [(u.name, "yes" if u.is_admin else "", _when(u.created), _when(u.last_used),
             "yes" if u.disabled else "", str(u.tokens), _when(u.expires, "never" if u.tokens else "-"))
            for u in users]
    widths = [max(len(r[i]) for r in (head, *rows)) for i in range(len(head))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in (head, *rows))


def _name(args: argparse.Namespace) -> str | None:
    name = args.name.strip()
    if not name or len(name) > 100:
        print(f"nacrelab user {args.user_command}: NAME must be 1 to 100 characters", file=sys.stderr)
        return None
    return name


def _check_expires(args: argparse.Namespace) -> bool:
    from backend.crud import expiry

    try:
        expiry(getattr(args, "expires_days", None))
    except ValueError as exc:
        print(f"nacrelab user {args.user_command}: --expires-days = {exc}", file=sys.stderr)
        return False
    return True


def _parse_quota(args: argparse.Namespace) -> tuple[bool, int | None]:
    """(ok, bytes) of `user quota`'s value; the error printed when it is not one."""
    from backend.core.config import QUOTA_BYTES_MAX, parse_bytes

    if getattr(args, "bytes", None) is None:
        return True, None
    if args.bytes.strip().lower() == "unlimited":  # above any disk: no quota even where the default sets one
        return True, QUOTA_BYTES_MAX
    try:
        return True, parse_bytes(args.bytes, "BYTES", "the service default, NACRELAB_USER_QUOTA_BYTES")
    except ValueError as exc:
        print(f"nacrelab user quota: {exc}", file=sys.stderr)
        return False, None


def _quota(session, settings, args: argparse.Namespace, name: str) -> None:  # noqa: ANN001
    from backend import accounts
    from backend.quota import human, usage_of

    if args.bytes is not None:
        accounts.set_quota(session, name, _parse_quota(args)[1])
    user = accounts.get_user(session, name)
    usage = usage_of(session, settings, user)
    if usage.quota_bytes is None:
        quota = "no quota"
    else:
        quota = f"quota {usage.quota_bytes} bytes ({human(usage.quota_bytes)})"
    source = "own" if user.quota_bytes is not None else "service default"
    pending = (f", about {usage.reserved_bytes} bytes ({human(usage.reserved_bytes)}) expected from "
               f"{usage.unfinished_jobs} unfinished job(s)" if usage.unfinished_jobs else "")
    print(f"{name}: {usage.used_bytes} bytes ({human(usage.used_bytes)}) stored in {usage.stored_jobs} job(s)"
          f"{pending}, {quota} ({source})")


def _run(session, args: argparse.Namespace, name: str | None, settings=None) -> int:  # noqa: ANN001 (Session)
    from backend import accounts
    from backend.crud import UserExists, create_user

    cmd = args.user_command
    try:
        if cmd == "add":
            print(create_user(session, name, admin=bool(args.admin), expires_days=args.expires_days)[1])
        elif cmd == "token":
            print(accounts.new_token(session, name, args.expires_days))
        elif cmd == "list":
            users = accounts.list_users(session)
            print(json.dumps([u.as_json() for u in users], indent=1) if args.json else _table(users))
        elif cmd == "revoke":
            n = accounts.revoke_tokens(session, name)
            print(f"revoked {n} token(s) of {name}")
        elif cmd == "quota":
            _quota(session, settings, args, name)
        else:
            changed = accounts.set_disabled(session, name, cmd == "disable")
            print(f"{name} {cmd}d" if changed else f"{name} was already {cmd}d")
    except (UserExists, accounts.NoSuchUser) as exc:
        print(f"nacrelab user {cmd}: {exc.args[0]}", file=sys.stderr)
        return 1
    return 0


def main(args: argparse.Namespace) -> int:
    from nacrelab.registry import registry_session

    if args.user_command not in COMMANDS:
        print(f"nacrelab user: unknown command {args.user_command!r}", file=sys.stderr)
        return 2
    name = _name(args) if hasattr(args, "name") else None
    if (hasattr(args, "name") and name is None) or not _check_expires(args) or not _parse_quota(args)[0]:
        return 2
    with registry_session(args) as (settings, session):
        return _run(session, args, name, settings)
