"""Re-checking a job's stored result against the hash recorded when it was written."""

from __future__ import annotations

from fastapi import APIRouter

from backend.api.deps import CurrentUser, SessionDep, SettingsDep, visible_job
from backend.api.responses import errors
from backend.integrity import DAMAGED, NO_RESULT, check
from backend.schemas import ResultVerification

router = APIRouter(tags=["jobs"])


@router.get("/jobs/{job_id}/verify", response_model=ResultVerification, operation_id="verify_result",
            responses=errors(401, 404, 422))
def verify_result(job_id: str, user: CurrentUser, session: SessionDep, settings: SettingsDep) -> ResultVerification:
    """Re-hash the job's result file (SHA-256) and compare it with the hash its worker recorded:
    `ok`, `mismatch`, `missing`, `unrecorded` (an older result) or `no_result` (not succeeded)."""
    c = check(settings, visible_job(session, user, job_id))
    return ResultVerification(id=c.job_id, status=c.status, ok=c.status not in DAMAGED and c.status != NO_RESULT,
                              recorded=c.recorded, actual=c.actual)
