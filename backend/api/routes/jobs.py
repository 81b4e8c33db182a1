"""Jobs: submit, list, read, cancel, download, export, plot."""

from __future__ import annotations

from pathlib import Path as PathLib
from typing import Annotated, Any, Literal

import redis
from fastapi import APIRouter, Body, HTTPException, Path, Query, Request, Response, status
from fastapi.responses import FileResponse
from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from backend.api.deps import (
    CurrentUser,
    RedisDep,
    SessionDep,
    SettingsDep,
    owned,
    served_result_or_409,
    visible_job,
)
from backend.api.responses import content, errors
from backend.compression import json_response
from backend.core.config import API_PREFIX, Settings
from backend.models import Job, StudyPoint, User
from backend.plots import JOB_PLOTS, job_figure
from backend.purge import NotFinished, purge_result
from backend.results import PARTICLE_STATES, curves_csv, particle_state, read_summary_attr
from backend.schemas import (
    JobDetail,
    JobPublic,
    JobsPublic,
    JobSubmitted,
    ParticleStateData,
    PlotlyFigure,
    ResultSummary,
    job_public,
)
from backend.services import submit_job
from backend.sync import cancel, sync_job
from backend.timeutil import aware
from contract.redis_schema import decode_progress, progress_key
from contract.states import ACTIVE, STATUSES, SUCCEEDED

router = APIRouter(prefix="/jobs", tags=["jobs"])

SPEC_BODY = {"requestBody": {"required": True, "description": "a spec (DESIGN.md; SI units)",
                             "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Spec"}}}}}
ERRORS = errors(401, 404, 422)  # a route with a path parameter: 422 for a bad one
RESULT_ERRORS = errors(401, 404, 409, 422)  # a route that serves the result file: 409 if it is damaged
INPUT_ERRORS = errors(422, 413)
RESULT_NOT_AVAILABLE = "Result not available"
JobId = Annotated[str, Path(max_length=64, description="job id (32 hex digits)")]
PlotName = Literal["stress_strain", "broken_bonds", "broken_bonds_map"]
assert set(PlotName.__args__) == set(JOB_PLOTS)  # type: ignore[attr-defined]


def live_progress(r: redis.Redis, job: Job) -> dict[str, Any] | None:
    if job.status not in ACTIVE:
        return None
    try:
        raw = r.hgetall(progress_key(job.id))
    except redis.RedisError:
        return None
    return decode_progress(raw) if raw else None


@router.post("", status_code=status.HTTP_202_ACCEPTED, response_model=JobSubmitted, operation_id="submit_job",
             openapi_extra=SPEC_BODY, responses=errors(401, 409, 413, 422, 429))
def submit(session: SessionDep, settings: SettingsDep, user: CurrentUser,
           spec: Annotated[dict[str, Any], Body(description="a spec (DESIGN.md)")]) -> JobSubmitted:
    """Submit one spec: 202 with the job's id: a new job, or your identical one (same spec, same
    engine version; `deduplicated: true`) so that nothing is computed twice. Always 202, as the
    contract says: a script that submits the same spec twice gets an accepted job both times.

    409 `quota_exceeded` when your stored results are at or over your disk quota
    (NACRELAB_USER_QUOTA_BYTES, GET /me `storage`): the detail names the quota, the usage and how to
    free space (DELETE /jobs/{id}/result). A deduplicated submission stores nothing and is accepted."""
    job, deduplicated = submit_job(session, settings, user, spec)
    return job_public(job, API_PREFIX, cls=JobSubmitted, deduplicated=deduplicated)


@router.get("", response_model=JobsPublic, operation_id="list_jobs", responses=errors(401, 422))
def list_jobs(session: SessionDep, user: CurrentUser,
              status_: Annotated[Literal[STATUSES] | None, Query(alias="status")] = None,  # type: ignore[valid-type]
              name: Annotated[str | None, Query(max_length=200, description="substring of the name")] = None,
              study: Annotated[str | None, Query(max_length=64, description="jobs of this study")] = None,
              owner: Annotated[str | None, Query(max_length=100, description="owner's name (admins)")] = None,
              limit: Annotated[int, Query(ge=1, le=1000)] = 100,
              offset: Annotated[int, Query(ge=0, le=10**9)] = 0) -> JobsPublic:
    """Your jobs (an admin's: everyone's), newest first, with filters and paging."""
    stmt = owned(select(Job), user, Job.owner_id)
    if status_ is not None:
        stmt = stmt.where(Job.status == status_)
    if name:
        escaped = name.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_")
        stmt = stmt.where(Job.name.ilike(f"%{escaped}%", escape="\\"))
    if study:
        stmt = stmt.where(Job.id.in_(select(StudyPoint.job_id).where(StudyPoint.study_id == study)))
    if owner and user.is_admin:
        stmt = stmt.where(Job.owner_id.in_(select(User.id).where(User.name == owner)))
    count = session.scalar(select(func.count()).select_from(stmt.subquery())) or 0
    jobs = session.scalars(stmt.order_by(Job.created.desc(), Job.id).limit(limit).offset(offset)).all()
    return JobsPublic(data=[job_public(j, API_PREFIX) for j in jobs], count=count)


@router.get("/{job_id}", response_model=JobDetail, operation_id="get_job", responses=ERRORS)
def read_job(session: SessionDep, settings: SettingsDep, r: RedisDep, user: CurrentUser,
             job_id: JobId) -> JobDetail:
    """Status, progress, summary, error, attempts, times and owner of one job."""
    job = visible_job(session, user, job_id)
    sync_job(session, settings, r, job)
    return job_public(job, API_PREFIX, progress=live_progress(r, job), cls=JobDetail)


@router.delete("/{job_id}", response_model=JobPublic, operation_id="cancel_job",
               responses={**errors(401, 404, 409, 422),
                          202: {"model": JobPublic, "description": "running: cancel requested"}})
def cancel_job(session: SessionDep, settings: SettingsDep, r: RedisDep, user: CurrentUser,
               job_id: JobId, response: Response) -> JobPublic:
    """Cancel: a queued job is cancelled at once (200); a running one is asked to stop (202; its worker
    stops at its next progress report and the job ends `cancelled`)."""
    job = visible_job(session, user, job_id)
    sync_job(session, settings, r, job)
    if job.terminal:
        raise HTTPException(status.HTTP_409_CONFLICT, f"Job already {job.status}")
    immediate = cancel(session, settings, r, job)
    if not immediate:
        response.status_code = status.HTTP_202_ACCEPTED
    return job_public(job, API_PREFIX)


def _result_path(session: Session, settings: Settings, r: redis.Redis, user: User, job_id: str
                 ) -> tuple[Job, PathLib]:
    job = visible_job(session, user, job_id)
    sync_job(session, settings, r, job)
    if job.purged is not None:
        when = f"{aware(job.purged):%Y-%m-%d %H:%M} UTC"
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"{RESULT_NOT_AVAILABLE} (purged {when})")
    # the path is built from the registry's id, never from the request; checked against the recorded
    # SHA-256 before anything opens it (backend.integrity.served_result: hashed once per change)
    path = served_result_or_409(settings, job) if job.status == SUCCEEDED else None
    if path is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"{RESULT_NOT_AVAILABLE} (job {job.status})")
    return job, path



@router.delete("/{job_id}/result", response_model=JobPublic, operation_id="purge_result",
               responses=errors(401, 404, 409, 422), summary="Purge the result files, keep the record")
def purge(session: SessionDep, settings: SettingsDep, r: RedisDep, user: CurrentUser, job_id: JobId) -> JobPublic:
    """Remove a finished job's result, checkpoint and trace files (backend.purge, the same code as the
    retention sweep): the record, summary and recorded SHA-256 stay, `purged` gives the time, the
    job's `stored_bytes` no longer count in your quota, and an identical spec submitted again runs
    afresh. A pinned job is purged too (the pin only keeps the retention sweep away). 409 while the
    job is queued or running (cancel it first: DELETE /jobs/{id}). Idempotent."""
    job = visible_job(session, user, job_id)
    sync_job(session, settings, r, job)
    try:
        purge_result(session, settings, job)
    except NotFinished as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, str(exc)) from None
    return job_public(job, API_PREFIX)


def _set_pin(session: Session, settings: Settings, r: redis.Redis, user: User, job_id: str,
             pinned: bool) -> JobPublic:
    job = visible_job(session, user, job_id)
    sync_job(session, settings, r, job)
    # one UPDATE of the column alone: a retention sweep deciding at the same moment sees the pin or not
    session.execute(update(Job).where(Job.id == job.id).values(pinned=pinned)
                    .execution_options(synchronize_session=False))
    session.commit()
    session.refresh(job)
    return job_public(job, API_PREFIX)


@router.put("/{job_id}/pin", response_model=JobPublic, operation_id="pin_job", responses=ERRORS,
            summary="Pin a job: the retention sweep keeps its result")
def pin(session: SessionDep, settings: SettingsDep, r: RedisDep, user: CurrentUser, job_id: JobId) -> JobPublic:
    """Keep this job's result when the retention rule (NACRELAB_RESULT_RETENTION_DAYS) would purge it;
    `pinned` is true in the record. Any job, in any state (a queued job's pin applies once it ends);
    its stored bytes still count in your quota, and DELETE /jobs/{id}/result still purges it.
    Idempotent; the owner or an admin."""
    return _set_pin(session, settings, r, user, job_id, True)


@router.delete("/{job_id}/pin", response_model=JobPublic, operation_id="unpin_job", responses=ERRORS,
               summary="Unpin a job: the retention rule applies to it again")
def unpin(session: SessionDep, settings: SettingsDep, r: RedisDep, user: CurrentUser, job_id: JobId) -> JobPublic:
    """The retention sweep may purge this job's result again (at its next run, if the job ended longer
    ago than the retention). Idempotent; the owner or an admin."""
    return _set_pin(session, settings, r, user, job_id, False)


@router.get("/{job_id}/result.h5", response_class=FileResponse, operation_id="get_result",
            responses={**content("application/x-hdf5", "the HDF5 result file", binary=True), **RESULT_ERRORS},
            summary="The HDF5 result file")
def download_result(session: SessionDep, settings: SettingsDep, r: RedisDep, user: CurrentUser,
                    job_id: JobId) -> FileResponse:
    job, path = _result_path(session, settings, r, user, job_id)
    return FileResponse(path, media_type="application/x-hdf5", filename=f"{job.id}.h5")


@router.get("/{job_id}/curves.csv", response_class=Response, operation_id="get_curves",
            responses={**content("text/csv", "the curves as CSV"), **RESULT_ERRORS},
            summary="Stress-strain and broken-bond curves as CSV")
def download_curves(session: SessionDep, settings: SettingsDep, r: RedisDep, user: CurrentUser,
                    job_id: JobId) -> Response:
    job, path = _result_path(session, settings, r, user, job_id)
    return Response(curves_csv(path), media_type="text/csv",
                    headers={"Content-Disposition": f'attachment; filename="{job.id}-curves.csv"'})


ExportDirection = Annotated[Literal["axial", "transverse"] | None,
                            Query(description="loaded direction (default: the first loaded)")]
ExportState = Annotated[Literal["reference", "initial", "init", "peak", "final"],
                        Query(description="reference (alias initial: before loading), init (Σ_init), "
                                          "peak (Σ_max) or final (the end of the run)")]
EXPORT_MEDIA = {"vtu": "application/vnd.vtk.vtu+xml", "data": "text/plain"}


def _export(session: Session, settings: Settings, r: redis.Redis, user: User, job_id: str, fmt: str,
            direction: str | None, state: str) -> Response:
    """One particle state of the result file as VTU (meshio) or a LAMMPS data file (engine.export,
    a light module: numpy, h5py, meshio; milliseconds to a second per file, built on request)."""
    import tempfile

    from engine.export import ExportError, read_state, write_lammps, write_vtu

    job, path = _result_path(session, settings, r, user, job_id)
    try:
        st = read_state(path, direction, state)
    except ExportError as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(exc)) from None
    name = f"{job.id}-{st.direction}-{st.state}.{fmt}"
    with tempfile.TemporaryDirectory() as tmp:
        out = PathLib(tmp) / name
        if fmt == "vtu":
            write_vtu(st, out)
        else:
            write_lammps(st, out, title=f"job {job.id}")
        body = out.read_bytes()
    return Response(body, media_type=EXPORT_MEDIA[fmt],
                    headers={"Content-Disposition": f'attachment; filename="{name}"'})


@router.get("/{job_id}/export.vtu", response_class=Response, operation_id="export_vtu",
            responses={**content(EXPORT_MEDIA["vtu"], "the particles and bonds as VTU (XML)"), **RESULT_ERRORS},
            summary="One particle state as VTU (ParaView)")
def export_vtu(session: SessionDep, settings: SettingsDep, r: RedisDep, user: CurrentUser, job_id: JobId,
               direction: ExportDirection = None, state: ExportState = "final") -> Response:
    """The particles (radius [m], phase, broken-bond count) and the bonds as lines (phase, broken,
    `broken_at_strain`; periodic bonds drawn to the minimum image) and the cell, at one state of one
    loaded direction (docs/spec.md, "Export"). 404 if the job has no result or the state is absent."""
    return _export(session, settings, r, user, job_id, "vtu", direction, state)


@router.get("/{job_id}/export.data", response_class=Response, operation_id="export_lammps",
            responses={**content(EXPORT_MEDIA["data"], "a LAMMPS data file"), **RESULT_ERRORS},
            summary="One particle state as a LAMMPS data file")
def export_lammps(session: SessionDep, settings: SettingsDep, r: RedisDep, user: CurrentUser, job_id: JobId,
                  direction: ExportDirection = None, state: ExportState = "final") -> Response:
    """`atom_style hybrid sphere bond` (SI units), bond type 2 for the bonds broken at that state
    (docs/spec.md, "Export"). 404 if the job has no result or the state is absent."""
    return _export(session, settings, r, user, job_id, "data", direction, state)


StateDirection = Annotated[Literal["axial", "transverse"], Path(description="a loaded direction")]
StateName = Annotated[Literal[PARTICLE_STATES], Path(  # type: ignore[valid-type]
    description="reference (before loading), init (Σ_init), peak (Σ_max) or final (the end of the run)")]


@router.get("/{job_id}/states/{direction}/{state}", operation_id="get_particle_state",
            responses={200: {"model": ParticleStateData, "description": "the particles at that state"},
                       **RESULT_ERRORS},
            summary="One particle state as JSON columns (the deformed-cell view)")
def particle_state_json(request: Request, session: SessionDep, settings: SettingsDep, r: RedisDep,
                        user: CurrentUser, job_id: JobId, direction: StateDirection, state: StateName) -> Response:
    """The particles of one state of one loaded direction (docs/results.md): centres wrapped into the
    state's periodic cell [m], radius [m], phase and broken bonds per particle at that state, as
    columns, with the cell, the strain and the stress. 404 if the job has no result, or the result
    lacks that direction or state (the message names what it has); 422 for a direction or state
    that is none of the allowed ones. gzip-compressed for a client that accepts it (backend.compression)."""
    import json

    from engine.export import ExportError

    _, path = _result_path(session, settings, r, user, job_id)
    try:
        data = particle_state(path, direction, state)
    except ExportError as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(exc)) from None
    return json_response(request, json.dumps(data, separators=(",", ":")))


@router.get("/{job_id}/summary.json", response_model=ResultSummary, response_model_exclude_unset=True,
            operation_id="get_summary", responses=RESULT_ERRORS, summary="The result summary as JSON")
def download_summary(session: SessionDep, settings: SettingsDep, r: RedisDep, user: CurrentUser,
                     job_id: JobId) -> dict[str, Any]:
    job, path = _result_path(session, settings, r, user, job_id)
    return job.summary or read_summary_attr(path) or {}


@router.get("/{job_id}/plots/{name}", operation_id="get_job_plot",
            responses={200: {"model": PlotlyFigure, "description": "the figure"}, **RESULT_ERRORS},
            summary="A plotly figure (JSON) of the result")
def job_plot(request: Request, session: SessionDep, settings: SettingsDep, r: RedisDep, user: CurrentUser,
             job_id: JobId, name: PlotName) -> Response:
    """`stress_strain` (per direction, Σ_init and Σ_max marked), `broken_bonds` (against strain, by
    phase), `broken_bonds_map` (broken bonds per particle on the x-y plane, Fig. 14)."""
    job, path = _result_path(session, settings, r, user, job_id)
    return json_response(request, job_figure(name, path, job.summary))  # the Fig. 14 map: one point a particle
