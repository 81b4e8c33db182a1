"""The real HTTP server (uvicorn in a subprocess) with its scheduler loop, the real Redis broker and
the registry in PostgreSQL; users made with the real `nacrelab user add`. The worker's part is
played at the boundary: take the message from the broker, heartbeat, progress, outcome, result."""

from __future__ import annotations

import base64
import json
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest
from harness import wait_for
from test_api_support import (
    REDIS_URL,
    ROOT,
    Server,
    bulk,
    start_running,
    write_outcome,
)

from backend.core.config import Settings

pytest_plugins = ["test_api_support"]  # the shared fixtures

pytestmark = pytest.mark.e2e


@pytest.fixture
def env(tmp_path: Path, pg_schema: str, flushed_redis) -> dict[str, str]:  # noqa: ANN001
    data = tmp_path / "data"
    data.mkdir()
    return {"NACRELAB_DATA_DIR": str(data), "REDIS_URL": REDIS_URL, "DATABASE_URL": pg_schema,
            "NACRELAB_SCHEDULER_INTERVAL_S": "0.2", "NACRELAB_HEARTBEAT_GRACE_S": "1"}


def user_add(env: dict[str, str], name: str, admin: bool = False) -> str:
    out = subprocess.run([sys.executable, "-m", "nacrelab.cli", "user", "add", name, *(["--admin"] if admin else [])],
                         cwd=ROOT, env={**__import__("os").environ, **env}, capture_output=True, text=True,
                         timeout=60, check=True)
    token = out.stdout.strip()
    assert token.startswith("nl_") and len(token) > 40
    return token


def take_message(r, timeout: float = 15.0) -> str:  # noqa: ANN001
    """What a worker does first: pop the next task message; returns its job id."""
    deadline = time.monotonic() + timeout
    item = None
    while item is None and time.monotonic() < deadline:
        item = r.brpop("jobs", timeout=1)  # short blocks: redis-py's socket timeout is 5 s
    assert item is not None, "no task message arrived"
    msg = json.loads(item[1])
    assert msg["headers"]["task"] == "nacrelab.run_job" and msg["content-type"] == "application/json"
    return json.loads(base64.b64decode(msg["body"]))[0][0]


@pytest.fixture
def server(env: dict[str, str]):  # noqa: ANN201
    s = Server(env).start()
    yield s
    s.stop()


def test_single_job_end_to_end_and_api_restart_mid_job(env, server, flushed_redis) -> None:  # noqa: ANN001
    r = flushed_redis
    settings = Settings(data_dir=env["NACRELAB_DATA_DIR"], redis_url=REDIS_URL, database_url=env["DATABASE_URL"])
    token = user_add(env, "alice")
    other = user_add(env, "bob")
    assert subprocess.run([sys.executable, "-m", "nacrelab.cli", "user", "add", "alice"], cwd=ROOT,
                          env={**__import__("os").environ, **env}, capture_output=True).returncode == 1
    c = httpx.Client(base_url=server.url + "/api/v1", headers={"Authorization": f"Bearer {token}"}, timeout=10)

    job = c.post("/jobs", json=bulk(seed=1)).json()
    assert take_message(r) == job["id"]  # the scheduler sent it
    start_running(r, job["id"], strain=0.002)
    got = wait_for(lambda: (j := c.get(f"/jobs/{job['id']}").json())["status"] == "running" and j, what="running")
    assert got["progress"]["strain"] == 0.002 and got["attempts"] == 1

    server.stop(kill=True)  # the API dies mid-job; the worker goes on
    r.set(f"nacrelab:heartbeat:{job['id']}", "1", ex=30)
    server.start()
    time.sleep(1.5)  # a few scheduler rounds (grace 1 s): a live heartbeat keeps the job where it is
    got = c.get(f"/jobs/{job['id']}").json()
    assert got["status"] == "running" and got["attempts"] == 1 and r.llen("jobs") == 0
    write_outcome(settings, job["id"])
    got = wait_for(lambda: (j := c.get(f"/jobs/{job['id']}").json())["status"] == "succeeded" and j,
                   what="succeeded")
    assert got["summary"]["sigma_max"] == 3.0e8
    assert c.get(f"/jobs/{job['id']}/result.h5").content[:8] == b"\x89HDF\r\n\x1a\n"
    assert c.get(f"/jobs/{job['id']}/curves.csv").text.startswith("direction,index,strain,stress_xx")
    assert c.get(f"/jobs/{job['id']}/plots/stress_strain").json()["data"][0]["name"] == "axial (σ_xx)"
    bob = httpx.get(f"{server.url}/api/v1/jobs/{job['id']}", headers={"Authorization": f"Bearer {other}"})
    assert (bob.status_code, bob.json()) == (404, {"detail": "Job not found"})

    # cancel while running: the flag reaches Redis, the worker's outcome ends it
    job2 = c.post("/jobs", json=bulk(seed=2)).json()
    assert take_message(r) == job2["id"]
    start_running(r, job2["id"])
    wait_for(lambda: c.get(f"/jobs/{job2['id']}").json()["status"] == "running", what="running")
    assert c.delete(f"/jobs/{job2['id']}").status_code == 202
    assert r.get(f"nacrelab:cancel:{job2['id']}") == "1"
    write_outcome(settings, job2["id"], "cancelled", error="cancelled")
    wait_for(lambda: c.get(f"/jobs/{job2['id']}").json()["status"] == "cancelled", what="cancelled")

    # a raw path-like request never reaches a file
    raw = httpx.get(f"{server.url}/api/v1/jobs/{job['id']}/plots/../../../registry.sqlite",
                    headers={"Authorization": f"Bearer {token}"})
    assert raw.status_code in (404, 422) and b"SQLite" not in raw.content


def test_killed_worker_is_requeued_and_wiped_redis_loses_no_job(env, server, flushed_redis) -> None:  # noqa: ANN001
    r = flushed_redis
    settings = Settings(data_dir=env["NACRELAB_DATA_DIR"], redis_url=REDIS_URL, database_url=env["DATABASE_URL"])
    c = httpx.Client(base_url=server.url + "/api/v1", headers={"Authorization": f"Bearer {user_add(env, 'a')}"},
                     timeout=10)
    job = c.post("/jobs", json=bulk(seed=1)).json()
    assert take_message(r) == job["id"]
    start_running(r, job["id"])
    wait_for(lambda: c.get(f"/jobs/{job['id']}").json()["status"] == "running", what="running")
    r.delete(f"nacrelab:heartbeat:{job['id']}")  # kill -9: the key expires (here at once)
    assert take_message(r, timeout=20) == job["id"]  # requeued and sent again
    got = wait_for(lambda: (j := c.get(f"/jobs/{job['id']}").json())["attempts"] == 2 and j, what="attempt 2")
    assert got["error"] == "worker lost on attempt 1 (no heartbeat); requeued"
    write_outcome(settings, job["id"], attempt=2)
    wait_for(lambda: c.get(f"/jobs/{job['id']}").json()["status"] == "succeeded", what="succeeded")

    ids = [c.post("/jobs", json=bulk(seed=s)).json()["id"] for s in (10, 11, 12, 13)]
    wait_for(lambda: r.llen("jobs") == 2, what="two in the broker")
    r.flushdb()  # Redis restarted with its data wiped while jobs were queued
    done: list[str] = []
    while len(done) < 4:  # a worker takes whatever comes; every job still arrives exactly once
        job_id = take_message(r, timeout=20)
        assert job_id in ids and job_id not in done
        start_running(r, job_id)
        write_outcome(settings, job_id)
        done.append(job_id)
    wait_for(lambda: all(c.get(f"/jobs/{j}").json()["status"] == "succeeded" for j in ids), what="all done")
    assert sorted(done) == sorted(ids)


def test_200_submissions_from_10_clients_none_lost_none_duplicated(env, server, flushed_redis) -> None:  # noqa: ANN001
    r = flushed_redis
    token = user_add(env, "load")
    busy = httpx.post(f"{server.url}/api/v1/jobs", json=bulk(seed=999), headers={"Authorization": f"Bearer {token}"})
    start_running(r, busy.json()["id"])  # a worker is busy
    latencies: list[float] = []
    ids: list[str] = []
    errors: list[str] = []
    lock = threading.Lock()

    def client(k: int) -> None:
        with httpx.Client(base_url=server.url + "/api/v1", headers={"Authorization": f"Bearer {token}"},
                          timeout=30) as c:
            for i in range(20):
                t0 = time.perf_counter()
                resp = c.post("/jobs", json=bulk(seed=1000 + 20 * k + i, name=f"load {k}"))
                dt = time.perf_counter() - t0
                with lock:
                    latencies.append(dt)
                    if resp.status_code == 202:
                        ids.append(resp.json()["id"])
                    else:
                        errors.append(f"{resp.status_code} {resp.text[:200]}")

    threads = [threading.Thread(target=client, args=(k,)) for k in range(10)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == [] and len(ids) == 200 and len(set(ids)) == 200
    with httpx.Client(base_url=server.url + "/api/v1", headers={"Authorization": f"Bearer {token}"}) as c:
        listed = c.get("/jobs", params={"name": "load", "limit": 1000}).json()
        assert listed["count"] == 200 and {j["id"] for j in listed["data"]} == set(ids)
        # ten identical submissions at once: one job
        same: list[str] = []
        ts = [threading.Thread(target=lambda: same.append(c.post("/jobs", json=bulk(seed=5000)).json()["id"]))
              for _ in range(10)]
        for t in ts:
            t.start()
        for t in ts:
            t.join()
        assert len(set(same)) == 1
    lat = sorted(latencies)
    p50, p99 = statistics.median(lat), lat[int(0.99 * (len(lat) - 1))]
    print(f"\nPOST /jobs latency over 200 submissions from 10 clients: median {p50 * 1e3:.1f} ms, "
          f"p99 {p99 * 1e3:.1f} ms")
    assert p99 < 5.0
