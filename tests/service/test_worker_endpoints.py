"""The worker endpoints in process (TestClient over the real app, the machine's Redis DB 15 flushed):
the rules a remote worker relies on, without starting one (tests/service/test_remote_worker.py runs
real ones).

- a succeeded outcome needs the stored result and its hash; the first outcome written stands, and a
  result beside another outcome is removed;
- after the outcome, no upload replaces the checkpoint or the result (nothing stored is lost);
- the registry takes a remote worker's outcome like a local one's: status, summary, `sha256`.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from test_api_support import Api, bulk, summary_for, write_result

from backend.worker_tokens import add as add_worker_token
from contract import jobfiles
from contract.worker_api import SHA256_HEADER, job_path

pytest_plugins = ["test_api_support"]  # the shared fixtures


def worker_headers(api: Api) -> dict[str, str]:
    with api.session() as s:
        return {"Authorization": f"Bearer {add_worker_token(s, 'node-1')}"}


def put(api: Api, headers: dict[str, str], job_id: str, what: str, body: bytes):  # noqa: ANN201
    return api.client.put(job_path(job_id, what), content=body,
                          headers={**headers, SHA256_HEADER: hashlib.sha256(body).hexdigest()})


def a_result(tmp_path: Path, spec: dict, seed: int) -> tuple[bytes, dict]:  # noqa: ANN001
    path = tmp_path / f"r{seed}.h5"
    summary = summary_for(seed)
    write_result(path, spec, summary)
    return path.read_bytes(), summary


def test_outcome_rules_and_the_registry(api_sqlite: Api, tmp_path: Path) -> None:
    api, w = api_sqlite, worker_headers(api_sqlite)
    job_id = api.submit(bulk(seed=7))["id"]
    files = api.settings.files(job_id)
    assert api.client.get(job_path(job_id, "spec"), headers=w).json() == jobfiles.read_spec(files.spec)
    assert api.client.get(job_path(job_id, "outcome"), headers=w).json() == {"outcome": None}
    assert [api.client.post(job_path(job_id, "deliveries"), headers=w).json()["deliveries"] for _ in range(2)] \
        == [1, 2]
    assert api.client.get(job_path(job_id, "checkpoint"), headers=w).status_code == 404
    body, summary = a_result(tmp_path, jobfiles.read_spec(files.spec), 7)
    sha = hashlib.sha256(body).hexdigest()
    assert put(api, w, job_id, "result", body).json() == {"stored": "result", "sha256": sha}
    r = api.client.post(job_path(job_id, "outcome"), headers=w,
                        json={"status": "succeeded", "attempt": 2, "summary": summary, "result_sha256": "0" * 64})
    assert r.status_code == 409 and r.json()["detail"].startswith("result_sha256: '" + "0" * 64), r.text
    r = api.client.post(job_path(job_id, "outcome"), headers=w,
                        json={"status": "succeeded", "attempt": 2, "summary": summary, "result_sha256": sha,
                              "resumed": True})
    assert r.status_code == 200 and r.json()["written"] is True, r.text
    # the outcome stands: a second one is not written, and nothing replaces the stored files
    r = api.client.post(job_path(job_id, "outcome"), headers=w, json={"status": "failed", "attempt": 3})
    assert r.json()["written"] is False and r.json()["outcome"]["status"] == "succeeded"
    other, _ = a_result(tmp_path, jobfiles.read_spec(files.spec), 8)
    for what in ("result", "checkpoint"):
        r = put(api, w, job_id, what, other)
        assert r.status_code == 409 and f"already ended (succeeded): its {what} is not replaced" in r.json()["detail"]
    assert files.result.read_bytes() == body and not files.checkpoint.exists()
    job = api.req("GET", f"/jobs/{job_id}").json()
    assert (job["status"], job["sha256"]) == ("succeeded", sha)
    assert api.req("GET", f"/jobs/{job_id}/result.h5").content == body
    assert api.req("GET", f"/jobs/{job_id}/verify").json()["status"] == "ok"


def test_a_result_beside_another_outcome_is_removed(api_sqlite: Api, tmp_path: Path) -> None:
    """The backend ended the job (e.g. cancelled) while a remote worker uploaded its result: the
    backend's outcome stands and the result, which would sit beside a cancelled job, is removed."""
    api, w = api_sqlite, worker_headers(api_sqlite)
    job_id = api.submit(bulk(seed=9))["id"]
    files = api.settings.files(job_id)
    body, summary = a_result(tmp_path, jobfiles.read_spec(files.spec), 9)
    assert put(api, w, job_id, "result", body).status_code == 200
    assert jobfiles.write_outcome(files.outcome, "cancelled", attempt=1, written_by="backend")
    r = api.client.post(job_path(job_id, "outcome"), headers=w, json={
        "status": "succeeded", "attempt": 1, "summary": summary, "result_sha256": hashlib.sha256(body).hexdigest()})
    assert r.json() == {"outcome": jobfiles.read_outcome(files.outcome), "written": False}
    assert not files.result.exists()
    assert api.client.get(job_path("0" * 32, "spec"), headers=w).status_code == 404
