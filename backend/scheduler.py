"""One background loop in the API process: sync outcomes and progress, reap, dispatch.

Several API processes may run (uvicorn --workers, several hosts); a Redis lock lets one of them run
the loop at a time. The loop never raises: a Redis or database outage is logged and retried.
"""

from __future__ import annotations

import logging
import os
import threading
import uuid

import redis
from celery import Celery

from backend.core.config import Settings
from backend.db import Database
from backend.dispatcher import dispatch_once
from backend.reaper import reap, recover_on_startup
from backend.sync import sync_active
from contract.redis_schema import SCHEDULER_LOCK

log = logging.getLogger("nacrelab.scheduler")

_RENEW = """if redis.call('get', KEYS[1]) == ARGV[1] then
  return redis.call('pexpire', KEYS[1], ARGV[2]) else return 0 end"""


class Scheduler:
    def __init__(self, settings: Settings, db: Database, r: redis.Redis, celery: Celery) -> None:
        self.settings, self.db, self.redis, self.celery = settings, db, r, celery
        self.owner = f"{os.getpid()}-{uuid.uuid4().hex[:8]}"
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._recovered = False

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

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                if self._hold_lock():
                    self.tick()
            except Exception:  # keep the loop alive through outages
                log.exception("scheduler tick failed")
            self._stop.wait(self.settings.scheduler_interval_s)
        try:
            if self.redis.get(SCHEDULER_LOCK) == self.owner:
                self.redis.delete(SCHEDULER_LOCK)
        except redis.RedisError:
            pass

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="nacrelab-scheduler", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
