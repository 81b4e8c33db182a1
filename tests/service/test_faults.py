"""Faults, with real processes only: a private redis-server (free port, own directory, AOF on; the
machine's Redis on 6379 is never touched), the API (uvicorn), Celery workers.

- `kill -9` a whole worker (process group: pool parent, child, heartbeat sidecar) mid-job: the
  reaper sees the heartbeat stop and requeues, a new worker resumes the job from its checkpoint,
  and the result's curves equal an uninterrupted run's, exactly;
- Redis killed and restarted with its files deleted while jobs are queued: every job still finishes;
- the API killed (-9) and restarted mid-job: nothing is lost;
- every accepted job ends in exactly one terminal state, the same in the registry and on disk.

Timings are shortened for the test (heartbeat TTL 6 s, checkpoints every 1 s: harness.py).
"""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import pytest
from harness import RedisServer, Service, bulk_spec, curves_of, reference_curves, wait_for

needs_engine = pytest.mark.e2e  # the real engine runs every job
pytestmark = [pytest.mark.e2e, needs_engine]

ACCEPTED: list[str] = []


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory, redis_server: RedisServer):
    # a few more deliveries than the default 3: the validation variant kills the same job three times
    svc = Service(tmp_path_factory.mktemp("faults"), redis_server.url, NACRELAB_MAX_ATTEMPTS="6")
    try:
        svc.add_user("carol")
        svc.add_user("root", admin=True)
        svc.start_api()
        svc.start_worker()
        yield svc
    finally:
        svc.stop()


def submit(http, spec: dict) -> str:  # noqa: ANN001
    r = http.post("/jobs", json=spec)
    assert r.status_code == 202, r.text
    ACCEPTED.append(r.json()["id"])
    return r.json()["id"]


def live_worker(service: Service):  # noqa: ANN201
    alive = [w for w in service.workers if w.alive()]
    return alive[-1] if alive else service.start_worker()


def test_kill9_worker_mid_job_resumes_from_checkpoint_and_equals_uninterrupted(service: Service,
                                                                                tmp_path: Path) -> None:
    spec = bulk_spec(600, seed=31, name="killed")
    with service.client("carol") as http:
        job_id = submit(http, spec)
        ckpt = service.data / "jobs" / job_id / "checkpoint.h5"
        wait_for(ckpt.exists, 600, 0.05, "a first checkpoint")
        victim = live_worker(service)
        victim.kill9()
        assert not victim.alive()
        service.start_worker()
        job = service.wait_job(http, job_id, 600)
        assert job["status"] == "succeeded", (job, service.logs())
        assert job["attempts"] >= 2, job
    outcome = json.loads((service.data / "jobs" / job_id / "outcome.json").read_text())
    assert outcome["resumed"] is True and outcome["summary"]["resumed_from_checkpoint"] is True
    got = curves_of(service.data / "results" / f"{job_id}.h5")
    ref = reference_curves(spec, tmp_path)
    assert set(got) == set(ref)
    for k in ref:
        assert got[k].shape == ref[k].shape and (got[k] == ref[k]).all(), k


def test_sigterm_mid_job_requeues_it_and_the_next_worker_resumes(service: Service) -> None:
    """`docker compose stop` / serve's Ctrl-C: a soft shutdown gives the job a few seconds (2 s here),
    then stops it and puts its message back; the next worker resumes from the checkpoint (no reaper
    needed). The job needs ~20 s of loading on this machine, so it cannot end inside the 2 s: the
    stopped worker must leave no outcome: the pool child must act on the cancel signal
    (worker/tasks.py `StopAtNextChunk`), not run the job on to success."""
    with service.client("carol") as http:
        job_id = submit(http, bulk_spec(2000, seed=35, name="sigterm",
                                     loading={"directions": ["axial", "transverse"], "max_strain": None}))
        ckpt = service.data / "jobs" / job_id / "checkpoint.h5"
        outcome_path = service.data / "jobs" / job_id / "outcome.json"
        wait_for(ckpt.exists, 600, 0.05, "a first checkpoint")
        w = live_worker(service)
        assert w.proc is not None
        w.proc.send_signal(signal.SIGTERM)
        assert w.proc.wait(timeout=30) == 0
        out = w.output()
        assert not outcome_path.exists(), out  # stopped mid-job, not run to the end
        assert "worker shutting down, job requeued" in out or "Restoring 1 unacknowledged message" in out, out
        assert ckpt.exists()  # kept for the next worker
        service.start_worker()
        job = service.wait_job(http, job_id, 600)
        assert job["status"] == "succeeded", (job, service.logs())
    outcome = json.loads((service.data / "jobs" / job_id / "outcome.json").read_text())
    assert outcome["resumed"] is True


def test_redis_wiped_while_jobs_are_queued_loses_none(service: Service, redis_server: RedisServer) -> None:
    live_worker(service)
    with service.client("carol") as http:
        ids = [submit(http, bulk_spec(300, seed=40 + i, name=f"wiped {i}")) for i in range(4)]

        def some_in_broker() -> bool:  # the window holds a few messages, the registry the rest
            return any(http.get(f"/jobs/{j}").json()["attempts"] > 0 for j in ids)

        wait_for(some_in_broker, 60, 0.05, "a dispatch")
        redis_server.wipe_and_restart()
        assert redis_server.ping()
        for j in ids:
            job = service.wait_job(http, j, 600)
            assert job["status"] == "succeeded", (job, service.logs())


def test_api_restart_mid_job_loses_nothing(service: Service) -> None:
    live_worker(service)
    with service.client("carol") as http:
        job_id = submit(http, bulk_spec(600, seed=51, name="api restart"))
        service.wait_job(http, job_id, 600, statuses=("running", "succeeded"))
    assert service.api is not None
    service.api.kill9()
    service.start_api()
    with service.client("carol") as http:
        job = service.wait_job(http, job_id, 600)
        assert job["status"] == "succeeded", (job, service.logs())
        listed = http.get("/jobs", params={"limit": 1000}).json()
        assert [j["id"] for j in listed["data"]].count(job_id) == 1


@pytest.mark.validation
def test_repeated_kills_across_both_directions_equal_uninterrupted(service: Service, tmp_path: Path) -> None:
    """Longer variant: a two-direction job killed three times (pool child, whole worker, pool child),
    each time after a new checkpoint; the resumed result still equals the uninterrupted one exactly."""
    spec = bulk_spec(1500, seed=81, name="killed thrice")
    spec["loading"]["directions"] = ["axial", "transverse"]
    with service.client("carol") as http:
        job_id = submit(http, spec)
        ckpt = service.data / "jobs" / job_id / "checkpoint.h5"
        last = 0
        for kill in ("child", "worker", "child"):
            wait_for(lambda last=last: ckpt.exists() and ckpt.stat().st_mtime_ns > last, 900, 0.05, "a new checkpoint")
            last = ckpt.stat().st_mtime_ns
            w = live_worker(service)
            if kill == "child":
                for pid in w.children():
                    os.kill(pid, signal.SIGKILL)
            else:
                w.kill9()
                service.start_worker()
        job = service.wait_job(http, job_id, 1800)
        assert job["status"] == "succeeded", (job, service.logs())
    got = curves_of(service.data / "results" / f"{job_id}.h5")
    ref = reference_curves(spec, tmp_path)
    assert set(got) == set(ref) and all((got[k] == ref[k]).all() for k in ref)


@pytest.mark.validation
def test_redis_wiped_while_a_job_runs(service: Service, redis_server: RedisServer) -> None:
    live_worker(service)
    with service.client("carol") as http:
        job_id = submit(http, bulk_spec(1500, seed=82, name="wiped mid-run"))
        service.wait_job(http, job_id, 600, statuses=("running",))
        redis_server.wipe_and_restart()
        job = service.wait_job(http, job_id, 1800)
        assert job["status"] == "succeeded", (job, service.logs())


def test_every_accepted_job_ends_in_exactly_one_terminal_state(service: Service) -> None:
    assert ACCEPTED, "the fault tests above accepted no job"
    with service.client("root") as admin:
        listed = admin.get("/jobs", params={"limit": 1000}).json()
    rows = {j["id"]: j for j in listed["data"]}
    assert listed["count"] == len(rows) == len(ACCEPTED) == len(set(ACCEPTED))
    assert set(rows) == set(ACCEPTED)
    for job_id, row in rows.items():
        assert row["status"] in ("succeeded", "failed", "cancelled"), row
        outcome_path = service.data / "jobs" / job_id / "outcome.json"
        outcome = json.loads(outcome_path.read_text())
        assert outcome["status"] == row["status"], (outcome, row)
        assert (service.data / "results" / f"{job_id}.h5").exists() == (row["status"] == "succeeded")
