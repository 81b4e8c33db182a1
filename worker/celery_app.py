"""The Celery application of the NacreLab workers (and of anyone who enqueues a job by name).

This module imports no Numba (of the engine only `engine.paths`, through `contract.config`), so the
prefork parent of `nacrelab worker` and the API process can both import it: the parent must never
start Numba's threads before it forks its child (see `nacrelab/cmd_worker.py`), and the API
enqueues by task name only.

Choices, after Celery's user guide (`tasks.rst`, `optimizing.rst`):

- JSON only, in and out (`accept_content`, `task_serializer`, `result_serializer`): a message can
  carry a job id and nothing executable. Results are not stored in Celery at all: the terminal
  state of a job is `D/jobs/<id>/outcome.json` (see docs/CONTRACTS-internal.md).
- Late acknowledgement, `task_reject_on_worker_lost`, prefetch 1: a job is acknowledged only
  after its outcome is on disk, a child killed mid-job puts its message back at once, and a busy
  worker never holds a second job that an idle worker could run.
- One explicit queue, `jobs`, and `task_create_missing_queues=False`: a typo in a queue name is an
  error, not a queue that nobody consumes. These and the serializers are `contract.tasks.celery_conf`,
  the settings the API's producer app shares.
- `visibility_timeout` above the longest allowed job (`contract.tasks.visibility_timeout_s`): a
  long healthy job is never delivered twice. A job lost with its whole worker host (no child left
  to report the loss) is requeued by the backend's reaper when its heartbeat key expires, long before.
- The broker is Redis (`REDIS_URL`); the worker reconnects forever, so a restarted Redis is a pause,
  not an outage. Messages are sent to the anonymous exchange with the queue name as routing key
  (Celery does so for a `direct` queue named without an explicit routing key), so no binding
  table is needed: a Redis that lost its data still routes new messages to `jobs`.
"""

from __future__ import annotations

import os
from typing import Any

from celery import Celery

from contract import tasks
from contract.config import redis_url
from contract.tasks import QUEUE, TASK_NAME

#: The longest wall time any job may run [s] and the grace between the soft limit (the task writes a
#: "failed: wall time" outcome) and the hard kill [s]: the variables the backend's settings read.
MAX_JOB_WALL_S = tasks.max_wall_time_s()
HARD_LIMIT_GRACE_S = tasks.hard_limit_grace_s()


def make_app(broker: str | None = None) -> Celery:
    """Build the Celery app (broker: `REDIS_URL` unless given)."""
    app = Celery("nacrelab", broker=broker or redis_url(), include=["worker.tasks"])
    app.conf.update(
        **tasks.celery_conf(MAX_JOB_WALL_S, HARD_LIMIT_GRACE_S),
        event_serializer="json",
        result_backend=None,
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        worker_prefetch_multiplier=1,
        task_soft_time_limit=MAX_JOB_WALL_S,
        task_time_limit=MAX_JOB_WALL_S + HARD_LIMIT_GRACE_S,
        broker_connection_max_retries=None,
        # On SIGTERM (serve's Ctrl-C, `docker compose stop`) wait a little for the running job, then
        # stop it and put its message back (Celery >= 5.5 "soft shutdown"): the next worker resumes
        # it from its checkpoint instead of the job waiting for the visibility timeout.
        worker_soft_shutdown_timeout=float(os.environ.get("NACRELAB_SOFT_SHUTDOWN_S", 10)),
        worker_enable_soft_shutdown_on_idle=True,
        worker_send_task_events=False,
        task_send_sent_event=False,
    )
    from worker.presence import Presence  # this worker's key in Redis, busy or idle (the API counts them)

    app.steps["worker"].add(Presence)
    return app


app = make_app()


def enqueue_job(job_id: str, time_limit_s: float | None = None, celery_app: Celery | None = None) -> Any:
    """Send `nacrelab.run_job(job_id)` to the `jobs` queue (what the backend's dispatcher does).

    `time_limit_s` is the job's wall time limit (the user's); the soft limit makes the task write a
    failed outcome, the hard limit, a minute later, kills the child.
    """
    options = {} if time_limit_s is None else tasks.time_limits(time_limit_s, HARD_LIMIT_GRACE_S)
    return (celery_app or app).send_task(TASK_NAME, args=[job_id], queue=QUEUE, **options)
