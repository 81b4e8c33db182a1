"""Registry rows follow what the workers leave at the service boundary (docs/CONTRACTS-internal.md):

- `D/jobs/<id>/outcome.json` (written atomically, last): the terminal state, summary and error;
- Redis `nacrelab:progress:<id>` (hash of JSON fields) and `nacrelab:heartbeat:<id>` (EX 30 s).

A terminal row never changes again, so every accepted job ends in exactly one terminal state.
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
from datetime import datetime
from typing import Any

import redis
from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.broker import cancel_key, decode_progress, heartbeat_key, progress_key
from backend.core.config import Settings
from backend.models import ACTIVE, CANCELLED, FAILED, QUEUED, RUNNING, TERMINAL, Job
from backend.timeutil import aware, now

log = logging.getLogger("nacrelab.sync")


def read_outcome(settings: Settings, job_id: str) -> dict[str, Any] | None:
    path = settings.outcome_path(job_id)
    try:
        text = path.read_text()
    except (FileNotFoundError, NotADirectoryError):
        return None
    try:
        data = json.loads(text)
    except ValueError:
        # outcome.json is replaced atomically, so a bad one is a broken worker, not a partial write
        return {"status": FAILED, "summary": None, "error": f"unreadable outcome file {path.name}"}
    return data if isinstance(data, dict) else {"status": FAILED, "summary": None,
                                                "error": "outcome file is not a JSON object"}


def finish(job: Job, status: str, *, error: str | None = None, summary: dict[str, Any] | None = None,
           when: datetime | None = None) -> None:
    """Move a job to its one terminal state."""
    assert status in TERMINAL
    job.status = status
    job.error = error
    if summary is not None:
        job.summary = summary
    job.finished = when or now()
    if status != "succeeded":
        job.dedupe_key = None  # a failed or cancelled spec may be submitted again
    wall = (summary or {}).get("wall_time_s") if isinstance(summary, dict) else None
    if isinstance(wall, int | float):
        job.wall_time_s = float(wall)
    elif job.started is not None:
        job.wall_time_s = (aware(job.finished) - aware(job.started)).total_seconds()


def write_backend_outcome(settings: Settings, job: Job) -> None:
    """For a terminal state the backend decided (cancelled before any worker had it, worker lost for
    good): the same `outcome.json` a worker writes, so the data directory agrees with the registry
    and a late delivery of the job finds it finished. Never replaces a worker's outcome."""
    path = settings.outcome_path(job.id)
    if path.exists():
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {"status": job.status, "summary": None, "error": job.error, "attempt": job.attempts,
            "finished": (aware(job.finished) or now()).isoformat(), "written_by": "backend"}
    fd, tmp = tempfile.mkstemp(prefix=".outcome.", suffix=".tmp", dir=path.parent)
    with os.fdopen(fd, "w") as f:
        json.dump(data, f)
    if not path.exists():
        os.replace(tmp, path)
    else:
        os.unlink(tmp)


def apply_outcome(job: Job, outcome: dict[str, Any]) -> None:
    if job.status in TERMINAL:
        return
    status = outcome.get("status")
    summary = outcome.get("summary") if isinstance(outcome.get("summary"), dict) else None
    error = outcome.get("error")
    if status not in TERMINAL:
        status, error = FAILED, f"worker reported an unknown outcome status {status!r}"
    attempt = outcome.get("attempt")
    if isinstance(attempt, int) and not isinstance(attempt, bool) and attempt > job.attempts:
        job.attempts = attempt  # deliveries the broker made by itself (a pool child killed and requeued)
    finish(job, status, error=None if error is None else str(error), summary=summary,
           when=_parse_time(outcome.get("finished")))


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
    outcome = read_outcome(settings, job.id)
    if outcome is not None:
        apply_outcome(job, outcome)
        if r is not None:
            try:  # the progress hash is not needed once the registry holds the outcome
                r.delete(cancel_key(job.id))
                r.expire(progress_key(job.id), 3600)
            except redis.RedisError:
                pass
    elif r is not None:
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
