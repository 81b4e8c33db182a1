"""Response schemas, one family per resource (Public, list with `data` and `count`); shared with the
CLI (`nacrelab submit`) so that both read the same fields. The result summary's family (and the
analytic values it holds) is `backend.summary_schema`; stored dicts answered as written are
`backend.open_model.OpenModel`s."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from backend.models import Job
from backend.open_model import OpenModel
from backend.summary_schema import ResultSummary
from backend.timeutil import aware


class JobLinks(BaseModel):
    self: str
    result: str = Field(description="HDF5 result file (GET; 404 until the job succeeded)")
    curves: str
    summary: str
    plots: dict[str, str]
    export_vtu: str = Field("", description="one particle state as VTU (?direction=&state=reference|init|peak|final)")
    export_data: str = Field("", description="one particle state as a LAMMPS data file (same query)")


class JobPublic(BaseModel):
    id: str
    name: str
    status: str = Field(description="queued, running, succeeded, failed or cancelled")
    owner: str
    progress: JobProgress | None = Field(
        None, description="last progress: status, step, strain, stress [Pa], broken_bonds, fraction, eta_s [s], ...")
    summary: ResultSummary | None = Field(None, description="the DESIGN.md result summary once succeeded (SI units)")
    error: str | None = None
    attempts: int = Field(description="deliveries to a worker so far")
    cancel_requested: bool = False
    created: datetime
    started: datetime | None = None
    finished: datetime | None = None
    wall_time_s: float | None = None
    wall_time_limit_s: float
    particles: int
    spec_hash: str
    engine_version: str
    sha256: str | None = Field(None, description="SHA-256 of the result file as its worker wrote it (succeeded "
                                                 "jobs; null for a result older than this field)")
    purged: datetime | None = Field(None, description="when the result files were purged (DELETE "
                                                     "/jobs/{id}/result, or the retention sweep); null: not purged")
    pinned: bool = Field(False, description="kept by the retention sweep (PUT /jobs/{id}/pin; DELETE to unpin); "
                                            "a pinned result can still be purged by DELETE /jobs/{id}/result")
    stored_bytes: int | None = Field(None, description="bytes the job's result and trace took on disk when it ended "
                                                       "(counted in its owner's quota until purged); null: unfinished "
                                                       "or not measured yet")
    links: JobLinks


class JobDetail(JobPublic):
    spec: dict[str, Any] = Field(description="the validated spec, defaults filled")


class JobSubmitted(JobDetail):
    deduplicated: bool = Field(
        False, description="true: an identical spec (same engine version) of yours already existed; "
                           "this is that job, nothing new is computed")


class JobsPublic(BaseModel):
    data: list[JobPublic]
    count: int = Field(description="jobs matching the filters (before paging)")


class StudyPointPublic(BaseModel):
    index: int
    params: dict[str, Any]
    job_id: str
    status: str
    summary: dict[str, Any] | None = None
    purged: datetime | None = Field(None, description="when this point's result files were purged (its summary "
                                                     "stays; re-submitting the study runs the point afresh); "
                                                     "null: the result is stored or not there yet")


class StudyAggregate(BaseModel):
    params: dict[str, Any] = Field(description="the swept values of this point, seeds excluded")
    seeds: list[Any]
    job_ids: list[str]
    n: int
    n_succeeded: int
    mean: dict[str, float] = Field(description="mean over seeds of each numeric summary value")
    std: dict[str, float] = Field(description="sample standard deviation over seeds (0 for one seed)")
    regime: int | None = Field(None, description="most frequent failure regime over seeds")


class StudyBrief(BaseModel):
    id: str
    name: str
    owner: str
    status: str
    counts: dict[str, int]
    created: datetime
    sweep: dict[str, list[Any]]


class StudyPublic(StudyBrief):
    """A study with its points and their aggregates (the listing's `StudyBrief` and more)."""

    parameters: list[str] = Field(description="swept paths other than discretization.seed")
    jobs: list[StudyPointPublic]
    purged_points: list[int] = Field([], description="indices of the points whose result files are gone "
                                                     "(purged); their summaries still count in `aggregate`")
    aggregate: list[StudyAggregate]


class StudiesPublic(BaseModel):
    data: list[StudyBrief]
    count: int


class StudySubmitted(StudyPublic):
    deduplicated_jobs: int = Field(0, description="points served by an identical job of yours")


class StoragePublic(BaseModel):
    """What a user's stored results take, against their quota (docs/operations.md)."""

    used_bytes: int = Field(description="bytes of stored results: the sum of `stored_bytes` over your jobs not purged")
    quota_bytes: int | None = Field(description="new jobs are refused (409) while used_bytes + reserved_bytes is at "
                                                "or over this; null: no quota")
    free_bytes: int | None = Field(description="quota_bytes - used_bytes - reserved_bytes (0 at or over the quota); "
                                               "null: no quota")
    reserved_bytes: int = Field(0, description="what your unfinished jobs are expected to store: their particles times "
                                               "this server's measured bytes per particle (0 before its first result)")
    unfinished_jobs: int = Field(0, description="your jobs queued, dispatched or running")
    stored_jobs: int = Field(description="jobs with a stored result")
    pinned_jobs: int = Field(description="of your jobs not purged, those pinned (kept by the retention sweep)")
    retention_days: int | None = Field(description="unpinned results are purged this many days after their job "
                                                   "ended; null: kept until purged")


class UserPublic(BaseModel):
    name: str
    is_admin: bool
    limits: dict[str, float | int]
    storage: StoragePublic | None = Field(None, description="stored results against the quota")


class Health(BaseModel):
    status: str
    db: str
    redis: str
    engine_version: str


class Message(BaseModel):
    detail: Any


def job_links(job_id: str, prefix: str) -> JobLinks:
    base = f"{prefix}/jobs/{job_id}"
    from backend.plots import JOB_PLOTS

    return JobLinks(self=base, result=f"{base}/result.h5", curves=f"{base}/curves.csv",
                    summary=f"{base}/summary.json", plots={n: f"{base}/plots/{n}" for n in JOB_PLOTS},
                    export_vtu=f"{base}/export.vtu", export_data=f"{base}/export.data")


def job_public(job: Job, prefix: str, progress: dict[str, Any] | None = None,
               cls: type[JobPublic] = JobPublic, **extra: Any) -> JobPublic:
    fields = dict(
        id=job.id, name=job.name, status=job.status, owner=job.owner.name,
        progress=progress if progress is not None else job.progress, summary=job.summary, error=job.error,
        attempts=job.attempts, cancel_requested=job.cancel_requested, created=aware(job.created),
        started=aware(job.started), finished=aware(job.finished), wall_time_s=job.wall_time_s,
        wall_time_limit_s=job.wall_time_limit_s, particles=job.particles, spec_hash=job.spec_hash,
        engine_version=job.engine_version, sha256=job.result_sha256, purged=aware(job.purged),
        pinned=bool(job.pinned), stored_bytes=job.stored_bytes, links=job_links(job.id, prefix))
    if issubclass(cls, JobDetail):
        fields["spec"] = job.spec
    return cls(**fields, **extra)


class QueueEntry(BaseModel):
    """One unfinished job in the order the service will run it (GET /api/v1/queue)."""

    position: int = Field(description="1 for the next job to run or the longest-running one; running jobs first")
    status: str = Field(description="running, or queued")
    owner: str
    mine: bool = Field(description="the caller's own job")
    id: str | None = Field(None, description="the job's id: yours (all, for an admin); null for another user's")
    name: str | None = Field(None, description="the job's name: yours (all, for an admin); null otherwise")
    in_broker: bool = Field(description="sent to the workers' queue (the next to start), not only in the registry")
    route: str | None = Field(None, description="the engine route, once the running job reported it; else null")
    solver_mode: str = Field(description="the spec's solver.mode ('auto': the engine picks the route at start)")
    particles: int
    created: datetime
    started: datetime | None = None
    fraction: float | None = Field(None, description="progress of a running job, 0 to 1")


class QueuePublic(BaseModel):
    data: list[QueueEntry] = Field(description="running jobs (longest first), then queued ones in dispatch order")
    count: int = Field(description="unfinished jobs in all (data holds the first `limit`)")
    running: int
    queued: int
    workers: int | None = Field(description="workers alive by their Redis presence key (null: Redis unreachable)")
    ahead: int | None = Field(None, description="jobs before your first queued job; null if none is listed")


class ResultVerification(BaseModel):
    """A job's result file re-hashed against the SHA-256 recorded when it was written."""

    id: str
    status: str = Field(description="ok, mismatch (the file changed since it was written), missing, "
                                    "unrecorded (no hash was recorded: an older result), or no_result")
    ok: bool = Field(description="true for ok and unrecorded; false for mismatch, missing (the stored result "
                                 "cannot be trusted) and no_result")
    recorded: str | None = Field(None, description="SHA-256 recorded at write time")
    actual: str | None = Field(None, description="SHA-256 of the file now (null: no file)")


class InputErrorItem(BaseModel):
    """One refused input (the body of every 422, and of a 413: `{"detail": [item, ...]}`)."""

    field: str = Field(description="dotted path of the field, e.g. discretization.particles")
    loc: list[str | int] = Field(description="where it is: body, query or path, then the path")
    value: Any = Field(None, description="the refused value (long values cut)")
    allowed: str | None = Field(None, description="the allowed range or values")
    msg: str
    type: str


class InputErrors(BaseModel):
    detail: list[InputErrorItem]


class JobProgress(OpenModel):
    """A job's last progress report, as its worker writes it (`worker.job.Progress`: the engine's
    report plus the estimate of `contract.progress.Estimator`; `contract.redis_schema`'s progress
    hash) and the registry keeps it once the job ends (`backend.sync.final_progress`). Every key is
    optional: a queued job has none, a job still building its sample has no direction yet, and more
    keys than those listed may be present. Answered exactly as written (the same keys and numbers;
    a value of another type than listed, from an older worker, passes through as it is)."""

    status: str | None = Field(None, description="the job's state at this report: queued, running, "
                                                 "succeeded, failed or cancelled")
    attempt: int | None = Field(None, description="the delivery this report is from (1: the first)")
    updated: float | None = Field(None, description="when the worker wrote it [s, Unix time]")
    error: str | None = Field(None, description="why the job failed, or was sent back to the queue")
    direction: str | None = Field(None, description="the loading direction running: axial or transverse "
                                                    "(null while the sample is built)")
    direction_index: int | None = Field(None, description="which direction of `directions` it is (0-based)")
    directions: int | None = Field(None, description="how many directions the spec loads")
    step: int | None = Field(None, description="steps (explicit route) or solves (static route) in this direction")
    strain: float | None = Field(None, description="imposed strain along the direction [1]")
    stress: float | None = Field(None, description="the cell's stress along the direction [Pa], tension positive")
    peak_stress: float | None = Field(None, description="the largest `stress` in this direction so far [Pa]")
    broken_bonds: int | None = Field(None, description="bonds broken so far [count]")
    fraction: float | None = Field(None, description="the engine's fraction done [0-1] (1 once succeeded; a "
                                                     "guess for a run loading to failure)")
    strain_fraction: float | None = Field(None, description="fraction done by strain [0-1], all directions "
                                                            "(runs with loading.max_strain only)")
    strain_rate: float | None = Field(None, description="imposed strain per wall-clock second over the last "
                                                        "seconds [1/s]")
    eta_s: float | None = Field(None, description="time left [s] where there is a basis for it (0 once "
                                                  "succeeded), else null and `eta_unknown` says why")
    eta_basis: str | None = Field(None, description="what `eta_s` rests on")
    eta_unknown: str | None = Field(None, description="why there is no `eta_s`")


class PlotlyFigure(BaseModel):
    """A plotly figure as JSON (`Plotly.react(div, fig.data, fig.layout)`)."""

    model_config = ConfigDict(extra="allow")

    data: list[dict[str, Any]] = Field(description="the traces")
    layout: dict[str, Any]


class JobLive(BaseModel):
    """A job while it runs (and after): the last progress, the trace so far as figures."""

    id: str
    status: str
    progress: JobProgress | None = Field(
        description="the last report: direction k of n, strain, stress [Pa] and its peak, broken bonds, "
                    "eta_s [s] where it has a basis (else eta_unknown says why)")
    points: int = Field(description="progress reports so far")
    directions: list[str]
    plots: dict[str, PlotlyFigure] = Field(description="stress_strain and broken_bonds so far")


class ComparedJob(BaseModel):
    id: str
    name: str
    status: str
    numbers: dict[str, Any] = Field(description="E_x, E_y, sigma_init, sigma_max, strain_at_max, "
                                                "dissipated_energy, regime, route (SI units)")


class JobsComparison(BaseModel):
    jobs: list[ComparedJob]
    units: dict[str, dict[str, Any]] = Field(description="per key number: {scale, unit} for one prefix a row")
    differs: dict[str, list[Any]] = Field(description="spec path -> each job's value, where they differ")
    plot: PlotlyFigure = Field(description="the stress-strain curves overlaid")


class ParticleStateData(BaseModel):
    """One particle state of a finished job (docs/results.md, /states/<direction>/<state>), per
    particle as columns (index i is particle i in every column): for the job page's deformed-cell view."""

    direction: str = Field(description="the loaded direction (axial or transverse)")
    state: str = Field(description="reference (before loading), init (Σ_init), peak (Σ_max) or final (the end)")
    directions: list[str] = Field(description="the directions the result holds states of")
    states: list[str] = Field(description="the states this direction has (init only if enough bonds broke)")
    strain: float = Field(description="the imposed strain at this state [-]")
    stress: list[float] = Field(description="the Voigt stress at this state (xx yy zz yz xz xy) [Pa]")
    box: list[float] = Field(description="the deformed periodic cell at this state, from the origin [m]")
    reference_box: list[float] = Field(description="the reference (unloaded) cell [m]")
    layers: int = Field(description="particle layers through z (geometry.thickness_layers)")
    n: int = Field(description="particles")
    broken_bonds_total: int = Field(description="bonds broken at this state [count]")
    x: list[float] = Field(description="centre x, wrapped into [0, box[0]) [m], 6 significant digits of the cell")
    y: list[float] = Field(description="centre y, wrapped into [0, box[1]) [m]")
    z: list[float] = Field(description="centre z, wrapped into [0, box[2]) [m]")
    radius: list[float] = Field(description="radius [m]")
    phase: list[int] = Field(description="0 tablet, 1 interface")
    broken_bonds: list[int] = Field(description="broken bonds of each particle at this state [count]")


# JobPublic names ResultSummary, defined below it
for _model in (JobPublic, JobDetail, JobSubmitted, JobsPublic):
    _model.model_rebuild()
