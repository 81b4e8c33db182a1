"""The dashboard's views of one job while it runs, and of finished jobs side by side."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Path, Query

from backend.api.deps import CurrentUser, RedisDep, SessionDep, SettingsDep, served_result_or_409, visible_job
from backend.api.responses import errors
from backend.compare import MAX_JOBS, compare_figure, differing_fields, key_numbers, table_units
from backend.errors import input_error
from backend.live import live_figures
from backend.schemas import JobLive, JobsComparison
from backend.sync import sync_job
from contract.progress import read_trace
from contract.redis_schema import decode_progress, progress_key
from contract.states import ACTIVE, SUCCEEDED

router = APIRouter(tags=["dashboard"])


@router.get("/jobs/{job_id}/live", response_model=JobLive, operation_id="get_job_live", responses=errors(401, 404, 422),
            summary="The curve so far and the honest progress")
def job_live(session: SessionDep, settings: SettingsDep, r: RedisDep, user: CurrentUser,
             job_id: Annotated[str, Path(max_length=64)]) -> dict[str, Any]:
    """While a job runs (and after): `progress` (the last report with the estimate of
    `contract.progress`: direction k of n, strain, stress and its peak so far, broken bonds, strain
    rate, `eta_s` only where it has a basis, else `eta_unknown` says why), `points` (progress reports
    so far) and `plots` (plotly figures of the stress-strain curve and the broken bonds so far, every
    direction from the first report, whenever the page is opened)."""
    job = visible_job(session, user, job_id)
    sync_job(session, settings, r, job)
    progress = job.progress
    if job.status in ACTIVE:
        try:
            raw = r.hgetall(progress_key(job.id))
            progress = decode_progress(raw) if raw else progress
        except Exception:  # noqa: BLE001 (Redis down: the registry's last copy)
            pass
    trace = read_trace(settings.files(job.id).trace)
    init = int(((job.spec or {}).get("solver") or {}).get("init_broken_bonds", 50))
    return {"id": job.id, "status": job.status, "progress": progress,
            "points": sum(len(v) for v in trace.values()), "directions": list(trace),
            "plots": live_figures(trace, init)}


@router.get("/compare", response_model=JobsComparison, operation_id="compare_jobs",
            responses=errors(401, 404, 409, 422),
            summary="Finished jobs side by side")
def compare(session: SessionDep, settings: SettingsDep, r: RedisDep, user: CurrentUser,
            ids: Annotated[str, Query(max_length=2000, description="comma-separated job ids, 2 to 12")]
            ) -> dict[str, Any]:
    """The stress-strain curves of 2 to 12 of your jobs overlaid (`plot`), their key numbers (E_x,
    E_y, Σ_init, Σ_max, strain at Σ_max, dissipated energy, regime, route: `jobs[i].numbers`, with
    one unit a row in `units`), and the spec fields that differ (`differs`: path -> each job's
    value). A job without a result is listed with its status and no curve."""
    wanted = list(dict.fromkeys(i.strip() for i in ids.split(",") if i.strip()))
    if not 2 <= len(wanted) <= MAX_JOBS:
        raise input_error("ids", len(wanted), f"2 to {MAX_JOBS} job ids",
                          f"ids: give 2 to {MAX_JOBS} job ids, comma-separated (got {len(wanted)})",
                          "value_error", "query")
    jobs = []
    for job_id in wanted:
        job = visible_job(session, user, job_id)
        sync_job(session, settings, r, job)
        jobs.append(job)
    # each result checked against its recorded SHA-256 before it is read: a damaged one answers 409
    paths = [(job, served_result_or_409(settings, job)) for job in jobs
             if job.status == SUCCEEDED and job.purged is None]
    with_result = [(f"{job.name or 'job'} · {job.id[:6]}", path) for job, path in paths if path is not None]
    return {
        "jobs": [{"id": j.id, "name": j.name, "status": j.status, "numbers": key_numbers(j.summary)} for j in jobs],
        "units": table_units([j.summary for j in jobs]),
        "differs": differing_fields([j.spec or {} for j in jobs]),
        "plot": compare_figure(with_result),
    }
