"""Real processes for the service tests and the load benchmark: Redis, Celery workers, the API.

Imported as `harness` by the tests of this folder (pytest puts the folder on `sys.path`) and by
`bench/api_load.py`. No eager mode, no fake Redis: every helper starts a real process in its own session (so a test can
`kill -9` its whole process group) and every start has a matching stop that the tests call from
fixture finalizers. Nothing here touches a Redis it did not start, except the one DB it is given.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx
import redis

from contract.states import TERMINAL

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable


def index_only_env() -> dict[str, str]:
    """This environment for a pip of another virtual environment, against the package index alone,
    as `make lock` compiles: this machine's pip configuration (local wheel folders, constraints) stays
    out, so the hashes checked are the lock's; nothing of this venv or checkout is on its path."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PIP_FIND_LINKS", "PIP_EXTRA_INDEX_URL", "PIP_INDEX_URL", "PIP_CONSTRAINT", "VIRTUAL_ENV",
                        "PYTHONPATH", "PYTHONHOME")}
    env["PIP_CONFIG_FILE"] = os.devnull
    return env


def kept_data_dir() -> Path:
    """Where the service tests keep what outlives one run (isolated venvs, one per lock content)."""
    return Path(os.environ.get("NACRELAB_DATA_DIR") or ROOT / ".pytest-data")

#: Short timings so a fault test takes seconds (production defaults: worker/job.py).
FAST_TIMINGS = {
    "NACRELAB_CHECKPOINT_INTERVAL_S": "1",
    "NACRELAB_HEARTBEAT_INTERVAL_S": "1",
    "NACRELAB_HEARTBEAT_TTL_S": "6",
    "NACRELAB_LOCK_TTL_S": "6",
    "NACRELAB_RETRY_BASE_S": "0.5",
    "NACRELAB_RETRY_MAX_S": "2",
    "NACRELAB_MAX_RETRIES": "2",
    "NACRELAB_SOFT_SHUTDOWN_S": "2",
    "NACRELAB_SCHEDULER_INTERVAL_S": "0.3",
    "NACRELAB_HEARTBEAT_GRACE_S": "2",
}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for(predicate: Callable[[], Any], timeout_s: float = 30.0, interval_s: float = 0.1, what: str = "") -> Any:
    """Poll `predicate` until it returns something truthy; its value, or TimeoutError."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout_s:.0f} s waiting for {what or predicate}")
        time.sleep(interval_s)


def bulk_spec(particles: int = 300, seed: int = 1, name: str = "tiny bulk", **extra: Any) -> dict[str, Any]:
    """A tiny one-phase periodic sample: a few seconds per job once the kernels are compiled."""
    spec: dict[str, Any] = {
        "name": name,
        "geometry": {"type": "bulk", "box_aspect": [3, 1, 1]},
        "tablet": {"young_modulus": 1.0e11, "poisson_ratio": 0.2, "strength": 1.0e9},
        "loading": {"directions": ["axial"], "max_strain": None},
        "discretization": {"particles": particles, "seed": seed},
    }
    spec.update(extra)
    return spec


def service_env(data: Path, redis_url: str, **overrides: str) -> dict[str, str]:
    """Environment of a worker or API process under test: its own data dir, one Redis DB, fast timings,
    and the shared Numba cache (so the kernels compile once per machine, not once per test)."""
    env = dict(os.environ)
    env.update(FAST_TIMINGS)
    env.update({
        "NACRELAB_DATA_DIR": str(data),
        "REDIS_URL": redis_url,
        "DATABASE_URL": f"sqlite:///{data / 'registry.sqlite'}",
        "NUMBA_CACHE_DIR": env.get("NUMBA_CACHE_DIR") or str(ROOT / ".pytest-data" / "numba_cache"),
        "PYTHONUNBUFFERED": "1",
    })
    env.update(overrides)
    return env


def _killpg(proc: subprocess.Popen[bytes], sig: int) -> None:
    try:
        os.killpg(proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


class Proc:
    """A child process in its own session, with its output in a log file."""

    def __init__(self, name: str, cmd: list[str], env: dict[str, str], log: Path) -> None:
        self.name, self.cmd, self.env, self.log = name, cmd, env, log
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self) -> Proc:
        self.log.parent.mkdir(parents=True, exist_ok=True)
        with open(self.log, "ab") as out:
            self.proc = subprocess.Popen(self.cmd, env=self.env, stdout=out, stderr=subprocess.STDOUT,
                                         start_new_session=True, cwd=ROOT)
        return self

    @property
    def pid(self) -> int:
        assert self.proc is not None
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def children(self) -> list[int]:
        """Direct children's pids (Linux /proc)."""
        try:
            text = Path(f"/proc/{self.pid}/task/{self.pid}/children").read_text()
        except OSError:
            return []
        return [int(x) for x in text.split()]

    def kill9(self) -> None:
        """`kill -9` the whole process group: the process, its pool children, their sidecars."""
        if self.proc is not None:
            _killpg(self.proc, signal.SIGKILL)
            self.proc.wait(timeout=10)

    def stop(self, timeout_s: float = 15.0) -> None:
        if self.proc is None:
            return
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)  # the main process; Celery stops its own pool
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                pass
        _killpg(self.proc, signal.SIGKILL)  # leftovers of the group (pool children, sidecars)
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pass

    def output(self) -> str:
        try:
            return self.log.read_text(errors="replace")
        except OSError:
            return ""


def start_worker(env: dict[str, str], log: Path, threads: int = 1, name: str = "w",
                 args: tuple[str, ...] = ()) -> Proc:
    cmd = [PY, "-m", "nacrelab.cli", "worker", "--threads", str(threads), "--name", f"{name}-{time.time_ns()}@%h",
           *args]
    proc = Proc(f"worker {name}", cmd, env, log).start()
    wait_for(lambda: "ready." in proc.output() or not proc.alive(), 60, 0.2, "the worker to be ready")
    if not proc.alive():
        raise RuntimeError(f"worker exited:\n{proc.output()[-3000:]}")
    return proc


def start_api(env: dict[str, str], port: int, log: Path) -> Proc:
    cmd = [PY, "-m", "uvicorn", "backend.main:app", "--host", "127.0.0.1", "--port", str(port),
           "--no-access-log"]
    proc = Proc("api", cmd, env, log).start()

    def healthy() -> bool:
        if not proc.alive():
            raise RuntimeError(f"API exited:\n{proc.output()[-3000:]}")
        try:
            return httpx.get(f"http://127.0.0.1:{port}/api/v1/healthz", timeout=2).status_code == 200
        except httpx.HTTPError:
            return False

    wait_for(healthy, 60, 0.2, "the API to answer /healthz")
    return proc


def add_user(env: dict[str, str], name: str, admin: bool = False) -> str:
    """`nacrelab user add NAME`: the token it prints (its last word)."""
    cmd = [PY, "-m", "nacrelab.cli", "user", "add", name] + (["--admin"] if admin else [])
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True, cwd=ROOT).stdout
    return out.split()[-1]


class RedisServer:
    """A private redis-server on a free port with its own directory (AOF on), for fault tests."""

    def __init__(self, workdir: Path, port: int | None = None) -> None:
        self.dir = workdir
        self.port = port or free_port()
        self.proc: Proc | None = None

    @property
    def url(self) -> str:
        return f"redis://127.0.0.1:{self.port}/0"

    def start(self) -> RedisServer:
        self.dir.mkdir(parents=True, exist_ok=True)
        cmd = [shutil.which("redis-server") or "redis-server", "--port", str(self.port), "--bind", "127.0.0.1",
               "--dir", str(self.dir), "--appendonly", "yes", "--save", "", "--daemonize", "no",
               "--maxmemory-policy", "noeviction"]
        self.proc = Proc("redis", cmd, dict(os.environ), self.dir / "redis.log").start()
        wait_for(self.ping, 15, 0.05, "redis-server to answer")
        return self

    def ping(self) -> bool:
        try:
            return bool(redis.Redis.from_url(self.url, socket_connect_timeout=0.5).ping())
        except redis.RedisError:
            return False

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.kill9()
            self.proc.stop()
            self.proc = None

    def wipe_and_restart(self) -> None:
        """Kill the server, delete every file it persisted, start it again empty on the same port."""
        self.stop()
        for p in self.dir.iterdir():
            if p.name != "redis.log":
                shutil.rmtree(p) if p.is_dir() else p.unlink()
        self.start()


def read_json(path: Path) -> Any:
    return json.loads(path.read_text())


class Service:
    """The whole service under test: API (uvicorn subprocess), workers, users, over a given Redis URL.

    `client(user)` gives an httpx client on `/api/v1` with that user's token. `stop()` ends every
    process it started (call it from a fixture finalizer).
    """

    def __init__(self, data: Path, redis_url: str, **env_overrides: str) -> None:
        self.data = data
        self.data.mkdir(parents=True, exist_ok=True)
        self.env = service_env(data, redis_url, **env_overrides)
        self.port = free_port()
        self.api: Proc | None = None
        self.workers: list[Proc] = []
        self.tokens: dict[str, str] = {}
        self._api_starts = 0

    @property
    def base(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start_api(self) -> Proc:
        self._api_starts += 1
        self.api = start_api(self.env, self.port, self.data / f"api-{self._api_starts}.log")
        return self.api

    def start_worker(self, threads: int = 1) -> Proc:
        n = len(self.workers) + 1
        w = start_worker(self.env, self.data / f"worker-{n}.log", threads=threads, name=f"w{n}")
        self.workers.append(w)
        return w

    def add_user(self, name: str, admin: bool = False) -> str:
        self.tokens[name] = add_user(self.env, name, admin)
        return self.tokens[name]

    def client(self, user: str, timeout_s: float = 30.0) -> httpx.Client:
        return httpx.Client(base_url=f"{self.base}/api/v1", timeout=timeout_s,
                            headers={"Authorization": f"Bearer {self.tokens[user]}"})

    def wait_job(self, http: httpx.Client, job_id: str, timeout_s: float = 300.0,
                 statuses: tuple[str, ...] = TERMINAL) -> dict[str, Any]:
        def done() -> dict[str, Any] | None:
            r = http.get(f"/jobs/{job_id}")
            r.raise_for_status()
            j = r.json()
            return j if j["status"] in statuses else None

        return wait_for(done, timeout_s, 0.2, f"job {job_id} to be {'/'.join(statuses)}")

    def stop(self) -> None:
        for w in self.workers:
            w.stop()
        if self.api is not None:
            self.api.stop()

    def logs(self) -> str:
        parts = []
        for p in sorted(self.data.glob("*.log")):
            parts.append(f"===== {p.name}\n{p.read_text(errors='replace')[-4000:]}")
        return "\n".join(parts)


@contextmanager
def service_on_own_redis(root: Path, users: tuple[str, ...] = ("alice", "bob")) -> Iterator[Service]:
    """A Service with its own Redis (its own port: no other test's keys), `users` added, the API and
    one worker started; everything stopped on exit."""
    redis_server = RedisServer(root / "redis").start()
    svc = Service(root / "svc", redis_server.url)
    try:
        for name in users:
            svc.add_user(name)
        svc.start_api()
        svc.start_worker()
        yield svc
    finally:
        svc.stop()
        redis_server.stop()


def curves_of(path: Path) -> dict[str, Any]:
    """Every `/curves/<direction>/<name>` array of a result file, keyed `direction/name`."""
    import h5py

    with h5py.File(path, "r") as f:
        return {f"{d}/{k}": f["curves"][d][k][()] for d in f["curves"] for k in f["curves"][d]}


def reference_curves(spec: dict[str, Any], workdir: Path, threads: int = 1) -> dict[str, Any]:
    """The spec run uninterrupted in a fresh process straight through `engine.run` (no service)."""
    workdir.mkdir(parents=True, exist_ok=True)
    spec_path, out = workdir / "reference.json", workdir / "reference.h5"
    spec_path.write_text(json.dumps(spec))
    code = "import json, sys, engine; engine.run(json.load(open(sys.argv[1]))).write_hdf5(sys.argv[2])"
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads),
               NUMBA_CACHE_DIR=os.environ.get("NUMBA_CACHE_DIR") or str(ROOT / ".pytest-data" / "numba_cache"))
    subprocess.run([PY, "-c", code, str(spec_path), str(out)], check=True, env=env, cwd=ROOT, timeout=900)
    return curves_of(out)


ENGINE_MODULES = ("runner", "loading", "packing", "simulation", "calibration", "analytic", "metrics", "results_io")


def engine_ready() -> bool:
    """Whether `engine.run` has every module it imports (the engine is written alongside the service)."""
    return all((ROOT / "engine" / f"{m}.py").exists() for m in ENGINE_MODULES)
