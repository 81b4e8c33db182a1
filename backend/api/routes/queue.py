"""The queue: unfinished jobs in the order they will run, and the live workers."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query

from backend.api.deps import CurrentUser, RedisDep, SessionDep
from backend.api.responses import errors
from backend.queue import MAX_LIMIT, queue_for
from backend.schemas import QueuePublic

router = APIRouter(tags=["queue"])


@router.get("/queue", response_model=QueuePublic, operation_id="get_queue", responses=errors(401, 422))
def read_queue(user: CurrentUser, session: SessionDep, r: RedisDep,
               limit: Annotated[int, Query(ge=1, le=MAX_LIMIT, description="entries listed")] = 200
               ) -> QueuePublic:
    """Running jobs, then queued ones in the dispatcher's order, with positions; how many jobs are ahead
    of your first queued one; the live workers. Other users' jobs show their owner only."""
    return queue_for(session, r, user, limit)
