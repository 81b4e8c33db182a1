"""`nacrelab worker-token ...`: the credentials of remote workers (docs/operations.md, "Workers on
other machines"), in the registry that `nacrelab serve` uses (same `--data` / `--database-url`).

- `worker-token add NAME`: create a worker token and print it, once (give it to the worker as
  `NACRELAB_WORKER_TOKEN`, by an env file, never on a command line);
- `worker-token list [--json]`: name, created, last used; never a token;
- `worker-token revoke NAME`: delete it; a worker holding it is refused at its next request.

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
    common(ws.add_parser("add", help="create a worker token and print it once")).add_argument("name")
    ls = common(ws.add_parser("list", help="worker tokens: name, created, last used"))
    ls.add_argument("--json", action="store_true", help="one JSON list instead of a table")
    common(ws.add_parser("revoke", help="delete a worker token")).add_argument("name")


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
    with registry_session(args) as (_settings, session):
        try:
            if cmd == "add":
                print(wt.add(session, args.name))
            elif cmd == "revoke":
                wt.revoke(session, args.name)
                print(f"revoked worker token {args.name}")
            else:
                rows = wt.list_tokens(session)
                if args.json:
                    print(json.dumps([{"name": r.name, "created": r.created.isoformat(),
                                       "last_used": r.last_used.isoformat() if r.last_used else None}
                                      for r in rows], indent=1))
                else:
                    table = [("name", "created", "last used")]
                    table += [(r.name, _when(r.created), _when(r.last_used)) for r in rows]
                    widths = [max(len(t[i]) for t in table) for i in range(3)]
                    print("\n".join("  ".join(c.ljust(w) for c, w in zip(t, widths, strict=True)).rstrip()
                                    for t in table))
        except (wt.WorkerTokenExists, wt.NoSuchWorkerToken) as exc:
            print(f"nacrelab worker-token {cmd}: {exc.args[0]}", file=sys.stderr)
            return 1
    return 0
