"""Redis keys of the service boundary and the producer-only Celery app (JSON only, tasks by name).

The API never imports worker code: it sends `nacrelab.run_job` by name to the `jobs` queue.
"""

from __future__ import annotations

import json
from typing import Any

import redis
from celery import Celery
from kombu import Queue

from backend.core.config import QUEUE, Settings


def progress_key(job_id: str) -> str:
    return f"nacrelab:progress:{job_id}"


def heartbeat_key(job_id: str) -> str:
    return f"nacrelab:heartbeat:{job_id}"


def cancel_key(job_id: str) -> str:
    return f"nacrelab:cancel:{job_id}"


EPOCH_KEY = "nacrelab:broker_epoch"  # vanishes with Redis' data: messages sent before are lost
SCHEDULER_LOCK = "nacrelab:scheduler_lock"


def make_redis(settings: Settings) -> redis.Redis:
    return redis.Redis.from_url(str(settings.redis_url), socket_timeout=5, socket_connect_timeout=5,
                                health_check_interval=30, decode_responses=True)


def make_celery(settings: Settings) -> Celery:
    app = Celery("nacrelab-api", broker=str(settings.redis_url), set_as_current=False)
    visibility = settings.max_wall_time_s + settings.hard_time_limit_grace_s + 3600
    app.conf.update(
        task_serializer="json",
        accept_content=["json"],
        result_serializer="json",
        result_accept_content=["json"],
        task_ignore_result=True,
        task_create_missing_queues=False,
        task_queues=[Queue(QUEUE, routing_key=QUEUE)],
        task_default_queue=QUEUE,
        broker_transport_options={"visibility_timeout": visibility},
        broker_connection_retry_on_startup=True,
    )
    return app


def decode_progress(raw: dict[str, str]) -> dict[str, Any]:
    """The progress hash has JSON-encoded fields; a field that does not parse is kept as text."""
    out: dict[str, Any] = {}
    for k, v in raw.items():
        try:
            out[k] = json.loads(v)
        except (TypeError, ValueError):
            out[k] = v
    return out
