"""Result integrity: each succeeded job's result file against the SHA-256 its worker recorded.

The worker hashes `D/results/<id>.h5` right after writing it and puts the hash in the job's
`outcome.json` (`result_sha256`); the registry keeps it (`Job.result_sha256`, set when the outcome
is applied). `check` re-reads the file and compares; `nacrelab verify` and
`GET /api/v1/jobs/{id}/verify` report the answer:

- `ok`: the file's hash is the recorded one;
- `mismatch`: the file changed or was damaged since it was written (a host crash, a disk, a hand);
- `missing`: the job succeeded but its file is gone;
- `unrecorded`: no hash was recorded (a result of a release before revision 0003); the file's
  hash is reported, nothing is compared;
- `no_result`: the job has not succeeded, so it has no result file;
- `purged`: the result was removed on request (DELETE /api/v1/jobs/{id}/result).

`served_result` is the check of the routes that serve a result (result.h5, curves.csv, summary.json,
plots, export.vtu/.data, states, compare): it raises `DamagedResult` (the API answers 409) for a
mismatch or a missing file, and hashes each file once per change (see `_hash_cached`).
"""

from __future__ import annotations

import logging
import os
import re
import threading
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.core.config import Settings
from backend.models import Job
from contract.integrity import file_sha256
from contract.jobfiles import read_outcome
from contract.states import SUCCEEDED

OK, MISMATCH, MISSING, UNRECORDED, NO_RESULT, PURGED = "ok", "mismatch", "missing", "unrecorded", "no_result", "purged"
#: The answers that mean the stored result cannot be trusted.
DAMAGED = (MISMATCH, MISSING)
_HEX64 = re.compile(r"[0-9a-f]{64}")
#: How many hex digits of a hash an error message shows (enough to compare by eye, not a whole line).
PREFIX = 12

log = logging.getLogger("nacrelab.integrity")


def recorded_sha256(outcome: dict[str, Any] | None) -> str | None:
    """The result hash an outcome records, if it is a well-formed SHA-256 hex digest."""
    value = (outcome or {}).get("result_sha256")
    return value if isinstance(value, str) and _HEX64.fullmatch(value) else None


@dataclass(frozen=True)
class ResultCheck:
    job_id: str
    status: str  # OK, MISMATCH, MISSING, UNRECORDED, NO_RESULT or PURGED
    recorded: str | None  # the hash recorded at write time
    actual: str | None  # the file's hash now (None: no file)

    def as_json(self) -> dict[str, Any]:
        return asdict(self)


def check(settings: Settings, job: Job) -> ResultCheck:
    """Re-hash one job's result file and compare it with the recorded hash."""
    if job.status != SUCCEEDED:
        return ResultCheck(job.id, NO_RESULT, None, None)
    if job.purged is not None:
        return ResultCheck(job.id, PURGED, job.result_sha256, None)
    files = settings.files(job.id)
    # the registry's copy; the outcome file's where the registry has none (applied before 0003)
    recorded = job.result_sha256 or recorded_sha256(read_outcome(files.outcome))
    try:
        actual = file_sha256(files.result)
    except FileNotFoundError:
        return ResultCheck(job.id, MISSING, recorded, None)
    if recorded is None:
        return ResultCheck(job.id, UNRECORDED, None, actual)
    return ResultCheck(job.id, OK if actual == recorded else MISMATCH, recorded, actual)


def verify(session: Session, settings: Settings, job_ids: list[str] | None = None) -> list[ResultCheck]:
    """Check the named jobs (unknown ids raise KeyError), or every succeeded job, oldest first."""
    if job_ids:
        jobs = []
        for job_id in job_ids:
            job = session.get(Job, job_id) if len(job_id) <= 64 else None
            if job is None:
                raise KeyError(job_id)
            jobs.append(job)
    else:
        jobs = list(session.scalars(select(Job).where(Job.status == SUCCEEDED).order_by(Job.created, Job.id)))
    return [check(settings, job) for job in jobs]


# ---- the check of the routes that serve a result ---------------------------------------------------
class DamagedResult(Exception):
    """A succeeded job's result file is not the one its worker wrote (`check.status` is MISMATCH or
    MISSING). Nothing stored is changed by raising it: not the file, the record or the outcome."""

    def __init__(self, result: ResultCheck) -> None:
        self.check = result
        super().__init__(self.message)

    @property
    def message(self) -> str:
        c = self.check
        if c.status == MISSING:
            what = "is missing"
        else:
            what = f"has SHA-256 {_prefix(c.actual)}... but {_prefix(c.recorded)}... was recorded when it was written"
        return f"The stored result of job {c.job_id} is damaged: its file results/{c.job_id}.h5 {what}."

    def as_json(self) -> dict[str, Any]:
        """The `detail` of the API's 409: the job, the verdict, both hash prefixes and what to do."""
        c = self.check
        return {
            "error": "result_damaged", "job_id": c.job_id, "status": c.status,
            "recorded_sha256_prefix": _prefix(c.recorded), "actual_sha256_prefix": _prefix(c.actual),
            "message": self.message,
            "action": (f"Nothing was changed. Restore results/{c.job_id}.h5 of the data directory from a backup "
                       f"(an operator), or re-run the job: DELETE /api/v1/jobs/{c.job_id}/result, then submit "
                       f"its spec again. GET /api/v1/jobs/{c.job_id}/verify re-checks the file."),
        }


def _prefix(digest: str | None) -> str | None:
    return digest[:PREFIX] if digest else None


# Cost: SHA-256 of a file is one full read of it plus about 1-2 s of one core per GB (hashlib, ~0.5-1
# GB/s); a lab's result of a million particles is some hundreds of MB, so hashing it on every download
# or plot would add a second or more to each request and read the disk each time. Hence the cache: a
# file is hashed on the first request after it changes (any process, once per API process), and every
# later request costs one os.stat (microseconds). The key is the file's (path, size, mtime_ns, inode,
# ctime_ns): a worker's atomic rename gives a new inode, an in-place write a new size or mtime, and
# ctime (which os.utime cannot set back) catches a write whose mtime was reset by hand. One entry per
# path (the last stamp seen), so the cache holds at most one 64-digit hash per result file.
_lock = threading.Lock()  # guards _cache and _inflight
_cache: dict[str, tuple[tuple[int, int, int, int], str]] = {}  # path -> (stamp, sha256 of the file at it)
_inflight: dict[tuple[str, tuple[int, int, int, int]], threading.Lock] = {}  # one hashing per (path, stamp)
#: Files hashed by `served_result` since the process started (or `clear_cache`): the tests' hook.
hash_count = 0


def _stamp(st: os.stat_result) -> tuple[int, int, int, int]:
    return st.st_size, st.st_mtime_ns, st.st_ino, st.st_ctime_ns


def _hash_cached(path: Path) -> str:
    """The SHA-256 of the file at `path`, from the cache while its stamp is unchanged; FileNotFoundError
    if it is missing. Thread-safe: concurrent requests for one changed file wait for one hashing."""
    global hash_count
    key = str(path)
    stamp = _stamp(os.stat(path))
    with _lock:
        hit = _cache.get(key)
        if hit is not None and hit[0] == stamp:
            return hit[1]
        gate = _inflight.setdefault((key, stamp), threading.Lock())
    with gate:
        try:
            with _lock:
                hit = _cache.get(key)
                if hit is not None and hit[0] == stamp:  # another thread hashed it while this one waited
                    return hit[1]
            digest = file_sha256(path)
            after = _stamp(os.stat(path))
            with _lock:
                hash_count += 1
                if after == stamp:  # not changed while it was read: the digest belongs to that stamp
                    _cache[key] = (stamp, digest)
        finally:  # also when the file vanished mid-read (FileNotFoundError: the caller's MISSING)
            with _lock:
                _inflight.pop((key, stamp), None)
    return digest


def clear_cache() -> None:
    """Forget every verdict (and reset `hash_count`)."""
    global hash_count
    with _lock:
        _cache.clear()
        hash_count = 0


def served_result(settings: Settings, job: Job) -> Path | None:
    """Call before opening a succeeded job's result file to serve it: the file's path when it can be
    served, None when there is no file and no recorded hash (an older result that is gone: the
    caller's 404, as before). `DamagedResult` when a hash is recorded and the file is missing or its
    hash is another. A job without a recorded hash (a release before 0003) is served unchecked."""
    files = settings.files(job.id)
    recorded = job.result_sha256 or recorded_sha256(read_outcome(files.outcome))
    if recorded is None:
        return files.result if files.result.is_file() else None
    try:
        actual = _hash_cached(files.result)
    except FileNotFoundError:
        actual = None
    if actual == recorded:
        return files.result
    result = ResultCheck(job.id, MISSING if actual is None else MISMATCH, recorded, actual)
    log.warning("damaged result of job %s: %s (recorded %s, file %s)", job.id, result.status,
                _prefix(recorded), _prefix(actual))
    raise DamagedResult(result)
