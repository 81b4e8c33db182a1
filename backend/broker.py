"""The API's Redis client and its producer-only Celery app (JSON only, tasks sent by name).

The API never imports worker code: it sends `contract.tasks.TASK_NAME` by name to `contract.tasks.QUEUE`,
with the broker settings the workers use too (`contract.tasks.celery_conf`). The Redis key names
are `contract.redis_schema`'s.
"""

from __future__ import annotations

import redis
from celery import Celery

from backend.core.config import Settings
from contract.tasks import celery_conf


def make_redis(settings: Settings) -> redis.Redis:
    return redis.Redis.from_url(str(settings.redis_url), socket_timeout=5, socket_connect_timeout=5,
                                health_check_interval=30, decode_responses=True)


def make_celery(settings: Settings) -> Celery:
    app = Celery("nacrelab-api", broker=str(settings.redis_url), set_as_current=False)
    app.conf.update(**celery_conf(settings.max_wall_time_s, settings.hard_time_limit_grace_s))
    return app
