"""The worker endpoints (`contract.worker_api`): a remote worker's access to a job's files.

A worker token only (`CurrentWorker`); a user's token gets 403. They are the internal boundary
(like the Redis keys), described in `contract.worker_api` and docs/CONTRACTS-internal.md, not part of
the public OpenAPI document. Every file lands where a worker
sharing the data directory would have written it (`contract.jobfiles.JobFiles`), so the registry's
sync, the reaper, the result downloads and `nacrelab verify` treat the job exactly as any other.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, HTTPException, Path, Request, status
from fastapi.responses import FileResponse
from sqlalchemy.orm import Session

from backend.api.deps import JOB_NOT_FOUND, CurrentWorker, SessionDep, SettingsDep
from backend.core.config import API_PREFIX, Settings
from backend.errors import input_error
from backend.models import Job
from backend.uploads import UploadRefused, receive_verified
from contract.integrity import file_sha256
from contract.jobfiles import JobFiles, bump_deliveries, read_outcome, read_spec, write_outcome
from contract.progress import append_trace_lines
from contract.states import SUCCEEDED, TERMINAL
from contract.worker_api import PREFIX, SHA256_HEADER, TRACE_BATCH_LINES

assert PREFIX == f"{API_PREFIX}/worker"  # the contract's path is the one this router serves

router = APIRouter(prefix="/worker", tags=["worker"], include_in_schema=False)
JobId = Annotated[str, Path(max_length=64, description="job id (32 hex digits)")]


def _files(session: SessionDep, settings: Settings, job_id: str) -> JobFiles:
    """The files of a job in the registry (404 otherwise), built from the registry's id."""
    job = session.get(Job, job_id)
    if job is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, JOB_NOT_FOUND)
    return settings.files(job.id)


def _unfinished(files: JobFiles, job_id: str, what: str) -> None:
    outcome = read_outcome(files.outcome)
    if outcome is not None:
        raise HTTPException(status.HTTP_409_CONFLICT, f"job {job_id} already ended ({outcome['status']}): "
                                                      f"its {what} is not replaced")


@router.get("/jobs/{job_id}/spec", operation_id="worker_get_spec",
            summary="A job's spec (worker token)")
def get_spec(session: SessionDep, settings: SettingsDep, worker: CurrentWorker, job_id: JobId) -> Any:
    files = _files(session, settings, job_id)
    try:
        return read_spec(files.spec)
    except FileNotFoundError:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"job {job_id} has no spec file in the data directory") from None


@router.get("/jobs/{job_id}/outcome", operation_id="worker_get_outcome",
            summary="A job's outcome, or null while it has none (worker token)")
def get_outcome(session: SessionDep, settings: SettingsDep, worker: CurrentWorker, job_id: JobId) -> dict[str, Any]:
    return {"outcome": read_outcome(_files(session, settings, job_id).outcome)}


@router.post("/jobs/{job_id}/outcome", operation_id="worker_post_outcome",
             summary="Write a job's terminal outcome (worker token); answers the outcome that stands")
def post_outcome(session: SessionDep, settings: SettingsDep, worker: CurrentWorker, job_id: JobId,
                 outcome: Annotated[dict[str, Any], Body()]) -> dict[str, Any]:
    """The first outcome written stands (`contract.jobfiles.write_outcome`): `written` says whether it
    is this one. A `succeeded` outcome needs the result uploaded first, with the `result_sha256` the
    outcome records."""
    files = _files(session, settings, job_id)
    fields = dict(outcome)
    st = fields.pop("status", None)
    if st not in TERMINAL:
        raise input_error("status", st, f"one of {', '.join(TERMINAL)}", f"status {st!r} is not a terminal state")
    attempt = fields.pop("attempt", 1)
    if isinstance(attempt, bool) or not isinstance(attempt, int) or attempt < 1:
        raise input_error("attempt", attempt, "an integer >= 1", f"attempt {attempt!r} is not a positive integer")
    summary, error = fields.pop("summary", None), fields.pop("error", None)
    fields.pop("finished", None)  # the API's clock decides
    if summary is not None and not isinstance(summary, dict):
        raise input_error("summary", type(summary).__name__, "an object or null", "summary is not an object")
    if st == SUCCEEDED:
        claimed = fields.get("result_sha256")
        try:
            stored = file_sha256(files.result)
        except FileNotFoundError:
            raise HTTPException(status.HTTP_409_CONFLICT, f"job {job_id}: a succeeded outcome needs its result "
                                "uploaded first (PUT .../result)") from None
        if claimed != stored:
            raise HTTPException(status.HTTP_409_CONFLICT, f"result_sha256: {claimed!r} is not the SHA-256 of the "
                                f"stored result ({stored}); outcome not written")
    written = write_outcome(files.outcome, st, summary=summary, error=None if error is None else str(error),
                            attempt=attempt, **fields)
    if written is not None:
        return {"outcome": written, "written": True}
    theirs = read_outcome(files.outcome) or {"status": "duplicate"}
    if theirs["status"] != SUCCEEDED and st == SUCCEEDED:
        files.result.unlink(missing_ok=True)  # a result exists only beside a succeeded outcome
    return {"outcome": theirs, "written": False}


@router.post("/jobs/{job_id}/deliveries", operation_id="worker_count_delivery",
             summary="Count one more start of the job (worker token)")
def count_delivery(session: SessionDep, settings: SettingsDep, worker: CurrentWorker, job_id: JobId
                   ) -> dict[str, int]:
    return {"deliveries": bump_deliveries(_files(session, settings, job_id).deliveries)}


@router.post("/jobs/{job_id}/trace", operation_id="worker_append_trace",
             summary="Append progress trace lines (worker token)")
def append_trace(session: SessionDep, settings: SettingsDep, worker: CurrentWorker, job_id: JobId,
                 lines: Annotated[list[str], Body(embed=True, max_length=TRACE_BATCH_LINES)]) -> dict[str, int]:
    """The live curve of a remote worker's job (`GET /jobs/{id}/live` reads the same trace file)."""
    files = _files(session, settings, job_id)
    files.dir.mkdir(parents=True, exist_ok=True)
    return {"appended": append_trace_lines(files.trace, lines)}


@router.get("/jobs/{job_id}/checkpoint", response_class=FileResponse, operation_id="worker_get_checkpoint",
            summary="The job's last checkpoint (worker token); 404 when there is none")
def get_checkpoint(session: SessionDep, settings: SettingsDep, worker: CurrentWorker, job_id: JobId) -> FileResponse:
    path = _files(session, settings, job_id).checkpoint
    if not path.is_file():
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"job {job_id} has no checkpoint")
    return FileResponse(path, media_type="application/x-hdf5", headers={SHA256_HEADER: file_sha256(path)})


@router.put("/jobs/{job_id}/checkpoint", operation_id="worker_put_checkpoint",
            summary="Replace the job's checkpoint (worker token; verified by SHA-256)")
async def put_checkpoint(request: Request, session: SessionDep, settings: SettingsDep, worker: CurrentWorker,
                         job_id: JobId) -> dict[str, Any]:
    return await _store_upload(request, session, settings, job_id, "checkpoint")


@router.delete("/jobs/{job_id}/checkpoint", operation_id="worker_delete_checkpoint",
               summary="Remove the job's checkpoint (worker token)")
def delete_checkpoint(session: SessionDep, settings: SettingsDep, worker: CurrentWorker, job_id: JobId
                      ) -> dict[str, bool]:
    path = _files(session, settings, job_id).checkpoint
    existed = path.is_file()
    path.unlink(missing_ok=True)
    return {"deleted": existed}


@router.put("/jobs/{job_id}/result", operation_id="worker_put_result",
            summary="Store the job's result file (worker token; verified by SHA-256)")
async def put_result(request: Request, session: SessionDep, settings: SettingsDep, worker: CurrentWorker,
                     job_id: JobId) -> dict[str, Any]:
    return await _store_upload(request, session, settings, job_id, "result")


#: What a worker may upload: the name in the path and in the answer, and the file of `JobFiles` it replaces.
UPLOADS = ("checkpoint", "result")


async def _store_upload(request: Request, session: Session, settings: Settings, job_id: str,
                        what: str) -> dict[str, Any]:
    """Store the request's body as the job's `what` (an UPLOADS name): 404 for a job not in the
    registry, 409 once the job has an outcome (nothing stored is replaced), the refusals of
    `backend.uploads.receive_verified` (hash mismatch, not HDF5, too large) with their own status."""
    assert what in UPLOADS, what
    files = _files(session, settings, job_id)
    _unfinished(files, job_id, what)
    try:
        sha = await receive_verified(request, getattr(files, what), what, settings.max_upload_bytes)
    except UploadRefused as exc:
        raise HTTPException(exc.status, str(exc)) from None
    return {"stored": what, "sha256": sha}
