"""Shared fixtures and helpers of the API tests (imported by the test_api_* modules; no tests here).

Real services only: the Redis at 127.0.0.1:6379 (database 12, flushed before and after each test)
and the registry in SQLite or in the PostgreSQL at 127.0.0.1:5432 (a fresh schema per test). A
"worker" is played by writing what a worker leaves at the service boundary (docs/CONTRACTS-internal.md):
heartbeat and progress in Redis, a real HDF5 result with the DESIGN.md keys and outcome.json.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
import redis
from harness import free_port

from backend.core.config import Settings
from contract import jobfiles
from contract.atomic import atomic_write

ROOT = Path(__file__).resolve().parents[2]
REDIS_DB = 12
REDIS_URL = f"redis://127.0.0.1:6379/{REDIS_DB}"
PG_URL = "postgresql+psycopg://postgres@127.0.0.1:5432/test"

# Small valid specs (bulk: cheap to validate; the brick-and-mortar one needs >= ~12500 particles).
BULK = {"name": "bulk sample", "geometry": {"type": "bulk"}, "discretization": {"particles": 500, "seed": 1}}
BRICK = {"name": "brick", "discretization": {"particles": 20000, "seed": 1}}


def bulk(seed: int = 1, name: str = "bulk sample", **extra: Any) -> dict[str, Any]:
    spec = json.loads(json.dumps(BULK))
    spec["name"] = name
    spec["discretization"]["seed"] = seed
    spec.update(extra)
    return spec


def redis_client() -> redis.Redis:
    return redis.Redis.from_url(REDIS_URL, decode_responses=True)


def _pg_available() -> bool:
    try:
        import psycopg

        with psycopg.connect("postgresql://postgres@127.0.0.1:5432/test", connect_timeout=3):
            return True
    except Exception:
        return False


@pytest.fixture
def flushed_redis() -> Iterator[redis.Redis]:
    r = redis_client()
    r.flushdb()
    yield r
    r.flushdb()


@pytest.fixture
def pg_schema() -> Iterator[str]:
    """A fresh PostgreSQL schema, dropped afterwards; its SQLAlchemy URL."""
    if not _pg_available():
        pytest.fail("no PostgreSQL at 127.0.0.1:5432 (`make test` starts one: tests/provision.sh)")
    import psycopg

    schema = f"nl_test_{uuid.uuid4().hex[:10]}"
    with psycopg.connect("postgresql://postgres@127.0.0.1:5432/test", autocommit=True) as c:
        c.execute(f'CREATE SCHEMA "{schema}"')
    yield f"{PG_URL}?options=-csearch_path%3D{schema}"
    with psycopg.connect("postgresql://postgres@127.0.0.1:5432/test", autocommit=True) as c:
        c.execute(f'DROP SCHEMA "{schema}" CASCADE')


def make_settings(tmp_path: Path, database_url: str | None = None, **kw: Any) -> Settings:
    data = tmp_path / "data"
    data.mkdir(exist_ok=True)
    kw.setdefault("scheduler_enabled", False)
    return Settings(data_dir=data, redis_url=REDIS_URL, database_url=database_url, **kw)


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str | None]:
    if request.param == "sqlite":
        yield None  # the default: an SQLite file in the data directory
    else:
        yield request.getfixturevalue("pg_schema")


class Api:
    """A TestClient over the real app, with three users' tokens."""

    def __init__(self, settings: Settings) -> None:
        from fastapi.testclient import TestClient

        from backend.crud import create_user
        from backend.main import create_app

        self.settings = settings
        self.app = create_app(settings)
        self.client = TestClient(self.app, raise_server_exceptions=False)
        self.client.__enter__()
        self.state = self.app.state.nacrelab
        with self.state.db.session() as s:
            self.tokens = {name: create_user(s, name, admin)[1]
                           for name, admin in (("alice", False), ("bob", False), ("root", True))}

    def h(self, user: str = "alice") -> dict[str, str]:
        return {"Authorization": f"Bearer {self.tokens[user]}"}

    def req(self, method: str, path: str, user: str | None = "alice", **kw: Any):  # noqa: ANN201
        headers = {**(self.h(user) if user else {}), **kw.pop("headers", {})}
        return self.client.request(method, f"/api/v1{path}", headers=headers, **kw)

    def submit(self, spec: dict[str, Any], user: str = "alice") -> dict[str, Any]:
        r = self.req("POST", "/jobs", user, json=spec)
        assert r.status_code in (200, 202), r.text
        return r.json()

    def session(self):  # noqa: ANN201
        return self.state.db.session()

    def dispatch(self) -> list[str]:
        """One dispatcher round: the ids sent to the broker."""
        from backend.dispatcher import dispatch_once

        with self.session() as s:
            return dispatch_once(s, self.settings, self.state.redis, self.state.celery)

    def tick(self) -> list[str]:
        """One scheduler round, as the background loop runs it (sync, reap, dispatch): the ids sent."""
        from backend.reaper import reap
        from backend.sync import sync_active

        with self.session() as s:
            sync_active(s, self.settings, self.state.redis)
            reap(s, self.settings, self.state.redis)
        return self.dispatch()

    def close(self) -> None:
        self.client.__exit__(None, None, None)


@pytest.fixture
def api(tmp_path: Path, db_url: str | None, flushed_redis: redis.Redis) -> Iterator[Api]:
    a = Api(make_settings(tmp_path, db_url))
    yield a
    a.close()


@pytest.fixture
def api_sqlite(tmp_path: Path, flushed_redis: redis.Redis) -> Iterator[Api]:
    a = Api(make_settings(tmp_path))
    yield a
    a.close()


# ---- playing the worker's side of the boundary ---------------------------------------------------
def summary_for(seed: int = 1, sigma_max: float = 3.0e8, regime: int | None = 1, **kw: Any) -> dict[str, Any]:
    s = {"E_x": 2.0e11 + 1e9 * seed, "E_y": 1.0e11, "sigma_init": 1.5e8, "sigma_max": sigma_max,
         "strain_at_max": 0.0015, "dissipated_energy": 1.0e5, "regime": regime,
         "broken_bonds": {"interface": 40 + seed, "tablet": 10, "mixed": 2}, "particles": 500,
         "bonds": 2400, "bond_coordination": 6.1, "density": 0.64, "steps": 1000, "wall_time_s": 2.5,
         "timings": {"packing": 0.1, "compile": 0.0, "solve": 2.0, "io": 0.1}, "engine_version": "0.1.0",
         "analytic": {"E_x_barthelat": 2.1e11}, "calibration": {"init_broken_bonds": 50}}
    s.update(kw)
    return s


def write_result(path: Path, spec: dict[str, Any], summary: dict[str, Any], n: int = 40, m: int = 60) -> None:
    """A small real result file with the DESIGN.md keys, written atomically as a worker's is."""
    atomic_write(path, lambda tmp: _fill_result(tmp, spec, summary, n, m))


def _fill_result(tmp: Path, spec: dict[str, Any], summary: dict[str, Any], n: int, m: int) -> None:
    rng = np.random.default_rng(0)
    with h5py.File(tmp, "w") as f:
        f.attrs["spec"] = json.dumps(spec)
        f.attrs["summary"] = json.dumps(summary)
        f.attrs["status"] = "succeeded"
        f.attrs["engine_version"] = "0.1.0"
        f.attrs["created"] = "2026-12-14T21:00:00+00:00"
        f.attrs["finished"] = "2026-12-14T21:00:03+00:00"
        for k, direction in enumerate(("axial", "transverse")):
            g = f.create_group(f"curves/{direction}")
            strain = np.linspace(0, 0.003, n)
            stress = np.zeros((n, 6))
            stress[:, k] = 2e11 * strain * np.exp(-((strain / 0.0015) ** 4))
            g["strain"] = strain
            g["stress"] = stress
            g["broken_interface"] = np.cumsum(np.arange(n) > n // 3) * 3
            g["broken_tablet"] = np.cumsum(np.arange(n) > n // 2)
            g["broken_mixed"] = np.zeros(n, int)
            g["kinetic_energy"] = np.full(n, 1e-12)
        p = f.create_group("particles")
        p["position"] = rng.random((m, 3)) * 1e-5
        p["radius"] = np.full(m, 1e-6)
        p["phase"] = (np.arange(m) % 2).astype(np.int8)
        p["broken_bonds"] = rng.integers(0, 4, m)
        b = f.create_group("bonds")
        b["pairs"] = np.stack([np.arange(m - 1), np.arange(1, m)], axis=1)
        b["phase"] = np.zeros(m - 1, np.int8)
        at = np.full(m - 1, np.nan)
        at[:5] = 0.001
        b["broken_at_strain"] = at


def write_outcome(settings: Settings, job_id: str, status: str = "succeeded",
                  summary: dict[str, Any] | None = None, error: str | None = None, attempt: int = 1,
                  result: bool = True) -> None:
    """What a worker leaves when a job ends: the result file (if succeeded), then outcome.json, atomically."""
    files = settings.files(job_id)
    spec = jobfiles.read_spec(files.spec)
    if status == "succeeded":
        summary = summary or summary_for(spec["discretization"]["seed"])
        if result:
            write_result(files.result, spec, summary)
    written = jobfiles.write_outcome(files.outcome, status, summary=summary if status == "succeeded" else None,
                                     error=error, attempt=attempt)
    assert written is not None, f"job {job_id} already has an outcome"


def start_running(r: redis.Redis, job_id: str, strain: float = 0.001, fraction: float = 0.25) -> None:
    """A worker's heartbeat and progress for `job_id`."""
    r.set(f"nacrelab:heartbeat:{job_id}", "1", ex=30)
    r.hset(f"nacrelab:progress:{job_id}", mapping={
        "status": json.dumps("running"), "step": json.dumps(120), "strain": json.dumps(strain),
        "stress": json.dumps(1.0e8), "broken_bonds": json.dumps(7), "fraction": json.dumps(fraction),
        "eta_s": json.dumps(9.0), "direction": json.dumps("axial"), "updated": json.dumps(time.time())})


def broker_messages(r: redis.Redis, queue: str = "jobs") -> list[dict[str, Any]]:
    """The task messages waiting in the broker's queue, in delivery order (kombu's Redis transport
    pushes on the left of a list named after the queue and workers pop on the right)."""
    return [json.loads(m) for m in reversed(r.lrange(queue, 0, -1))]


# ---- the real HTTP server -------------------------------------------------------------------------
class Server:
    """`uvicorn backend.main:app` in a subprocess on a free loopback port."""

    def __init__(self, env: dict[str, str], port: int | None = None) -> None:
        self.port = port or free_port()
        self.env = {**os.environ, **env}
        self.proc: subprocess.Popen | None = None
        self.url = f"http://127.0.0.1:{self.port}"

    def start(self, timeout: float = 60) -> Server:
        import httpx

        self.log = open(Path(self.env["NACRELAB_DATA_DIR"]) / f"uvicorn-{self.port}.log", "ab")  # noqa: SIM115
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "uvicorn", "backend.main:app", "--host", "127.0.0.1", "--port",
             str(self.port), "--log-level", "warning"], cwd=ROOT, env=self.env, stdout=self.log,
            stderr=subprocess.STDOUT)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"uvicorn exited with {self.proc.returncode}")
            try:
                if httpx.get(f"{self.url}/api/v1/healthz", timeout=2).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        raise TimeoutError("uvicorn did not answer")

    def stop(self, kill: bool = False) -> None:
        if self.proc is not None and self.proc.poll() is None:
            if kill:
                self.proc.kill()
            else:
                self.proc.terminate()
            self.proc.wait(timeout=30)
        if getattr(self, "log", None):
            self.log.close()
