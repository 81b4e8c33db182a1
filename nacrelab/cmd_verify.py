"""`nacrelab verify [JOB_ID ...] [--json]`: re-hash stored result files against the SHA-256 their
workers recorded (backend.integrity), on the registry and data directory that `nacrelab serve` uses.

Without ids, every succeeded job is checked. One line per job: its id and `ok`, `MISMATCH`,
`MISSING`, `unrecorded` (an older result, no hash recorded) or `no_result`; then a count. Exit
codes: 0 nothing damaged, 1 a result is damaged or missing, 2 bad arguments (an unknown job id).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable


def add_parser(sub: argparse._SubParsersAction, common: Callable[[argparse.ArgumentParser], argparse.ArgumentParser]
               ) -> None:
    """The `verify` subcommand (cli.py calls this; `common` adds the configuration flags)."""
    s = common(sub.add_parser("verify", help="re-check stored results against their recorded SHA-256"))
    s.add_argument("job_ids", nargs="*", metavar="JOB_ID", help="jobs to check (default: every succeeded job)")
    s.add_argument("--json", action="store_true", help="one JSON list instead of lines")


def main(args: argparse.Namespace) -> int:
    from backend.integrity import DAMAGED, verify
    from nacrelab.registry import registry_session

    with registry_session(args) as (settings, session):
        try:
            checks = verify(session, settings, list(args.job_ids))
        except KeyError as exc:
            print(f"nacrelab verify: no job {exc.args[0]!r}", file=sys.stderr)
            return 2
    if args.json:
        print(json.dumps([c.as_json() for c in checks], indent=1))
    else:
        for c in checks:
            word = c.status.upper() if c.status in DAMAGED else c.status
            print(f"{c.job_id}  {word}" + (f"  (recorded {c.recorded}, file {c.actual or 'absent'})"
                                            if c.status in DAMAGED else ""))
        counts = {s: sum(c.status == s for c in checks) for s in dict.fromkeys(c.status for c in checks)}
        print(", ".join(f"{n} {s}" for s, n in counts.items()) or "no succeeded job")
    return 1 if any(c.status in DAMAGED for c in checks) else 0
