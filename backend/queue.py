"""The queue as the service will run it, and the live workers (GET /api/v1/queue, /metrics).

Order: running jobs (longest-running first), then the jobs already sent to the broker (the workers
take them first, in the order they were sent), then the jobs waiting in the registry in the
dispatcher's own fair-share order (`backend.dispatcher.pick_fair`: the same function decides it).
That order holds until a job ends or a new one is submitted, which can move another user's job
ahead of yours (fair share), never one of your own.

Live workers: the `nacrelab:worker:<node>` presence keys each worker rewrites every few seconds
(`worker.presence`); a worker killed outright is gone from the count once its key expires.
"""

from __future__ import annotations

import json
import logging
from typing import Any

import redis
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.dispatcher import pick_fair
from backend.models import Job, User
from backend.schemas import QueueEntry, QueuePublic
from backend.timeutil import aware
from contract.redis_schema import WORKER_PREFIX
from contract.states import QUEUED, RUNNING

log = logging.getLogger("nacrelab.api")
#: The longest listing one request may ask for (`limit`).
MAX_LIMIT = 1000


def live_workers(r: redis.Redis) -> list[dict[str, Any]] | None:
    """The presence records of the live workers, or None when Redis does not answer."""
    try:
        keys = list(r.scan_iter(match=f"{WORKER_PREFIX}*", count=500))
        values = r.mget(keys) if keys else []
    except redis.RedisError as exc:
        log.warning("queue: Redis unreachable for the worker count: %s", exc)
        return None
    out = []
    for v in values:
        if v is None:  # expired between SCAN and MGET
            continue
        try:
            out.append(json.loads(v))
        except (TypeError, ValueError):
            out.append({})
    return out


def counts(session: Session) -> dict[str, int]:
    """Unfinished jobs by state and, of the queued ones, how many are in the broker."""
    running = session.scalar(select(func.count()).select_from(Job).where(Job.status == RUNNING)) or 0
    queued = session.scalar(select(func.count()).select_from(Job).where(Job.status == QUEUED)) or 0
    in_broker = session.scalar(select(func.count()).select_from(Job).where(
        Job.status == QUEUED, Job.dispatched.is_not(None))) or 0
    return {"running": int(running), "queued": int(queued), "in_broker": int(in_broker)}


def ordered(session: Session, limit: int) -> list[Job]:
    """The first `limit` unfinished jobs in the order described above."""
    jobs = list(session.scalars(select(Job).where(Job.status == RUNNING)
                                .order_by(Job.started, Job.id).limit(limit)))
    jobs += session.scalars(select(Job).where(Job.status == QUEUED, Job.dispatched.is_not(None))
                            .order_by(Job.dispatched, Job.id).limit(limit - len(jobs)))
    return jobs + pick_fair(session, limit - len(jobs))


def _entry(position: int, job: Job, user: User, progress: dict[str, Any] | None) -> QueueEntry:
    visible = user.is_admin or job.owner_id == user.id
    progress = progress or {}
    fraction = progress.get("fraction")
    return QueueEntry(
        position=position, status=job.status, owner=job.owner.name, mine=job.owner_id == user.id,
        id=job.id if visible else None, name=job.name if visible else None,
        in_broker=job.status == QUEUED and job.dispatched is not None,
        route=progress.get("route") if isinstance(progress.get("route"), str) else None,
        solver_mode=str(((job.spec or {}).get("solver") or {}).get("mode", "auto")),
        particles=job.particles, created=aware(job.created), started=aware(job.started),
        fraction=float(fraction) if isinstance(fraction, int | float) and job.status == RUNNING else None)


def queue_for(session: Session, r: redis.Redis, user: User, limit: int) -> QueuePublic:
    n = counts(session)
    entries = [_entry(i, job, user, job.progress) for i, job in enumerate(ordered(session, limit), start=1)]
    mine = next((e.position for e in entries if e.mine and e.status == QUEUED), None)
    workers = live_workers(r)
    return QueuePublic(data=entries, count=n["running"] + n["queued"], running=n["running"], queued=n["queued"],
                       workers=None if workers is None else len(workers),
                       ahead=None if mine is None else mine - 1)
