"""`nacrelab worker-token ...`: the credentials of remote workers (docs/operations.md, "Workers on
other machines"), in the registry that `nacrelab serve` uses (same `--data` / `--database-url`).

- `worker-token add NAME [--expires-in DAYS | --expires DATE]`: create a worker token and print it,
  once (give it to the worker as `NACRELAB_WORKER_TOKEN`, by an env file, never on a command line);
  it is refused from its expiry on (default: never expires);
- `worker-token list [--json]`: name, created, last used, expires, state (enabled, disabled,
  expired); never a token;
- `worker-token revoke NAME`: delete it; a worker holding it is refused at its next request;
- `worker-token disable NAME` / `enable NAME`: refuse it until enabled again (it stays listed).

A worker token opens the worker endpoints only; a user token does not open them. Exit codes: 0 done,
1 no such token / already exists, 2 bad arguments.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from datetime import datetime


def add_parser(sub: argparse._SubParsersAction, common: Callable[[argparse.ArgumentParser], argparse.ArgumentParser]
               ) -> None:
    s = sub.add_parser("worker-token", help="manage the tokens of remote workers")
    ws = s.add_subparsers(dest="worker_token_command", required=True)
    # nothing of the backend is imported to build the parser (every subcommand builds it): the range
    # below is backend.crud.EXPIRES_DAYS_RANGE, which the command itself enforces
    lo, hi = 1, 3650
    a = common(ws.add_parser("add", help="create a worker token and print it once"))
    a.add_argument("name")
    when = a.add_mutually_exclusive_group()
    when.add_argument("--expires-in", type=int, metavar="DAYS", dest="expires_in",
                      help=f"refuse the token DAYS days from now ({lo} to {hi}; default: it never expires)")
    when.add_argument("--expires", metavar="DATE", dest="expires_on",
                      help="refuse the token from DATE on: an ISO date (00:00 UTC that day) or date-time")
    ls = common(ws.add_parser("list", help="worker tokens: name, created, last used, expires, state"))
    ls.add_argument("--json", action="store_true", help="one JSON list instead of a table")
    common(ws.add_parser("revoke", help="delete a worker token")).add_argument("name")
    common(ws.add_parser("disable", help="refuse a worker token until it is enabled again")).add_argument("name")
    common(ws.add_parser("enable", help="accept a disabled worker token again")).add_argument("name")


def _when(d: datetime | None) -> str:
    return d.strftime("%Y-%m-%d %H:%M UTC") if d is not None else "never"


def main(args: argparse.Namespace) -> int:
    from backend import worker_tokens as wt
    from nacrelab.registry import registry_session

    cmd = args.worker_token_command
    if hasattr(args, "name"):
        try:
            wt.check_name(args.name)
        except ValueError as exc:
            print(f"nacrelab worker-token {cmd}: NAME: {exc}", file=sys.stderr)
            return 2
    expires = None
    if cmd == "add":
        try:
            expires = wt.parse_expiry(args.expires_in, args.expires_on)
        except ValueError as exc:
            print(f"nacrelab worker-token add: {exc}", file=sys.stderr)
            return 2
    with registry_session(args) as (_settings, session):
        try:
            if cmd == "add":
                print(wt.add(session, args.name, expires))
            elif cmd == "revoke":
                wt.revoke(session, args.name)
                print(f"revoked worker token {args.name}")
            elif cmd in ("disable", "enable"):
                changed = wt.set_disabled(session, args.name, cmd == "disable")
                print(f"{cmd}d worker token {args.name}" if changed else f"worker token {args.name} was already {cmd}d")
            else:
                rows = wt.list_tokens(session)
                if args.json:
                    print(json.dumps([r.as_json() for r in rows], indent=1))
                else:
                    table = [("name", "created", "last used", "expires", "state")]
                    table += [(r.name, _when(r.created), _when(r.last_used), _when(r.expires), r.state) for r in rows]
                    widths = [max(len(t[i]) for t in table) for i in range(len(table[0]))]
                    print("\n".join("  ".join(c.ljust(w) for c, w in zip(t, widths, strict=True)).rstrip()
                                    for t in table))
        except (wt.WorkerTokenExists, wt.NoSuchWorkerToken) as exc:
            print(f"nacrelab worker-token {cmd}: {exc.args[0]}", file=sys.stderr)
            return 1
    return 0
