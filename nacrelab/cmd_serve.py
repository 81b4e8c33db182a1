"""`nacrelab serve`: the whole service on this machine, with no configuration.

- Redis: used if one answers at `REDIS_URL`; else, for a local URL, a `redis-server` is started
  with its files in `<data>/redis` and append-only persistence (so queued messages survive a
  restart of `serve`), `noeviction` (a broker must never drop messages to save memory).
- The API: `uvicorn backend.main:app` on `--host`/`--port` (one process; it runs the scheduler).
- Workers: `--workers` processes of `nacrelab worker`, the cores divided between them.
- An admin user is created on the first start; every start replaces its login token (the previous
  start's stops working) and prints the dashboard URL with it, like a notebook server:
  `http://127.0.0.1:8000/#token=...` (a URL fragment: the browser never sends it, so no server
  or proxy log sees the token).

The children run in their own sessions, so Ctrl-C reaches this process only, which stops them in
order: API and workers first (a worker gets a soft shutdown: its running job is put back in the
queue and resumes from its checkpoint at the next start), Redis last (it flushes its append-only
file). If this process is killed outright, the kernel sends the children SIGTERM
(`PR_SET_PDEATHSIG`), so nothing is left running. A worker that dies is restarted.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import urlparse

import httpx
import redis

from backend.log_redaction import redact
from nacrelab.cmd_worker import available_cores
from nacrelab.config import data_dir, redis_url

LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1", "")


def _die_with_parent() -> None:  # runs in the child between fork and exec
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def redis_answers(url: str, timeout_s: float = 1.0) -> bool:
    try:
        return bool(redis.Redis.from_url(url, socket_connect_timeout=timeout_s, socket_timeout=timeout_s).ping())
    except (redis.RedisError, OSError, ValueError):
        return False


class Child:
    def __init__(self, name: str, cmd: list[str], env: dict[str, str], log: Path | None = None) -> None:
        self.name, self.cmd, self.env, self.log = name, cmd, env, log
        self.proc: subprocess.Popen[bytes] | None = None
        self.restarts = 0

    def start(self) -> Child:
        out = open(self.log, "ab") if self.log else None  # noqa: SIM115 (kept open for the child)
        self.proc = subprocess.Popen(self.cmd, env=self.env, stdout=out, stderr=subprocess.STDOUT if out else None,
                                     start_new_session=True, preexec_fn=_die_with_parent)
        return self

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def send(self, sig: int) -> None:
        """SIGTERM/SIGINT to the child itself (Celery's main process handles its pool); SIGKILL to its
        whole process group (pool children, heartbeat sidecars)."""
        if self.proc is None:
            return
        try:
            if sig == signal.SIGKILL:
                os.killpg(self.proc.pid, sig)
            elif self.alive():
                self.proc.send_signal(sig)
        except ProcessLookupError:
            pass

    def wait(self, timeout_s: float) -> bool:
        if self.proc is None:
            return True
        try:
            self.proc.wait(timeout=timeout_s)
            return True
        except subprocess.TimeoutExpired:
            return False

    def stop(self, sig: int | None = signal.SIGTERM, timeout_s: float = 15.0) -> None:
        """Signal (unless `sig` is None: already signalled), wait, then kill what is left."""
        if sig is not None:
            self.send(sig)  # once: a second SIGTERM would make Celery cut its soft shutdown short
        if not self.wait(timeout_s):
            print(f"nacrelab serve: {self.name} did not stop in {timeout_s:.0f} s; killing it", flush=True)
        self.send(signal.SIGKILL)  # and whatever it left behind in its group
        self.wait(5.0)


def start_redis(url: str, data: Path, env: dict[str, str]) -> Child:
    """A redis-server for `url` (a local one) with append-only persistence in `<data>/redis`."""
    server = shutil.which("redis-server")
    if server is None:
        raise SystemExit("nacrelab serve: nothing answers at REDIS_URL and redis-server is not installed "
                         "(install Redis or set REDIS_URL to a running one)")
    u = urlparse(url)
    rdir = data / "redis"
    rdir.mkdir(parents=True, exist_ok=True)
    cmd = [server, "--port", str(u.port or 6379), "--bind", "127.0.0.1", "--dir", str(rdir),
           "--appendonly", "yes", "--appendfsync", "everysec", "--maxmemory-policy", "noeviction",
           "--daemonize", "no", "--protected-mode", "yes", "--logfile", str(rdir / "redis.log")]
    if u.password:
        cmd += ["--requirepass", u.password]
    child = Child("redis", cmd, env).start()
    deadline = time.monotonic() + 15
    while not redis_answers(url):
        if not child.alive() or time.monotonic() > deadline:
            child.stop()
            raise SystemExit(f"nacrelab serve: redis-server did not start (see {rdir / 'redis.log'})")
        time.sleep(0.1)
    return child


def admin_token(env: dict[str, str]) -> str:
    """Create the admin user on the first start, and replace its login token (printed in the URL): the
    token of the previous start stops working, the admin's other tokens (`nacrelab user add`) stay."""
    from sqlalchemy import select

    from backend.accounts import replace_serve_token
    from backend.core.config import Settings
    from backend.db import Database
    from backend.models import User

    settings = Settings(data_dir=env["NACRELAB_DATA_DIR"], redis_url=env["REDIS_URL"],
                        database_url=env.get("DATABASE_URL") or None)
    db = Database(settings)
    try:
        db.migrate()
        with db.session() as s:
            admin = s.scalar(select(User).where(User.is_admin.is_(True)).order_by(User.id))
            return replace_serve_token(s, admin.name if admin else "admin")
    finally:
        db.dispose()


def api_target() -> list[str]:
    """uvicorn's app argument (backend/main.py builds `app` on first access)."""
    return ["backend.main:app"]


def wait_healthy(base: str, api: Child, timeout_s: float = 60.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if not api.alive():
            return False
        try:
            if httpx.get(f"{base}/api/v1/healthz", timeout=2.0).status_code < 500:
                return True
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    return False


class _Stop(Exception):
    pass


def _raise_stop(signum: int, frame: object) -> None:
    raise _Stop


def main(args: argparse.Namespace) -> int:
    data = data_dir(getattr(args, "data", None))
    url = redis_url(getattr(args, "redis_url", None))
    env = dict(os.environ, NACRELAB_DATA_DIR=str(data), REDIS_URL=url, PYTHONUNBUFFERED="1")
    from contract.worker_api import API_URL_ENV, WORKER_TOKEN_ENV

    for var in (API_URL_ENV, WORKER_TOKEN_ENV):  # serve's workers share its data directory, never remote
        env.pop(var, None)
    from engine import _numba_env

    if not _numba_env.USER_CACHE_DIR:  # the children's compile cache follows --data
        env["NUMBA_CACHE_DIR"] = str(data / "numba_cache")
    if getattr(args, "database_url", None):
        env["DATABASE_URL"] = args.database_url
    host, port, n_workers = args.host, int(args.port), max(1, int(getattr(args, "workers", 1) or 1))
    signal.signal(signal.SIGTERM, _raise_stop)
    # Ctrl-C (SIGINT) stops serve whatever it inherited: a process started with `&` by a
    # non-interactive shell (a script, a CI job) inherits SIGINT ignored, and Python then leaves it so
    signal.signal(signal.SIGINT, signal.default_int_handler)

    children: list[Child] = []
    redis_child: Child | None = None
    code = 0
    try:
        if redis_answers(url):
            print(f"nacrelab serve: using the Redis at {redact(url)}", flush=True)
        elif (urlparse(url).hostname or "") in LOCAL_HOSTS:
            redis_child = start_redis(url, data, env)
            print(f"nacrelab serve: started redis-server for {redact(url)} (data in {data / 'redis'})", flush=True)
        else:
            print(f"nacrelab serve: nothing answers at {redact(url)}", file=sys.stderr)
            return 1
        token = admin_token(env)
        api = Child("api", [sys.executable, "-m", "uvicorn", *api_target(), "--host", host, "--port", str(port),
                            "--no-access-log"], env).start()
        children.append(api)
        threads = max(1, available_cores() // n_workers)
        workers = [Child(f"worker {i}", [sys.executable, "-m", "nacrelab.cli", "worker", "--threads", str(threads),
                                         "--name", f"serve{i}-{os.getpid()}@%h"],
                         dict(env, NACRELAB_WORKERS_PER_HOST=str(n_workers))).start()
                   for i in range(n_workers)]
        children += workers
        shown = "127.0.0.1" if host in ("0.0.0.0", "::", "") else host
        base = f"http://{shown}:{port}"
        if not wait_healthy(base, api):
            print("nacrelab serve: the API did not start (see its output above)", file=sys.stderr)
            return 1
        print("\n    NacreLab is running. Open the dashboard (this token logs you in as admin):\n"
              f"\n        {base}/#token={token}\n"
              f"\n    API: {base}/api/v1  (OpenAPI: {base}/docs)   data: {data}\n"
              "    Press Ctrl-C to stop.\n", flush=True)
        while True:
            time.sleep(1.0)
            if not api.alive():
                print("nacrelab serve: the API exited; stopping", file=sys.stderr)
                code = 1
                break
            if redis_child is not None and not redis_child.alive():
                print("nacrelab serve: redis-server exited; stopping", file=sys.stderr)
                code = 1
                break
            for w in workers:
                if not w.alive():
                    w.restarts += 1
                    print(f"nacrelab serve: {w.name} exited (code {w.proc.returncode if w.proc else '?'}); "
                          f"restarting ({w.restarts})", file=sys.stderr, flush=True)
                    time.sleep(min(30.0, 2.0**w.restarts))
                    w.start()
    except (KeyboardInterrupt, _Stop):
        print("\nnacrelab serve: stopping...", flush=True)
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C must not leave orphans
        for c in children:
            c.send(signal.SIGTERM)
        for c in children:
            c.stop(sig=None, timeout_s=30.0)
        if redis_child is not None:
            redis_child.stop(timeout_s=15.0)
        signal.signal(signal.SIGINT, signal.default_int_handler)
    print("nacrelab serve: stopped", flush=True)
    return code
