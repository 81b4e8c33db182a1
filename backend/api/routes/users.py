"""Who the token belongs to (the dashboard's sign-in check)."""

from __future__ import annotations

from fastapi import APIRouter

from backend.api.deps import CurrentUser, SettingsDep
from backend.api.responses import errors
from backend.schemas import UserPublic
from backend.services import limits_for

router = APIRouter(tags=["users"])


@router.get("/me", response_model=UserPublic, operation_id="get_me", responses=errors(401))
def read_me(user: CurrentUser, settings: SettingsDep) -> UserPublic:
    """The token's user and the limits that apply to them."""
    lim = limits_for(user, settings)
    return UserPublic(name=user.name, is_admin=user.is_admin, limits={
        "max_queued_jobs": lim.max_queued_jobs, "max_particles": lim.max_particles,
        "max_sweep_size": lim.max_sweep_size, "max_wall_time_s": lim.max_wall_time_s,
        "max_body_bytes": settings.max_body_bytes})
