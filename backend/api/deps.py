"""Dependencies of the routes (aliases in the fastapi template's style)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Any

import redis
from fastapi import Depends, HTTPException, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy import Select
from sqlalchemy.orm import InstrumentedAttribute, Session

from backend import worker_tokens
from backend.accounts import touch_last_used
from backend.core.config import Settings
from backend.crud import INVALID_TOKEN, check_token
from backend.integrity import DamagedResult, served_result
from backend.models import Job, Study, User, WorkerToken
from backend.state import AppState
from contract.worker_api import PREFIX as WORKER_PREFIX

_bearer = HTTPBearer(auto_error=False, description="API token printed by `nacrelab user add NAME`")

NOT_AUTHENTICATED = "Not authenticated"
JOB_NOT_FOUND = "Job not found"
STUDY_NOT_FOUND = "Study not found"
WORKER_TOKEN_ON_USER_ENDPOINT = (f"A worker token is accepted on the worker endpoints ({WORKER_PREFIX}/...) only; "
                                 "use a user token (nacrelab user add NAME) here")
USER_TOKEN_ON_WORKER_ENDPOINT = ("The worker endpoints accept a worker token only, not a user's token; "
                                 "create one with `nacrelab worker-token add NAME`")


def get_state(request: Request) -> AppState:
    return request.app.state.nacrelab


StateDep = Annotated[AppState, Depends(get_state)]


def get_settings(state: StateDep) -> Settings:
    return state.settings


def get_redis(state: StateDep) -> redis.Redis:
    return state.redis


def get_session(state: StateDep) -> Iterator[Session]:
    with state.db.session() as session:
        yield session


SettingsDep = Annotated[Settings, Depends(get_settings)]
RedisDep = Annotated[redis.Redis, Depends(get_redis)]
SessionDep = Annotated[Session, Depends(get_session)]


def get_current_user(session: SessionDep,
                     credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]) -> User:
    if credentials is None or not credentials.credentials:
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, NOT_AUTHENTICATED,
                            headers={"WWW-Authenticate": "Bearer"})
    user, refused = check_token(session, credentials.credentials)
    if user is None and refused == INVALID_TOKEN and worker_tokens.check(session, credentials.credentials):
        raise HTTPException(status.HTTP_403_FORBIDDEN, WORKER_TOKEN_ON_USER_ENDPOINT)
    if user is None:  # unknown, expired, or its user disabled: the detail says which
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, refused,
                            headers={"WWW-Authenticate": "Bearer"})
    touch_last_used(session, user)
    return user


CurrentUser = Annotated[User, Depends(get_current_user)]


def get_current_worker(session: SessionDep,
                       credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]) -> WorkerToken:
    """The worker token of the request (the worker endpoints): 401 without a valid one (unknown,
    expired or disabled: the detail says which), 403 for a user's token (valid, but not for these
    endpoints)."""
    if credentials is None or not credentials.credentials:
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, NOT_AUTHENTICATED, headers={"WWW-Authenticate": "Bearer"})
    row = worker_tokens.check(session, credentials.credentials)
    if row is None:
        if check_token(session, credentials.credentials)[0] is not None:
            raise HTTPException(status.HTTP_403_FORBIDDEN, USER_TOKEN_ON_WORKER_ENDPOINT)
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, INVALID_TOKEN, headers={"WWW-Authenticate": "Bearer"})
    refused = worker_tokens.refusal(row)
    if refused is not None:  # expired or disabled: the detail names the token, why, and what to do
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, refused, headers={"WWW-Authenticate": "Bearer"})
    worker_tokens.touch(session, row)
    return row


CurrentWorker = Annotated[WorkerToken, Depends(get_current_worker)]


def visible_job(session: Session, user: User, job_id: str) -> Job:
    """The job if it exists and the user may see it; 404 either way otherwise (no existence leak)."""
    job = session.get(Job, job_id) if len(job_id) <= 64 else None
    if job is None or (job.owner_id != user.id and not user.is_admin):
        raise HTTPException(status.HTTP_404_NOT_FOUND, JOB_NOT_FOUND)
    return job


def visible_study(session: Session, user: User, study_id: str) -> Study:
    study = session.get(Study, study_id) if len(study_id) <= 64 else None
    if study is None or (study.owner_id != user.id and not user.is_admin):
        raise HTTPException(status.HTTP_404_NOT_FOUND, STUDY_NOT_FOUND)
    return study


def owned(stmt: Select[Any], user: User, column: InstrumentedAttribute[int]) -> Select[Any]:
    """Restrict a select to the user's rows unless the user is an admin."""
    return stmt if user.is_admin else stmt.where(column == user.id)


def served_result_or_409(settings: Settings, job: Job) -> Path | None:
    """`backend.integrity.served_result`, a damaged result answered as a 409 whose `detail` names the
    job, the recorded and actual hash prefixes and what to do (DamagedResult.as_json).

    409 Conflict rather than 422: the request is well-formed and names a job that exists (422 in this
    API means "your input is invalid": a client would fix its request), while the conflict is between
    the server's stored file and its own record of it: repeating the request cannot succeed until the
    state is resolved (restore the file, or purge and re-run), which is what 409 says. Not a 5xx: the
    server works and has diagnosed the fault; not a 404: the job does have a (damaged) result."""
    try:
        return served_result(settings, job)
    except DamagedResult as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, exc.as_json()) from None
