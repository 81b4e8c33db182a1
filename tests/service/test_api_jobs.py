"""Jobs over the real app (TestClient), real Redis, and the registry in SQLite and PostgreSQL."""

from __future__ import annotations

import csv
import io
import json

import h5py
import pytest
from test_api_support import (
    Api,
    bulk,
    start_running,
    summary_for,
    write_outcome,
)

from backend.models import Job
from backend.sync import sync_active

pytest_plugins = ["test_api_support"]  # the shared fixtures


def test_submit_returns_202_with_id_and_writes_spec_file(api: Api) -> None:
    r = api.req("POST", "/jobs", json=bulk(seed=3))
    assert r.status_code == 202
    job = r.json()
    assert len(job["id"]) == 32 and job["status"] == "queued" and job["deduplicated"] is False
    assert job["owner"] == "alice" and job["attempts"] == 0 and job["particles"] == 500
    spec = json.loads(api.settings.files(job["id"]).spec.read_text())
    assert spec["discretization"]["seed"] == 3 and spec["friction"] == 0.5  # defaults filled
    assert spec == job["spec"]
    assert job["links"]["result"] == f"/api/v1/jobs/{job['id']}/result.h5"


def test_identical_spec_is_not_computed_twice(api: Api) -> None:
    first = api.req("POST", "/jobs", json=bulk(seed=5))
    again = api.req("POST", "/jobs", json={**bulk(seed=5), "friction": 0.5})  # same once defaults filled
    assert (first.status_code, again.status_code) == (202, 202)  # DESIGN: POST /jobs answers 202
    assert again.json()["id"] == first.json()["id"] and again.json()["deduplicated"] is True
    job_id = first.json()["id"]
    api.dispatch()
    write_outcome(api.settings, job_id)
    assert api.req("GET", f"/jobs/{job_id}").json()["status"] == "succeeded"
    third = api.req("POST", "/jobs", json=bulk(seed=5))  # the stored result, at once
    assert third.status_code == 202 and third.json()["deduplicated"] is True and third.json()["id"] == job_id
    assert third.json()["status"] == "succeeded" and third.json()["summary"]["sigma_max"] == 3.0e8
    # another user's identical spec is that user's own job
    assert api.req("POST", "/jobs", "bob", json=bulk(seed=5)).status_code == 202
    assert api.req("GET", "/jobs").json()["count"] == 1


def test_deduplication_is_keyed_on_the_code_that_decides_the_numbers(api: Api, tmp_path, monkeypatch) -> None:
    """An engine source change makes an identical spec a fresh job (its old result may be of other
    numbers); a docs-only change keeps the stored result. The API process runs in this test
    (TestClient), so the engine it hashes is pointed at a copy of the real tree that the test edits."""
    import shutil

    from engine import ENGINE_VERSION, provenance

    code = tmp_path / "checkout"
    engine_copy = code / "engine"
    shutil.copytree(provenance.ENGINE_DIR, engine_copy, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(provenance, "ENGINE_DIR", engine_copy)
    provenance.numbers_hash.cache_clear()
    key = provenance.code_key()
    assert key.startswith(f"{ENGINE_VERSION}+") and len(key) <= 32  # fits the engine_version column

    first = api.submit(bulk(seed=8))
    assert first["deduplicated"] is False and first["engine_version"] == key
    api.dispatch()
    write_outcome(api.settings, first["id"])
    assert api.req("GET", f"/jobs/{first['id']}").json()["status"] == "succeeded"

    # a commit that changes only docs: the same code key, the stored result
    (code / "README.md").write_text("docs only\n")
    (code / "docs").mkdir()
    (code / "docs" / "spec.md").write_text("more docs\n")
    provenance.numbers_hash.cache_clear()  # as a restarted API process would hash again
    assert provenance.code_key() == key
    again = api.submit(bulk(seed=8))
    assert again["deduplicated"] is True and again["id"] == first["id"]

    # an engine change: a new code key, a fresh job for the identical spec
    runner = engine_copy / "runner.py"
    runner.write_bytes(runner.read_bytes() + b"\n# the physics changed\n")
    provenance.numbers_hash.cache_clear()
    new_key = provenance.code_key()
    assert new_key != key
    fresh = api.submit(bulk(seed=8))
    assert fresh["deduplicated"] is False and fresh["id"] != first["id"]
    assert fresh["status"] == "queued" and fresh["engine_version"] == new_key
    assert fresh["spec_hash"] != first["spec_hash"]
    # ...which is then the one identical submissions get
    assert api.submit(bulk(seed=8))["id"] == fresh["id"]
    provenance.numbers_hash.cache_clear()


def test_failed_or_cancelled_spec_can_be_submitted_again(api: Api) -> None:
    a = api.submit(bulk(seed=6))
    assert api.req("DELETE", f"/jobs/{a['id']}").json()["status"] == "cancelled"
    b = api.req("POST", "/jobs", json=bulk(seed=6))
    assert b.status_code == 202 and b.json()["id"] != a["id"]


def test_lifecycle_progress_result_downloads_and_plots(api: Api) -> None:
    job_id = api.submit(bulk(seed=2, name="nacre run"))["id"]
    assert api.dispatch() == [job_id]
    start_running(api.state.redis, job_id, strain=0.0012)
    got = api.req("GET", f"/jobs/{job_id}").json()
    assert got["status"] == "running" and got["attempts"] == 1 and got["started"] is not None
    assert got["progress"]["strain"] == 0.0012 and got["progress"]["eta_s"] == 9.0
    assert api.req("GET", f"/jobs/{job_id}/result.h5").json() == {"detail": "Result not available (job running)"}

    write_outcome(api.settings, job_id)
    with api.session() as s:
        sync_active(s, api.settings, api.state.redis)
    got = api.req("GET", f"/jobs/{job_id}").json()
    assert got["status"] == "succeeded" and got["error"] is None and got["finished"] is not None
    assert got["summary"]["E_x"] == 2.02e11 and got["wall_time_s"] == 2.5

    r = api.req("GET", f"/jobs/{job_id}/result.h5")
    assert r.status_code == 200 and r.headers["content-type"] == "application/x-hdf5"
    with h5py.File(io.BytesIO(r.content), "r") as f:
        assert json.loads(f.attrs["summary"])["sigma_max"] == 3.0e8
        assert f["curves/axial/stress"].shape == (40, 6)

    r = api.req("GET", f"/jobs/{job_id}/curves.csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    rows = list(csv.DictReader(io.StringIO(r.text)))
    assert len(rows) == 80 and {row["direction"] for row in rows} == {"axial", "transverse"}
    assert list(rows[0])[:4] == ["direction", "index", "strain", "stress_xx"]
    assert "broken_interface" in rows[0] and "kinetic_energy" in rows[0]

    assert api.req("GET", f"/jobs/{job_id}/summary.json").json()["regime"] == 1

    fig = api.req("GET", f"/jobs/{job_id}/plots/stress_strain").json()
    names = [t["name"] for t in fig["data"]]
    assert names == ["axial (σ_xx)", "transverse (σ_yy)", "Σ_init", "Σ_max"]
    # Σ_max at strain 0.0015, drawn in % (backend.units: strains in %, stresses in MPa)
    assert fig["data"][3]["y"] == [300.0] and fig["data"][3]["x"] == [pytest.approx(0.15)]
    assert fig["layout"]["xaxis"]["title"]["text"] == "strain [%]"
    assert fig["layout"]["uirevision"] == "nacrelab"
    fig = api.req("GET", f"/jobs/{job_id}/plots/broken_bonds").json()
    assert [t["name"] for t in fig["data"]][:3] == ["interface (axial)", "tablet (axial)", "mixed (axial)"]
    fig = api.req("GET", f"/jobs/{job_id}/plots/broken_bonds_map").json()
    assert fig["data"][0]["type"] == "scattergl" and len(fig["data"][0]["x"]) == 60
    assert fig["data"][0]["marker"]["color"] == sorted(fig["data"][0]["marker"]["color"])


def test_failed_outcome_is_synced_with_its_error(api: Api) -> None:
    job_id = api.submit(bulk(seed=7))["id"]
    api.dispatch()
    write_outcome(api.settings, job_id, "failed", error="SimulationError: non-finite force (step 12, bond 3)")
    got = api.req("GET", f"/jobs/{job_id}").json()
    assert got["status"] == "failed" and got["error"] == "SimulationError: non-finite force (step 12, bond 3)"
    assert api.req("GET", f"/jobs/{job_id}/plots/stress_strain").status_code == 404


def test_list_filters_and_paging(api: Api) -> None:
    ids = [api.submit(bulk(seed=s, name=f"run {s}"))["id"] for s in range(1, 6)]
    api.submit(bulk(seed=1, name="other thing"))
    api.submit(bulk(seed=1), user="bob")
    r = api.req("GET", "/jobs").json()
    assert r["count"] == 6 and {j["owner"] for j in r["data"]} == {"alice"}
    page = api.req("GET", "/jobs", params={"name": "run", "limit": 2, "offset": 1}).json()
    assert page["count"] == 5 and len(page["data"]) == 2
    assert [j["id"] for j in page["data"]] == ids[::-1][1:3]  # newest first
    api.req("DELETE", f"/jobs/{ids[0]}")
    assert [j["id"] for j in api.req("GET", "/jobs", params={"status": "cancelled"}).json()["data"]] == [ids[0]]
    assert api.req("GET", "/jobs", params={"name": "%"}).json()["count"] == 0  # LIKE wildcards are literal
    assert api.req("GET", "/jobs", "root").json()["count"] == 7  # admins see all
    assert api.req("GET", "/jobs", "root", params={"owner": "bob"}).json()["count"] == 1


def test_other_users_job_is_404_and_admin_sees_it(api: Api) -> None:
    job_id = api.submit(bulk(seed=8))["id"]
    api.dispatch()
    write_outcome(api.settings, job_id)
    for path in ("", "/result.h5", "/curves.csv", "/summary.json", "/plots/stress_strain"):
        r = api.req("GET", f"/jobs/{job_id}{path}", "bob")
        assert (r.status_code, r.json()) == (404, {"detail": "Job not found"}), path
        missing = api.req("GET", f"/jobs/{'0' * 32}{path}", "bob")
        assert (missing.status_code, missing.json()) == (404, {"detail": "Job not found"})
    assert api.req("DELETE", f"/jobs/{job_id}", "bob").status_code == 404
    assert api.req("GET", f"/jobs/{job_id}", "root").json()["owner"] == "alice"
    assert api.req("GET", f"/jobs/{job_id}/result.h5", "root").status_code == 200


def test_cancel_queued_is_immediate_and_running_sets_the_redis_flag(api: Api) -> None:
    r = api.redis = api.state.redis
    waiting = api.submit(bulk(seed=9))["id"]
    got = api.req("DELETE", f"/jobs/{waiting}")
    assert got.status_code == 200 and got.json()["status"] == "cancelled"
    assert r.get(f"nacrelab:cancel:{waiting}") is None  # never sent: nothing to tell a worker
    assert api.req("DELETE", f"/jobs/{waiting}").json() == {"detail": "Job already cancelled"}

    running = api.submit(bulk(seed=10))["id"]
    sent = api.submit(bulk(seed=11))["id"]
    assert set(api.dispatch()) == {running, sent}
    start_running(r, running)
    got = api.req("DELETE", f"/jobs/{running}")
    assert got.status_code == 202 and got.json()["status"] == "running" and got.json()["cancel_requested"]
    assert r.get(f"nacrelab:cancel:{running}") == "1"
    write_outcome(api.settings, running, "cancelled", error="cancelled")
    assert api.req("GET", f"/jobs/{running}").json()["status"] == "cancelled"
    # sent to the broker but not started: cancelled at once, and flagged for the worker that gets it
    got = api.req("DELETE", f"/jobs/{sent}")
    assert got.status_code == 200 and got.json()["status"] == "cancelled"
    assert r.get(f"nacrelab:cancel:{sent}") == "1"
    # a late outcome from that worker does not change the terminal state
    write_outcome(api.settings, sent, "succeeded")
    with api.session() as s:
        sync_active(s, api.settings, r)
        assert s.get(Job, sent).status == "cancelled"


def test_per_user_limits(tmp_path, flushed_redis) -> None:  # noqa: ANN001
    from test_api_support import make_settings

    a = Api(make_settings(tmp_path, max_particles=400, max_queued_jobs=2, max_wall_time_s=120.0))
    try:
        r = a.req("POST", "/jobs", json=bulk())
        assert r.status_code == 422
        assert r.json()["detail"] == [{
            "field": "discretization.particles", "loc": ["body", "discretization", "particles"], "value": 500,
            "allowed": "<= 400", "type": "limit_exceeded",
            "msg": "discretization.particles = 500 is above this user's limit of 400 particles per job"}]
        small = {**bulk(), "discretization": {"particles": 300, "seed": 1}}
        j1 = a.submit(small)
        a.submit({**small, "discretization": {"particles": 300, "seed": 2}})
        r = a.req("POST", "/jobs", json={**small, "discretization": {"particles": 300, "seed": 3}})
        assert r.status_code == 429
        assert r.json()["detail"][0]["msg"] == ("2 unfinished job(s) + 1 new would exceed this user's limit "
                                                "of 2 queued or running jobs")
        dup = a.req("POST", "/jobs", json=small)  # a duplicate needs no room
        assert dup.status_code == 202 and dup.json()["deduplicated"] is True
        assert j1["wall_time_limit_s"] == 120.0
        # a per-user override beats the service default
        from backend.models import User

        with a.session() as s:
            bob = s.query(User).filter_by(name="bob").one()
            bob.max_particles = 1000
            s.commit()
        assert a.req("POST", "/jobs", "bob", json=bulk()).status_code == 202
    finally:
        a.close()


def test_unknown_plot_names_are_refused_without_leaking(api_sqlite: Api) -> None:
    api = api_sqlite
    job_id = api.submit(bulk())["id"]
    for name in ("result", "stress_strain.json", "%2e%2e", "..%5C..%5Cregistry.sqlite", "~root"):
        mine = api.req("GET", f"/jobs/{job_id}/plots/{name}")
        nobody = api.req("GET", f"/jobs/{'f' * 32}/plots/{name}")
        assert mine.status_code == nobody.status_code and mine.json() == nobody.json(), name
        assert mine.status_code in (404, 422)
    for path in ("/jobs/..%2F..%2Fetc%2Fpasswd/result.h5", f"/jobs/{job_id}/..%2F..%2Fregistry.sqlite",
                 f"/jobs/{job_id}/plots/..%2F..%2F..%2Fregistry.sqlite"):
        r = api.req("GET", path)
        assert r.status_code == 404 and r.json() == {"detail": "Not Found"}, path


@pytest.mark.parametrize("route", ["/jobs", "/jobs/" + "a" * 32, "/jobs/" + "a" * 32 + "/result.h5",
                                   "/studies", "/analytic?spec=%7B%7D"])
def test_no_token_and_wrong_token_are_401(api_sqlite: Api, route: str) -> None:
    r = api_sqlite.req("GET", route, user=None)
    assert (r.status_code, r.json()) == (401, {"detail": "Not authenticated"})
    assert r.headers["www-authenticate"] == "Bearer"
    r = api_sqlite.req("GET", route, user=None, headers={"Authorization": "Bearer nl_wrong"})
    assert (r.status_code, r.json()) == (401, {"detail": "Invalid token"})
    r = api_sqlite.req("GET", route, user=None, headers={"Authorization": "Basic YTpi"})
    assert r.status_code == 401


def test_healthz_and_static(api_sqlite: Api) -> None:
    r = api_sqlite.client.get("/api/v1/healthz")
    assert r.json() == {"status": "ok", "db": "ok", "redis": "ok", "engine_version": "0.1.0"}
    r = api_sqlite.client.get("/static/plotly.min.js")
    assert r.status_code == 200 and r.headers["content-type"].startswith("application/javascript")
    assert len(r.content) > 1_000_000
    assert api_sqlite.client.get("/docs").status_code == 200
    schema = api_sqlite.client.get("/openapi.json").json()
    assert "/api/v1/jobs/{job_id}/plots/{name}" in schema["paths"]
    assert "Spec" in schema["components"]["schemas"]


def test_summary_for_is_consistent() -> None:
    assert summary_for(2)["E_x"] == 2.02e11


def test_attempts_count_redeliveries_the_worker_reports(api: Api) -> None:
    job_id = api.submit(bulk(seed=12))["id"]
    api.dispatch()
    write_outcome(api.settings, job_id, attempt=3)  # the broker redelivered it twice by itself
    assert api.req("GET", f"/jobs/{job_id}").json()["attempts"] == 3
