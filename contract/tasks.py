"""The job task as its producer (the API's dispatcher) and its consumers (the workers) must both see it.

- `TASK_NAME` (`nacrelab.run_job`, args `[job_id]`), sent by name to the one queue `QUEUE` (`jobs`)
  with the queue name as routing key, JSON only: a message carries a job id and nothing executable,
  and the API never imports worker code.
- Time limits: a job's wall time limit is Celery's soft limit (the task then writes a `failed`
  outcome with the reason) and the hard limit, `hard_limit_grace_s()` later, kills the pool child.
  The longest limit any job may have, `max_wall_time_s()`, and the grace are read from the same
  environment variables on both sides.
- The visibility timeout: the Redis transport redelivers a message that was not acknowledged within
  it, and a job's message is acknowledged only when the job ends (late acknowledgement), so it must
  exceed the longest hard limit, or a long healthy job would run twice. The margin (an hour) covers
  the time a message is held outside the run itself: a retry's countdown, a pool child starting.
  Every process that connects to the broker sets the same value (`celery_conf`), so none of them
  redelivers on a shorter clock.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

TASK_NAME = "nacrelab.run_job"
QUEUE = "jobs"

#: The environment variables of the longest wall time a job may have [s] (the first one set counts).
MAX_WALL_TIME_ENV = ("NACRELAB_MAX_WALL_TIME_S", "NACRELAB_MAX_JOB_WALL_S")
#: The environment variable of the grace between the soft and the hard time limit [s].
HARD_LIMIT_GRACE_ENV = "NACRELAB_HARD_TIME_LIMIT_GRACE_S"
DEFAULT_MAX_WALL_TIME_S = 24 * 3600.0
DEFAULT_HARD_LIMIT_GRACE_S = 60.0
VISIBILITY_MARGIN_S = 3600.0


def max_wall_time_s(env: Mapping[str, str] = os.environ) -> float:
    """The longest wall time any job may run [s] (a user's own limit may be lower)."""
    return float(next((env[k] for k in MAX_WALL_TIME_ENV if env.get(k)), DEFAULT_MAX_WALL_TIME_S))


def hard_limit_grace_s(env: Mapping[str, str] = os.environ) -> float:
    return float(env.get(HARD_LIMIT_GRACE_ENV) or DEFAULT_HARD_LIMIT_GRACE_S)


def visibility_timeout_s(max_wall_s: float, grace_s: float) -> int:
    """Seconds after which Redis redelivers an unacknowledged message: above the longest hard limit."""
    return int(max_wall_s + grace_s + VISIBILITY_MARGIN_S)


def time_limits(wall_time_limit_s: float, grace_s: float) -> dict[str, float]:
    """A message's Celery time limits for a job of this wall time limit [s]."""
    soft = float(wall_time_limit_s)
    return {"soft_time_limit": soft, "time_limit": soft + float(grace_s)}


def celery_conf(max_wall_s: float, grace_s: float) -> dict[str, Any]:
    """The Celery settings that the producer and the consumers share: JSON only, no stored results,
    the one explicit queue (`task_create_missing_queues` off: a misspelt queue is an error, not a
    queue nobody consumes), the visibility timeout, and a broker connection retried at start."""
    from kombu import Queue  # here: importing the contract costs nothing of Celery's

    return {
        "accept_content": ["json"],
        "task_serializer": "json",
        "result_serializer": "json",
        "result_accept_content": ["json"],
        "task_ignore_result": True,
        "task_queues": (Queue(QUEUE, routing_key=QUEUE),),
        "task_default_queue": QUEUE,
        "task_create_missing_queues": False,
        "task_routes": {TASK_NAME: {"queue": QUEUE}},
        "broker_transport_options": {"visibility_timeout": visibility_timeout_s(max_wall_s, grace_s)},
        "broker_connection_retry_on_startup": True,
    }
