"""The final progress of a job is read with its terminal state (backend/sync.py).

A job that ends between two polls used to keep the progress of the poll before its end: the sync
took the outcome file without reading the progress hash again, so `nacrelab submit --wait` could
print "0 % succeeded". Deterministic: the worker's side of the boundary is played (real Redis, the
real app, the registry in SQLite and PostgreSQL), with no poll between the last report and the end.
"""

from __future__ import annotations

import json
import time

from test_api_support import Api, bulk, start_running, write_outcome

from backend.sync import sync_active

pytest_plugins = ["test_api_support"]  # the shared fixtures


def _last_report(api: Api, job_id: str, strain: float, broken: int, fraction: float) -> None:
    """What a worker's last progress call and its `finish` leave in the progress hash."""
    api.state.redis.hset(f"nacrelab:progress:{job_id}", mapping={
        "strain": json.dumps(strain), "broken_bonds": json.dumps(broken), "fraction": json.dumps(fraction),
        "step": json.dumps(4000), "status": json.dumps("succeeded"), "updated": json.dumps(time.time())})


def test_a_job_that_ends_between_two_polls_keeps_its_last_progress(api: Api) -> None:
    job_id = api.submit(bulk(seed=41))["id"]
    api.dispatch()
    start_running(api.state.redis, job_id, strain=0.0, fraction=0.0)
    got = api.req("GET", f"/jobs/{job_id}").json()  # the poll before the end stores 0 %
    assert got["status"] == "running" and got["progress"]["fraction"] == 0.0

    # the run goes on and ends before the next poll: last report, then outcome.json
    _last_report(api, job_id, strain=0.0042, broken=77, fraction=0.97)
    write_outcome(api.settings, job_id)
    with api.session() as s:
        sync_active(s, api.settings, api.state.redis)
    got = api.req("GET", f"/jobs/{job_id}").json()
    assert got["status"] == "succeeded"
    p = got["progress"]
    # read, not the stale row: the last report's strain and broken bonds
    assert p["strain"] == 0.0042 and p["broken_bonds"] == 77
    assert p["fraction"] == 1.0 and p["eta_s"] == 0.0 and p["status"] == "succeeded"


def test_a_job_read_once_its_outcome_exists_has_its_final_progress(api: Api) -> None:
    """The read path (GET /jobs/{id}) syncs the same way as the scheduler's round."""
    job_id = api.submit(bulk(seed=42))["id"]
    api.dispatch()
    start_running(api.state.redis, job_id, strain=0.0, fraction=0.0)
    api.req("GET", f"/jobs/{job_id}")
    _last_report(api, job_id, strain=0.003, broken=12, fraction=0.5)
    write_outcome(api.settings, job_id, status="failed", error="boom")
    got = api.req("GET", f"/jobs/{job_id}").json()
    assert got["status"] == "failed" and got["progress"]["strain"] == 0.003
    assert got["progress"]["fraction"] == 0.5 and got["progress"]["status"] == "failed"  # where it stopped


def test_final_progress() -> None:
    from backend.sync import final_progress

    assert final_progress(None, "cancelled") is None
    assert final_progress(None, "succeeded") == {"status": "succeeded", "fraction": 1.0, "eta_s": 0.0}
    assert final_progress({"fraction": 0.3, "strain": 1e-3}, "failed") == {"fraction": 0.3, "strain": 1e-3,
                                                                           "status": "failed"}
