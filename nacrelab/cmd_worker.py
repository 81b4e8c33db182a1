"""`nacrelab worker`: one Celery worker consuming the `jobs` queue.

Pool and threads. Each worker runs one job at a time, and that job is parallel inside Numba
(`NUMBA_NUM_THREADS` threads). Numba's OpenMP threading layer is not fork-safe: a process that forks
after OpenMP started its thread pool gives a child whose first parallel region hangs. So:

- pool `prefork`, concurrency 1. The parent (Celery's MainProcess) never imports Numba (the task
  module imports the engine inside the task only), so it can fork a fresh child at any time: at
  start, and again after a child died (`kill -9`, a crash in compiled code, the hard time limit).
  The child imports Numba on its first job and keeps its compiled kernels for the next ones; it
  never forks (the heartbeat sidecar is started with fork+exec, which is safe).
- Why not `solo`: time limits (a user's wall time per job) need a pool that can kill the process
  running the task, and `task_reject_on_worker_lost` needs a parent that sees its child die and
  puts the message back; with `solo` a crash takes the consumer down with the job.
- Why not threads or more concurrency: one job already uses every core it is given; running two
  in one worker would oversubscribe them. To use more cores for more jobs, run more workers, each
  with `--threads cores/N` (the default divides by `NACRELAB_WORKERS_PER_HOST`, default 1).

`NUMBA_NUM_THREADS` (and the BLAS/OpenMP thread counts, which must not oversubscribe either) are set
in the environment here, before anything imports Numba, and the forked child inherits them: from
`--threads`, else a `NUMBA_NUM_THREADS` already set (docker-compose sets it per container), else the
available cores divided by `NACRELAB_WORKERS_PER_HOST`.

Remote mode (`--remote`, or `NACRELAB_API_URL` and `NACRELAB_WORKER_TOKEN` both set): the worker
shares no data directory with the API; it reads specs and writes checkpoints, results and outcomes
through the API's worker endpoints (`worker.store.RemoteStore`), and its own data directory is a
scratch directory (engine caches, the running job's files before upload). Redis is used as by any
worker (broker, progress, heartbeats, locks, cancel flags).

Stopping: SIGTERM is remapped to Celery's cold shutdown with a soft-shutdown wait (`REMAP_SIGTERM=
SIGQUIT`, `worker_soft_shutdown_timeout`, default 10 s): a running job gets that long to finish,
then it is stopped and its message goes back to the queue; the next worker resumes it from its
checkpoint. (A plain warm shutdown would wait for the job to end, which may be hours.)
"""

from __future__ import annotations

import argparse
import os
import socket


def available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def default_threads(workers_per_host: int | None = None) -> int:
    n = workers_per_host or int(os.environ.get("NACRELAB_WORKERS_PER_HOST", "1") or 1)
    return max(1, available_cores() // max(1, n))


def configure_environment(args: argparse.Namespace) -> int:
    """Set the data dir, Redis URL and thread counts in the environment; return the thread count."""
    if getattr(args, "data", None):
        from engine import _numba_env

        os.environ["NACRELAB_DATA_DIR"] = str(args.data)
        _numba_env.configure()  # the compile cache follows the data directory
    if getattr(args, "redis_url", None):
        os.environ["REDIS_URL"] = args.redis_url
    if getattr(args, "database_url", None):
        os.environ["DATABASE_URL"] = args.database_url
    preset = os.environ.get("NUMBA_NUM_THREADS", "")
    threads = args.threads or (int(preset) if preset.isdigit() and int(preset) > 0 else default_threads())
    os.environ["NUMBA_NUM_THREADS"] = str(threads)
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(threads)
    return threads


def remote_mode(args: argparse.Namespace) -> str | None:
    """The API URL of a remote worker, None for a worker of the shared data directory; ValueError for
    a half-given configuration (one variable without the other, `--remote` without them)."""
    from contract.worker_api import API_URL_ENV, WORKER_TOKEN_ENV
    from worker.api_client import remote_settings

    remote = remote_settings()
    if getattr(args, "remote", False) and remote is None:
        raise ValueError(f"--remote needs {API_URL_ENV} and {WORKER_TOKEN_ENV} in the environment "
                         "(the token by environment or an env file, never on a command line)")
    return None if remote is None else remote[0]


def main(args: argparse.Namespace) -> int:
    try:
        api_url = remote_mode(args)
    except ValueError as exc:
        print(f"nacrelab worker: {exc}", file=__import__("sys").stderr)
        return 2
    threads = configure_environment(args)
    # SIGTERM (docker compose stop, serve's Ctrl-C) = Celery's soft shutdown: wait
    # `worker_soft_shutdown_timeout` for the running job, then stop it and requeue its message, so the
    # next worker resumes it from its checkpoint (plain SIGTERM would wait for the job to finish).
    os.environ.setdefault("REMAP_SIGTERM", "SIGQUIT")
    if "numba" in __import__("sys").modules:  # a programming error: the pool must fork before Numba
        raise RuntimeError("numba was imported before the worker forked its pool")
    from backend.log_redaction import redact  # the URL's password, if any, is not printed
    from contract.tasks import QUEUE
    from nacrelab.config import data_dir, redis_url
    from worker.celery_app import app

    scratch = data_dir()  # create it
    queues = args.queues or QUEUE
    name = getattr(args, "name", None) or f"nacrelab-{os.getpid()}@{socket.gethostname()}"
    mode = f"remote: API {redact(api_url)}, scratch {scratch}" if api_url else f"data directory {scratch}"
    print(f"nacrelab worker {name}: queues {queues}, {threads} Numba thread(s), broker {redact(redis_url())}, "
          f"{mode}", flush=True)
    argv = ["worker", "--pool=prefork", "--concurrency=1", f"--queues={queues}", f"--hostname={name}",
            f"--loglevel={getattr(args, 'loglevel', None) or 'INFO'}", "--prefetch-multiplier=1",
            "--without-gossip", "--without-mingle", "--without-heartbeat"]
    app.worker_main(argv)
    return 0
