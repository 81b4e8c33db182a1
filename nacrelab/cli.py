"""The `nacrelab` console script: argument parsing only; each subcommand lives in its own module.

Configuration is flags, else environment variables (`NACRELAB_DATA_DIR`, `REDIS_URL`,
`DATABASE_URL`), the same for every subcommand.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from nacrelab import extras

# subcommand -> "module:function"; the function takes the parsed namespace and returns an exit code.
HANDLERS = {
    "simulate": "nacrelab.cmd_simulate:main",
    "serve": "nacrelab.cmd_serve:main",
    "worker": "nacrelab.cmd_worker:main",
    "user": "nacrelab.cmd_user:main",
    "worker-token": "nacrelab.cmd_worker_token:main",
    "submit": "nacrelab.cmd_submit:main",
    "verify": "nacrelab.cmd_verify:main",
    "jobs": "nacrelab.cmd_jobs:main",
    "show": "nacrelab.cmd_jobs:main",
    "cancel": "nacrelab.cmd_jobs:main",
    "download": "nacrelab.cmd_jobs:main",
    "purge": "nacrelab.cmd_jobs:main",
    "pin": "nacrelab.cmd_jobs:main",
    "unpin": "nacrelab.cmd_jobs:main",
}


def version_text() -> str:
    """What `nacrelab --version` prints: the package version and the code key of the results this
    installation makes (`engine.provenance.code_version()["key"]`), with the commit where known."""
    from engine import provenance

    cv = provenance.code_version()
    commit = f", commit {cv['commit'][:12]}{' (modified)' if cv.get('dirty') else ''}" if cv.get("commit") else ""
    return f"nacrelab {cv['package']} (code_version {cv['key']}{commit})"


class _Version(argparse.Action):
    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS, **kw: object) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS,
                         help="print the package version and the code_version key, and exit")

    def __call__(self, parser: argparse.ArgumentParser, *args: object) -> None:
        print(version_text())
        parser.exit()


def _common(s: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The configuration flags, accepted after the subcommand too (`nacrelab user add x --data D`);
    SUPPRESS keeps a global flag given before the subcommand from being reset to None."""
    s.add_argument("--data", default=argparse.SUPPRESS, help="data directory (same as the global --data)")
    s.add_argument("--redis-url", default=argparse.SUPPRESS, help="Redis URL (same as the global flag)")
    s.add_argument("--database-url", default=argparse.SUPPRESS, help="SQLAlchemy URL (same as the global flag)")
    return s


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="nacrelab",
        description="DEM simulation of brick-and-mortar composites (Radi et al., JMPS 2019).",
    )
    p.add_argument("--version", action=_Version)
    p.add_argument("--data", default=None, help="data directory (default: $NACRELAB_DATA_DIR)")
    p.add_argument("--redis-url", default=None, help="Redis URL (default: $REDIS_URL)")
    p.add_argument("--database-url", default=None, help="SQLAlchemy URL (default: $DATABASE_URL)")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    s = _common(sub.add_parser("simulate", help="run one job in this process, no service needed"))
    s.add_argument("spec", help="spec JSON file (SI units)")
    s.add_argument("-o", "--output", required=True, help="HDF5 result file to write")
    s.add_argument("--json", action="store_true", help="print the result summary as JSON")

    s = _common(sub.add_parser("serve", help="the whole service on this machine: API, worker, Redis, dashboard"))
    s.add_argument("--host", default="127.0.0.1")
    s.add_argument("--port", type=int, default=8000)
    s.add_argument("--workers", type=int, default=1, help="number of worker processes to start")

    s = _common(sub.add_parser("worker", help="one Celery worker"))
    s.add_argument("--threads", type=int, default=None, help="NUMBA_NUM_THREADS for this worker")
    s.add_argument("--queues", default=None, help="comma-separated queues to consume")
    s.add_argument("--name", default=None, help="Celery node name (default: nacrelab-<pid>@<host>)")
    s.add_argument("--loglevel", default="INFO", help="Celery log level")
    s.add_argument("--remote", action="store_true",
                   help="no shared data directory: specs, checkpoints and results go through the API "
                        "($NACRELAB_API_URL, $NACRELAB_WORKER_TOKEN; --data is then a scratch directory). "
                        "Without it, remote mode is chosen when both variables are set")

    from nacrelab.cmd_user import add_parser as add_user_parser  # add, token, list, revoke, disable, enable

    add_user_parser(sub, _common)
    from nacrelab.cmd_worker_token import add_parser as add_worker_token_parser

    add_worker_token_parser(sub, _common)
    from nacrelab.cmd_verify import add_parser as add_verify_parser

    add_verify_parser(sub, _common)

    s = _common(sub.add_parser("submit", help="submit a spec to a running service ($NACRELAB_URL, $NACRELAB_TOKEN)"))
    s.add_argument("spec")
    s.add_argument("--wait", action="store_true", help="show a progress bar until the job ends")
    s.add_argument("--url", default=None, help="service URL (default: $NACRELAB_URL or http://127.0.0.1:8000)")
    s.add_argument("--token", default=None, help="API token (default: $NACRELAB_TOKEN)")
    s.add_argument("--json", action="store_true", help="print the final job (or study) as JSON")

    from nacrelab.cmd_jobs import add_parsers

    add_parsers(sub, _common)  # jobs, show ID, cancel ID, download ID, purge ID, pin ID, unpin ID
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    # a command whose extra is not installed: one line naming it, before anything is imported
    lacking = extras.problem(args.command)
    if lacking is not None:
        print(f"nacrelab {args.command}: {lacking}", file=sys.stderr)
        return 2
    target = HANDLERS[args.command]
    module_name, func_name = target.split(":")
    try:
        module = importlib.import_module(module_name)
        return int(getattr(module, func_name)(args) or 0)
    except ModuleNotFoundError as exc:
        line = extras.module_problem(args.command, exc)
        if line is None:
            raise
        print(f"nacrelab {args.command}: {line}", file=sys.stderr)
        return 2
    except Exception as exc:
        lines = _settings_error_lines(exc)
        if lines is None:
            raise
        for line in lines:  # a bad NACRELAB_* setting: its own line, not a traceback
            print(f"nacrelab {args.command}: {line}", file=sys.stderr)
        return 2


def _settings_error_lines(exc: Exception) -> list[str] | None:
    """The lines of a bad service setting (`backend.core.config.settings_error_lines`), None for any
    other error. pydantic is looked up, not imported: a client command never loads it, and an error
    of pydantic's can only come from a command that did."""
    pydantic = sys.modules.get("pydantic")
    if pydantic is None or not isinstance(exc, pydantic.ValidationError):
        return None
    from backend.core.config import settings_error_lines

    return settings_error_lines(exc)


if __name__ == "__main__":
    sys.exit(main())
