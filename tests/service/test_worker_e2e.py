"""End to end through the real HTTP server: submit, progress, result, downloads, cancel, for one job
and for a study of 2 values x 2 seeds; `nacrelab submit --wait`. Real processes only: the API
(uvicorn), one Celery worker, the real Redis (DB 14 by default, flushed before and after).
"""

from __future__ import annotations

import io
import json
import os
import subprocess
from pathlib import Path

import h5py
import pytest
import redis
from harness import PY, ROOT, Service, bulk_spec, wait_for

REDIS_DB = int(os.environ.get("NACRELAB_TEST_REDIS_DB", "14"))
URL = f"redis://127.0.0.1:6379/{REDIS_DB}"

needs_engine = pytest.mark.e2e  # the real engine runs every job
needs_backend = pytest.mark.e2e  # the real API serves every request
pytestmark = [pytest.mark.e2e, needs_engine, needs_backend]


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory):
    r = redis.Redis.from_url(URL)
    r.flushdb()
    svc = Service(tmp_path_factory.mktemp("e2e"), URL)
    try:
        svc.add_user("alice")
        svc.add_user("bob")
        svc.start_api()
        svc.start_worker()
        yield svc
    finally:
        svc.stop()
        r.flushdb()


def test_single_job_progress_result_downloads(service: Service) -> None:
    with service.client("alice") as http:
        # 1,500 particles: a solve of several 1-second chunks, so a progress report stands while the job
        # still runs (a job of one chunk reports only with its end, which a poll can miss)
        r = http.post("/jobs", json=bulk_spec(1500, seed=21, name="e2e single"))
        assert r.status_code == 202, r.text
        job_id = r.json()["id"]
        seen: set[str] = set()
        progress_seen: list[dict] = []

        def finished() -> dict | None:
            j = http.get(f"/jobs/{job_id}").json()
            seen.add(j["status"])
            if j["status"] == "running" and j.get("progress") and j["progress"].get("step"):
                progress_seen.append(j["progress"])
            return j if j["status"] in ("succeeded", "failed", "cancelled") else None

        job = wait_for(finished, 600, 0.1, "the job to finish")
        assert job["status"] == "succeeded", (job, service.logs())
        assert "running" in seen and progress_seen, seen
        p = progress_seen[-1]
        assert {"strain", "broken_bonds", "fraction", "eta_s", "direction", "step"} <= set(p)
        assert job["summary"]["particles"] > 0 and job["error"] is None

        h5 = http.get(f"/jobs/{job_id}/result.h5")
        assert h5.status_code == 200
        with h5py.File(io.BytesIO(h5.content), "r") as f:
            assert f.attrs["status"] == "succeeded"
            assert "curves/axial/strain" in f
        csv = http.get(f"/jobs/{job_id}/curves.csv")
        assert csv.status_code == 200 and "strain" in csv.text.splitlines()[0]
        summary = http.get(f"/jobs/{job_id}/summary.json")
        assert summary.status_code == 200 and summary.json()["particles"] == job["summary"]["particles"]
    with service.client("bob") as other:  # another user's job does not exist for bob
        assert other.get(f"/jobs/{job_id}").status_code == 404
        assert other.get(f"/jobs/{job_id}/result.h5").status_code == 404


def test_cancel_a_running_job(service: Service) -> None:
    with service.client("alice") as http:
        job_id = http.post("/jobs", json=bulk_spec(1000, seed=22, name="e2e cancel")).json()["id"]

        def running() -> bool:
            j = http.get(f"/jobs/{job_id}").json()
            return j["status"] == "running" and bool((j.get("progress") or {}).get("step"))

        wait_for(running, 600, 0.1, "the job to run")
        r = http.delete(f"/jobs/{job_id}")
        assert r.status_code == 202, r.text
        job = service.wait_job(http, job_id, 60)
        assert job["status"] == "cancelled"
        assert http.get(f"/jobs/{job_id}/result.h5").status_code == 404
        assert http.delete(f"/jobs/{job_id}").status_code == 409
    outcome = json.loads((service.data / "jobs" / job_id / "outcome.json").read_text())
    assert outcome["status"] == "cancelled"


def test_study_two_values_two_seeds(service: Service) -> None:
    study = bulk_spec(300, name="e2e study")
    study["sweep"] = {"tablet.strength": [1.0e9, 1.2e9], "discretization.seed": [1, 2]}
    with service.client("alice") as http:
        r = http.post("/studies", json=study)
        assert r.status_code == 202, r.text
        sid = r.json()["id"]
        assert len(r.json()["jobs"]) == 4

        def done() -> dict | None:
            s = http.get(f"/studies/{sid}").json()
            return s if sum(s["counts"].get(k, 0) for k in ("succeeded", "failed", "cancelled")) == 4 else None

        s = wait_for(done, 600, 0.3, "the study to finish")
        assert s["counts"]["succeeded"] == 4, (s["counts"], service.logs())
        assert len({j["job_id"] for j in s["jobs"]}) == 4
        assert len(s["aggregate"]) == 2 and all(a["n_succeeded"] == 2 for a in s["aggregate"])
        for a in s["aggregate"]:
            assert "sigma_max" in a["mean"] and "sigma_max" in a["std"]
        for j in s["jobs"]:
            assert http.get(f"/jobs/{j['job_id']}/result.h5").status_code == 200


def test_cli_submit_wait_and_bad_spec(service: Service, tmp_path: Path) -> None:
    env = dict(os.environ, NACRELAB_URL=service.base, NACRELAB_TOKEN=service.tokens["alice"])
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps(bulk_spec(300, seed=23, name="cli")))
    r = subprocess.run([PY, "-m", "nacrelab.cli", "submit", str(spec), "--wait"], env=env, capture_output=True,
                       text=True, timeout=600, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "succeeded" in r.stdout and "sigma_max" in r.stdout
    assert "ETA" in r.stderr and "[" in r.stderr  # the progress bar (lines when not a terminal)
    bad = bulk_spec(300)
    bad["discretization"]["particles"] = -5
    spec.write_text(json.dumps(bad))
    r = subprocess.run([PY, "-m", "nacrelab.cli", "submit", str(spec)], env=env, capture_output=True, text=True,
                       timeout=60, cwd=ROOT)
    assert r.returncode == 2
    assert "discretization.particles" in r.stderr and "Traceback" not in r.stderr
