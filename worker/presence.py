"""A worker's presence in Redis, busy or idle: `nacrelab:worker:<node name>` (contract.redis_schema).

A Celery worker bootstep: when the worker starts it writes the key and then rewrites it every
`NACRELAB_WORKER_BEAT_S` seconds (default `WORKER_BEAT_S`) with an expiry of three beats; when it
stops it deletes the key. A worker killed outright leaves its key to expire. The API counts the
keys as the live workers (`GET /api/v1/queue`, `/metrics`).

The beat runs on the worker's own timer (the event loop of the prefork parent), not in a thread:
the parent forks its pool children, and a thread holding a lock (Redis, logging) at a fork would
leave the child's copy of that lock held forever.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import time
from typing import Any

import redis
from celery import bootsteps

from contract.config import redis_url
from contract.redis_schema import WORKER_BEAT_S, worker_key

log = logging.getLogger("nacrelab.worker")


def beat_interval_s() -> float:
    return float(os.environ.get("NACRELAB_WORKER_BEAT_S", WORKER_BEAT_S))


class Presence(bootsteps.StartStopStep):
    requires = {"celery.worker.components:Timer"}

    def __init__(self, worker: Any, **kwargs: Any) -> None:
        super().__init__(worker, **kwargs)
        self.tref: Any = None
        self.redis: redis.Redis | None = None
        self.key = ""

    def start(self, worker: Any) -> None:
        self.key = worker_key(worker.hostname)
        self.interval = beat_interval_s()
        self.redis = redis.Redis.from_url(redis_url(), socket_timeout=2.0, socket_connect_timeout=2.0)
        self.info = {"hostname": socket.gethostname(), "pid": os.getpid(), "concurrency": worker.concurrency,
                     "queues": sorted(q.name for q in worker.app.amqp.queues.consume_from.values())
                     if worker.app.amqp.queues.consume_from else []}
        self.beat()
        self.tref = worker.timer.call_repeatedly(self.interval, self.beat)

    def beat(self) -> None:
        try:
            assert self.redis is not None
            self.redis.set(self.key, json.dumps({**self.info, "updated": time.time()}),
                           px=int(3 * self.interval * 1000))
        except redis.RedisError as exc:  # a Redis pause: the next beat writes it again
            log.warning("presence: could not write %s: %s", self.key, exc)

    def stop(self, worker: Any) -> None:
        if self.tref is not None:
            self.tref.cancel()
            self.tref = None
        if self.redis is not None:
            try:
                self.redis.delete(self.key)
            except redis.RedisError:
                pass  # it expires on its own
            self.redis.close()
            self.redis = None

    shutdown = stop
