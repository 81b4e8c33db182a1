"""Remote workers (issue 21, "More than one machine"), with real processes only: a private redis-server,
the API (uvicorn) on its data directory, and Celery workers in remote mode, each with its own scratch
directory (not the API's, not each other's): they reach the job files through the API's worker
endpoints with a worker token, and Redis as any worker does.

- a remote worker is killed (`kill -9`, its whole process group) after it uploaded a checkpoint; the
  reaper requeues the job and a second remote worker, which has never seen the first one's files,
  resumes it from the uploaded checkpoint; the result is the uninterrupted run's, served by the API
  with the SHA-256 the API verified on upload; both workers' progress traces reach the API;
- credentials: a user token is refused on the worker endpoints (403), a worker token on the user
  endpoints (403), a revoked worker token everywhere (401);
- a corrupt upload (bytes that do not hash to their header) is refused with a clear error, and the
  checkpoint stored before it is unchanged.

Timings are the fault tests' (harness.FAST_TIMINGS: checkpoints every 1 s, heartbeat TTL 6 s).
"""

from __future__ import annotations

import hashlib
import io
import json
import subprocess
from pathlib import Path

import h5py
import httpx
import pytest
from harness import PY, ROOT, RedisServer, Service, bulk_spec, curves_of, reference_curves, service_env, wait_for
from harness import start_worker as start_worker_proc

from contract.worker_api import API_URL_ENV, PREFIX, SHA256_HEADER, WORKER_TOKEN_ENV

pytestmark = [pytest.mark.e2e]


def worker_token(env: dict[str, str], *args: str) -> str:
    """`nacrelab worker-token ARGS` against the API's registry: its stdout."""
    cmd = [PY, "-m", "nacrelab.cli", "worker-token", *args]
    return subprocess.run(cmd, env=env, capture_output=True, text=True, check=True, cwd=ROOT).stdout.strip()


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory, redis_server: RedisServer):
    """The API alone on its data directory (no worker shares it), a user and a worker token."""
    svc = Service(tmp_path_factory.mktemp("api"), redis_server.url)
    try:
        svc.add_user("carol")
        svc.tokens["worker"] = worker_token(svc.env, "add", "cluster-a")
        svc.start_api()
        yield svc
    finally:
        svc.stop()


def remote_env(service: Service, scratch: Path, token: str) -> dict[str, str]:
    """A remote worker's environment: its own scratch data directory, the broker, the API URL and the
    worker token; no registry, no access to the API's data directory."""
    env = service_env(scratch, service.env["REDIS_URL"], **{API_URL_ENV: service.base, WORKER_TOKEN_ENV: token})
    env.pop("DATABASE_URL")
    return env


def start_remote_worker(service: Service, scratch: Path, *args: str):  # noqa: ANN201
    n = len(service.workers) + 1
    w = start_worker_proc(remote_env(service, scratch, service.tokens["worker"]), service.data / f"worker-{n}.log",
                          name=f"remote{n}", args=args)
    service.workers.append(w)
    return w


def worker_http(service: Service, token: str) -> httpx.Client:
    return httpx.Client(base_url=service.base, timeout=30, headers={"Authorization": f"Bearer {token}"})


def tiny_hdf5(value: int) -> bytes:
    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        f.attrs["value"] = value
    return buf.getvalue()


def test_worker_endpoints_take_worker_tokens_only(service: Service) -> None:
    path = f"{PREFIX}/jobs/{'0' * 32}/outcome"
    with worker_http(service, service.tokens["carol"]) as user:
        r = user.get(path)
        assert r.status_code == 403, r.text
        assert r.json()["detail"] == ("The worker endpoints accept a worker token only, not a user's token; "
                                      "create one with `nacrelab worker-token add NAME`")
    with worker_http(service, service.tokens["worker"]) as w:
        r = w.get("/api/v1/jobs")
        assert r.status_code == 403, r.text
        assert "worker token is accepted on the worker endpoints (/api/v1/worker/...) only" in r.json()["detail"]
        assert w.get(f"{PREFIX}/jobs/{'0' * 32}/outcome").status_code == 404  # accepted: no such job
    assert httpx.get(f"{service.base}{path}").status_code == 401
    # a revoked worker token is refused at its next request
    spare = worker_token(service.env, "add", "spare")
    assert spare.startswith("nlw_")
    assert "spare" in worker_token(service.env, "list")
    with worker_http(service, spare) as w:
        assert w.get(f"{PREFIX}/jobs/{'0' * 32}/outcome").status_code == 404
        worker_token(service.env, "revoke", "spare")
        r = w.get(f"{PREFIX}/jobs/{'0' * 32}/outcome")
        assert (r.status_code, r.json()["detail"]) == (401, "Invalid token")
    assert "spare" not in worker_token(service.env, "list")


def test_corrupt_upload_is_refused_and_keeps_the_stored_checkpoint(service: Service) -> None:
    """No worker runs yet: the job stays queued, so its checkpoint may be replaced."""
    with service.client("carol") as http:
        r = http.post("/jobs", json=bulk_spec(300, seed=51, name="uploads"))
        assert r.status_code == 202, r.text
        job_id = r.json()["id"]
    stored = service.data / "jobs" / job_id / "checkpoint.h5"
    good, other = tiny_hdf5(1), tiny_hdf5(2)
    url = f"{PREFIX}/jobs/{job_id}/checkpoint"
    with worker_http(service, service.tokens["worker"]) as w:
        r = w.put(url, content=good, headers={SHA256_HEADER: hashlib.sha256(good).hexdigest()})
        assert r.status_code == 200, r.text
        assert stored.read_bytes() == good
        # bytes that do not hash to their header (corrupted in transit)
        wrong = hashlib.sha256(b"something else").hexdigest()
        r = w.put(url, content=other, headers={SHA256_HEADER: wrong})
        assert r.status_code == 400, r.text
        detail = r.json()["detail"]
        assert f"{SHA256_HEADER} is {wrong} but the {len(other)} bytes received hash to " \
               f"{hashlib.sha256(other).hexdigest()}" in detail and "stored checkpoint is unchanged" in detail
        assert stored.read_bytes() == good
        # no header; a header that is no hash; a body that is no HDF5 file
        r = w.put(url, content=other)
        assert (r.status_code, r.json()["detail"]) == (400, f"header {SHA256_HEADER} is missing (the hex SHA-256 "
                                                             "of the body)")
        r = w.put(url, content=other, headers={SHA256_HEADER: "abc"})
        assert (r.status_code, r.json()["detail"]) == (400, f"header {SHA256_HEADER} is 'abc': not 64 hex digits")
        junk = b"not an HDF5 file"
        r = w.put(url, content=junk, headers={SHA256_HEADER: hashlib.sha256(junk).hexdigest()})
        assert r.status_code == 422 and "is not an HDF5 file" in r.json()["detail"], r.text
        assert stored.read_bytes() == good
        assert [p.name for p in stored.parent.iterdir() if p.name.endswith(".tmp")] == []  # no temp file left
        got = w.get(url)
        assert got.content == good and got.headers[SHA256_HEADER] == hashlib.sha256(good).hexdigest()
        # a result that does not match its hash is not stored either, and no outcome can claim it
        r = w.put(f"{PREFIX}/jobs/{job_id}/result", content=other, headers={SHA256_HEADER: wrong})
        assert r.status_code == 400, r.text
        assert not (service.data / "results" / f"{job_id}.h5").exists()
        r = w.post(f"{PREFIX}/jobs/{job_id}/outcome", json={"status": "succeeded", "attempt": 1,
                                                            "result_sha256": wrong})
        assert r.status_code == 409 and "needs its result uploaded first" in r.json()["detail"], r.text
        r = w.post(f"{PREFIX}/jobs/{job_id}/outcome", json={"status": "done", "attempt": 1})
        assert r.status_code == 422 and r.json()["detail"][0]["field"] == "status", r.text
    with service.client("carol") as http:  # the job never runs (a worker started later sees the flag)
        assert http.delete(f"/jobs/{job_id}").status_code in (200, 202)


def test_remote_worker_killed_mid_job_resumes_on_another_from_the_uploaded_checkpoint(
        service: Service, tmp_path_factory: pytest.TempPathFactory, tmp_path: Path) -> None:
    spec = bulk_spec(600, seed=53, name="remote killed")
    scratch_a, scratch_b = tmp_path_factory.mktemp("scratch-a"), tmp_path_factory.mktemp("scratch-b")
    assert len({scratch_a, scratch_b, service.data}) == 3
    first = start_remote_worker(service, scratch_a, "--remote")
    assert "remote: API http://127.0.0.1" in first.output()
    with service.client("carol") as http:
        r = http.post("/jobs", json=spec)
        assert r.status_code == 202, r.text
        job_id = r.json()["id"]
        uploaded = service.data / "jobs" / job_id / "checkpoint.h5"  # only the API's upload writes it here
        wait_for(uploaded.exists, 600, 0.05, "a first checkpoint uploaded to the API")
        first.kill9()
        assert (scratch_a / "jobs" / job_id / "checkpoint.h5").exists()  # written in the first worker's scratch
        with h5py.File(uploaded, "r") as f:
            saved_steps = f["state"]["axial::curve.step"][()]
        assert len(saved_steps) > 0 and saved_steps[-1] > 0
        second = start_remote_worker(service, scratch_b)
        job = service.wait_job(http, job_id, 600)
        assert job["status"] == "succeeded", (job, service.logs())
        assert job["attempts"] >= 2, job
        result = http.get(f"/jobs/{job_id}/result.h5")
        assert result.status_code == 200
        assert hashlib.sha256(result.content).hexdigest() == job["sha256"]
    assert "resuming from checkpoint" in second.output()
    outcome = json.loads((service.data / "jobs" / job_id / "outcome.json").read_text())
    assert outcome["resumed"] is True and outcome["summary"]["resumed_from_checkpoint"] is True
    assert outcome["result_sha256"] == job["sha256"]
    assert not uploaded.exists()  # discarded once the outcome was final
    # the live curve (trace) that both workers sent: the first one's points before its checkpoint, then
    # the second one's (a point is sent before the checkpoint of the same chunk is saved)
    trace = [json.loads(line) for line in (service.data / "jobs" / job_id / "trace.jsonl").read_text().splitlines()]
    attempts = {p["a"] for p in trace}
    assert 1 in attempts and max(attempts) >= 2, trace[:3]
    assert not (scratch_b / "jobs" / job_id).exists() and not (scratch_b / "results" / f"{job_id}.h5").exists()
    got = curves_of(service.data / "results" / f"{job_id}.h5")
    # the resumed curve continues the checkpoint's: its first points are the saved ones
    assert (got["axial/step"][: len(saved_steps)] == saved_steps).all()
    assert got["axial/step"][-1] > saved_steps[-1]
    ref = reference_curves(spec, tmp_path)  # and it is the uninterrupted run's, exactly
    assert set(got) == set(ref)
    for k in ref:
        assert got[k].shape == ref[k].shape and (got[k] == ref[k]).all(), k


def test_half_a_remote_configuration_is_refused(tmp_path: Path) -> None:
    env = service_env(tmp_path, "redis://127.0.0.1:1/0", **{API_URL_ENV: "http://127.0.0.1:1"})
    env.pop(WORKER_TOKEN_ENV, None)
    r = subprocess.run([PY, "-m", "nacrelab.cli", "worker"], env=env, capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2
    assert f"{WORKER_TOKEN_ENV} is not set: a remote worker needs both {API_URL_ENV} and {WORKER_TOKEN_ENV}" in r.stderr
    env.pop(API_URL_ENV)
    r = subprocess.run([PY, "-m", "nacrelab.cli", "worker", "--remote"], env=env, capture_output=True, text=True,
                       cwd=ROOT)
    assert r.returncode == 2 and "--remote needs NACRELAB_API_URL and NACRELAB_WORKER_TOKEN" in r.stderr
