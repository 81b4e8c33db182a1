"""`nacrelab submit SPEC.json [--wait]`: a client of a running service over its REST API.

`NACRELAB_URL` (default http://127.0.0.1:8000) and `NACRELAB_TOKEN` (or `--url`, `--token`). A spec
with a `"sweep"` is a study (`POST /studies`), otherwise a job (`POST /jobs`). The job id is printed
at once. With `--wait`, a progress bar (strain, broken bonds, ETA) is drawn until the job ends, then
its summary is printed; the exit code is 0 only for `succeeded`. An invalid spec prints the API's
422 message, one line per field, and exits 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import httpx

from contract.states import RUNNING, SUCCEEDED, TERMINAL
from nacrelab.client import (
    APIError,
    AuthenticationError,
    Client,
    ConnectionFailed,
    InputRejected,
    Job,
    Study,
    progress_parts,
)


def error_text(resp: httpx.Response) -> str:
    """The API's error body as text: one `field: message` line per entry of a 422."""
    try:
        body = resp.json()
    except ValueError:
        return resp.text.strip() or resp.reason_phrase
    detail = body.get("detail", body) if isinstance(body, dict) else body
    if isinstance(detail, list):
        lines = []
        for d in detail:
            if isinstance(d, dict):
                loc = d.get("field") or ".".join(str(x) for x in d.get("loc", []) if x != "body")
                lines.append(f"{loc}: {d.get('message') or d.get('msg') or d}" if loc else str(d.get("msg", d)))
            else:
                lines.append(str(d))
        return "\n".join(lines)
    return detail if isinstance(detail, str) else json.dumps(detail)


def failure(exc: Exception) -> tuple[str, int]:
    """What `nacrelab submit` prints for a client error, and its exit code (2: the spec was refused)."""
    if isinstance(exc, ConnectionFailed):
        return f"cannot reach {exc.base_url}: {exc.reason}", 1
    assert isinstance(exc, APIError)
    if isinstance(exc, AuthenticationError):
        return f"{exc.status_code}: {error_text(exc.response)} (set NACRELAB_TOKEN)", 1
    if isinstance(exc, InputRejected) and exc.status_code == 422:
        return f"the spec was refused:\n{error_text(exc.response)}", 2
    return f"{exc.status_code}: {error_text(exc.response)}", 1


def _fmt_eta(eta: Any) -> str:
    if not isinstance(eta, int | float) or eta < 0:
        return "--:--"
    eta = int(eta)
    if eta >= 3600:
        return f"{eta // 3600:d}:{eta % 3600 // 60:02d}:{eta % 60:02d}"
    return f"{eta // 60:02d}:{eta % 60:02d}"


def progress_line(status: str, progress: dict[str, Any] | None, width: int = 30) -> str:
    """`[#####.....]  42%  running  axial  strain 1.23e-03  broken 17  ETA 00:12`."""
    p = progress or {}
    frac = p.get("fraction")
    frac = min(max(float(frac), 0.0), 1.0) if isinstance(frac, int | float) else (1.0 if status == SUCCEEDED else 0.0)
    bar = "#" * int(round(frac * width))
    parts = [f"[{bar:.<{width}}] {frac * 100:3.0f}%", f"{status:<9}", *progress_parts(p)]
    parts.append(f"ETA {_fmt_eta(p.get('eta_s'))}")
    return "  ".join(parts)


_QUIET_S = 10.0  # without a terminal, a new line at most this often (or when the status changes)


def _draw(line: str, tty: bool, last: list, status: str = "") -> None:
    """Redraw the bar in place on a terminal; otherwise print a line now and then (logs, CI)."""
    if tty:
        sys.stderr.write("\r" + line.ljust(len(last[0]) if last else 0))
        sys.stderr.flush()
        last[:] = [line, status, time.monotonic()]
    elif not last or status != last[1] or (line != last[0] and time.monotonic() - last[2] >= _QUIET_S):
        print(line, file=sys.stderr, flush=True)
        last[:] = [line, status, time.monotonic()]


def _study_counts(study: dict[str, Any]) -> dict[str, int]:
    counts = study.get("counts")
    if isinstance(counts, dict):
        return {str(k): int(v) for k, v in counts.items() if isinstance(v, int)}
    out: dict[str, int] = {}
    for j in study.get("jobs") or []:
        s = j.get("status", "?") if isinstance(j, dict) else "?"
        out[s] = out.get(s, 0) + 1
    return out


def wait_job(job: Job, poll_s: float = 1.0) -> dict[str, Any]:
    """`Job.wait` drawing this command's own progress line (kept as it was before the client)."""
    tty = sys.stderr.isatty()
    last: list = []

    def draw(j: Job) -> None:
        _draw(progress_line(j.status, j.progress), tty, last, j.status)

    job.wait(progress=False, poll_s=poll_s, callback=draw)
    if tty:
        sys.stderr.write("\n")
    return job.record


def wait_study(study: Study, poll_s: float = 1.0) -> dict[str, Any]:
    tty = sys.stderr.isatty()
    last: list = []

    def draw(s: Study) -> None:
        counts = _study_counts(s.record)
        total = sum(counts.values()) or int(s.record.get("n_jobs") or 0) or 1
        done = sum(counts.get(k, 0) for k in TERMINAL)
        status = s.record.get("status") or (SUCCEEDED if done == total else RUNNING)
        bar = "#" * int(round(30 * done / total))
        text = ", ".join(f"{k} {v}" for k, v in sorted(counts.items()) if v)
        _draw(f"[{bar:.<30}] {done}/{total} jobs  {status:<9}  {text}", tty, last, f"{status} {done}")

    study.wait(progress=False, poll_s=poll_s, callback=draw)
    if tty:
        sys.stderr.write("\n")
    return study.record


def print_summary(job: dict[str, Any]) -> None:
    s = job.get("summary") or {}
    print(f"job {job.get('id')}: {job.get('status')}" + (f" ({job['error']})" if job.get("error") else ""))
    for key in ("E_x", "E_y", "E", "nu", "sigma_init", "sigma_max", "strain_at_max", "dissipated_energy",
                "regime", "broken_bonds", "particles", "bonds", "steps", "wall_time_s"):
        if s.get(key) is not None:
            v = s[key]
            print(f"  {key:<18} {v:.4g}" if isinstance(v, float) else f"  {key:<18} {v}")


def main(args: argparse.Namespace) -> int:
    try:
        spec = json.loads(Path(args.spec).read_text())
    except FileNotFoundError:
        print(f"nacrelab submit: no such file: {args.spec}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"nacrelab submit: {args.spec} is not valid JSON: {exc}", file=sys.stderr)
        return 2
    # --url, --token, else $NACRELAB_URL, $NACRELAB_TOKEN (the client's own defaults)
    client = Client(getattr(args, "url", None) or None, getattr(args, "token", None) or None)
    study = isinstance(spec, dict) and "sweep" in spec
    try:
        submitted = client.submit(spec)
        created = submitted.record
        ident = submitted.id
        kind = "study" if study else "job"
        # with --json, stdout is the JSON document alone (this line goes to stderr)
        print(f"{kind} {ident}: {created.get('status', 'accepted')}", flush=True,
              file=sys.stderr if getattr(args, "json", False) else sys.stdout)
        if not args.wait:
            if getattr(args, "json", False):
                print(json.dumps(created, indent=1))
            return 0
        final = wait_study(submitted) if isinstance(submitted, Study) else wait_job(submitted)
    except (APIError, ConnectionFailed) as exc:
        message, code = failure(exc)
        print(f"nacrelab submit: {message}", file=sys.stderr)
        return code
    except KeyboardInterrupt:
        print("\nnacrelab submit: stopped waiting (the job keeps running)", file=sys.stderr)
        return 130
    finally:
        client.close()
    if getattr(args, "json", False):
        print(json.dumps(final, indent=1))
    elif study:
        counts = ", ".join(f"{k} {v}" for k, v in sorted(_study_counts(final).items()) if v)
        print(f"study {ident}: {final.get('status')} ({counts})")
    else:
        print_summary(final)
    if study:
        return 0 if _study_counts(final).get(SUCCEEDED, 0) == sum(_study_counts(final).values()) else 1
    return 0 if final.get("status") == SUCCEEDED else 1
