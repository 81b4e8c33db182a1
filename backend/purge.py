"""Purge: remove a finished job's result files from the data directory, keep its record.

`DELETE /api/v1/jobs/{id}/result` frees the disk a result takes (the HDF5 result, the checkpoint,
the progress trace) and keeps what is small and in the registry: the record, its summary, the
result's recorded SHA-256. A purged job is no longer a duplicate: an identical spec submitted again
runs afresh (its `dedupe_key` is cleared). Only a terminal job can be purged (a running one still
writes its files); purging twice is the same as once.
"""

from __future__ import annotations

from sqlalchemy.orm import Session

from backend.core.config import Settings
from backend.models import Job
from backend.timeutil import now


class NotFinished(RuntimeError):
    """The job is queued or running: cancel it first."""


def purge_result(session: Session, settings: Settings, job: Job) -> Job:
    """Remove the job's result, checkpoint and trace files, mark it purged (once), commit."""
    if not job.terminal:
        raise NotFinished(f"Job is {job.status}: only a finished job's result can be purged (cancel it first)")
    files = settings.files(job.id)
    for path in (files.result, files.checkpoint, files.trace):
        path.unlink(missing_ok=True)
    if job.purged is None:
        job.purged = now()
    job.dedupe_key = None
    session.commit()
    return job
