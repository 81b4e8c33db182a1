"""Fair-share release of queued jobs into Celery.

The registry is the queue; the broker holds only `dispatch_window` jobs that no worker has started,
so a user's 200-job sweep sits in the registry, not ahead of everyone in Redis. Each free slot goes
to the user with the fewest jobs in flight (sent or running), ties to the one served longest ago,
and within a user to the oldest job: round-robin across users, FIFO within one.

Tasks are sent by name (`nacrelab.run_job`, args `[job_id]`, queue `jobs`, JSON) with the job's
wall-time limit as Celery's soft and hard time limits; no worker code is imported here.
"""

from __future__ import annotations

import logging
import uuid
from collections import defaultdict
from datetime import UTC, datetime, timedelta

import redis
from celery import Celery
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.core.config import Settings
from backend.models import Job
from backend.sync import apply_outcome
from backend.timeutil import aware, now
from contract.jobfiles import read_outcome
from contract.redis_schema import EPOCH_KEY
from contract.states import QUEUED, RUNNING
from contract.tasks import QUEUE, TASK_NAME, time_limits

log = logging.getLogger("nacrelab.dispatcher")
_EPOCH0 = datetime(1970, 1, 1, tzinfo=UTC)


def broker_epoch(r: redis.Redis) -> str:
    """An id of the broker's current data: it vanishes when Redis loses its data (wipe, flush), and
    every message sent under an older id is known to be gone."""
    epoch = r.get(EPOCH_KEY)
    if epoch is None:
        r.set(EPOCH_KEY, uuid.uuid4().hex, nx=True)
        epoch = r.get(EPOCH_KEY)
    return str(epoch)


def requeue_lost_messages(session: Session, r: redis.Redis) -> list[str]:
    """Sent-but-unstarted jobs whose message went with Redis' data go back to the registry queue."""
    epoch = broker_epoch(r)
    lost = session.scalars(select(Job).where(Job.status == QUEUED, Job.dispatched.is_not(None),
                                             Job.broker_epoch != epoch)).all()
    for job in lost:
        job.dispatched = None
        job.broker_epoch = None
        job.attempts = max(0, job.attempts - 1)  # never delivered: not an attempt
    session.commit()
    if lost:
        log.warning("%d queued job(s) lost from the broker; requeued", len(lost))
    return [j.id for j in lost]


def pick_fair(session: Session, slots: int) -> list[Job]:
    """Up to `slots` waiting jobs in fair-share order (see module docstring); changes nothing."""
    if slots <= 0:
        return []
    waiting_users = session.scalars(
        select(Job.owner_id).where(Job.status == QUEUED, Job.dispatched.is_(None)).distinct()).all()
    if not waiting_users:
        return []
    inflight: dict[int, int] = defaultdict(int)
    for owner, n in session.execute(
            select(Job.owner_id, func.count()).where(
                ((Job.status == QUEUED) & Job.dispatched.is_not(None)) | (Job.status == RUNNING))
            .group_by(Job.owner_id)):
        inflight[owner] = n
    last: dict[int, datetime] = {}
    for owner, t in session.execute(select(Job.owner_id, func.max(Job.dispatched))
                                    .where(Job.owner_id.in_(waiting_users)).group_by(Job.owner_id)):
        last[owner] = aware(t) or _EPOCH0
    queues: dict[int, list[Job]] = {}
    for owner in waiting_users:
        queues[owner] = list(session.scalars(
            select(Job).where(Job.owner_id == owner, Job.status == QUEUED, Job.dispatched.is_(None))
            .order_by(Job.created, Job.id).limit(slots)).all())
    picked: list[Job] = []
    t0 = now()
    while len(picked) < slots:
        candidates = [u for u, q in queues.items() if q]
        if not candidates:
            break
        user = min(candidates, key=lambda u: (inflight[u], last.get(u, _EPOCH0), u))
        picked.append(queues[user].pop(0))
        inflight[user] += 1
        last[user] = t0 + timedelta(microseconds=len(picked))  # "served just now", in pick order
    return picked


def in_broker(session: Session) -> int:
    return int(session.scalar(select(func.count()).select_from(Job).where(
        Job.status == QUEUED, Job.dispatched.is_not(None))) or 0)


def send(celery: Celery, job: Job, settings: Settings) -> str:
    task_id = f"{job.id}-{job.attempts + 1}"
    celery.send_task(TASK_NAME, args=[job.id], queue=QUEUE, routing_key=QUEUE, task_id=task_id,
                     **time_limits(job.wall_time_limit_s, settings.hard_time_limit_grace_s),
                     serializer="json", retry=True,
                     retry_policy={"max_retries": 2, "interval_start": 0.2, "interval_step": 0.5})
    return task_id


def dispatch_once(session: Session, settings: Settings, r: redis.Redis, celery: Celery) -> list[str]:
    """Fill the broker window fairly; returns the ids sent. A job is sent before its row is marked,
    so a crash in between re-sends it (the worker skips a job that already has an outcome) rather
    than losing it."""
    requeue_lost_messages(session, r)
    epoch = broker_epoch(r)
    slots = settings.dispatch_window - in_broker(session)
    sent: list[str] = []
    for job in pick_fair(session, slots):
        outcome = read_outcome(settings.files(job.id).outcome)
        if outcome is not None:  # it ended after all (a requeued job whose worker was alive)
            apply_outcome(job, outcome)
            session.commit()
            continue
        try:
            task_id = send(celery, job, settings)
        except Exception as exc:  # broker down: try again on the next tick
            log.warning("could not send job %s to the broker: %s", job.id, exc)
            break
        job.dispatched = now()
        job.broker_epoch = epoch
        job.task_id = task_id
        job.attempts += 1
        session.commit()
        sent.append(job.id)
    return sent
