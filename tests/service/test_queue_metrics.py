"""GET /api/v1/queue and GET /metrics (issue 21) on the real app, registry and Redis, and the workers
counted by a real Celery worker's presence key.
"""

from __future__ import annotations

import time
from pathlib import Path

from harness import service_env, start_worker, wait_for
from prometheus_client.parser import text_string_to_metric_families
from test_api_support import REDIS_URL, Api, bulk, make_settings, start_running

from backend.sync import sync_active
from contract.redis_schema import WORKER_PREFIX

pytest_plugins = ["test_api_support"]  # the shared fixtures


def queue(api: Api, user: str = "alice", **params: object) -> dict:
    r = api.req("GET", "/queue", user, params=params)
    assert r.status_code == 200, r.text
    return r.json()


def samples(text: str) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
    """Every sample of a Prometheus text exposition, parsed by prometheus_client's own parser."""
    return {(s.name, tuple(sorted(s.labels.items()))): s.value
            for family in text_string_to_metric_families(text) for s in family.samples}


def test_queue_lists_running_then_queued_jobs_in_dispatch_order(api: Api) -> None:
    a1, a2, a3 = (api.submit(bulk(seed=s, name=f"alice {s}"))["id"] for s in (1, 2, 3))
    b1, b2 = (api.submit(bulk(seed=s, name=f"bob {s}"), "bob")["id"] for s in (4, 5))
    # fair share (backend.dispatcher): one job per user in turn, each user's oldest first
    fair = [a1, b1, a2, b2, a3]
    q = queue(api, "root")
    assert [e["id"] for e in q["data"]] == fair and [e["position"] for e in q["data"]] == [1, 2, 3, 4, 5]
    assert (q["count"], q["running"], q["queued"], q["workers"]) == (5, 0, 5, 0)

    bob = queue(api, "bob")  # another user's jobs: their owner and place, not their id or name
    assert [(e["owner"], e["mine"]) for e in bob["data"]] == [
        ("alice", False), ("bob", True), ("alice", False), ("bob", True), ("alice", False)]
    assert [e["id"] for e in bob["data"]] == [None, b1, None, b2, None]
    assert [e["name"] for e in bob["data"]][:2] == [None, "bob 4"] and bob["ahead"] == 1
    assert queue(api, "alice")["ahead"] == 0

    assert api.dispatch() == [a1, b1]  # the dispatcher takes them in the order the queue showed
    start_running(api.state.redis, a1, fraction=0.25)
    with api.session() as s:
        sync_active(s, api.settings, api.state.redis)
    q = queue(api, "root")
    assert [e["id"] for e in q["data"]] == fair  # running first, then the one in the broker, then waiting
    assert [(e["status"], e["in_broker"]) for e in q["data"]] == [
        ("running", False), ("queued", True), ("queued", False), ("queued", False), ("queued", False)]
    first = q["data"][0]
    assert first["fraction"] == 0.25 and first["started"] is not None and first["solver_mode"] == "auto"
    assert first["route"] is None  # the worker's progress names no route yet
    assert (q["running"], q["queued"]) == (1, 4) and queue(api, "bob")["ahead"] == 1

    short = queue(api, "root", limit=2)
    assert [e["id"] for e in short["data"]] == [a1, b1] and short["count"] == 5


def test_queue_refuses_a_bad_limit_and_no_token(api_sqlite: Api) -> None:
    for bad, allowed in ((0, ">= 1"), (1001, "<= 1000")):
        r = api_sqlite.req("GET", "/queue", params={"limit": bad})
        assert r.status_code == 422
        (item,) = r.json()["detail"]
        assert (item["field"], item["value"], item["allowed"]) == ("limit", str(bad), allowed)
    r = api_sqlite.req("GET", "/queue", params={"limit": "many"})
    assert r.status_code == 422 and r.json()["detail"][0]["field"] == "limit"
    assert api_sqlite.req("GET", "/queue", None).status_code == 401


def test_metrics_count_requests_by_route_and_report_jobs_and_queue(api: Api) -> None:
    ids = [api.submit(bulk(seed=s, name=f"secret-name-{s}"))["id"] for s in (1, 2, 3)]
    api.dispatch()
    for _ in range(3):
        assert api.req("GET", f"/jobs/{ids[0]}").status_code == 200
    assert api.req("GET", "/jobs/nope").status_code == 404
    assert api.client.get("/no/such/file").status_code == 404
    r = api.client.get("/metrics")  # no token needed: counts only (docs/operations.md)
    # the text exposition format (prometheus_client names its version in the content type)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/plain; version=")
    got = samples(r.text)

    def req(method: str, route: str, status: int) -> float:
        return got.get(("nacrelab_http_requests_total",
                        (("method", method), ("route", route), ("status", str(status)))), 0.0)

    assert req("POST", "/api/v1/jobs", 202) == 3
    assert req("GET", "/api/v1/jobs/{job_id}", 200) == 3 and req("GET", "/api/v1/jobs/{job_id}", 404) == 1
    assert req("GET", "other", 404) == 1  # no path of its own: bounded labels
    assert got[("nacrelab_http_request_duration_seconds_count",
                (("method", "GET"), ("route", "/api/v1/jobs/{job_id}")))] == 4
    assert got[("nacrelab_jobs", (("state", "queued"),))] == 3
    assert got[("nacrelab_jobs", (("state", "succeeded"),))] == 0
    assert got[("nacrelab_queue_length", ())] == 3 and got[("nacrelab_queue_in_broker", ())] == 2
    assert got[("nacrelab_workers_alive", ())] == 0
    assert got[("nacrelab_metrics_scrape_error", (("source", "registry"),))] == 0
    for private in ("alice", "secret-name", *ids):  # no user, job name or id in any series
        assert private not in r.text
    assert "_created" not in r.text


def test_a_real_worker_is_counted_while_it_runs(tmp_path: Path, flushed_redis) -> None:  # noqa: ANN001
    """The worker's presence key (worker.presence) appears when it starts and goes when it stops."""
    api = Api(make_settings(tmp_path))
    worker = None
    try:
        env = service_env(api.settings.data, REDIS_URL, NACRELAB_WORKER_BEAT_S="1")
        worker = start_worker(env, tmp_path / "worker.log", name="presence")
        assert wait_for(lambda: queue(api)["workers"] == 1, 20, 0.2, "the worker counted")
        (key,) = flushed_redis.keys(f"{WORKER_PREFIX}*")
        assert "presence-" in key and 0 < flushed_redis.pttl(key) <= 3000  # three beats of 1 s
        time.sleep(2.5)  # past the first expiry: the beat keeps it alive
        assert queue(api)["workers"] == 1
        assert samples(api.client.get("/metrics").text)[("nacrelab_workers_alive", ())] == 1
        worker.stop()  # SIGTERM: the worker deletes its key as it stops
        worker = None
        assert wait_for(lambda: queue(api)["workers"] == 0, 30, 0.2, "the stopped worker not counted")
        assert flushed_redis.keys(f"{WORKER_PREFIX}*") == []
    finally:
        if worker is not None:
            worker.stop()
        api.close()
