"""Every route that serves a result checks the file against its recorded SHA-256 first (issue 21,
Durability: "verify it where results are served, and answer a damaged result with a clear error").

- A succeeded job's file with one byte flipped, cut short, or deleted answers 409 with a JSON body
  naming the job, the recorded and actual hash prefixes and what to do, on each result route
  (parametrized), while `/verify` reports the damage; nothing stored changes; the restored file is
  served again, byte for byte as before (the cache notices the change).
- Repeated requests hash a file once per change (`backend.integrity.hash_count`), also when threads
  ask at once.
- A job of an older release, whose hash was never recorded, is served as before, unhashed.

The real app over TestClient (test_api_support.Api) and real HDF5 files, as a worker leaves them.
"""

from __future__ import annotations

import hashlib
import json
import threading
import time
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
from test_api_support import Api, bulk, summary_for, write_result

from backend import integrity
from backend.models import Job
from contract import jobfiles

pytest_plugins = ["test_api_support"]  # the shared fixtures

# Every route that opens D/results/<id>.h5 ({id}: the damaged job, {other}: a sound one).
ENDPOINTS = [
    "/jobs/{id}/result.h5",
    "/jobs/{id}/curves.csv",
    "/jobs/{id}/summary.json",
    "/jobs/{id}/plots/stress_strain",
    "/jobs/{id}/plots/broken_bonds",
    "/jobs/{id}/plots/broken_bonds_map",
    "/jobs/{id}/export.vtu?state=final",
    "/jobs/{id}/export.data?state=peak",
    "/jobs/{id}/states/axial/final",
    "/compare?ids={id},{other}",
]


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _add_states(path: Path) -> None:
    """The particle states and cell the export and /states routes read (as engine/run.py writes them)."""
    with h5py.File(path, "a") as f:
        m, nb = len(f["particles/radius"]), len(f["bonds/pairs"])
        f["cell/box"] = np.full(3, 1e-5)
        for k, name in enumerate(("peak", "final")):
            g = f.create_group(f"states/axial/{name}")
            g["position"] = f["particles/position"][()] * (1 + 0.001 * (k + 1))
            g["box"] = np.array([1.001e-5, 1e-5, 1e-5])
            g["broken"] = np.arange(nb) < 5 * k
            g.attrs["strain"] = 0.0015 * (k + 1)
            g.attrs["stress"] = np.array([3e8, 0, 0, 0, 0, 0])
        f["states/axial/broken_at_strain"] = np.full(nb, np.nan)
        assert m > 0


def finished(api: Api, seed: int, recorded: bool = True) -> tuple[str, Path]:
    """A succeeded job as a worker leaves it: the result file, then outcome.json with its hash
    (`recorded`), or without one (a worker of a release before 0003). The job's id and file."""
    job_id = api.submit(bulk(seed=seed))["id"]
    files = api.settings.files(job_id)
    spec = jobfiles.read_spec(files.spec)
    summary = summary_for(seed)
    write_result(files.result, spec, summary)
    _add_states(files.result)
    more = {"result_sha256": sha256(files.result)} if recorded else {}
    assert jobfiles.write_outcome(files.outcome, "succeeded", summary=summary, attempt=1, **more)
    job = api.req("GET", f"/jobs/{job_id}").json()
    assert job["status"] == "succeeded" and job["sha256"] == more.get("result_sha256")
    return job_id, files.result


def get(api: Api, template: str, job_id: str, other: str) -> Any:
    return api.req("GET", template.format(id=job_id, other=other))


def rewrite(path: Path, data: bytes | None) -> None:
    """Change the file in place (None: delete it). A pause first: the kernel's file timestamps tick
    coarsely (a few ms), and an in-place write of the same size within one tick keeps the file's
    (size, mtime, inode): see "What is weak" in docs/operations.md."""
    time.sleep(0.03)
    if data is None:
        path.unlink()
    else:
        with open(path, "r+b" if path.exists() else "wb") as f:  # same inode, as a disk fault or a hand
            f.write(data)
            f.truncate()


def flipped(blob: bytes) -> bytes:
    b = bytearray(blob)
    b[len(b) // 2] ^= 0xFF  # a damaged disk block in the middle of the data
    return bytes(b)


DAMAGES = {"flipped": flipped, "truncated": lambda blob: blob[: len(blob) // 2], "deleted": lambda blob: None}


@pytest.fixture(autouse=True)
def _fresh_cache() -> None:
    integrity.clear_cache()


@pytest.mark.parametrize("endpoint", ENDPOINTS)
def test_a_damaged_result_is_a_clear_409_and_restoring_it_serves_again(api_sqlite: Api, endpoint: str) -> None:
    api = api_sqlite
    job_id, path = finished(api, seed=1)
    other, _ = finished(api, seed=2)
    recorded = sha256(path)
    outcome = api.settings.files(job_id).outcome
    before = get(api, endpoint, job_id, other)
    assert before.status_code == 200, before.text
    good = path.read_bytes()
    for damage, make in DAMAGES.items():
        data = make(good)
        rewrite(path, data)
        outcome_bytes = outcome.read_bytes()
        r = get(api, endpoint, job_id, other)
        assert r.status_code == 409, (damage, r.status_code, r.text[:300])
        assert r.headers["content-type"] == "application/json"
        detail = r.json()["detail"]
        actual = None if data is None else hashlib.sha256(data).hexdigest()
        status = "missing" if data is None else "mismatch"
        assert {k: v for k, v in detail.items() if k not in ("message", "action")} == {
            "error": "result_damaged", "job_id": job_id, "status": status,
            "recorded_sha256_prefix": recorded[:12], "actual_sha256_prefix": actual and actual[:12]}
        assert job_id in detail["message"] and (recorded[:12] in detail["message"] or data is None)
        assert "Restore" in detail["action"] and f"DELETE /api/v1/jobs/{job_id}/result" in detail["action"]
        assert "Traceback" not in r.text
        # /verify says the same; the failed check changed nothing stored
        v = api.req("GET", f"/jobs/{job_id}/verify").json()
        assert (v["status"], v["ok"], v["recorded"], v["actual"]) == (status, False, recorded, actual)
        assert (path.read_bytes() if path.exists() else None) == data
        assert outcome.read_bytes() == outcome_bytes
        job = api.req("GET", f"/jobs/{job_id}").json()
        assert (job["status"], job["sha256"], job["purged"]) == ("succeeded", recorded, None)

        rewrite(path, good)  # restored from a backup: served again, as it was
        after = get(api, endpoint, job_id, other)
        assert (after.status_code, after.content) == (200, before.content), damage
    assert api.req("GET", f"/jobs/{job_id}/verify").json()["status"] == "ok"


def test_repeated_requests_hash_the_file_once_per_change(api_sqlite: Api) -> None:
    api = api_sqlite
    job_id, path = finished(api, seed=1)
    other, _ = finished(api, seed=2)
    assert integrity.hash_count == 0
    for _ in range(3):
        for endpoint in ENDPOINTS[:-1]:
            assert get(api, endpoint, job_id, other).status_code == 200, endpoint
    assert integrity.hash_count == 1  # nine routes, three times each: one hashing
    good = path.read_bytes()
    rewrite(path, flipped(good))
    for _ in range(3):
        assert get(api, "/jobs/{id}/curves.csv", job_id, other).status_code == 409
    assert integrity.hash_count == 2  # the change noticed once, the damaged verdict then cached
    rewrite(path, good)
    for _ in range(3):
        assert get(api, "/jobs/{id}/curves.csv", job_id, other).status_code == 200
    assert integrity.hash_count == 3
    assert get(api, "/compare?ids={id},{other}", job_id, other).status_code == 200
    assert integrity.hash_count == 4  # the other job's file, once
    # /verify always re-reads (an explicit re-check), outside the serving cache
    assert api.req("GET", f"/jobs/{job_id}/verify").json()["status"] == "ok"
    assert integrity.hash_count == 4


def test_threads_asking_at_once_share_one_hashing(api_sqlite: Api) -> None:
    api = api_sqlite
    job_id, path = finished(api, seed=1)
    with api.session() as s:
        job = s.get(Job, job_id)
        s.expunge(job)
    start = threading.Barrier(8)
    got: list[Any] = []

    def serve() -> None:
        start.wait()
        got.append(integrity.served_result(api.settings, job))

    threads = [threading.Thread(target=serve) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert got == [path] * 8 and integrity.hash_count == 1


def test_a_result_without_a_recorded_hash_is_served_as_before(api_sqlite: Api) -> None:
    api = api_sqlite
    old, path = finished(api, seed=1, recorded=False)
    other, _ = finished(api, seed=2, recorded=False)
    for endpoint in ENDPOINTS:
        assert get(api, endpoint, old, other).status_code == 200, endpoint
    assert integrity.hash_count == 0  # nothing to compare with: not hashed at all
    assert api.req("GET", f"/jobs/{old}/verify").json()["status"] == "unrecorded"
    assert api.req("GET", f"/jobs/{old}/result.h5").content == path.read_bytes()
    path.unlink()  # as before: an older result that is gone is a 404, not a 409
    r = api.req("GET", f"/jobs/{old}/curves.csv")
    assert (r.status_code, r.json()) == (404, {"detail": "Result not available (job succeeded)"})


def test_a_purged_result_is_still_a_404(api_sqlite: Api) -> None:
    api = api_sqlite
    job_id, _ = finished(api, seed=1)
    assert api.req("DELETE", f"/jobs/{job_id}/result").status_code == 200
    r = api.req("GET", f"/jobs/{job_id}/result.h5")
    assert r.status_code == 404 and json.loads(r.text)["detail"].startswith("Result not available (purged")


def test_the_python_client_says_what_is_wrong_and_what_to_do(api_sqlite: Api) -> None:
    from nacrelab.client import APIError, Client

    api = api_sqlite
    job_id, path = finished(api, seed=1)
    rewrite(path, flipped(path.read_bytes()))
    transport = api.client._transport  # the TestClient's: the same app, no socket
    with Client("http://testserver", api.tokens["alice"], transport=transport) as c:
        with pytest.raises(APIError) as err:
            c.request("GET", f"/jobs/{job_id}/curves.csv")
    assert err.value.status_code == 409 and err.value.detail["job_id"] == job_id
    text = str(err.value)
    assert text.startswith(f"409: The stored result of job {job_id} is damaged") and "Restore" in text
