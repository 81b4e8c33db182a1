"""The per-user disk quota on stored results (`NACRELAB_USER_QUOTA_BYTES`, `nacrelab user quota`).

A job's stored bytes are measured once, when the registry takes its outcome (`record_stored_bytes`,
called by `backend.sync`): its result file and its progress trace, what stays in the data directory
after the job ended (the checkpoint is the running job's and goes with the outcome; a purge removes
any left). A user's usage is the sum over their jobs not purged: one indexed SQL sum per submission,
no folder walked per request.

A submission that would store something new (a new job, a study with at least one new point) is
refused with 409 while the usage is at or over the quota; one answered by an identical job of yours
(deduplicated) stores nothing and is accepted. Jobs still queued or running are not counted until
they end, so a user just under the quota may queue several jobs at once: the quota bounds what is
stored when a submission is made, not what those jobs will add.
"""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import func, select, true
from sqlalchemy.orm import Session

from backend.core.config import API_PREFIX, QUOTA_ENV, Settings
from backend.errors import InputError
from backend.models import Job, User


@dataclass(frozen=True)
class Usage:
    used_bytes: int  # the sum of stored_bytes over the user's jobs not purged
    quota_bytes: int | None  # None: no quota
    stored_jobs: int  # jobs with a stored result (not purged, stored_bytes > 0)
    pinned_jobs: int

    @property
    def over(self) -> bool:
        return self.quota_bytes is not None and self.used_bytes >= self.quota_bytes


def measure(settings: Settings, job: Job) -> int:
    """Bytes of the job's result file and trace on disk now (0 for what is missing)."""
    files = settings.files(job.id)
    total = 0
    for path in (files.result, files.trace):
        try:
            total += path.stat().st_size
        except OSError:
            pass
    return total


def record_stored_bytes(settings: Settings, job: Job) -> None:
    """Measure a job that just ended (once; the caller commits)."""
    if job.terminal and job.stored_bytes is None and job.purged is None:
        job.stored_bytes = measure(settings, job)


def quota_for(user: User, settings: Settings) -> int | None:
    return user.quota_bytes if user.quota_bytes is not None else settings.user_quota_bytes


def usage_of(session: Session, settings: Settings, user: User) -> Usage:
    live = (Job.owner_id == user.id, Job.purged.is_(None))
    used, stored = session.execute(select(func.coalesce(func.sum(Job.stored_bytes), 0),
                                          func.count(Job.stored_bytes).filter(Job.stored_bytes > 0))
                                   .where(*live)).one()
    pinned = session.scalar(select(func.count()).select_from(Job).where(*live, Job.pinned == true())) or 0
    return Usage(int(used or 0), quota_for(user, settings), int(stored or 0), int(pinned))


def human(n: int) -> str:
    """1.5 GiB, 300.0 MiB, 512 B."""
    size = float(n)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if size < 1024 or unit == "PiB":
            return f"{n} B" if unit == "B" else f"{size:.1f} {unit}"
        size /= 1024
    return f"{n} B"


def check_quota(session: Session, settings: Settings, user: User, new_jobs: int) -> None:
    """409 (InputError) naming the quota, the usage and how to free space, if `new_jobs` > 0 and the
    user's stored results are at or over their quota."""
    if new_jobs <= 0:
        return
    usage = usage_of(session, settings, user)
    if not usage.over:
        return
    quota = usage.quota_bytes
    source = "this user's own quota (nacrelab user quota)" if user.quota_bytes is not None else QUOTA_ENV
    raise InputError([{
        "field": "quota", "loc": ["body"], "value": usage.used_bytes,
        "allowed": f"< {quota} bytes of stored results",
        "msg": (f"stored results of {user.name}: {usage.used_bytes} bytes ({human(usage.used_bytes)}) in "
                f"{usage.stored_jobs} job(s), at or over the quota of {quota} bytes ({human(quota)}, {source}); "
                f"{new_jobs} new job(s) refused. Free space by purging results you no longer need "
                f"(DELETE {API_PREFIX}/jobs/{{id}}/result); pinned jobs (PUT/DELETE {API_PREFIX}/jobs/{{id}}/pin) "
                "are kept by the retention sweep but still count. An identical spec of yours is still "
                "accepted (deduplicated): it stores nothing new"),
        "type": "quota_exceeded", "quota_bytes": quota, "usage_bytes": usage.used_bytes,
        "stored_jobs": usage.stored_jobs, "pinned_jobs": usage.pinned_jobs,
        "free_space": f"DELETE {API_PREFIX}/jobs/{{id}}/result"}], status_code=409)
