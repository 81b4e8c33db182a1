"""`nacrelab simulate SPEC.json -o OUT.h5 [--json]`: one job in this process, no service needed.

The spec is validated by the same pydantic models as the API (`engine.spec`); input errors print
the field, the value and the allowed range and exit with 2, never a stack trace. The summary and the
result file carry the provenance keys of `engine.provenance` (code_version, libraries, threads,
host, spec_hash), as a worker's result does.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path


def _fail(msg: str) -> int:
    print(f"nacrelab simulate: {msg}", file=sys.stderr)
    return 2


def _progress_printer(enabled: bool):
    def progress(info: dict) -> None:
        if not enabled:
            return
        eta = info.get("eta_s")
        eta_text = f"  ETA {eta:7.0f} s" if eta is not None else ""
        print(f"\r{info['direction']:>10}  strain {info['strain']:.3e}  stress {info['stress'] / 1e6:9.2f} MPa"
              f"  broken {info['broken_bonds']:6d}  {100 * info['fraction']:5.1f}%{eta_text}",
              end="", file=sys.stderr, flush=True)

    return progress


def main(args: argparse.Namespace) -> int:
    if args.data:
        os.environ["NACRELAB_DATA_DIR"] = str(Path(args.data).expanduser().resolve())
    path = Path(args.spec)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        return _fail(f"spec file not found: {path}")
    except (OSError, UnicodeDecodeError) as exc:
        return _fail(f"cannot read {path}: {exc}")
    except json.JSONDecodeError as exc:
        return _fail(f"{path} is not valid JSON: {exc}")
    from engine.spec import SpecError, validate_spec

    try:
        spec = validate_spec(data)
    except SpecError as exc:
        return _fail(f"invalid spec {path}:\n{exc}")

    out = Path(args.output)
    problem = _output_problem(out)
    if problem:  # before the run, not after it: a finished run must never be lost to a bad path
        return _fail(f"-o {out}: {problem}")

    import engine
    from engine.errors import SetupError, SimulationError

    try:
        result = engine.run(spec, progress=_progress_printer(not args.json and sys.stderr.isatty()))
    except (SetupError, SpecError) as exc:
        return _fail(f"cannot set up the simulation: {exc}")
    except (ArithmeticError, LookupError, ValueError) as exc:  # a defect, not the user's input
        return _fail(f"internal engine error ({type(exc).__name__}: {exc}); the spec was valid: please report it")
    except SimulationError as exc:
        return _fail(f"simulation failed: {exc}")
    from engine import provenance
    from engine.results_io import write_with_attrs

    # provenance (code version, libraries, threads, host, spec hash): in the summary and as root
    # attributes of the result file, as the worker stamps its results
    prov = provenance.provenance(spec)
    result.summary.update(prov)
    try:
        write_with_attrs(result, out, provenance.hdf5_attrs(prov))
        written = True
    except OSError as exc:  # the disk filled up or the folder went away during the run
        print(f"nacrelab simulate: could not write {out}: {exc}; the summary follows on stdout",
              file=sys.stderr)
        written = False
    if not args.json and sys.stderr.isatty():
        print(file=sys.stderr)
    from contract.jobfiles import jsonable  # the outcome file's JSON: NaN and infinities become null

    print(json.dumps(jsonable(result.summary), indent=2 if args.json else None, sort_keys=True, allow_nan=False))
    return 0 if written else 1


def _output_problem(out: Path) -> str | None:
    """Why the result file cannot be written at `out` (None when it can): checked before the run."""
    if out.is_dir():
        return "is a directory; give a file name such as OUT.h5"
    parent = out.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return f"cannot create the folder {parent}: {exc.strerror or exc}"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"the folder {parent} is not writable"
    return None

