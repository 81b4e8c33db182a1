"""`nacrelab jobs | show ID | cancel ID | download ID | purge ID | pin ID | unpin ID`: a running
service's jobs, over the client. `jobs` ends with your stored bytes against your quota (on stderr,
so the table on stdout stays the table).

Every call goes through `nacrelab.client.Client` (`--url`, `--token`, else `NACRELAB_URL`,
`NACRELAB_TOKEN`). Errors are one line on stderr, `nacrelab <command>: <what went wrong>`, never a
traceback; exit codes: 0 done, 1 the service refused or could not be reached (or the job had already
ended, for `cancel`), 2 bad arguments.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from typing import Any

from nacrelab.client import EXPORT_FORMATS, APIError, Client, ConnectionFailed, InputRejected, Job
from nacrelab.cmd_submit import error_text, failure, print_summary

#: `download --format` (DESIGN.md) -> the job's file; `--what` names the file itself
FORMATS = {"h5": "result.h5", "csv": "curves.csv", **EXPORT_FORMATS}
FILES = ("result.h5", "curves.csv", "export.vtu", "export.data")


def _client(args: argparse.Namespace) -> Client:
    return Client(getattr(args, "url", None) or None, getattr(args, "token", None) or None)


def _run(name: str, args: argparse.Namespace, body: Callable[[Client], int]) -> int:
    """`body(client)`, with the client's errors as one line and an exit code."""
    client = _client(args)
    try:
        return body(client)
    except (APIError, ConnectionFailed) as exc:
        if isinstance(exc, InputRejected):
            message, code = f"{exc.status_code}: {error_text(exc.response)}", 2
        else:
            message, code = failure(exc)
        print(f"nacrelab {name}: " + "; ".join(message.splitlines()), file=sys.stderr)
        return code
    except OSError as exc:  # the output file of `download`
        print(f"nacrelab {name}: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "), file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"\nnacrelab {name}: interrupted", file=sys.stderr)
        return 130
    finally:
        client.close()


def _percent(job: dict[str, Any]) -> str:
    p = job.get("progress") or {}
    frac = p.get("fraction")
    if job.get("status") == "succeeded":
        return "100%"
    return f"{100 * float(frac):.0f}%" if isinstance(frac, int | float) else "-"


def jobs_table(jobs: list[dict[str, Any]]) -> str:
    """The rows `nacrelab jobs` prints: id, status, progress, particles, created, wall time, name."""
    rows = [("ID", "STATUS", "DONE", "PARTICLES", "CREATED", "WALL_S", "NAME")]
    for j in jobs:
        wall = j.get("wall_time_s")
        rows.append((str(j.get("id")), str(j.get("status")), _percent(j), str(j.get("particles") or "-"),
                     str(j.get("created") or "-")[:19], f"{wall:.1f}" if isinstance(wall, int | float) else "-",
                     str(j.get("name") or "")))
    widths = [max(len(r[c]) for r in rows) for c in range(len(rows[0]) - 1)]
    return "\n".join("  ".join([*(r[c].ljust(widths[c]) for c in range(len(widths))), r[-1]]).rstrip() for r in rows)


def cmd_jobs(args: argparse.Namespace) -> int:
    def body(client: Client) -> int:
        found = client.jobs(status=args.status, name=args.name, limit=args.limit)
        records = [j.record for j in found]
        if args.json:
            print(json.dumps(records, indent=1))
        elif records:
            print(jobs_table(records))
        else:
            print("no jobs" + (f" with status {args.status}" if args.status else ""), file=sys.stderr)
        if not args.json:
            line = storage_line(client)
            if line:
                print(line, file=sys.stderr)
        return 0

    return _run("jobs", args, body)


def _bytes(n: int) -> str:
    size = float(n)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if size < 1024 or unit == "TiB":
            return f"{n} B" if unit == "B" else f"{size:.1f} {unit}"
        size /= 1024
    return f"{n} B"


def storage_line(client: Client) -> str | None:
    """`stored results: 1.2 GiB of a 50.0 GiB quota (3 jobs, 1 pinned); retention 90 days`, from GET /me
    (None where the service says nothing of storage: an older release)."""
    try:
        st = client.me().get("storage")
    except (APIError, ConnectionFailed):
        return None
    if not isinstance(st, dict):
        return None
    quota = st.get("quota_bytes")
    text = f"stored results: {_bytes(int(st.get('used_bytes') or 0))}"
    text += f" of a {_bytes(int(quota))} quota" if isinstance(quota, int) else " (no quota)"
    text += f" ({st.get('stored_jobs', 0)} jobs, {st.get('pinned_jobs', 0)} pinned)"
    reserved = int(st.get("reserved_bytes") or 0)
    if st.get("unfinished_jobs"):
        text += f", about {_bytes(reserved)} expected from {st['unfinished_jobs']} unfinished"
    days = st.get("retention_days")
    text += f"; unpinned results are purged {days} days after their job ended" if days else ""
    if isinstance(quota, int) and int(st.get("used_bytes") or 0) + reserved >= quota:
        text += "; at the quota: new jobs are refused until you purge some (nacrelab purge ID)"
    return text


def cmd_purge(args: argparse.Namespace) -> int:
    def body(client: Client) -> int:
        job = Job(client, {"id": args.id}).purge()
        print(f"job {job.id}: result purged (record and summary kept)")
        return 0

    return _run("purge", args, body)


def cmd_pin(args: argparse.Namespace) -> int:
    pinned = args.command == "pin"

    def body(client: Client) -> int:
        job = Job(client, {"id": args.id}).pin(pinned)
        print(f"job {job.id}: " + ("pinned (the retention sweep keeps its result)" if pinned
                                   else "unpinned (the retention rule applies again)"))
        return 0

    return _run(args.command, args, body)


def cmd_show(args: argparse.Namespace) -> int:
    def body(client: Client) -> int:
        job = client.job(args.id)
        if args.json:
            print(json.dumps(job.record, indent=1))
            return 0
        print_summary(job.record)
        r = job.record
        p = r.get("progress") or {}
        if r.get("status") in ("queued", "running") and p:
            print(f"  {'progress':<18} {_percent(r)}  " + "  ".join(f"{k} {p[k]}" for k in
                                                               ("direction", "strain", "broken_bonds") if k in p))
        for key in ("name", "owner", "created", "started", "finished", "attempts"):
            if r.get(key) not in (None, ""):
                print(f"  {key:<18} {r[key]}")
        return 0

    return _run("show", args, body)


def cmd_cancel(args: argparse.Namespace) -> int:
    def body(client: Client) -> int:
        job = client.job(args.id)
        if job.done:
            print(f"nacrelab cancel: job {job.id} had already ended ({job.status})", file=sys.stderr)
            return 1
        job.cancel()
        if job.status == "cancelled":
            print(f"job {job.id}: cancelled")
        else:
            print(f"job {job.id}: cancel requested (it stops at its next progress report)")
        return 0

    return _run("cancel", args, body)


def cmd_download(args: argparse.Namespace) -> int:
    what = args.what or FORMATS[args.format or "h5"]
    if args.what and args.format and FORMATS[args.format] != args.what:
        print(f"nacrelab download: --format {args.format} and --what {args.what} disagree", file=sys.stderr)
        return 2
    export = what.startswith("export.")
    if not export and (args.direction or args.state):
        print(f"nacrelab download: --direction and --state apply to export.vtu and export.data, not {what}",
              file=sys.stderr)
        return 2

    def body(client: Client) -> int:
        job = Job(client, {"id": args.id})
        if export:
            path = job.download_export(args.output, format=what.split(".")[1], direction=args.direction,
                                       state=args.state or "final")
        elif what == "result.h5":
            path = job.download(args.output)
        else:
            path = job.save(what, args.output)
        print(path)
        return 0

    return _run("download", args, body)


HANDLERS = {"jobs": cmd_jobs, "show": cmd_show, "cancel": cmd_cancel, "download": cmd_download,
            "purge": cmd_purge, "pin": cmd_pin, "unpin": cmd_pin}


def main(args: argparse.Namespace) -> int:
    return HANDLERS[args.command](args)


def add_parsers(sub: Any, common: Callable[[argparse.ArgumentParser], argparse.ArgumentParser]) -> None:
    """The subcommands' arguments (called by `nacrelab.cli.build_parser`)."""

    def client_flags(s: argparse.ArgumentParser) -> argparse.ArgumentParser:
        s.add_argument("--url", default=None, help="service URL (default: $NACRELAB_URL or http://127.0.0.1:8000)")
        s.add_argument("--token", default=None, help="API token (default: $NACRELAB_TOKEN)")
        return common(s)

    s = client_flags(sub.add_parser("jobs", help="list your jobs on a running service (newest first)"))
    s.add_argument("--status", "--state", dest="status", default=None,
                   choices=("queued", "running", "succeeded", "failed", "cancelled"), help="only jobs in this state")
    s.add_argument("--name", default=None, help="only jobs whose name contains this")
    s.add_argument("--limit", type=int, default=50, help="at most this many (1 to 1000; default 50)")
    s.add_argument("--json", action="store_true", help="print the job records as JSON")

    s = client_flags(sub.add_parser("show", help="one job: status, progress, summary"))
    s.add_argument("id")
    s.add_argument("--json", action="store_true", help="print the job record as JSON")

    s = client_flags(sub.add_parser("cancel", help="cancel a queued or running job"))
    s.add_argument("id")

    for name, what in (("purge", "remove a finished job's result files (its record and summary stay)"),
                       ("pin", "keep a job's result through the retention sweep"),
                       ("unpin", "let the retention rule purge a job's result again")):
        client_flags(sub.add_parser(name, help=what)).add_argument("id")

    s = client_flags(sub.add_parser("download", help="save a job's result file, curves or a particle export"))
    s.add_argument("id")
    s.add_argument("--format", choices=tuple(FORMATS), default=None,
                   help="h5 (result.h5, the default), csv (curves.csv), vtk (export.vtu), lammps (export.data)")
    s.add_argument("--what", choices=FILES, default=None, help="the same choice by file name")
    s.add_argument("--direction", choices=("axial", "transverse"), default=None,
                   help="export: the loaded direction (default: the first loaded)")
    s.add_argument("--state", choices=("reference", "initial", "init", "peak", "final"), default=None,
                   help="export: reference (alias initial), init (Σ_init), peak (Σ_max), final (default)")
    s.add_argument("-o", "--output", default=None, help="file or existing folder (default: the current folder)")
