"""Celery tasks: thin wrappers that receive a job id (the work is in `worker/job.py`).

`nacrelab.run_job(job_id)`:

- idempotent: a job with a terminal `outcome.json` returns it at once; a redelivered job resumes
  from its checkpoint; a second delivery while another worker runs the job is dropped;
- input errors (`SpecError`, `SetupError`) and physics failures end the job `failed` and are never
  retried; the wall time limit (Celery's soft time limit) ends it `failed` with that reason;
- anything else is an infrastructure error: retried with exponential backoff and jitter
  (`NACRELAB_RETRY_BASE_S` doubling per retry, capped at `NACRELAB_RETRY_MAX_S`), at most
  `NACRELAB_MAX_RETRIES` times, then the job ends `failed` with the last error. Each retry resumes
  from the last checkpoint.
"""

from __future__ import annotations

import logging
import os
import random
import signal
import threading
import time
from typing import Any

from billiard.common import EX_SOFTWARE, TERM_SIGNAL
from celery import Task
from celery.exceptions import SoftTimeLimitExceeded

from contract.config import redis_url
from contract.jobfiles import BadJobId
from contract.redis_schema import heartbeat_key
from contract.states import FAILED
from contract.tasks import TASK_NAME
from worker import job
from worker.celery_app import app

log = logging.getLogger("nacrelab.worker")

MAX_RETRIES = int(os.environ.get("NACRELAB_MAX_RETRIES", 5))


def backoff_s(retries: int) -> float:
    """Delay before retry number `retries + 1` [s]: base * 2**retries, capped, with +-25 % jitter."""
    base = float(os.environ.get("NACRELAB_RETRY_BASE_S", 10))
    cap = float(os.environ.get("NACRELAB_RETRY_MAX_S", 600))
    return min(cap, base * 2.0**retries) * random.uniform(0.75, 1.25)


def soft_limit_s(task: Task) -> float | None:
    """The job's wall time limit [s]: the message's soft time limit, else the worker's default."""
    tl = task.request.timelimit
    soft = tl[1] if tl else None
    return soft if soft else task.app.conf.task_soft_time_limit


class StopAtNextChunk:
    """During a job, the pool child's terminate signal (billiard's TERM_SIGNAL: SIGQUIT under
    `REMAP_SIGTERM=SIGQUIT`, what Celery's cold shutdown sends to cancel a running job) only asks the
    job to stop (`job.request_shutdown`): the engine saves a checkpoint at its next chunk boundary
    and the progress callback raises `job.WorkerShutdown`, billiard's own exit, where Python cannot
    drop it. A job that does not reach a chunk boundary within `NACRELAB_SHUTDOWN_GRACE_S` (default
    30 s; e.g. still packing) is ended by `os._exit`, so a stuck job never holds up the shutdown, and a
    second signal ends it at once.
    Outside a job the child keeps billiard's handler."""

    def __init__(self) -> None:
        self.signum = TERM_SIGNAL
        self.previous: Any = None

    def __enter__(self) -> StopAtNextChunk:
        try:
            self.previous = signal.signal(self.signum, self._handle)
        except ValueError:  # not the main thread (a test calling the task inline): nothing to do
            self.previous = None
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        if job.shutdown_requested():  # the second signal: stop now
            os._exit(EX_SOFTWARE)
        job.request_shutdown(signum, frame)
        grace = float(os.environ.get("NACRELAB_SHUTDOWN_GRACE_S") or 30.0)
        watchdog = threading.Timer(grace, os._exit, args=(EX_SOFTWARE,))
        watchdog.daemon = True
        watchdog.start()

    def __exit__(self, exc_type: type[BaseException] | None, *_: object) -> None:
        if self.previous is not None:
            signal.signal(self.signum, self.previous)
        if exc_type is None and job.shutdown_requested():  # told to stop, but the job ended first:
            raise job.WorkerShutdown.for_signal(job.shutdown_requested())  # exit as billiard would have


@app.task(bind=True, name=TASK_NAME, max_retries=MAX_RETRIES, acks_late=True, reject_on_worker_lost=True)
def run_job(self: Task, job_id: str) -> dict[str, Any]:
    """Run job `job_id` (its spec is `D/jobs/<id>/spec.json`) to a terminal outcome."""
    limit = soft_limit_s(self)
    deadline = None if limit is None else time.monotonic() + float(limit)
    with StopAtNextChunk():
        return _run_job(self, job_id, deadline)


def _run_job(self: Task, job_id: str, deadline: float | None) -> dict[str, Any]:
    try:
        return _brief(job_id, job.execute(job_id, worker=self.request.hostname, deadline=deadline))
    except BadJobId as exc:
        log.error("rejected message: %s", exc)  # never a path, never retried
        return {"status": "rejected", "error": str(exc)}
    except (SoftTimeLimitExceeded, job.WallTimeLimitExceeded):
        limit = self.request.timelimit[1] if self.request.timelimit else None
        return _brief(job_id, job.finish(job_id, FAILED, attempt=_attempt(job_id),
                                         error=f"wall time limit exceeded ({limit or 'default'} s)"))
    except Exception as exc:
        reason = f"{type(exc).__name__}: {exc}"
        retries = self.request.retries
        if retries >= self.max_retries:
            log.exception("job %s: infrastructure error, giving up after %d retries", job_id, retries)
            return _brief(job_id, job.finish(job_id, FAILED, attempt=_attempt(job_id),
                                             error=f"infrastructure error after {retries + 1} tries: {reason}"))
        delay = backoff_s(retries)
        log.warning("job %s: infrastructure error (%s); retry %d/%d in %.1f s", job_id, reason, retries + 1,
                    self.max_retries, delay)
        r = job.Redis(redis_url())
        job.Progress(r, job_id, "", _attempt(job_id), Exception).publish(
            {"status": "queued", "error": f"retrying in {delay:.0f} s after: {reason}"})
        # This worker holds the retry (an ETA message): keep the job alive for the reaper until then.
        ttl = job.settings()["heartbeat_ttl_s"]
        r.call("set", heartbeat_key(job_id), f"retry in {delay:.1f} s", px=int((delay + ttl) * 1000))
        raise self.retry(exc=exc, countdown=delay) from exc


def _brief(job_id: str, outcome: dict[str, Any]) -> dict[str, Any]:
    """What Celery logs as the task's return value (the summary stays in outcome.json)."""
    return {"job_id": job_id, "status": outcome.get("status"), "attempt": outcome.get("attempt")}


def _attempt(job_id: str) -> int:
    try:
        return job.store_for(job_id).deliveries() or 1
    except (OSError, ValueError):
        return 1
