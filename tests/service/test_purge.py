"""DELETE /api/v1/jobs/{id}/result (DESIGN.md, second wave; backend.purge): a finished job's result,
checkpoint and trace files removed, its record, summary and recorded SHA-256 kept; 409 for a job
still running; another user's job is not found; an identical spec afterwards runs afresh.

Against the real service (API, worker, Redis: tests/service/harness.py)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from harness import Service, bulk_spec, service_on_own_redis

e2e = pytest.mark.e2e


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    with service_on_own_redis(tmp_path_factory.mktemp("purge")) as svc:
        yield svc


@e2e
def test_purge_removes_the_files_and_keeps_the_record(service: Service) -> None:
    spec = bulk_spec(300, seed=71, name="purge job")
    with service.client("alice") as http, service.client("bob") as bob:
        job_id = http.post("/jobs", json=spec).json()["id"]
        before = service.wait_job(http, job_id)
        assert before["status"] == "succeeded", service.logs()
        files = service.data / "results" / f"{job_id}.h5"
        assert files.is_file() and before["purged"] is None
        assert bob.delete(f"/jobs/{job_id}/result").status_code == 404  # not bob's job
        r = http.delete(f"/jobs/{job_id}/result")
        assert r.status_code == 200, r.text
        after = r.json()
        assert after["purged"] is not None and after["status"] == "succeeded"
        assert after["summary"] == before["summary"] and after["sha256"] == before["sha256"]
        assert not files.exists()
        r = http.get(f"/jobs/{job_id}/result.h5")
        assert r.status_code == 404 and "purged" in r.json()["detail"]
        assert http.get(f"/jobs/{job_id}/verify").json()["status"] == "purged"
        assert http.delete(f"/jobs/{job_id}/result").status_code == 200  # idempotent
        # no longer a duplicate: the same spec runs again
        again = http.post("/jobs", json=spec).json()
        assert again["id"] != job_id
        assert service.wait_job(http, again["id"])["status"] == "succeeded"


@e2e
def test_an_unfinished_job_is_not_purged(service: Service) -> None:
    """A queued job (no worker running, so it stays queued) cannot be purged: 409, naming the cure."""
    for w in service.workers:
        w.stop()
    service.workers.clear()
    try:
        with service.client("alice") as http:
            job_id = http.post("/jobs", json=bulk_spec(300, seed=72, name="queued job")).json()["id"]
            assert http.get(f"/jobs/{job_id}").json()["status"] == "queued"
            r = http.delete(f"/jobs/{job_id}/result")
            assert r.status_code == 409 and "cancel it first" in r.json()["detail"]
            assert http.delete(f"/jobs/{job_id}").status_code == 200  # a queued job cancels at once
            r = http.delete(f"/jobs/{job_id}/result")  # finished now (cancelled): purgeable
            assert r.status_code == 200 and r.json()["purged"] is not None
    finally:
        service.start_worker()
