"""Purge: remove a finished job's result files from the data directory, keep its record.

The one home of a purge, for both ways a result goes: `DELETE /api/v1/jobs/{id}/result` (its owner or
an admin) and the retention sweep (`backend.retention`, `NACRELAB_RESULT_RETENTION_DAYS`). It frees
the disk a result takes (the HDF5 result, the checkpoint, the progress trace) and keeps what is small
and in the registry: the record, its summary, the result's recorded SHA-256. A purged job is no longer
a duplicate: an identical spec submitted again runs afresh (its `dedupe_key` is cleared), and it no
longer counts towards its owner's quota (`backend.quota`). Only a terminal job can be purged (a
running one still writes its files); purging twice is the same as once.

Several API processes may purge at once (two sweeps, a sweep and a DELETE): the registry decides.
The row is marked by one conditional UPDATE (`purged IS NULL`, and for the sweep also "not pinned,
ended before the cutoff"), committed before any file is removed; the process whose UPDATE changed
the row is the one that purged it. A pin set a moment before the sweep's UPDATE therefore wins.
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import false, update
from sqlalchemy.orm import Session

from backend.core.config import Settings
from backend.models import Job
from backend.timeutil import now
from contract.states import TERMINAL


class NotFinished(RuntimeError):
    """The job is queued or running: cancel it first."""


def purge_result(session: Session, settings: Settings, job: Job, *, ended_before: datetime | None = None) -> bool:
    """Mark the job purged (once) and remove its result, checkpoint and trace files; committed.

    `ended_before` is the retention sweep's condition: the job is purged only if it is still unpinned,
    unpurged and ended before that instant when the registry is asked (otherwise nothing is done and
    no file is touched). Without it (DELETE) the files are removed even if the job was purged before,
    so a retry finishes a purge that a crash cut between the mark and the unlink.
    Returns whether this call marked the job purged."""
    if not job.terminal:
        raise NotFinished(f"Job is {job.status}: only a finished job's result can be purged (cancel it first)")
    where = [Job.id == job.id, Job.status.in_(TERMINAL), Job.purged.is_(None)]
    if ended_before is not None:
        where += [Job.pinned == false(), Job.finished < ended_before]
    marked = session.execute(update(Job).where(*where).values(purged=now(), dedupe_key=None)
                             .execution_options(synchronize_session=False)).rowcount == 1
    session.commit()
    session.refresh(job)
    if ended_before is not None and not marked:
        return False  # pinned or purged meanwhile (by another process, which removes the files)
    files = settings.files(job.id)
    for path in (files.result, files.checkpoint, files.trace):
        path.unlink(missing_ok=True)
    return marked
