"""Registry rows follow what the workers leave at the service boundary (docs/CONTRACTS-internal.md):

- `D/jobs/<id>/outcome.json` (written atomically, last; `contract.jobfiles`): the terminal state,
  summary and error;
- Redis `nacrelab:progress:<id>` (hash of JSON fields) and `nacrelab:heartbeat:<id>`
  (`contract.redis_schema`).

A terminal row never changes again, so every accepted job ends in exactly one terminal state.
"""

from __future__ import annotations

import logging
from datetime import datetime
from typing import Any

import redis
from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.core.config import Settings
from backend.integrity import recorded_sha256
from backend.models import Job
from backend.quota import record_stored_bytes
from backend.timeutil import aware, now
from contract.jobfiles import read_outcome, write_outcome
from contract.redis_schema import cancel_key, decode_progress, heartbeat_key, progress_key
from contract.states import ACTIVE, CANCELLED, QUEUED, RUNNING, SUCCEEDED, TERMINAL

log = logging.getLogger("nacrelab.sync")


def finish(job: Job, status: str, *, error: str | None = None, summary: dict[str, Any] | None = None,
           when: datetime | None = None) -> None:
    """Move a job to its one terminal state."""
    assert status in TERMINAL
    job.status = status
    job.error = error
    if summary is not None:
        job.summary = summary
    job.finished = when or now()
    if status != SUCCEEDED:
        job.dedupe_key = None  # a failed or cancelled spec may be submitted again
    wall = (summary or {}).get("wall_time_s") if isinstance(summary, dict) else None
    if isinstance(wall, int | float):
        job.wall_time_s = float(wall)
    elif job.started is not None:
        job.wall_time_s = (aware(job.finished) - aware(job.started)).total_seconds()


def write_backend_outcome(settings: Settings, job: Job) -> None:
    """For a terminal state the backend decided (cancelled before any worker had it, worker lost for
    good): the same `outcome.json` a worker writes, so the data directory agrees with the registry
    and a late delivery of the job finds it finished. Never replaces a worker's outcome: the first
    outcome written stands, so when a worker ended the job after the last sync, the job takes the
    worker's outcome instead of the state the backend was about to record."""
    path = settings.files(job.id).outcome
    if write_outcome(path, job.status, error=job.error, attempt=job.attempts,
                     finished=aware(job.finished) or now(), written_by="backend") is None:
        outcome = read_outcome(path)
        if outcome is not None:
            _take_outcome(job, outcome)
    record_stored_bytes(settings, job)  # the quota's count of what the job left on disk


def apply_outcome(job: Job, outcome: dict[str, Any]) -> None:
    """A job that is not yet terminal takes the outcome a worker (or the backend) wrote."""
    if job.status not in TERMINAL:
        _take_outcome(job, outcome)


def _take_outcome(job: Job, outcome: dict[str, Any]) -> None:
    summary = outcome.get("summary") if isinstance(outcome.get("summary"), dict) else None
    error = outcome.get("error")
    attempt = outcome.get("attempt")
    if isinstance(attempt, int) and not isinstance(attempt, bool) and attempt > job.attempts:
        job.attempts = attempt  # deliveries the broker made by itself (a pool child killed and requeued)
    # the status is terminal: `read_outcome` reads any other as failed
    finish(job, outcome["status"], error=None if error is None else str(error), summary=summary,
           when=_parse_time(outcome.get("finished")))
    job.progress = final_progress(job.progress, job.status)
    job.result_sha256 = recorded_sha256(outcome) if job.status == SUCCEEDED else None  # (backend.integrity)


def final_progress(progress: dict[str, Any] | None, status: str) -> dict[str, Any] | None:
    """The progress a terminal job keeps: its last report with the terminal status; a succeeded job's
    fraction is 1 and its ETA 0 (its last report may predate the end: the routes report between
    chunks). A job that never reported keeps none, unless it succeeded."""
    if progress is None and status != SUCCEEDED:
        return None
    out = {**(progress or {}), "status": status}
    if status == SUCCEEDED:
        out.update(fraction=1.0, eta_s=0.0)
    return out


def _read_progress(r: redis.Redis, job: Job) -> bool:
    """Store the job's progress hash in its row (and a later attempt number); whether its heartbeat
    is alive. Redis errors read as no progress and no heartbeat."""
    try:
        pipe = r.pipeline(transaction=False)
        pipe.hgetall(progress_key(job.id))
        pipe.exists(heartbeat_key(job.id))
        raw, alive = pipe.execute()
    except redis.RedisError:
        raw, alive = None, 0
    if raw:
        progress = decode_progress(raw)
        if progress != job.progress:
            job.progress = progress
        attempt = progress.get("attempt")
        if isinstance(attempt, int) and not isinstance(attempt, bool) and attempt > job.attempts:
            job.attempts = attempt
    return bool(alive)


def _parse_time(value: Any) -> datetime | None:
    if not isinstance(value, str):
        return None
    try:
        t = datetime.fromisoformat(value)
    except ValueError:
        return None
    return aware(t)


def sync_job(session: Session, settings: Settings, r: redis.Redis | None, job: Job,
             commit: bool = True) -> Job:
    """Bring one job up to date (outcome file, then progress and heartbeat). Cheap; used on reads too."""
    if job.status in TERMINAL:
        return job
    outcome = read_outcome(settings.files(job.id).outcome)
    if outcome is not None:
        if r is not None:
            # the last progress report, read before the terminal state is taken: a job that ended
            # between two polls would otherwise keep the report of the poll before (e.g. "0 %")
            _read_progress(r, job)
        apply_outcome(job, outcome)
        record_stored_bytes(settings, job)  # the result is in place before its outcome (backend.quota)
        if r is not None:
            try:  # the progress hash is not needed once the registry holds the outcome
                r.delete(cancel_key(job.id))
                r.expire(progress_key(job.id), 3600)
            except redis.RedisError:
                pass
    elif r is not None:
        alive = _read_progress(r, job)
        if alive:
            t = now()
            job.heartbeat_seen = t
            if job.status == QUEUED and job.dispatched is not None:
                job.status = RUNNING
                job.started = job.started or t
    if commit:
        session.commit()
    return job


def sync_active(session: Session, settings: Settings, r: redis.Redis | None) -> int:
    """Sync every unfinished job that has been sent to the broker; returns how many changed state."""
    jobs = session.scalars(select(Job).where(Job.status.in_(ACTIVE), Job.dispatched.is_not(None))).all()
    changed = 0
    for job in jobs:
        before = job.status
        sync_job(session, settings, r, job, commit=False)
        changed += job.status != before
        if job.cancel_requested and job.status == RUNNING and r is not None:
            try:  # re-assert after a Redis wipe
                r.set(cancel_key(job.id), "1", ex=int(job.wall_time_limit_s) + 86400, nx=True)
            except redis.RedisError:
                pass
    session.commit()
    return changed


def cancel(session: Session, settings: Settings, r: redis.Redis | None, job: Job) -> bool:
    """Cancel: a queued job is cancelled at once; a running one gets the Redis cancel flag (the worker
    stops at its next progress call and writes a `cancelled` outcome). Returns whether it was immediate."""
    sync_job(session, settings, r, job, commit=False)
    if job.status in TERMINAL:
        session.commit()
        return True
    flag_needed = job.dispatched is not None
    if job.status == QUEUED:
        finish(job, CANCELLED, error="cancelled by the user before it started")
        if not flag_needed:  # no worker will ever see it: the backend writes its outcome
            write_backend_outcome(settings, job)
        immediate = True
    else:
        job.cancel_requested = True
        immediate = False
    session.commit()
    if flag_needed and r is not None:
        try:  # a message still in the broker is skipped by the worker that receives it
            r.set(cancel_key(job.id), "1", ex=int(job.wall_time_limit_s) + 86400)
        except redis.RedisError as exc:
            log.warning("could not set the cancel flag of %s: %s", job.id, exc)
    return immediate
