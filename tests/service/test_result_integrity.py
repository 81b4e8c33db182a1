"""Result integrity (issue 21): the SHA-256 of each result file recorded when it is written, kept in
the job record, and re-checked by `GET /api/v1/jobs/{id}/verify` and `nacrelab verify`.

- A real worker runs a real job: its outcome, the registry and the API all carry the hash of the
  file on disk; a damaged file then reads `mismatch`, a deleted one `missing`.
- At the service boundary (a result and outcome written as a worker leaves them): a result of an
  older worker, which recorded no hash, is `unrecorded`; a job without a result is `no_result`;
  someone else's job is a 404; a bad id to the CLI is an error naming it.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pytest
import redis
from harness import Service, bulk_spec
from test_api_support import Api, bulk, summary_for, write_result

from contract import jobfiles
from nacrelab.cli import main as nacrelab

pytest_plugins = ["test_api_support"]  # the shared fixtures

URL = f"redis://127.0.0.1:6379/{int(os.environ.get('NACRELAB_TEST_REDIS_DB', '14'))}"


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def cli_verify(capsys: pytest.CaptureFixture[str], data: Path, *args: str) -> tuple[int, str, str]:
    capsys.readouterr()
    code = nacrelab(["verify", *args, "--data", str(data)])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.e2e
def test_a_real_jobs_result_hash_is_recorded_and_rechecked(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                                          ) -> None:
    r = redis.Redis.from_url(URL)
    r.flushdb()
    svc = Service(tmp_path / "svc", URL)
    try:
        svc.add_user("alice")
        svc.add_user("bob")
        svc.start_api()
        svc.start_worker()
        with svc.client("alice") as http:
            job_id = http.post("/jobs", json=bulk_spec(300, seed=71, name="integrity")).json()["id"]
            job = svc.wait_job(http, job_id, 300)
            assert job["status"] == "succeeded", job
            result = svc.data / "results" / f"{job_id}.h5"
            outcome = json.loads((svc.data / "jobs" / job_id / "outcome.json").read_text())
            # recorded at write time by the worker, kept by the registry, shown by the API
            assert outcome["result_sha256"] == sha256(result) == job["sha256"]
            assert http.get(f"/jobs/{job_id}/verify").json() == {
                "id": job_id, "status": "ok", "ok": True, "recorded": job["sha256"], "actual": job["sha256"]}
            assert cli_verify(capsys, svc.data) == (0, f"{job_id}  ok\n1 ok\n", "")
            with svc.client("bob") as other:
                assert other.get(f"/jobs/{job_id}/verify").status_code == 404  # not bob's job

            blob = bytearray(result.read_bytes())  # one byte flipped in the middle: a damaged disk block
            blob[len(blob) // 2] ^= 0xFF
            result.write_bytes(bytes(blob))
            got = http.get(f"/jobs/{job_id}/verify").json()
            assert (got["status"], got["ok"], got["recorded"]) == ("mismatch", False, job["sha256"])
            assert got["actual"] == sha256(result) != job["sha256"]
            code, out, _ = cli_verify(capsys, svc.data, job_id)
            assert code == 1 and out.startswith(f"{job_id}  MISMATCH  (recorded {job['sha256']}, file {got['actual']})")

            result.unlink()
            got = http.get(f"/jobs/{job_id}/verify").json()
            assert (got["status"], got["ok"], got["actual"]) == ("missing", False, None)
            code, out, _ = cli_verify(capsys, svc.data, "--json")
            assert code == 1 and json.loads(out) == [
                {"job_id": job_id, "status": "missing", "recorded": job["sha256"], "actual": None}]
    finally:
        svc.stop()
        r.flushdb()


def test_older_results_jobs_without_one_and_bad_ids(api_sqlite: Api, capsys: pytest.CaptureFixture[str]) -> None:
    api = api_sqlite
    old = api.submit(bulk(seed=1))["id"]
    new = api.submit(bulk(seed=2))["id"]
    waiting = api.submit(bulk(seed=3))["id"]
    for job_id, extra in ((old, {}), (new, "recorded")):
        files = api.settings.files(job_id)
        spec = jobfiles.read_spec(files.spec)
        summary = summary_for(spec["discretization"]["seed"])
        write_result(files.result, spec, summary)
        # an older worker's outcome records no hash; this one's does (as worker/job.py writes it)
        more = {"result_sha256": sha256(files.result)} if extra else {}
        assert jobfiles.write_outcome(files.outcome, "succeeded", summary=summary, attempt=1, **more)
    assert api.req("GET", f"/jobs/{new}").json()["sha256"] == sha256(api.settings.files(new).result)
    assert api.req("GET", f"/jobs/{old}").json()["sha256"] is None
    got = api.req("GET", f"/jobs/{old}/verify").json()
    assert (got["status"], got["ok"], got["recorded"]) == ("unrecorded", True, None)
    assert got["actual"] == sha256(api.settings.files(old).result)
    assert api.req("GET", f"/jobs/{waiting}/verify").json() == {
        "id": waiting, "status": "no_result", "ok": False, "recorded": None, "actual": None}
    assert api.req("GET", f"/jobs/{new}/verify", "bob").status_code == 404
    assert api.req("GET", "/jobs/nope/verify").status_code == 404

    data = api.settings.data
    assert cli_verify(capsys, data) == (0, f"{old}  unrecorded\n{new}  ok\n1 unrecorded, 1 ok\n", "")
    assert cli_verify(capsys, data, waiting) == (0, f"{waiting}  no_result\n1 no_result\n", "")
    assert cli_verify(capsys, data, "nope") == (2, "", "nacrelab verify: no job 'nope'\n")
