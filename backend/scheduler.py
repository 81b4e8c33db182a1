"""One background loop in the API process: sync outcomes and progress, reap, dispatch.

Several API processes may run (uvicorn --workers, several hosts); a Redis lock lets one of them run
the loop at a time. The loop never raises: a Redis or database outage is logged and retried.
"""

from __future__ import annotations

import logging
import os
import uuid

import redis
from celery import Celery

from backend.core.config import Settings
from backend.db import Database
from backend.dispatcher import dispatch_once
from backend.periodic import Periodic
from backend.reaper import reap, recover_on_startup
from backend.sync import sync_active
from contract.redis_schema import SCHEDULER_LOCK

log = logging.getLogger("nacrelab.scheduler")

_RENEW = """if redis.call('get', KEYS[1]) == ARGV[1] then
  return redis.call('pexpire', KEYS[1], ARGV[2]) else return 0 end"""


class Scheduler(Periodic):
    name = "nacrelab-scheduler"
    log = log

    def __init__(self, settings: Settings, db: Database, r: redis.Redis, celery: Celery) -> None:
        super().__init__()
        self.settings, self.db, self.redis, self.celery = settings, db, r, celery
        self.owner = f"{os.getpid()}-{uuid.uuid4().hex[:8]}"
        self._recovered = False

    def interval_s(self) -> float:
        return self.settings.scheduler_interval_s

    def _hold_lock(self) -> bool:
        # a killed holder's lock lapses after this; ticks are far shorter
        ttl_ms = int(max(5.0, 5 * self.settings.scheduler_interval_s) * 1000)
        if self.redis.set(SCHEDULER_LOCK, self.owner, nx=True, px=ttl_ms):
            return True
        return bool(self.redis.eval(_RENEW, 1, SCHEDULER_LOCK, self.owner, ttl_ms))

    def tick(self) -> None:
        """One round; public so tests can drive the loop step by step."""
        with self.db.session() as session:
            if not self._recovered:
                counts = recover_on_startup(session, self.settings, self.redis)
                log.info("startup recovery: %s", counts)
                self._recovered = True
            sync_active(session, self.settings, self.redis)
            reap(session, self.settings, self.redis)
            dispatch_once(session, self.settings, self.redis, self.celery)

    def round(self) -> None:
        if self._hold_lock():
            self.tick()

    def finish(self) -> None:
        try:
            if self.redis.get(SCHEDULER_LOCK) == self.owner:
                self.redis.delete(SCHEDULER_LOCK)
        except redis.RedisError:
            pass
