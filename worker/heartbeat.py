"""Heartbeat of a running job, from a small sidecar process: `python -m worker.heartbeat`.

Why a process and not a thread: a Numba kernel compiled without `nogil=True` holds the GIL for as
long as it runs, so a Python thread in the worker could not beat during a long compiled call and the
reaper would requeue a healthy job. The sidecar has its own interpreter. It is started with
fork+exec (`subprocess`), which is safe even after Numba's OpenMP threads started (a bare `fork`
would not be).

Every `interval` seconds it sets `nacrelab:heartbeat:<job>` (EX `ttl`) and refreshes the job lock
`nacrelab:lock:<job>` if it still holds our token (re-taking it when a wiped Redis lost it). Its
stdin is a pipe from the job process. A clean stop writes `done` first: the sidecar exits and the job
process keeps the lock until its outcome is written. A bare EOF means the job process died (even by
`kill -9`): the sidecar then releases the lock at once (so the redelivered job needs not wait for it
to expire) and exits; the heartbeat key is left to expire, the reaper reads its absence as death.
Redis errors are logged and retried at the next beat; the sidecar never gives up while its job lives.
"""

from __future__ import annotations

import argparse
import logging
import os
import select
import subprocess
import sys
import time
from types import TracebackType

import redis

from contract.config import redis_url as default_redis_url
from contract.redis_schema import heartbeat_key, lock_key

log = logging.getLogger("nacrelab.heartbeat")
#: The sidecar's Redis URL, set by `Sidecar` in the child's environment (it may hold a password).
REDIS_URL_ENV = "NACRELAB_HEARTBEAT_REDIS_URL"

# Refresh the lock's expiry only while it is ours; take it back if it vanished (a wiped Redis).
_REFRESH = """
local v = redis.call('GET', KEYS[1])
if v == ARGV[1] then return redis.call('PEXPIRE', KEYS[1], ARGV[2]) end
if not v then redis.call('SET', KEYS[1], ARGV[1], 'PX', ARGV[2]); return 2 end
return 0
"""
_RELEASE = """
if redis.call('GET', KEYS[1]) == ARGV[1] then return redis.call('DEL', KEYS[1]) end
return 0
"""


def beat(r: redis.Redis, job_id: str, token: str, ttl_s: float, lock_ttl_s: float) -> int:
    """One heartbeat; returns 1 (lock refreshed), 2 (lock re-taken) or 0 (lock held by another)."""
    r.set(heartbeat_key(job_id), f"{time.time():.3f} {token}", px=int(ttl_s * 1000))
    return int(r.eval(_REFRESH, 1, lock_key(job_id), token, int(lock_ttl_s * 1000)))


def release_lock(r: redis.Redis, job_id: str, token: str) -> None:
    r.eval(_RELEASE, 1, lock_key(job_id), token)


def serve(redis_url: str, job_id: str, token: str, interval_s: float, ttl_s: float, lock_ttl_s: float) -> int:
    r = redis.Redis.from_url(redis_url, socket_timeout=max(1.0, interval_s), socket_connect_timeout=2.0)
    fd = sys.stdin.fileno()
    received = b""
    while True:
        try:
            if beat(r, job_id, token, ttl_s, lock_ttl_s) == 0:
                log.warning("job %s: lock held by another worker", job_id)
        except redis.RedisError as exc:
            log.warning("job %s: heartbeat failed (%s); retrying", job_id, exc)
        ready, _, _ = select.select([fd], [], [], interval_s)
        if ready:
            chunk = os.read(fd, 4096)
            received += chunk
            if b"done" in received:
                return 0  # clean stop: the job process releases the lock itself
            if not chunk:
                break  # bare EOF: the job process died
    try:
        release_lock(r, job_id, token)
    except redis.RedisError:
        pass  # it expires on its own
    return 0


class Sidecar:
    """Context manager that runs the heartbeat sidecar for one job while the block runs."""

    def __init__(self, redis_url: str, job_id: str, token: str, interval_s: float, ttl_s: float,
                 lock_ttl_s: float) -> None:
        # The Redis URL may carry the broker's password: it goes by environment, never on the command
        # line (which `ps` shows to every user of the host or container).
        self.redis_url = redis_url
        self.cmd = [sys.executable, "-m", "worker.heartbeat", "--job", job_id,
                    "--token", token, "--interval", str(interval_s), "--ttl", str(ttl_s),
                    "--lock-ttl", str(lock_ttl_s)]
        self.proc: subprocess.Popen[bytes] | None = None

    def __enter__(self) -> Sidecar:
        env = dict(os.environ)
        env.pop("NUMBA_NUM_THREADS", None)
        env[REDIS_URL_ENV] = self.redis_url
        self.proc = subprocess.Popen(self.cmd, stdin=subprocess.PIPE, env=env, close_fds=True)
        return self

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self.proc is None:
            return
        try:
            if self.proc.stdin:
                try:
                    self.proc.stdin.write(b"done\n")
                    self.proc.stdin.flush()
                except OSError:
                    pass  # the sidecar is gone already
                self.proc.stdin.close()
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m worker.heartbeat")
    p.add_argument("--redis-url", default=None, help=f"default: ${REDIS_URL_ENV}, else $REDIS_URL")
    p.add_argument("--job", required=True)
    p.add_argument("--token", required=True)
    p.add_argument("--interval", type=float, default=5.0)
    p.add_argument("--ttl", type=float, default=30.0)
    p.add_argument("--lock-ttl", type=float, default=30.0)
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="[heartbeat %(process)d] %(message)s")
    try:
        url = a.redis_url or os.environ.get(REDIS_URL_ENV) or default_redis_url()
        return serve(url, a.job, a.token, a.interval, a.ttl, a.lock_ttl)
    except KeyboardInterrupt:
        return 0


if __name__ == "__main__":
    sys.exit(main())
