from __future__ import annotations

from fastapi import APIRouter, Response, status

from backend.api.deps import StateDep
from backend.schemas import Health
from engine import ENGINE_VERSION

router = APIRouter(tags=["health"])


def health(state: StateDep, response: Response) -> Health:
    """Registry and Redis reachability; 503 when either is down."""
    db = rd = "ok"
    try:
        state.db.ping()
    except Exception as exc:  # any driver error means "down"
        db = f"error: {type(exc).__name__}"
    try:
        state.redis.ping()
    except Exception as exc:
        rd = f"error: {type(exc).__name__}"
    ok = db == "ok" and rd == "ok"
    if not ok:
        response.status_code = status.HTTP_503_SERVICE_UNAVAILABLE
    return Health(status="ok" if ok else "degraded", db=db, redis=rd, engine_version=ENGINE_VERSION)


router.add_api_route("/healthz", health, methods=["GET"], response_model=Health, operation_id="health",
                     responses={503: {"model": Health, "description": "database or Redis down"}})
