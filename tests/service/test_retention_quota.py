"""Durability (issue 21): the retention sweep, pins, the per-user disk quota on stored results.

Over the real app (TestClient), real Redis, and the registry in SQLite and PostgreSQL
(test_api_support); a worker is played by writing a real result file and outcome.json. The sweep is
`backend.retention.sweep`, what the API's sweeper thread runs (it is off in these fixtures, as the
scheduler is, so each test runs it when it wants); its start-up run in a real uvicorn process is
tested at the end, with the startup errors of bad settings.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from datetime import timedelta
from pathlib import Path

import pytest
import redis
from harness import wait_for
from pydantic import ValidationError
from sqlalchemy import update
from test_api_support import REDIS_URL, ROOT, Api, Server, bulk, make_settings, write_outcome

from backend import accounts
from backend.core.config import Settings
from backend.models import Job
from backend.retention import sweep
from backend.timeutil import now

pytest_plugins = ["test_api_support"]  # the shared fixtures

DAYS = 30


@pytest.fixture
def api(tmp_path: Path, db_url: str | None, flushed_redis: redis.Redis) -> Iterator[Api]:
    """The app with a 30-day retention and a 1-byte default quota (alice's own quota: none)."""
    a = Api(make_settings(tmp_path, db_url, result_retention_days=DAYS, user_quota_bytes=1))
    with a.session() as s:
        accounts.set_quota(s, "alice", 10**12)  # alice is below hers; bob has the default of 1 byte
    yield a
    a.close()


def finished_job(api: Api, spec: dict, user: str = "alice") -> dict:
    """Submit, dispatch, play the worker's success, read the record (the registry takes the outcome)."""
    job = api.submit(spec, user)
    api.dispatch()
    write_outcome(api.settings, job["id"])
    record = api.req("GET", f"/jobs/{job['id']}", user).json()
    assert record["status"] == "succeeded", record
    return record


def ended_days_ago(api: Api, job_id: str, days: float) -> None:
    with api.session() as s:
        s.execute(update(Job).where(Job.id == job_id).values(finished=now() - timedelta(days=days)))
        s.commit()


def run_sweep(api: Api) -> list[str]:
    with api.session() as s:
        return sweep(s, api.settings).purged


# ---- retention ------------------------------------------------------------------------------------
def test_retention_purges_an_old_job_and_keeps_a_recent_and_a_pinned_one(api: Api) -> None:
    r = api.req("POST", "/studies", json={**bulk(name="retained study"), "sweep": {"discretization.seed": [1, 2, 3]}})
    assert r.status_code == 202, r.text
    study = r.json()
    old, recent, pinned = (p["job_id"] for p in study["jobs"])
    api.dispatch()
    for job_id in (old, recent, pinned):
        write_outcome(api.settings, job_id)
    assert api.req("GET", f"/studies/{study['id']}").json()["status"] == "succeeded"
    r = api.req("PUT", f"/jobs/{pinned}/pin")
    assert r.status_code == 200 and r.json()["pinned"] is True
    assert api.req("PUT", f"/jobs/{pinned}/pin", "bob").status_code == 404  # not bob's
    ended_days_ago(api, old, DAYS + 1)
    ended_days_ago(api, pinned, DAYS + 5)
    ended_days_ago(api, recent, DAYS - 1)
    before = api.req("GET", f"/jobs/{old}").json()
    assert before["stored_bytes"] > 0 and api.settings.files(old).result.is_file()

    assert run_sweep(api) == [old]
    after = api.req("GET", f"/jobs/{old}").json()
    assert after["purged"] is not None and after["summary"] == before["summary"] and after["sha256"] == before["sha256"]
    assert not api.settings.files(old).result.exists()
    assert api.req("GET", f"/jobs/{old}/result.h5").status_code == 404
    for kept in (recent, pinned):
        assert api.req("GET", f"/jobs/{kept}").json()["purged"] is None
        assert api.settings.files(kept).result.is_file()
    assert run_sweep(api) == []  # a second sweep finds nothing more

    # the study says which point is gone; its aggregate still holds the kept summary
    s = api.req("GET", f"/studies/{study['id']}").json()
    assert s["purged_points"] == [0]
    assert s["jobs"][0]["purged"] is not None and s["jobs"][1]["purged"] is None and s["jobs"][2]["purged"] is None
    assert s["aggregate"][0]["n_succeeded"] == 3

    # no longer a dedupe target: the same spec runs again, alone and in the study
    again = api.submit(bulk(name="retained study", seed=1))
    assert again["deduplicated"] is False and again["id"] != old and again["status"] == "queued"
    r = api.req("POST", "/studies", json={**bulk(name="retained study"), "sweep": {"discretization.seed": [1, 2, 3]}})
    assert r.status_code == 202 and r.json()["deduplicated_jobs"] == 3  # seed 1: the re-run just submitted
    assert r.json()["jobs"][0]["job_id"] == again["id"]

    # unpinned, the old pinned job goes at the next sweep
    r = api.req("DELETE", f"/jobs/{pinned}/pin")
    assert r.status_code == 200 and r.json()["pinned"] is False
    assert run_sweep(api) == [pinned]


def test_retention_purges_failed_and_cancelled_jobs_and_waits_for_unfinished_ones(api: Api) -> None:
    failed = api.submit(bulk(seed=21))["id"]
    queued = api.submit(bulk(seed=22))["id"]
    cancelled = api.submit(bulk(seed=23))["id"]
    api.dispatch()
    write_outcome(api.settings, failed, status="failed", error="boom")
    api.settings.files(failed).trace.write_text('{"step": 1}\n')
    assert api.req("DELETE", f"/jobs/{cancelled}").status_code in (200, 202)
    api.req("GET", f"/jobs/{failed}")
    for job_id in (failed, queued, cancelled):
        ended_days_ago(api, job_id, DAYS + 1)  # `finished` on a queued job: the sweep still waits for its end
    with api.session() as s:
        s.execute(update(Job).where(Job.id == queued).values(status="queued"))
        s.commit()
    purged = run_sweep(api)
    assert set(purged) == {failed, cancelled} and queued not in purged
    assert not api.settings.files(failed).trace.exists()


def test_without_retention_nothing_is_purged(tmp_path: Path, db_url: str | None, flushed_redis: redis.Redis) -> None:
    a = Api(make_settings(tmp_path, db_url))
    try:
        job = finished_job(a, bulk(seed=31))
        ended_days_ago(a, job["id"], 10_000)
        assert run_sweep(a) == [] and a.settings.files(job["id"]).result.is_file()
    finally:
        a.close()


def test_the_sweep_and_delete_are_one_purge_and_a_pin_set_before_the_update_wins(api: Api) -> None:
    from backend.purge import purge_result

    job = finished_job(api, bulk(seed=41))
    ended_days_ago(api, job["id"], DAYS + 1)
    cutoff = now() - timedelta(days=DAYS)
    with api.session() as s:  # another process read the job as a candidate, then the user pinned it
        row = s.get(Job, job["id"])
        assert api.req("PUT", f"/jobs/{job['id']}/pin").status_code == 200
        assert purge_result(s, api.settings, row, ended_before=cutoff) is False
    assert api.settings.files(job["id"]).result.is_file()
    # DELETE purges a pinned job (the pin only keeps the sweep away); a sweep then has nothing to do
    r = api.req("DELETE", f"/jobs/{job['id']}/result")
    assert r.status_code == 200 and r.json()["purged"] is not None and r.json()["pinned"] is True
    with api.session() as s:
        assert purge_result(s, api.settings, s.get(Job, job["id"]), ended_before=cutoff) is False  # once


# ---- quota ------------------------------------------------------------------------------------------
def test_quota_refuses_a_new_job_names_quota_and_usage_accepts_a_duplicate_and_purge_frees_it(api: Api) -> None:
    first = finished_job(api, bulk(seed=51), "bob")
    used = first["stored_bytes"]
    assert used > 1000  # a real HDF5 result
    me = api.req("GET", "/me", "bob").json()["storage"]
    assert me == {"used_bytes": used, "quota_bytes": 1, "free_bytes": 0, "reserved_bytes": 0, "unfinished_jobs": 0,
                  "stored_jobs": 1, "pinned_jobs": 0, "retention_days": DAYS}

    r = api.req("POST", "/jobs", "bob", json=bulk(seed=52))
    assert r.status_code == 409, r.text
    (detail,) = r.json()["detail"]
    assert detail["type"] == "quota_exceeded" and detail["quota_bytes"] == 1 and detail["usage_bytes"] == used
    assert f"{used} bytes" in detail["msg"] and "quota of 1 bytes" in detail["msg"]
    assert "NACRELAB_USER_QUOTA_BYTES" in detail["msg"] and "DELETE /api/v1/jobs/{id}/result" in detail["msg"]
    assert detail["free_space"] == "DELETE /api/v1/jobs/{id}/result"
    assert api.req("GET", "/jobs", "bob").json()["count"] == 1  # nothing was created

    # a duplicate stores nothing new: accepted; a study of only known points too, one with a new point not
    dup = api.req("POST", "/jobs", "bob", json=bulk(seed=51))
    assert dup.status_code == 202 and dup.json()["deduplicated"] is True and dup.json()["id"] == first["id"]
    known = api.req("POST", "/studies", "bob", json={**bulk(), "sweep": {"discretization.seed": [51]}})
    assert known.status_code == 202 and known.json()["deduplicated_jobs"] == 1
    mixed = api.req("POST", "/studies", "bob", json={**bulk(), "sweep": {"discretization.seed": [51, 53]}})
    assert mixed.status_code == 409 and "1 new job(s) refused" in mixed.json()["detail"][0]["msg"]

    # alice's own quota (far above her usage) is hers; a pinned job still counts
    a = finished_job(api, bulk(seed=54))
    api.req("PUT", f"/jobs/{a['id']}/pin")
    assert api.req("GET", "/me").json()["storage"]["pinned_jobs"] == 1
    assert api.req("POST", "/jobs", json=bulk(seed=55)).status_code == 202

    # purging frees the space: the next submission passes
    assert api.req("DELETE", f"/jobs/{first['id']}/result", "bob").status_code == 200
    assert api.req("GET", "/me", "bob").json()["storage"]["used_bytes"] == 0
    assert api.req("POST", "/jobs", "bob", json=bulk(seed=52)).status_code == 202


def test_unfinished_jobs_count_at_the_registrys_bytes_per_particle(api: Api) -> None:
    """A quota of 1.5 results: one stored result and one queued job of the same size project 2 results,
    so the third submission is refused naming the reserved bytes; when the queued job is cancelled
    (terminal, no result) its reservation is gone and the submission passes."""
    first = finished_job(api, bulk(seed=81), "bob")
    size = first["stored_bytes"]
    with api.session() as s:
        accounts.set_quota(s, "bob", size * 3 // 2)
    queued = api.req("POST", "/jobs", "bob", json=bulk(seed=82))
    assert queued.status_code == 202, queued.text
    me = api.req("GET", "/me", "bob").json()["storage"]
    # the registry's only measured job has the same particle count: the estimate is its size exactly
    # (alice's own finished job would change the mean, so none is made here)
    assert me["reserved_bytes"] == size and me["unfinished_jobs"] == 1 and me["free_bytes"] == 0, me
    r = api.req("POST", "/jobs", "bob", json=bulk(seed=83))
    assert r.status_code == 409, r.text
    (detail,) = r.json()["detail"]
    assert detail["reserved_bytes"] == size and detail["unfinished_jobs"] == 1 and detail["usage_bytes"] == size
    assert f"about {size} bytes" in detail["msg"] and "1 unfinished job(s)" in detail["msg"]
    assert api.req("DELETE", f"/jobs/{queued.json()['id']}", "bob").status_code == 200
    assert api.req("GET", "/me", "bob").json()["storage"]["reserved_bytes"] == 0
    assert api.req("POST", "/jobs", "bob", json=bulk(seed=83)).status_code == 202


def test_a_users_own_quota_overrides_the_default_and_none_restores_it(api: Api) -> None:
    finished_job(api, bulk(seed=61), "bob")
    assert api.req("POST", "/jobs", "bob", json=bulk(seed=62)).status_code == 409
    with api.session() as s:
        accounts.set_quota(s, "bob", 10**9)
    assert api.req("POST", "/jobs", "bob", json=bulk(seed=62)).status_code == 202
    assert api.req("GET", "/me", "bob").json()["storage"]["quota_bytes"] == 10**9
    with api.session() as s:
        accounts.set_quota(s, "bob", None)
    r = api.req("POST", "/jobs", "bob", json=bulk(seed=63))
    assert r.status_code == 409 and r.json()["detail"][0]["quota_bytes"] == 1


def test_no_quota_by_default(tmp_path: Path, db_url: str | None, flushed_redis: redis.Redis) -> None:
    a = Api(make_settings(tmp_path, db_url))
    try:
        finished_job(a, bulk(seed=71))
        assert a.req("GET", "/me").json()["storage"]["quota_bytes"] is None
        assert a.req("POST", "/jobs", json=bulk(seed=72)).status_code == 202
    finally:
        a.close()


# ---- settings -----------------------------------------------------------------------------------------
@pytest.mark.parametrize(("var", "value", "allowed"), [
    ("NACRELAB_RESULT_RETENTION_DAYS", "-3", "whole days from 1 to 36500"),
    ("NACRELAB_RESULT_RETENTION_DAYS", "0", "whole days from 1 to 36500"),
    ("NACRELAB_RESULT_RETENTION_DAYS", "2.5", "whole days from 1 to 36500"),
    ("NACRELAB_RESULT_RETENTION_DAYS", "forever", "whole days from 1 to 36500"),
    ("NACRELAB_USER_QUOTA_BYTES", "-1", "0 to 1152921504606846976 bytes"),
    ("NACRELAB_USER_QUOTA_BYTES", "lots", "0 to 1152921504606846976 bytes"),
    ("NACRELAB_USER_QUOTA_BYTES", "5 parsecs", "0 to 1152921504606846976 bytes"),
])
def test_a_bad_setting_names_the_variable_the_value_and_the_range(monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
                                                                 var: str, value: str, allowed: str) -> None:
    monkeypatch.setenv(var, value)
    with pytest.raises(ValidationError) as err:
        Settings(data_dir=tmp_path)
    assert f"{var} = {value!r}: allowed are {allowed}" in str(err.value)


@pytest.mark.parametrize(("env", "days", "quota"), [
    ({}, None, None), ({"NACRELAB_RESULT_RETENTION_DAYS": "", "NACRELAB_USER_QUOTA_BYTES": "none"}, None, None),
    ({"NACRELAB_RESULT_RETENTION_DAYS": "90", "NACRELAB_USER_QUOTA_BYTES": "50G"}, 90, 50 * 10**9),
    ({"NACRELAB_USER_QUOTA_BYTES": "1.5GiB"}, None, 3 << 29), ({"NACRELAB_USER_QUOTA_BYTES": "1000"}, None, 1000),
])
def test_good_settings(monkeypatch: pytest.MonkeyPatch, tmp_path: Path, env: dict, days: int | None,
                       quota: int | None) -> None:
    for k in ("NACRELAB_RESULT_RETENTION_DAYS", "NACRELAB_USER_QUOTA_BYTES"):
        monkeypatch.delenv(k, raising=False)
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    s = Settings(data_dir=tmp_path)
    assert (s.result_retention_days, s.user_quota_bytes) == (days, quota)


def test_user_quota_command(tmp_path: Path) -> None:
    env = {**os.environ, "NACRELAB_DATA_DIR": str(tmp_path), "DATABASE_URL": ""}
    env.pop("DATABASE_URL")

    def cli(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-m", "nacrelab.cli", "user", *args], env=env, cwd=ROOT,
                              capture_output=True, text=True, timeout=120)

    assert cli("add", "carol").returncode == 0
    r = cli("quota", "carol", "50G")
    assert r.returncode == 0 and "quota 50000000000 bytes (46.6 GiB) (own)" in r.stdout
    r = cli("quota", "carol", "none")
    assert r.returncode == 0 and "carol: 0 bytes (0 B) stored in 0 job(s), no quota (service default)" in r.stdout
    r = cli("quota", "carol", "lots")
    assert r.returncode == 2 and "BYTES = 'lots': allowed are 0 to" in r.stderr
    r = cli("quota", "nobody", "5")
    assert r.returncode == 1 and "no user 'nobody'" in r.stderr


# ---- the sweep in a real API process --------------------------------------------------------------------
def test_the_api_sweeps_at_start_and_measures_older_jobs(tmp_path: Path, flushed_redis: redis.Redis) -> None:
    """A registry with an old finished job and one whose stored bytes were never measured (as a job of
    before revision 0007): a uvicorn process started with a retention purges the first and measures
    the second at once, with no request."""
    a = Api(make_settings(tmp_path))
    try:
        old = finished_job(a, bulk(seed=81))["id"]
        unmeasured = finished_job(a, bulk(seed=82))["id"]
        ended_days_ago(a, old, 8)
        with a.session() as s:
            s.execute(update(Job).where(Job.id == unmeasured).values(stored_bytes=None))
            s.commit()
    finally:
        a.close()
    data = tmp_path / "data"
    server = Server({"NACRELAB_DATA_DIR": str(data), "REDIS_URL": REDIS_URL, "NACRELAB_RESULT_RETENTION_DAYS": "7"})
    server.start()
    try:
        def state() -> tuple | None:
            from sqlalchemy import create_engine, select

            engine = create_engine(f"sqlite:///{data / 'registry.sqlite'}")
            try:
                with engine.connect() as c:
                    rows = dict(c.execute(select(Job.id, Job.purged).where(Job.id == old)).all())
                    measured = c.execute(select(Job.stored_bytes).where(Job.id == unmeasured)).scalar()
            finally:
                engine.dispose()
            return (rows[old], measured) if rows[old] is not None and measured else None

        wait_for(state, 30, 0.2, "the start-up sweep")
        assert not (data / "results" / f"{old}.h5").exists() and (data / "results" / f"{unmeasured}.h5").is_file()
    finally:
        server.stop()


def test_the_api_refuses_to_start_with_a_bad_retention(tmp_path: Path) -> None:
    data = tmp_path / "data"
    data.mkdir()
    server = Server({"NACRELAB_DATA_DIR": str(data), "REDIS_URL": REDIS_URL, "NACRELAB_RESULT_RETENTION_DAYS": "-3"})
    with pytest.raises(RuntimeError, match="uvicorn exited"):
        server.start()
    log = next(data.glob("uvicorn-*.log")).read_text()
    assert "NACRELAB_RESULT_RETENTION_DAYS = '-3': allowed are whole days from 1 to 36500" in log
    # `uvicorn backend.main:app` run by hand: the one line and exit status 2, no traceback
    assert "Traceback" not in log and server.proc.returncode == 2, log


def test_cli_pin_purge_and_the_storage_line_of_jobs(tmp_path: Path, flushed_redis: redis.Redis) -> None:
    """`nacrelab pin | unpin | purge ID`, `nacrelab jobs`' storage line and `nacrelab submit`'s quota
    refusal, against a real uvicorn process with a 1-byte quota and a 7-day retention."""
    import json

    a = Api(make_settings(tmp_path))
    try:
        job = finished_job(a, bulk(seed=91))
        token = a.tokens["alice"]
    finally:
        a.close()
    data = tmp_path / "data"
    server = Server({"NACRELAB_DATA_DIR": str(data), "REDIS_URL": REDIS_URL, "NACRELAB_USER_QUOTA_BYTES": "1",
                     "NACRELAB_RESULT_RETENTION_DAYS": "7"}).start()
    env = {**os.environ, "NACRELAB_URL": server.url, "NACRELAB_TOKEN": token}

    def cli(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-m", "nacrelab.cli", *args], env=env, cwd=ROOT, capture_output=True,
                              text=True, timeout=120)

    try:
        r = cli("pin", job["id"])
        assert r.returncode == 0
        assert r.stdout.strip() == f"job {job['id']}: pinned (the retention sweep keeps its result)"
        r = cli("jobs")
        assert r.returncode == 0 and r.stdout.splitlines()[1].startswith(job["id"])
        assert (f"stored results: {job['stored_bytes'] / 1024:.1f} KiB of a 1 B quota (1 jobs, 1 pinned); unpinned "
                "results are purged 7 days after their job ended; at the quota") in r.stderr
        spec = tmp_path / "new.json"
        spec.write_text(json.dumps(bulk(seed=92)))
        r = cli("submit", str(spec))
        assert r.returncode == 1 and "409" in r.stderr and "at or over the quota of 1 bytes" in r.stderr
        assert cli("unpin", job["id"]).returncode == 0
        r = cli("purge", job["id"])
        assert r.returncode == 0 and r.stdout.strip() == f"job {job['id']}: result purged (record and summary kept)"
        assert "stored results: 0 B of a 1 B quota (0 jobs, 0 pinned)" in cli("jobs").stderr
        assert cli("submit", str(spec)).returncode == 0
    finally:
        server.stop()
