"""The Celery application of the NacreLab workers (and of anyone who enqueues a job by name).

This module imports neither the engine nor Numba, so the prefork parent of `nacrelab worker` and the
API process can both import it: the parent must never start Numba's threads before it forks its
child (see `nacrelab/cmd_worker.py`), and the API enqueues by task name only.

Choices, after Celery's user guide (`tasks.rst`, `optimizing.rst`):

- JSON only, in and out (`accept_content`, `task_serializer`, `result_serializer`): a message can
  carry a job id and nothing executable. Results are not stored in Celery at all: the terminal
  state of a job is `D/jobs/<id>/outcome.json` (see docs/CONTRACTS-internal.md).
- Late acknowledgement, `task_reject_on_worker_lost`, prefetch 1: a job is acknowledged only
  after its outcome is on disk, a child killed mid-job puts its message back at once, and a busy
  worker never holds a second job that an idle worker could run.
- One explicit queue, `jobs`, and `task_create_missing_queues=False`: a typo in a queue name is an
  error, not a queue that nobody consumes.
- `visibility_timeout` above the longest allowed job: the Redis transport redelivers a message that
  has not been acknowledged within the visibility timeout, so it must exceed the hard time limit,
  or a long healthy job would be run twice. A job lost with its whole worker host (no child left to
  report the loss) is requeued by the backend's reaper when its heartbeat key expires, long before.
- The broker is Redis (`REDIS_URL`); the worker reconnects forever, so a restarted Redis is a pause,
  not an outage. Messages are sent to the anonymous exchange with the queue name as routing key
  (Celery does so for a `direct` queue named without an explicit routing key), so no binding
  table is needed: a Redis that lost its data still routes new messages to `jobs`.
"""

from __future__ import annotations

import os
from typing import Any

from celery import Celery
from kombu import Queue

from nacrelab.config import redis_url

TASK_NAME = "nacrelab.run_job"
QUEUE = "jobs"

#: The longest wall time any job may run [s]: the same variable as the backend's `max_wall_time_s`
#: (a user's own limit may be lower; the backend sends it per message as Celery's time limits).
MAX_JOB_WALL_S = float(os.environ.get("NACRELAB_MAX_WALL_TIME_S") or os.environ.get("NACRELAB_MAX_JOB_WALL_S")
                       or 24 * 3600)
#: Grace between the soft limit (the task writes a "failed: wall time" outcome) and the hard kill [s]
#: (the backend's `hard_time_limit_grace_s`).
HARD_LIMIT_GRACE_S = float(os.environ.get("NACRELAB_HARD_TIME_LIMIT_GRACE_S") or 60.0)
#: Redis redelivers an unacknowledged message after this many seconds: above the hard time limit.
VISIBILITY_TIMEOUT_S = int(MAX_JOB_WALL_S + HARD_LIMIT_GRACE_S + 3600)


def make_app(broker: str | None = None) -> Celery:
    """Build the Celery app (broker: `REDIS_URL` unless given)."""
    app = Celery("nacrelab", broker=broker or redis_url(), include=["worker.tasks"])
    app.conf.update(
        accept_content=["json"],
        task_serializer="json",
        result_serializer="json",
        event_serializer="json",
        task_ignore_result=True,
        result_backend=None,
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        worker_prefetch_multiplier=1,
        task_queues=(Queue(QUEUE, routing_key=QUEUE),),
        task_default_queue=QUEUE,
        task_create_missing_queues=False,
        task_routes={TASK_NAME: {"queue": QUEUE}},
        task_soft_time_limit=MAX_JOB_WALL_S,
        task_time_limit=MAX_JOB_WALL_S + HARD_LIMIT_GRACE_S,
        broker_transport_options={"visibility_timeout": VISIBILITY_TIMEOUT_S},
        broker_connection_retry_on_startup=True,
        broker_connection_max_retries=None,
        # On SIGTERM (serve's Ctrl-C, `docker compose stop`) wait a little for the running job, then
        # stop it and put its message back (Celery >= 5.5 "soft shutdown"): the next worker resumes
        # it from its checkpoint instead of the job waiting for the visibility timeout.
        worker_soft_shutdown_timeout=float(os.environ.get("NACRELAB_SOFT_SHUTDOWN_S", 10)),
        worker_enable_soft_shutdown_on_idle=True,
        worker_send_task_events=False,
        task_send_sent_event=False,
    )
    return app


app = make_app()


def enqueue_job(job_id: str, time_limit_s: float | None = None, celery_app: Celery | None = None) -> Any:
    """Send `nacrelab.run_job(job_id)` to the `jobs` queue (what the backend's dispatcher does).

    `time_limit_s` is the job's wall time limit (the user's); the soft limit makes the task write a
    failed outcome, the hard limit, a minute later, kills the child.
    """
    options: dict[str, Any] = {}
    if time_limit_s is not None:
        options["soft_time_limit"] = float(time_limit_s)
        options["time_limit"] = float(time_limit_s) + HARD_LIMIT_GRACE_S
    return (celery_app or app).send_task(TASK_NAME, args=[job_id], queue=QUEUE, **options)
