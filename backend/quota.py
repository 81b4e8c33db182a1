"""The per-user disk quota on stored results (`NACRELAB_USER_QUOTA_BYTES`, `nacrelab user quota`).

A job's stored bytes are measured once, when the registry takes its outcome (`record_stored_bytes`,
called by `backend.sync`): its result file and its progress trace, what stays in the data directory
after the job ended (the checkpoint is the running job's and goes with the outcome; a purge removes
any left). A user's usage is the sum over their jobs not purged: one indexed SQL sum per submission,
no folder walked per request.

A submission that would store something new (a new job, a study with at least one new point) is
refused with 409 while the projected usage is at or over the quota; one answered by an identical job
of yours (deduplicated) stores nothing and is accepted. The projected usage is the stored bytes plus
what the user's unfinished jobs (queued, dispatched, running) are expected to add: their particles
times this registry's measured bytes per particle (the sum of `stored_bytes` over the sum of
`particles` of the finished jobs with a measured result, any user's). The estimate is the mean of
what this server stored, so a job of many more states than usual is under-counted; a fresh
registry with no measured result has no estimate and counts unfinished jobs as 0 until its first
result. A submission is checked against what was stored and reserved before it, so one submission
(a job, a study of at most `max_sweep_size` points) may still carry the usage past the quota.
"""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import func, select, true
from sqlalchemy.orm import Session

from backend.core.config import API_PREFIX, QUOTA_ENV, Settings
from backend.errors import InputError
from backend.models import Job, User
from contract.states import TERMINAL


@dataclass(frozen=True)
class Usage:
    used_bytes: int  # the sum of stored_bytes over the user's jobs not purged
    quota_bytes: int | None  # None: no quota
    stored_jobs: int  # jobs with a stored result (not purged, stored_bytes > 0)
    pinned_jobs: int
    reserved_bytes: int = 0  # what the user's unfinished jobs are expected to store (`reserved_bytes`)
    unfinished_jobs: int = 0  # queued, dispatched or running

    @property
    def projected_bytes(self) -> int:
        return self.used_bytes + self.reserved_bytes

    @property
    def over(self) -> bool:
        return self.quota_bytes is not None and self.projected_bytes >= self.quota_bytes

    @property
    def free_bytes(self) -> int | None:
        """quota - projected usage (0 at or over the quota); None: no quota."""
        return None if self.quota_bytes is None else max(0, self.quota_bytes - self.projected_bytes)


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


def bytes_per_particle(session: Session) -> float | None:
    """This registry's stored bytes per requested particle over finished jobs with a measured result
    (None: none yet). One indexed aggregate."""
    stored, particles = session.execute(
        select(func.coalesce(func.sum(Job.stored_bytes), 0), func.coalesce(func.sum(Job.particles), 0))
        .where(Job.status.in_(TERMINAL), Job.purged.is_(None), Job.stored_bytes > 0, Job.particles > 0)).one()
    return float(stored) / float(particles) if particles else None


def reserved_of(session: Session, user: User) -> tuple[int, int]:
    """(bytes the user's unfinished jobs are expected to store, how many there are)."""
    particles, count = session.execute(
        select(func.coalesce(func.sum(Job.particles), 0), func.count())
        .where(Job.owner_id == user.id, Job.status.not_in(TERMINAL))).one()
    if not count:
        return 0, 0
    per = bytes_per_particle(session)
    return (0 if per is None else int(round(per * float(particles)))), int(count)


def usage_of(session: Session, settings: Settings, user: User) -> Usage:
    live = (Job.owner_id == user.id, Job.purged.is_(None))
    used, stored = session.execute(select(func.coalesce(func.sum(Job.stored_bytes), 0),
                                          func.count(Job.stored_bytes).filter(Job.stored_bytes > 0))
                                   .where(*live)).one()
    pinned = session.scalar(select(func.count()).select_from(Job).where(*live, Job.pinned == true())) or 0
    reserved, unfinished = reserved_of(session, user)
    return Usage(int(used or 0), quota_for(user, settings), int(stored or 0), int(pinned), reserved, unfinished)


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
    pending = (f" plus about {usage.reserved_bytes} bytes ({human(usage.reserved_bytes)}) that {usage.unfinished_jobs} "
               "unfinished job(s) are expected to store" if usage.unfinished_jobs else "")
    raise InputError([{
        "field": "quota", "loc": ["body"], "value": usage.projected_bytes,
        "allowed": f"< {quota} bytes of stored and expected results",
        "msg": (f"stored results of {user.name}: {usage.used_bytes} bytes ({human(usage.used_bytes)}) in "
                f"{usage.stored_jobs} job(s){pending}, at or over the quota of {quota} bytes ({human(quota)}, "
                f"{source}); {new_jobs} new job(s) refused. Free space by purging results you no longer need "
                f"(DELETE {API_PREFIX}/jobs/{{id}}/result) or wait for your running jobs to end; pinned jobs "
                f"(PUT/DELETE {API_PREFIX}/jobs/{{id}}/pin) are kept by the retention sweep but still count. An "
                "identical spec of yours is still accepted (deduplicated): it stores nothing new"),
        "type": "quota_exceeded", "quota_bytes": quota, "usage_bytes": usage.used_bytes,
        "reserved_bytes": usage.reserved_bytes, "unfinished_jobs": usage.unfinished_jobs,
        "stored_jobs": usage.stored_jobs, "pinned_jobs": usage.pinned_jobs,
        "free_space": f"DELETE {API_PREFIX}/jobs/{{id}}/result"}], status_code=409)
