"""Prometheus metrics at `GET /metrics` (text exposition format, prometheus_client; at the root).

Counted by the API process as requests pass (a middleware):

- `nacrelab_http_requests_total{method, route, status}` and
  `nacrelab_http_request_duration_seconds{method, route}` (histogram): `route` is the route's
  template (`/api/v1/jobs/{job_id}`), never a path with an id in it; anything that matched no API
  route (the dashboard's files, a 404) is `other`. Bounded labels, no user data.

Read from the registry and Redis at each scrape (a collector, so every API process reports the
same numbers, and a restart loses nothing):

- `nacrelab_jobs{state}`: jobs in each state (queued, running, succeeded, failed, cancelled).
- `nacrelab_queue_length`: queued jobs, of which `nacrelab_queue_in_broker` are sent to the workers.
- `nacrelab_workers_alive`: workers whose presence key is live (`backend.queue.live_workers`).
- `nacrelab_metrics_scrape_error{source}`: 1 when the registry or Redis could not be read (their
  metrics are then left out rather than reported as zero).

The registry is the app's own (`CollectorRegistry`), not the process-global one, so two apps in one
process (the tests) never clash.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator
from typing import Any

from prometheus_client import (
    CONTENT_TYPE_LATEST,
    CollectorRegistry,
    Counter,
    Histogram,
    disable_created_metrics,
    generate_latest,
)
from prometheus_client.core import GaugeMetricFamily
from prometheus_client.registry import Collector
from sqlalchemy import func, select
from starlette.responses import Response
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from backend.core.config import API_PREFIX
from backend.models import Job
from backend.queue import counts, live_workers
from backend.state import AppState
from contract.states import STATUSES

log = logging.getLogger("nacrelab.api")
disable_created_metrics()  # no `*_created` series: a timestamp per label set that no dashboard reads
#: Request latency buckets [s]: a listing answers in milliseconds, a CSV or plot of a big result in seconds.
METHODS = frozenset({"GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS"})
LATENCY_BUCKETS = (0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0)


class ServiceCollector(Collector):
    """Job, queue and worker gauges, read at scrape time."""

    NAMES = (("nacrelab_jobs", ["state"]), ("nacrelab_queue_length", None), ("nacrelab_queue_in_broker", None),
             ("nacrelab_workers_alive", None), ("nacrelab_metrics_scrape_error", ["source"]))

    def __init__(self, state: AppState) -> None:
        self.state = state

    def describe(self) -> Iterator[Any]:
        """The families without values: registering the collector reads neither registry nor Redis."""
        for name, labels in self.NAMES:
            yield GaugeMetricFamily(name, name, labels=labels)

    def collect(self) -> Iterator[Any]:
        errors = GaugeMetricFamily("nacrelab_metrics_scrape_error", "1: this source could not be read",
                                   labels=["source"])
        try:
            with self.state.db.session() as s:
                by_state = dict(s.execute(select(Job.status, func.count()).group_by(Job.status)).all())
                n = counts(s)
            jobs = GaugeMetricFamily("nacrelab_jobs", "jobs in the registry by state", labels=["state"])
            for state in STATUSES:
                jobs.add_metric([state], int(by_state.get(state, 0)))
            yield jobs
            yield GaugeMetricFamily("nacrelab_queue_length", "queued jobs (registry and broker)", value=n["queued"])
            yield GaugeMetricFamily("nacrelab_queue_in_broker", "queued jobs already sent to the workers' queue",
                                    value=n["in_broker"])
            errors.add_metric(["registry"], 0)
        except Exception as exc:  # a scrape must answer even with the registry down
            log.warning("metrics: registry unreadable: %s", exc)
            errors.add_metric(["registry"], 1)
        workers = live_workers(self.state.redis)
        if workers is not None:
            yield GaugeMetricFamily("nacrelab_workers_alive", "workers with a live presence key", value=len(workers))
        errors.add_metric(["redis"], 0 if workers is not None else 1)
        yield errors


class Metrics:
    """The app's metric registry and its request metrics."""

    def __init__(self, state: AppState) -> None:
        self.registry = CollectorRegistry(auto_describe=True)
        self.requests = Counter("nacrelab_http_requests", "HTTP requests answered",
                                ["method", "route", "status"], registry=self.registry)
        self.latency = Histogram("nacrelab_http_request_duration_seconds", "time to answer an HTTP request",
                                 ["method", "route"], buckets=LATENCY_BUCKETS, registry=self.registry)
        self.registry.register(ServiceCollector(state))

    def response(self) -> Response:
        return Response(generate_latest(self.registry), media_type=CONTENT_TYPE_LATEST)


def route_label(scope: Scope) -> str:
    """The matched route's template; a route of an included router holds it without the router's
    prefix, which the request's own path then supplies (`/jobs/{job_id}` under `/api/v1`)."""
    route = scope.get("route")
    path = getattr(route, "path", None)
    if not isinstance(path, str) or not getattr(route, "methods", None):
        return "other"
    if scope.get("path", "").startswith(API_PREFIX + "/") and not path.startswith(API_PREFIX + "/"):
        path = API_PREFIX + path
    return path


class MetricsMiddleware:
    """Counts and times every HTTP request, by route template and status."""

    def __init__(self, app: ASGIApp, metrics: Metrics) -> None:
        self.app, self.metrics = app, metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        t0 = time.perf_counter()
        status = [500]

        async def send_and_note(message: Message) -> None:
            if message["type"] == "http.response.start":
                status[0] = int(message["status"])
            await send(message)

        try:
            await self.app(scope, receive, send_and_note)
        finally:
            route, method = route_label(scope), scope.get("method", "")
            method = method if method in METHODS else "other"  # a fuzzer's methods do not make new series
            self.metrics.requests.labels(method, route, str(status[0])).inc()
            self.metrics.latency.labels(method, route).observe(time.perf_counter() - t0)
