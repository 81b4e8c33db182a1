"""Builds the app; nothing else lives here (`uvicorn backend.main:app`, or `create_app(settings)`)."""

from __future__ import annotations

import logging
import sys
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

import plotly
from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from fastapi.responses import FileResponse, Response
from fastapi.staticfiles import StaticFiles
from prometheus_client import CONTENT_TYPE_LATEST

from backend import api_docs
from backend.api.responses import content
from backend.api.routes import analytic, health, integrity, jobs, live, queue, studies, users, worker
from backend.broker import make_celery, make_redis
from backend.core.config import API_PREFIX, Settings, get_settings, settings_error_lines
from backend.db import Database
from backend.errors import BodyLimitMiddleware, install_exception_handlers
from backend.log_redaction import install as mask_secrets_in_logs
from backend.metrics import Metrics, MetricsMiddleware
from backend.retention import Sweeper
from backend.scheduler import Scheduler
from backend.security_headers import SecurityHeadersMiddleware
from backend.state import AppState
from contract.worker_api import PREFIX as WORKER_PREFIX
from engine import ENGINE_VERSION
from engine.spec import Spec, SpecError, StudySpec

log = logging.getLogger("nacrelab.api")
PLOTLY_JS = Path(plotly.__file__).resolve().parent / "package_data" / "plotly.min.js"


class _Frontend(StaticFiles):
    """The dashboard's static files; the package's Python files are not served."""

    async def get_response(self, path: str, scope):  # noqa: ANN001, ANN201
        if path.endswith((".py", ".pyc")) or "__pycache__" in path:
            from starlette.exceptions import HTTPException

            raise HTTPException(404)
        return await super().get_response(path, scope)


def _openapi(app: FastAPI) -> dict[str, Any]:
    if app.openapi_schema:
        return app.openapi_schema
    schema = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
    components = schema.setdefault("components", {}).setdefault("schemas", {})
    for model in (Spec, StudySpec):
        s = model.model_json_schema(ref_template="#/components/schemas/{model}")
        for name, sub in s.pop("$defs", {}).items():
            components.setdefault(name, sub)
        components[model.__name__] = s
    for ops in schema.get("paths", {}).values():  # a body given by $ref (Spec, StudySpec) is only that
        for op in ops.values():
            content = (op.get("requestBody") or {}).get("content", {}).get("application/json", {})
            if "$ref" in content.get("schema", {}):
                content["schema"] = {"$ref": content["schema"]["$ref"]}
    app.openapi_schema = schema
    return schema


def create_app(settings: Settings | None = None) -> FastAPI:
    mask_secrets_in_logs()  # before anything logs: tokens, Authorization headers, URL passwords
    settings = settings or get_settings()
    db = Database(settings)
    state = AppState(settings=settings, db=db, redis=make_redis(settings), celery=make_celery(settings))

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        db.migrate()
        scheduler = Scheduler(settings, db, state.redis, state.celery)
        sweeper = Sweeper(settings, db)  # retention and the quota's measurements (backend.retention)
        if settings.scheduler_enabled:
            scheduler.start()
            sweeper.start()
        app.state.scheduler = scheduler
        app.state.sweeper = sweeper
        try:
            yield
        finally:
            sweeper.stop()
            scheduler.stop()
            db.dispose()

    app = FastAPI(title="NacreLab", version=ENGINE_VERSION, lifespan=lifespan, docs_url=None, redoc_url=None,
                  description="DEM simulation of nacre-like composites as a lab service. Authenticate with "
                              "`Authorization: Bearer <token>` (`nacrelab user add NAME` prints one).")
    app.state.nacrelab = state
    install_exception_handlers(app, SpecError)
    metrics = Metrics(state)
    app.state.metrics = metrics
    # the worker endpoints stream their uploads to disk under `max_upload_bytes` (backend.uploads)
    app.add_middleware(BodyLimitMiddleware, max_bytes=settings.max_body_bytes, exempt_puts_under=WORKER_PREFIX + "/")
    app.add_middleware(MetricsMiddleware, metrics=metrics)  # outside the body limit: a 413 is counted
    app.add_middleware(SecurityHeadersMiddleware)  # added last: outermost, so on a 413 too
    for module in (jobs, live, studies, analytic, users, health, queue, integrity, worker):
        app.include_router(module.router, prefix=API_PREFIX)
    app.add_api_route("/healthz", health.health, methods=["GET"], include_in_schema=False)
    # Prometheus text at the root (DESIGN.md): counts and timings only, no job names or user data
    app.add_api_route("/metrics", metrics.response, methods=["GET"], operation_id="get_metrics", tags=["health"],
                      summary="Prometheus metrics (text)", response_class=Response,
                      responses=content(CONTENT_TYPE_LATEST.split(";")[0], "Prometheus text format"))

    @app.get("/static/plotly.min.js", include_in_schema=False)
    def plotly_js() -> FileResponse:
        return FileResponse(PLOTLY_JS, media_type="application/javascript")

    api_docs.install(app)  # /docs and /redoc from installed assets (no CDN)
    if (settings.frontend_dir / "index.html").is_file():
        app.mount("/", _Frontend(directory=settings.frontend_dir, html=True), name="frontend")
    app.openapi = lambda: _openapi(app)  # type: ignore[method-assign]
    return app


_app: FastAPI | None = None


def __getattr__(name: str) -> Any:
    """`backend.main:app`, built on first access (importing this module has no side effects)."""
    global _app
    if name == "app":
        if _app is None:
            try:
                _app = create_app()
            except ValueError as exc:  # pydantic's ValidationError: a bad NACRELAB_* setting
                lines = settings_error_lines(exc)
                if lines is None:
                    raise
                # `uvicorn backend.main:app` would print a traceback: one line per setting, exit 2
                print("\n".join(f"nacrelab api: {line}" for line in lines), file=sys.stderr)
                raise SystemExit(2) from None
        return _app
    raise AttributeError(name)
