"""The reaper: a running job whose heartbeat stopped (killed worker, lost host) goes back to the
queue, up to `max_attempts` deliveries, then fails with the reason. On start, every accepted job
without a final outcome is accounted for (see `recover_on_startup`), so a wiped Redis loses no job."""

from __future__ import annotations

import logging

import redis
from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.core.config import Settings
from backend.dispatcher import requeue_lost_messages
from backend.models import Job
from backend.sync import finish, sync_job, write_backend_outcome
from backend.timeutil import aware, now
from contract.redis_schema import heartbeat_key
from contract.states import ACTIVE, CANCELLED, FAILED, QUEUED, RUNNING

log = logging.getLogger("nacrelab.reaper")


def reap(session: Session, settings: Settings, r: redis.Redis) -> list[str]:
    """Requeue or fail running jobs whose heartbeat has been missing for `heartbeat_grace_s`.

    The heartbeat key itself expires 30 s after the worker's last refresh, so a job is reaped about
    30 s + grace after its worker died. Returns the ids acted on."""
    acted = []
    t = now()
    for job in session.scalars(select(Job).where(Job.status == RUNNING)).all():
        sync_job(session, settings, r, job, commit=False)
        if job.status != RUNNING:
            continue
        try:
            alive = r.exists(heartbeat_key(job.id))
        except redis.RedisError:
            return acted  # Redis down: nothing can be judged now
        if alive:
            continue
        last = aware(job.heartbeat_seen or job.started or job.dispatched) or t
        silent = (t - last).total_seconds()
        if silent < settings.heartbeat_grace_s:
            continue
        acted.append(job.id)
        if job.cancel_requested:
            finish(job, CANCELLED, error="cancelled (its worker stopped before confirming)")
            write_backend_outcome(settings, job)
        elif job.attempts >= settings.max_attempts:
            finish(job, FAILED, error=(
                f"worker lost: no heartbeat seen for {silent:.0f} s on attempt {job.attempts}; "
                f"attempt limit {settings.max_attempts} reached"))
            write_backend_outcome(settings, job)
        else:
            log.warning("job %s lost its worker on attempt %d: requeued", job.id, job.attempts)
            job.status = QUEUED
            job.dispatched = None
            job.broker_epoch = None
            job.error = f"worker lost on attempt {job.attempts} (no heartbeat); requeued"
    session.commit()
    return acted


def recover_on_startup(session: Session, settings: Settings, r: redis.Redis | None) -> dict[str, int]:
    """Account for every accepted job without a final outcome when the API starts.

    - an outcome file exists: the job takes it (it finished while the API was down);
    - sent to a broker whose data is gone (Redis wiped): back to the queue (`requeue_lost_messages`);
    - running: its heartbeat is judged afresh from now, so a dead worker's job is requeued after the
      grace period, and a live one (API restart mid-job) keeps running untouched;
    - queued and never sent: the dispatcher sends it.
    """
    counts = {"finished": 0, "requeued": 0, "running": 0}
    for job in session.scalars(select(Job).where(Job.status.in_(ACTIVE))).all():
        before = job.status
        sync_job(session, settings, r, job, commit=False)
        if job.status not in ACTIVE:
            counts["finished"] += before != job.status
        elif job.status == RUNNING:
            job.heartbeat_seen = max(aware(job.heartbeat_seen) or now(), now())
            counts["running"] += 1
    session.commit()
    if r is not None:
        try:
            counts["requeued"] = len(requeue_lost_messages(session, r))
        except redis.RedisError as exc:
            log.warning("Redis unavailable at startup (%s): lost messages are checked later", exc)
    return counts
