"""Dispatcher (fair share, the broker message), reaper and recovery, against the real registry
(SQLite and PostgreSQL) and the real Redis broker."""

from __future__ import annotations

import base64
import json
from datetime import timedelta

from test_api_support import (
    Api,
    broker_messages,
    bulk,
    start_running,
    write_outcome,
)

from backend.dispatcher import pick_fair
from backend.models import Job
from backend.reaper import reap, recover_on_startup
from backend.sync import finish, sync_active, write_backend_outcome
from backend.timeutil import now

pytest_plugins = ["test_api_support"]  # the shared fixtures


def finish_started(api: Api, job_ids: list[str]) -> None:
    for j in job_ids:
        write_outcome(api.settings, j)


def test_broker_message_is_json_by_task_name_with_time_limits(api: Api) -> None:
    job_id = api.submit(bulk())["id"]
    assert api.tick() == [job_id]
    (msg,) = broker_messages(api.state.redis)
    assert msg["content-type"] == "application/json"
    assert msg["headers"]["task"] == "nacrelab.run_job" and msg["headers"]["id"] == f"{job_id}-1"
    assert msg["headers"]["timelimit"] == [86400.0 + 60.0, 86400.0]  # hard, soft: the user's wall limit
    assert msg["properties"]["delivery_info"]["routing_key"] == "jobs"
    args, kwargs, _ = json.loads(base64.b64decode(msg["body"]))
    assert (args, kwargs) == ([job_id], {})
    got = api.req("GET", f"/jobs/{job_id}").json()
    assert got["status"] == "queued" and got["attempts"] == 1


def test_broker_holds_only_the_window(api: Api) -> None:
    ids = [api.submit(bulk(seed=s))["id"] for s in range(1, 8)]
    assert api.tick() == ids[:2]  # dispatch_window = 2
    assert api.tick() == []  # nothing started: nothing more is sent
    start_running(api.state.redis, ids[0])
    assert api.tick() == [ids[2]]
    assert len(broker_messages(api.state.redis)) == 3  # (nobody consumes in this test)


def test_fair_share_a_200_job_sweep_does_not_starve_a_single_job(api: Api) -> None:
    """alice queues 200 jobs, then bob 1: bob's job is sent within the next window, not after 200."""
    r = api.state.redis
    alice = api.req("POST", "/studies", json={**bulk(), "sweep": {"discretization.seed": list(range(1, 201))}})
    assert alice.status_code == 202 and alice.json()["counts"]["queued"] == 200
    sent_order: list[str] = []
    sent_order += api.tick()  # two of alice's, the broker window
    bob_job = api.submit(bulk(seed=1), user="bob")["id"]
    running: list[str] = []
    for _ in range(6):  # one worker: it takes the oldest message, runs it, finishes it
        waiting = [j for j in sent_order if j not in running and not api.settings.files(j).outcome.exists()]
        if waiting:
            start_running(r, waiting[0])
            running.append(waiting[0])
        sent_order += api.tick()
        finish_started(api, running)
        if bob_job in sent_order:
            break
    # sent right after the two already in the broker: only the window's jobs are ahead of it
    assert sent_order.index(bob_job) == 2, sent_order.index(bob_job) if bob_job in sent_order else None


def test_pick_fair_round_robin_across_users(api: Api) -> None:
    for s in range(1, 6):
        api.submit(bulk(seed=s), user="alice")
    for s in range(1, 3):
        api.submit(bulk(seed=s), user="bob")
    api.submit(bulk(seed=1), user="root")
    with api.session() as s:
        owners = [j.owner.name for j in pick_fair(s, 8)]
    assert owners[:3] in (["alice", "bob", "root"], ["alice", "root", "bob"])
    assert sorted(owners) == sorted(["alice"] * 5 + ["bob"] * 2 + ["root"])
    assert owners[3:6].count("alice") == 2 and owners[-2:] == ["alice", "alice"]


def test_reaper_requeues_a_lost_worker_then_fails_at_the_attempt_limit(api: Api) -> None:
    r = api.state.redis
    job_id = api.submit(bulk())["id"]
    for attempt in (1, 2, 3):
        assert job_id in api.tick()
        start_running(r, job_id)
        api.tick()
        with api.session() as s:
            job = s.get(Job, job_id)
            assert job.status == "running" and job.attempts == attempt
            # the worker is killed: its heartbeat key expires and the grace period passes
            r.delete(f"nacrelab:heartbeat:{job_id}")
            job.heartbeat_seen = now() - timedelta(seconds=api.settings.heartbeat_grace_s + 1)
            s.commit()
            assert reap(s, api.settings, r) == [job_id]
        got = api.req("GET", f"/jobs/{job_id}").json()
        if attempt < 3:
            assert got["status"] == "queued"
            assert got["error"] == f"worker lost on attempt {attempt} (no heartbeat); requeued"
    assert got["status"] == "failed" and got["attempts"] == 3
    assert got["error"] == "worker lost: no heartbeat seen for 11 s on attempt 3; attempt limit 3 reached"
    assert api.tick() == []  # a failed job is never sent again
    assert json.loads(api.settings.files(job_id).outcome.read_text())["status"] == "failed"


def test_a_worker_outcome_that_lands_first_beats_the_backends_verdict(api: Api) -> None:
    """The reaper decides a job is lost while its worker is just writing a succeeded outcome: the
    first outcome written stands, and the registry takes it instead of the backend's failure."""
    r = api.state.redis
    job_id = api.submit(bulk())["id"]
    api.tick()
    start_running(r, job_id)
    api.tick()
    write_outcome(api.settings, job_id)  # the worker, between the reaper's sync and its verdict
    with api.session() as s:
        job = s.get(Job, job_id)
        finish(job, "failed", error="worker lost")
        write_backend_outcome(api.settings, job)
        s.commit()
    got = api.req("GET", f"/jobs/{job_id}").json()
    assert got["status"] == "succeeded" and got["error"] is None and got["summary"]["particles"] > 0
    assert json.loads(api.settings.files(job_id).outcome.read_text())["status"] == "succeeded"


def test_live_heartbeat_is_not_reaped_and_cancelled_lost_job_ends_cancelled(api: Api) -> None:
    r = api.state.redis
    job_id = api.submit(bulk())["id"]
    api.tick()
    start_running(r, job_id)
    with api.session() as s:
        sync_active(s, api.settings, r)
        s.get(Job, job_id).heartbeat_seen = now() - timedelta(hours=1)
        s.commit()
        assert reap(s, api.settings, r) == []  # the key is there: the worker lives
    assert api.req("DELETE", f"/jobs/{job_id}").status_code == 202
    r.delete(f"nacrelab:heartbeat:{job_id}")
    with api.session() as s:
        s.get(Job, job_id).heartbeat_seen = now() - timedelta(minutes=5)
        s.commit()
        reap(s, api.settings, r)
    got = api.req("GET", f"/jobs/{job_id}").json()
    assert got["status"] == "cancelled" and got["error"] == "cancelled (its worker stopped before confirming)"


def test_wiped_redis_requeues_the_messages_it_lost(api: Api) -> None:
    r = api.state.redis
    ids = [api.submit(bulk(seed=s))["id"] for s in (1, 2, 3)]
    assert api.tick() == ids[:2]
    r.flushdb()  # Redis restarted with its data gone: both messages are lost
    assert api.tick() == ids[:2]  # sent again, in the same order
    assert [json.loads(base64.b64decode(m["body"]))[0][0] for m in broker_messages(r)] == ids[:2]
    with api.session() as s:
        assert [s.get(Job, j).attempts for j in ids] == [1, 1, 0]  # a lost message is not an attempt


def test_startup_recovery_accounts_for_every_unfinished_job(api: Api) -> None:
    r = api.state.redis
    ids = [api.submit(bulk(seed=s))["id"] for s in (1, 2, 3, 4)]
    api.tick()
    start_running(r, ids[0])
    api.tick()  # ids[0] running, ids[1] .. ids[2] sent, ids[3] waiting
    assert api.req("GET", f"/jobs/{ids[0]}").json()["status"] == "running"
    write_outcome(api.settings, ids[0])  # it finished while the API was down
    r.flushdb()  # ... and Redis lost its data
    with api.session() as s:
        counts = recover_on_startup(s, api.settings, r)
    assert counts == {"finished": 1, "requeued": 2, "running": 0}
    statuses = [api.req("GET", f"/jobs/{j}").json()["status"] for j in ids]
    assert statuses == ["succeeded", "queued", "queued", "queued"]
    assert api.tick() == ids[1:3]


def test_requeued_job_whose_worker_finished_after_all_is_not_sent_again(api: Api) -> None:
    r = api.state.redis
    job_id = api.submit(bulk())["id"]
    api.tick()
    start_running(r, job_id)
    api.tick()
    r.delete(f"nacrelab:heartbeat:{job_id}")
    with api.session() as s:
        s.get(Job, job_id).heartbeat_seen = now() - timedelta(minutes=1)
        s.commit()
        assert reap(s, api.settings, r) == [job_id]  # requeued ...
    write_outcome(api.settings, job_id)  # ... but its worker was only cut off from Redis, and finished
    r.delete("jobs")
    assert api.tick() == [] and broker_messages(r) == []
    got = api.req("GET", f"/jobs/{job_id}").json()
    assert got["status"] == "succeeded" and got["attempts"] == 1


def test_backend_decided_terminal_states_leave_an_outcome_file(api: Api) -> None:
    never_sent = api.submit(bulk(seed=21))["id"]
    api.req("DELETE", f"/jobs/{never_sent}")
    outcome = json.loads(api.settings.files(never_sent).outcome.read_text())
    assert outcome["status"] == "cancelled" and outcome["attempt"] == 0 and outcome["written_by"] == "backend"
    sent = api.submit(bulk(seed=22))["id"]
    api.tick()
    api.req("DELETE", f"/jobs/{sent}")  # in the broker: its worker writes the outcome when it gets it
    assert not api.settings.files(sent).outcome.exists()
