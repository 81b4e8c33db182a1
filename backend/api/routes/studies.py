"""Studies: a spec plus a sweep, fanned out to one job per point, aggregated over seeds."""

from __future__ import annotations

import re
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Body, Path, Query, Response, status
from pydantic import BaseModel, Field
from sqlalchemy import func, select

from backend.aggregate import SEED, aggregate, flatten_numeric, overall_status, parameters, status_counts
from backend.api.deps import CurrentUser, RedisDep, SessionDep, SettingsDep, owned, visible_study
from backend.api.responses import content, errors
from backend.errors import input_error
from backend.models import Study
from backend.plots import regime_map_figure, sweep_figure
from backend.schemas import (
    PlotlyFigure,
    StudiesPublic,
    StudyBrief,
    StudyPointPublic,
    StudyPublic,
    StudySubmitted,
)
from backend.services import submit_study
from backend.sync import cancel, sync_job
from backend.timeutil import aware
from contract.states import ACTIVE
from contract.table import study_rows, to_csv

router = APIRouter(prefix="/studies", tags=["studies"])
ERRORS = errors(401, 404, 422)
STUDY_BODY = {"requestBody": {"required": True, "description": "a spec plus `sweep`",
                              "content": {"application/json": {
                                  "schema": {"$ref": "#/components/schemas/StudySpec"}}}}}
StudyId = Annotated[str, Path(max_length=64, description="study id (32 hex digits)")]
_KEY = re.compile(r"^[A-Za-z0-9_.]{1,100}$")


def _sync_points(session: SessionDep, settings: SettingsDep, r: RedisDep, study: Study) -> None:
    for p in study.points:
        sync_job(session, settings, r, p.job, commit=False)
    session.commit()


def study_public(study: Study, cls: type[StudyPublic] = StudyPublic, **extra: Any) -> StudyPublic:
    counts = status_counts(study)
    return cls(id=study.id, name=study.name, owner=study.owner.name, status=overall_status(counts),
               counts=counts, created=aware(study.created), sweep=study.sweep, parameters=parameters(study),
               jobs=[StudyPointPublic(index=p.index, params=p.params, job_id=p.job_id, status=p.job.status,
                                      summary=p.job.summary, purged=aware(p.job.purged))
                     for p in study.points],
               purged_points=[p.index for p in study.points if p.job.purged is not None],
               aggregate=aggregate(study), **extra)


@router.post("", status_code=status.HTTP_202_ACCEPTED, response_model=StudySubmitted, openapi_extra=STUDY_BODY,
             operation_id="create_study", responses=errors(401, 409, 413, 422, 429))
def submit(session: SessionDep, settings: SettingsDep, user: CurrentUser,
           body: Annotated[dict[str, Any], Body(description="spec fields plus sweep")]) -> StudySubmitted:
    """One job per point of the product of the sweep lists (identical specs of yours are reused).
    409 `quota_exceeded` when the study has new points and your stored results are at or over your
    disk quota (a study made only of points you already have stores nothing and is accepted)."""
    study, dedup = submit_study(session, settings, user, body)
    return study_public(study, StudySubmitted, deduplicated_jobs=dedup)


@router.get("", response_model=StudiesPublic, operation_id="list_studies", responses=errors(401, 422))
def list_studies(session: SessionDep, user: CurrentUser,
                 limit: Annotated[int, Query(ge=1, le=1000)] = 100,
                 offset: Annotated[int, Query(ge=0, le=10**9)] = 0) -> StudiesPublic:
    stmt = owned(select(Study), user, Study.owner_id)
    count = session.scalar(select(func.count()).select_from(stmt.subquery())) or 0
    studies = session.scalars(stmt.order_by(Study.created.desc(), Study.id).limit(limit).offset(offset)).all()
    data = []
    for s in studies:
        counts = status_counts(s)
        data.append(StudyBrief(id=s.id, name=s.name, owner=s.owner.name, status=overall_status(counts),
                               counts=counts, created=aware(s.created), sweep=s.sweep))
    return StudiesPublic(data=data, count=count)


@router.get("/{study_id}", response_model=StudyPublic, operation_id="get_study", responses=ERRORS)
def read_study(session: SessionDep, settings: SettingsDep, r: RedisDep, user: CurrentUser,
               study_id: StudyId) -> StudyPublic:
    """The study's jobs and, per swept point, the mean and std over `discretization.seed`."""
    study = visible_study(session, user, study_id)
    _sync_points(session, settings, r, study)
    return study_public(study)


@router.delete("/{study_id}", response_model=StudyPublic, operation_id="cancel_study", responses=ERRORS)
def cancel_study(session: SessionDep, settings: SettingsDep, r: RedisDep, user: CurrentUser,
                 study_id: StudyId) -> StudyPublic:
    """Cancel every unfinished job of the study (queued ones at once, running ones by flag)."""
    study = visible_study(session, user, study_id)
    _sync_points(session, settings, r, study)
    for job in {p.job_id: p.job for p in study.points if p.job.status in ACTIVE}.values():
        cancel(session, settings, r, job)
    return study_public(study)


class StudyTable(BaseModel):
    """A study as a table (the Python client's `Study.table()`): one row per job."""

    id: str = Field(description="the study's id")
    columns: list[str] = Field(description="point, job_id, the swept paths but the seed, seed, status, then "
                                           "the summary flattened to dotted keys (SI units, as in the summary)")
    data: list[dict[str, Any]] = Field(description="one object per job, keyed by `columns` (null: no value)")
    count: int = Field(description="jobs (rows)")


def study_table(session: SessionDep, settings: SettingsDep, r: RedisDep, user: CurrentUser,
                study_id: str) -> tuple[Study, list[str], list[dict[str, Any]]]:
    study = visible_study(session, user, study_id)
    _sync_points(session, settings, r, study)
    base_seed = (study.spec.get("discretization") or {}).get("seed")
    points = [{"point": p.index, "job_id": p.job_id, "params": p.params, "status": p.job.status,
               "seed": p.params.get(SEED, (p.job.spec.get("discretization") or {}).get("seed", base_seed)),
               "summary": p.job.summary} for p in study.points]
    columns, rows = study_rows(study.sweep, points)
    return study, columns, rows


@router.get("/{study_id}/table.json", response_model=StudyTable, operation_id="get_study_table", responses=ERRORS,
            summary="The study as a table (JSON): one row per job, the summary flattened")
def study_table_json(session: SessionDep, settings: SettingsDep, r: RedisDep, user: CurrentUser,
                     study_id: StudyId) -> StudyTable:
    """Columns `point` (the index in the sweep), `job_id`, each swept path but the seed, `seed`,
    `status`, then every summary value under its dotted key (`broken_bonds.tablet`,
    `directions.axial.sigma_max`); a job without a summary yet has null there."""
    study, columns, rows = study_table(session, settings, r, user, study_id)
    return StudyTable(id=study.id, columns=columns, data=rows, count=len(rows))


@router.get("/{study_id}/table.csv", response_class=Response, operation_id="get_study_table_csv",
            responses={**content("text/csv", "the table as CSV"), **ERRORS},
            summary="The study as a table (CSV): one row per job, the summary flattened")
def study_table_csv(session: SessionDep, settings: SettingsDep, r: RedisDep, user: CurrentUser,
                    study_id: StudyId) -> Response:
    """The rows of `table.json` as CSV for a spreadsheet: an empty cell for no value, a list as JSON."""
    study, columns, rows = study_table(session, settings, r, user, study_id)
    return Response(to_csv(columns, rows), media_type="text/csv",
                    headers={"Content-Disposition": f'attachment; filename="{study.id}-table.csv"'})


@router.get("/{study_id}/plots/{name}", operation_id="get_study_plot",
            responses={200: {"model": PlotlyFigure, "description": "the figure"}, **ERRORS},
            summary="A plotly figure (JSON) of a summary value against a swept parameter")
def study_plot(session: SessionDep, settings: SettingsDep, r: RedisDep, user: CurrentUser,
               study_id: StudyId, name: Literal["sweep", "regime_map"],
               y: Annotated[str, Query(max_length=100, description="summary key, e.g. E_x, sigma_max, "
                                                                   "broken_bonds.interface")] = "sigma_max",
               x: Annotated[str | None, Query(max_length=100, description="swept parameter (default: "
                                                                          "the first one but the seed)")] = None,
               ) -> Response:
    """`sweep`: mean ± std over seeds of `y` against the swept parameter `x`, points coloured by
    failure regime, with the analytic model values for `y` beside them. `regime_map`: the failure
    regime of each point over `x` and the next swept parameter (`y` is not used)."""
    study = visible_study(session, user, study_id)
    _sync_points(session, settings, r, study)
    params = parameters(study)
    params_x = params or [SEED]
    if x is None:
        x = params_x[0]
    if x not in params_x:
        raise input_error("x", x, f"one of {params_x}", f"x = {x!r} is not a swept parameter of this study",
                          "enum", "query")
    if name == "regime_map":
        second = next((p for p in params if p != x), None)
        return Response(regime_map_figure(aggregate(study), x, second), media_type="application/json")
    known = sorted({k for p in study.points for k in flatten_numeric(p.job.summary)})
    if not _KEY.match(y) or (known and y not in known):
        raise input_error("y", y, f"one of {known}" if known else "a numeric summary key",
                          f"y = {y!r} is not a numeric summary value of this study's jobs", "enum", "query")
    points = aggregate(study)
    if not params:  # only seeds swept: one point per seed
        points = [{"params": {SEED: pt.params.get(SEED)}, "seeds": [pt.params.get(SEED)],
                   "job_ids": [pt.job_id], "n": 1, "n_succeeded": int(pt.job.summary is not None),
                   "mean": flatten_numeric(pt.job.summary), "std": {},
                   "regime": (pt.job.summary or {}).get("regime")} for pt in study.points]
    others = [p for p in params if p != x]
    base = study.spec

    def analytic(point_params: dict[str, Any]) -> dict[str, Any] | None:
        from backend.api.routes.analytic import analytic_values_for_point

        return analytic_values_for_point(base, point_params)

    return Response(sweep_figure(points, x, y, others, analytic), media_type="application/json")
