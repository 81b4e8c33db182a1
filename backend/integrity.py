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
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass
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
