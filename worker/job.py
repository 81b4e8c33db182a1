"""One job run by a worker, at the service boundary of docs/CONTRACTS-internal.md (no Celery here);
the files, Redis keys and states it shares with the API are the `contract` package's.

`execute(job_id)` reads `D/jobs/<id>/spec.json`, runs `engine.run` with a progress callback (Redis
progress hash, cancel flag) and an HDF5 checkpoint, writes `D/results/<id>.h5` atomically and then,
last, `D/jobs/<id>/outcome.json`. It returns the outcome. It is idempotent: a job whose outcome is
already written is not run again, and a job whose checkpoint exists resumes from it, unless that
checkpoint was written by other engine code (its code key, `engine.provenance.code_key()`, differs):
then the job starts afresh. The summary and the result file's root attributes carry the provenance
of the run (`engine.provenance`: code_version, libraries, threads, host, spec_hash).

Errors: input errors (`engine.errors.SpecError`, `SetupError`) and physics failures
(`SimulationError`) end the job as `failed` with the message, at once. Anything else is an
infrastructure error and is raised, for the Celery task to retry with backoff.

The files are those of a store (`worker.store`): the shared data directory `D` by default, or, for a
remote worker (the API URL and a worker token set), the API's worker endpoints, with checkpoints and
the result uploaded and the spec and outcome sent as JSON; the paths above are then the API's.

Redis is used best-effort during a run: progress, heartbeat, cancel flag and lock survive a Redis
restart (they are written again at the next call), and a Redis outage never fails a job.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import socket
import sys
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

import redis

from contract.config import data_dir, redis_url
from contract.jobfiles import JobFiles, jsonable
from contract.progress import UNKNOWN_STARTING, Estimator, append_trace
from contract.redis_schema import cancel_key, encode_progress, heartbeat_key, lock_key, progress_key
from contract.states import CANCELLED, FAILED, SUCCEEDED
from worker.heartbeat import Sidecar, release_lock
from worker.store import Store, store_for

log = logging.getLogger("nacrelab.worker")


def _env_float(name: str, default: float) -> float:
    value = os.environ.get(name)
    return float(value) if value else default


def settings() -> dict[str, float]:
    """Timings, from the environment (tests shorten them): seconds."""
    return {
        "checkpoint_interval_s": _env_float("NACRELAB_CHECKPOINT_INTERVAL_S", 30.0),
        "heartbeat_interval_s": _env_float("NACRELAB_HEARTBEAT_INTERVAL_S", 5.0),
        "heartbeat_ttl_s": _env_float("NACRELAB_HEARTBEAT_TTL_S", 30.0),
        "lock_ttl_s": _env_float("NACRELAB_LOCK_TTL_S", 30.0),
        "max_deliveries": _env_float("NACRELAB_MAX_DELIVERIES", 8),
    }


def job_files(job_id: str, data: Path | None = None) -> JobFiles:
    """The job's files in `data` (default: this installation's data directory); BadJobId for an id
    that is not a plain name."""
    return JobFiles.of(data or data_dir(), job_id)


class Redis:
    """Best-effort Redis: every call returns None (and logs, at most every 30 s) when Redis is down."""

    def __init__(self, url: str) -> None:
        self.client = redis.Redis.from_url(url, socket_timeout=5.0, socket_connect_timeout=2.0)
        self._last_warning = 0.0

    def call(self, method: str, *args: Any, **kwargs: Any) -> Any:
        try:
            return getattr(self.client, method)(*args, **kwargs)
        except redis.RedisError as exc:
            now = time.monotonic()
            if now - self._last_warning > 30:
                log.warning("redis unavailable (%s): carrying on without it", exc)
                self._last_warning = now
            return None


class WorkerShutdown(SystemExit):  # noqa: N818 (a stop request, like KeyboardInterrupt, not an error)
    """Raised in the progress callback once this worker's pool child was told to stop (Celery's cold
    shutdown cancels the running job with billiard's terminate signal). It is billiard's own
    `sys.exit` on that signal, deferred from the signal handler to a call where nothing swallows it:
    an exception raised in a signal handler surfaces wherever the main thread is, and Python drops
    one raised while a finaliser or weakref callback runs, so the job could run on to success during
    the shutdown. The child exits, its message goes back to the queue
    (`task_reject_on_worker_lost`, or the restore at shutdown), the lock is released and the
    checkpoint just saved is where the next worker resumes."""

    @classmethod
    def for_signal(cls, signum: int) -> WorkerShutdown:
        """billiard's exit code for a child stopped by signal `signum`: -(256 - signum)."""
        return cls(-(256 - signum))


#: Set (from a signal handler, `request_shutdown`) when the worker stops; read by `Progress`.
_SHUTDOWN: dict[str, Any] = {"signum": 0}


def request_shutdown(signum: int, frame: Any = None) -> None:  # noqa: ARG001
    """Ask the running job to stop at the engine's next chunk boundary (a signal handler)."""
    _SHUTDOWN["signum"] = int(signum) or 1


def shutdown_requested() -> int:
    """The signal number that asked this process to stop (0: none)."""
    return int(_SHUTDOWN["signum"])


class Progress:
    """The engine's progress callback: writes the progress hash and checks the cancel flag.

    Raises `engine.errors.Cancelled` when `nacrelab:cancel:<id>` exists, so the engine stops cleanly.
    Also checks, every few seconds, that the job lock is still ours (`LockLost` otherwise: another
    worker took the job, this one must stop without writing anything). Once `request_shutdown` was
    called it asks the checkpoint for a save at the next chunk boundary, then raises `WorkerShutdown`
    at the call after it: a stopped worker loses at most one chunk (~1 s) of the run.
    """

    def __init__(self, r: Redis, job_id: str, token: str, attempt: int, cancelled: type[BaseException],
                 deadline: float | None = None, checkpoint: Any = None, spec: Any = None,
                 trace: Path | None = None, trace_flush: Callable[[], None] | None = None) -> None:
        self.r, self.job_id, self.token, self.attempt = r, job_id, token, attempt
        # the honest estimate (contract.progress): its eta_s replaces the engine's extrapolation of a
        # fraction, which has no basis for a run to failure
        self.estimator = Estimator(spec or {})
        self.trace = trace
        self.trace_flush = trace_flush  # sends the trace on (a remote worker's store), if set
        self.cancelled = cancelled
        self.deadline = deadline
        self.checkpoint = checkpoint
        self.calls = 0
        self._lock_checked = time.monotonic()
        self._shutdown_saves = None  # the checkpoint's save count when the shutdown save was asked for

    def publish(self, fields: dict[str, Any]) -> None:
        fields = {**fields, "attempt": self.attempt, "updated": time.time()}
        self.r.call("hset", progress_key(self.job_id), mapping=encode_progress(fields))

    def __call__(self, info: dict[str, Any]) -> None:
        self.calls += 1
        keep = ("direction", "step", "strain", "stress", "broken_bonds", "fraction")
        t = time.time()
        if self.trace is not None:
            try:  # the curve so far, for the dashboard (best-effort: a full disk never fails the run)
                append_trace(self.trace, info, t, self.attempt)
                if self.trace_flush is not None:
                    self.trace_flush()
            except OSError as exc:
                log.warning("job %s: trace not appended (%s)", self.job_id, exc)
                self.trace = None
        self.publish({"status": "running", **{k: info.get(k) for k in keep}, **self.estimator.update(info, t)})
        if self.r.call("exists", cancel_key(self.job_id)):
            raise self.cancelled(f"job {self.job_id} cancelled")
        if shutdown_requested():
            self._stop_for_shutdown()
        now = time.monotonic()
        if self.deadline is not None and now > self.deadline:
            raise WallTimeLimitExceeded(f"job {self.job_id}: wall time limit exceeded")
        if now - self._lock_checked > 5.0:
            self._lock_checked = now
            owner = self.r.call("get", lock_key(self.job_id))
            if owner is not None and owner.decode() != self.token:
                raise LockLost(f"job {self.job_id}: another worker holds the lock")

    def _stop_for_shutdown(self) -> None:
        ckpt = self.checkpoint
        if ckpt is not None and self._shutdown_saves is None:  # first call: a save at this chunk boundary
            self._shutdown_saves = getattr(ckpt, "saves", 0)
            ckpt.save_now = True
            return
        if ckpt is not None and getattr(ckpt, "saves", 0) == self._shutdown_saves:  # e.g. a direction ended
            log.info("job %s: stopping; it resumes from its last periodic checkpoint", self.job_id)
        self.publish({"status": "queued", "error": "worker stopped: the job goes back to the queue"})
        log.warning("job %s: worker shutting down, job requeued", self.job_id)
        raise WorkerShutdown.for_signal(shutdown_requested())


class WallTimeLimitExceeded(Exception):
    """Raised in the progress callback once the job's wall time limit has passed."""


class JobCancelled(Exception):
    """Raised in the progress callback when the engine defines no `engine.errors.Cancelled`."""


def engine_errors() -> Any:
    """`engine.errors`, completed with `SpecError` (from `engine.spec`) and `Cancelled` if absent."""
    from types import SimpleNamespace

    from engine import errors

    spec_error = getattr(errors, "SpecError", None)
    if spec_error is None:
        from engine.spec import SpecError as spec_error
    return SimpleNamespace(SpecError=spec_error, SetupError=errors.SetupError,
                           SimulationError=errors.SimulationError,
                           Cancelled=getattr(errors, "Cancelled", JobCancelled))


#: Exception types that, raised from engine code, are defects rather than infrastructure faults.
#: Not OSError or MemoryError (disk, memory: a retry may succeed), not Celery's time-limit signal.
PROGRAMMING_ERRORS = (ArithmeticError, LookupError, ValueError, TypeError, AttributeError, AssertionError,
                      NameError)


def raised_by_engine_code(exc: BaseException) -> bool:
    """Whether the innermost frame of this repository's code in exc's traceback is in `engine/`
    (numpy's own frames below it do not count; a frame in `worker/` or `contract/`, e.g. the
    checkpoint store or the progress callback, makes it not the engine's)."""
    root = Path(__file__).resolve().parents[1]
    engine_dir = root / "engine"
    ours = (engine_dir, root / "worker", root / "contract")
    last = None
    tb = exc.__traceback__
    while tb is not None:
        f = Path(tb.tb_frame.f_code.co_filename).resolve()
        if any(f.is_relative_to(d) for d in ours):
            last = f
        tb = tb.tb_next
    return last is not None and last.is_relative_to(engine_dir)


class LockLost(RuntimeError):
    """Another worker took over this job (its lock is no longer ours)."""


def _acquire_lock(r: Redis, job_id: str, token: str, ttl_s: float, store: Store) -> str:
    """Take the job lock: 'ok', 'done' (someone finished it meanwhile) or 'busy' (a live holder)."""
    deadline = time.monotonic() + ttl_s + 5.0
    while True:
        got = r.call("set", lock_key(job_id), token, nx=True, px=int(ttl_s * 1000))
        if got is None and r.call("ping") is None:
            return "ok"  # Redis is down: run anyway (a duplicate run writes the same files)
        if got:
            return "ok"
        if store.outcome() is not None:
            return "done"
        if time.monotonic() > deadline:
            return "busy"
        time.sleep(0.5)


def finish(job_id: str, status: str, summary: dict[str, Any] | None = None, error: str | None = None,
           attempt: int = 1, data: Path | None = None, r: Redis | None = None, store: Store | None = None,
           **extra: Any) -> dict[str, Any]:
    """Write the terminal outcome (atomically, last) and the final progress status; return it.
    `store`: where the job's files are (default: `store_for(job_id, data)`)."""
    store = store or store_for(job_id, data)
    outcome = store.write_outcome(status, summary=summary, error=error, attempt=attempt, **extra)
    if outcome is None:
        # Someone decided first (the backend failed the job as lost, or another copy finished): a
        # job has exactly one terminal state, so theirs stands, and a result file exists only for
        # a succeeded outcome.
        theirs = store.outcome() or {"status": "duplicate"}  # (the folder was purged meanwhile)
        log.warning("job %s: outcome already written (%s); this %s is dropped", job_id, theirs["status"], status)
        if theirs["status"] != SUCCEEDED and status == SUCCEEDED:
            store.drop_result()
        return theirs
    r = r or Redis(redis_url())
    fields = {"status": status, "error": error, "attempt": attempt, "updated": time.time()}
    r.call("hset", progress_key(job_id), mapping=encode_progress(fields))
    r.call("delete", heartbeat_key(job_id))
    log.info("job %s %s (attempt %d)%s", job_id, status, attempt, f": {error}" if error else "")
    return outcome


def spec_sha256(spec: Any) -> str:
    return hashlib.sha256(json.dumps(spec, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def execute(job_id: str, worker: str | None = None, data: Path | None = None,
            url: str | None = None, deadline: float | None = None) -> dict[str, Any]:
    """Run one job to its terminal outcome (see the module docstring); returns the outcome dict.

    `deadline` (time.monotonic() value): the job's wall time limit; past it the progress callback
    raises `WallTimeLimitExceeded` (the caller ends the job `failed`). Celery's soft time limit
    raises the same kind of error asynchronously, from a signal handler, and Python drops an
    exception raised while a weakref callback or finaliser runs, so that job would run on to
    success; the progress callback checks the limit too, where nothing can swallow the exception.

    Returns `{"status": "duplicate"}` (and writes nothing) when another live worker runs the job.
    Raises on infrastructure errors (the caller retries); the checkpoint survives for the retry.
    """
    cfg = settings()
    store = store_for(job_id, data)  # the shared data directory, or the API for a remote worker
    done = store.outcome()
    if done is not None:
        log.info("job %s already %s: nothing to do", job_id, done["status"])
        return done

    url = url or redis_url()
    r = Redis(url)
    token = f"{worker or socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"
    got = _acquire_lock(r, job_id, token, cfg["lock_ttl_s"], store)
    if got == "done":
        return store.outcome() or {"status": "duplicate"}
    if got == "busy":
        log.warning("job %s is running on another worker: this delivery is a duplicate", job_id)
        return {"status": "duplicate"}

    try:
        done = store.outcome()  # finished while we waited for the lock
        if done is not None:
            return done
        # First beat at once (the sidecar starts a moment later): a redelivered job's heartbeat must
        # not lapse while its new process gets going, or the reaper would requeue it needlessly.
        r.call("set", heartbeat_key(job_id), f"{time.time():.3f} {token}", px=int(cfg["heartbeat_ttl_s"] * 1000))
        attempt = store.bump_deliveries()
        if r.call("exists", cancel_key(job_id)):
            return finish(job_id, CANCELLED, attempt=attempt, r=r, store=store, resumed=False)
        if attempt > cfg["max_deliveries"]:
            return finish(job_id, FAILED, attempt=attempt, r=r, store=store,
                          error=f"the job was started {attempt - 1} times without finishing "
                                "(its worker died each time); giving up")
        spec = store.spec()  # OSError, ApiError: infrastructure
        return _run(job_id, spec, store, r, token, attempt, cfg, url, deadline)
    finally:
        release_lock_quietly(r, job_id, token)


def release_lock_quietly(r: Redis, job_id: str, token: str) -> None:
    try:
        release_lock(r.client, job_id, token)
    except redis.RedisError:
        pass


def _run(job_id: str, spec: Any, store: Store, r: Redis, token: str, attempt: int,
         cfg: dict[str, float], url: str, deadline: float | None = None) -> dict[str, Any]:
    import engine  # here, not at import: the prefork parent must never import Numba
    from engine import provenance
    from engine.results_io import write_with_attrs

    errors = engine_errors()
    # the key of the code this process imported (hashed once per process, at its first job): a
    # checkpoint written by other engine code is refused, and the run starts afresh
    ckpt = store.checkpoint(interval_s=cfg["checkpoint_interval_s"], spec_sha256=spec_sha256(spec),
                            code_key=provenance.code_key())
    progress = Progress(r, job_id, token, attempt, errors.Cancelled, deadline=deadline, checkpoint=ckpt,
                        spec=spec, trace=store.trace, trace_flush=store.flush_trace)
    progress.publish({"status": "running", "step": 0, "fraction": 0.0, "broken_bonds": 0,
                      "strain": 0.0, "eta_s": None, "eta_unknown": UNKNOWN_STARTING, "direction": None})
    t0 = time.monotonic()
    recorded: dict[str, str] = {}  # what the outcome records of the result file (its sha256)
    # The sidecar beats while the engine runs; it stops before the outcome is written, so the
    # heartbeat key is gone once the job is final. The lock stays ours until `execute` returns.
    with Sidecar(url, job_id, token, cfg["heartbeat_interval_s"], cfg["heartbeat_ttl_s"], cfg["lock_ttl_s"]):
        try:
            result = engine.run(spec, progress=progress, checkpoint=ckpt)
        except errors.Cancelled:
            status, error, summary = CANCELLED, None, None
        except (errors.SpecError, errors.SetupError) as exc:
            status, error, summary = FAILED, f"invalid input: {exc}", None
        except errors.SimulationError as exc:
            status, error, summary = FAILED, f"simulation failed: {exc}", None
        except LockLost as exc:
            log.warning("%s: stopping this copy", exc)
            return {"status": "duplicate"}
        except PROGRAMMING_ERRORS as exc:
            if not raised_by_engine_code(exc):
                raise  # infrastructure (disk, Redis, checkpoint file): the task retries it
            if ckpt.loaded:  # the saved state may be what fails (one the engine cannot resume): retry afresh
                log.warning("job %s: engine error on a resumed run (%s); checkpoint discarded, retrying",
                            job_id, exc)
                ckpt.discard()
                raise
            # a defect of the engine on an accepted spec: deterministic, so a retry would only
            # repeat it; the job fails at once with the reason instead of 5 retries as "infrastructure"
            log.exception("job %s: internal engine error", job_id)
            status, summary = FAILED, None
            error = f"internal engine error ({type(exc).__name__}: {exc}); the spec was valid: please report it"
        else:
            # provenance (code version, libraries, threads, host, spec hash) in the summary and as
            # root attributes of the result file, written to a temp file and moved into place
            prov = provenance.provenance(spec)
            result.summary.update(prov)
            write_with_attrs(result, store.result, provenance.hdf5_attrs(prov))
            # the file's hash as it now is on disk (a remote worker's: as the API verified it on upload),
            # recorded in the outcome (the registry keeps it; `nacrelab verify` and GET /jobs/{id}/verify
            # re-check the file against it)
            recorded["result_sha256"] = store.publish_result()
            status, error, summary = SUCCEEDED, None, jsonable(result.summary)  # with timings.io
    store.flush_trace(force=True)  # the last points of the live curve, before the outcome
    numba = sys.modules.get("numba")
    outcome = finish(job_id, status, summary=summary, error=error, attempt=attempt, r=r, store=store, **recorded,
                     resumed=ckpt.loaded, checkpoints_saved=ckpt.saves,
                     worker_wall_s=round(time.monotonic() - t0, 3),
                     numba_threads=numba.get_num_threads() if numba is not None else None)
    ckpt.discard()  # the outcome is final: the checkpoint is garbage (a crash before this leaves a stale file)
    store.cleanup()
    return outcome
