"""Who the token belongs to (the dashboard's sign-in check)."""

from __future__ import annotations

from fastapi import APIRouter

from backend.api.deps import CurrentUser, SessionDep, SettingsDep
from backend.api.responses import errors
from backend.quota import usage_of
from backend.schemas import StoragePublic, UserPublic
from backend.services import limits_for

router = APIRouter(tags=["users"])


@router.get("/me", response_model=UserPublic, operation_id="get_me", responses=errors(401))
def read_me(session: SessionDep, user: CurrentUser, settings: SettingsDep) -> UserPublic:
    """The token's user, the limits that apply to them, and their stored results against their disk
    quota (`storage`: used, reserved by unfinished jobs, quota, free, the retention in days; docs/operations.md)."""
    lim = limits_for(user, settings)
    usage = usage_of(session, settings, user)
    return UserPublic(name=user.name, is_admin=user.is_admin, limits={
        "max_queued_jobs": lim.max_queued_jobs, "max_particles": lim.max_particles,
        "max_sweep_size": lim.max_sweep_size, "max_wall_time_s": lim.max_wall_time_s,
        "max_body_bytes": settings.max_body_bytes},
        storage=StoragePublic(used_bytes=usage.used_bytes, quota_bytes=usage.quota_bytes,
                              free_bytes=usage.free_bytes, reserved_bytes=usage.reserved_bytes,
                              unfinished_jobs=usage.unfinished_jobs, stored_jobs=usage.stored_jobs,
                              pinned_jobs=usage.pinned_jobs,
                              retention_days=settings.result_retention_days))
