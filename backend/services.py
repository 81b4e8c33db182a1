"""Submission: validate (engine.spec), apply the per-user limits, deduplicate, write the boundary's
`D/jobs/<id>/spec.json`, and record the job as queued (the dispatcher sends it later).

Deduplication is keyed on the code key (`engine.provenance.code_key()`: the package version and the
hash of the engine sources and calibration table, computed once per API process): after an engine
change an identical spec is a fresh job, while a change to docs, tests, the backend or the worker
keeps the old results. The job record's `engine_version` holds that code key.
"""

from __future__ import annotations

import itertools
import math
import shutil
import typing
from dataclasses import dataclass
from typing import Any

from pydantic import BaseModel
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from backend.core.config import Settings
from backend.errors import InputError, input_error, reject_non_finite
from backend.models import Job, Study, StudyPoint, User, new_id
from backend.quota import check_quota
from contract.jobfiles import write_spec
from contract.states import ACTIVE
from engine import provenance
from engine.spec import Spec, expand_study, spec_hash, validate_spec, validate_study


@dataclass
class Limits:
    max_queued_jobs: int
    max_particles: int
    max_sweep_size: int
    max_wall_time_s: float


def limits_for(user: User, settings: Settings) -> Limits:
    def pick(name: str) -> Any:
        own = getattr(user, name)
        return own if own is not None else getattr(settings, name)

    # a user's wall time may be lower than the service's, never higher: the workers' broker
    # visibility timeout is sized by the service-wide limit
    wall = min(float(pick("max_wall_time_s")), float(settings.max_wall_time_s))
    return Limits(pick("max_queued_jobs"), pick("max_particles"), pick("max_sweep_size"), wall)


def check_particles(spec: Spec, limits: Limits, prefix: str = "") -> None:
    n = spec.discretization.particles
    if n > limits.max_particles:
        raise input_error(f"{prefix}discretization.particles", n, f"<= {limits.max_particles}",
                          f"discretization.particles = {n} is above this user's limit of "
                          f"{limits.max_particles} particles per job", "limit_exceeded")


def check_queue_room(session: Session, user: User, limits: Limits, new_jobs: int) -> None:
    active = session.scalar(select(func.count()).select_from(Job).where(
        Job.owner_id == user.id, Job.status.in_(ACTIVE))) or 0
    if active + new_jobs > limits.max_queued_jobs:
        raise InputError([{"field": "jobs", "loc": ["body"], "value": active + new_jobs,
                           "allowed": f"<= {limits.max_queued_jobs} unfinished jobs per user",
                           "msg": f"{active} unfinished job(s) + {new_jobs} new would exceed this user's "
                                  f"limit of {limits.max_queued_jobs} queued or running jobs",
                           "type": "limit_exceeded"}], status_code=429)


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    out: list[type[BaseModel]] = []
    stack = [annotation]
    while stack:
        a = stack.pop()
        if isinstance(a, type) and issubclass(a, BaseModel):
            out.append(a)
        else:
            stack.extend(typing.get_args(a))
    return out


def _accepts_bool(annotation: Any) -> bool:
    stack = [annotation]
    while stack:
        a = stack.pop()
        if a is bool or a is Any:
            return True
        stack.extend(typing.get_args(a))
    return False


def _bool_allowed(parts: list[str], model: type[BaseModel] = Spec) -> bool:
    """Whether the spec field at `parts` may hold true/false (unknown paths: left to engine.spec)."""
    models = [model]
    annotation: Any = None
    for part in parts:
        if part.isdigit():  # a list item: the list's own annotation decides
            continue
        found = [m.model_fields[part] for m in models if part in m.model_fields]
        if not found:
            return True
        annotation = found[0].annotation
        models = [sub for f in found for sub in _models_in(f.annotation)]
    return annotation is None or _accepts_bool(annotation)


def reject_booleans(body: Any, root: str = "body") -> None:
    """JSON true/false where the spec wants a number or text: pydantic's lax mode would read them
    as 1 and 0, so they are refused here as wrong types."""
    stack: list[tuple[list[str], Any]] = [([], body)]
    while stack:
        parts, v = stack.pop()
        if isinstance(v, bool):
            spec_parts = parts
            if parts[:1] == ["sweep"] and len(parts) >= 2:
                spec_parts = parts[1].split(".")
            if not _bool_allowed(spec_parts):
                field = ".".join(parts)
                raise input_error(field, v, "a number or text, not true/false",
                                  f"{field} = {str(v).lower()}: wrong type (a boolean)", "bool_type", root)
        elif isinstance(v, dict):
            stack.extend(([*parts, str(k)], x) for k, x in v.items())
        elif isinstance(v, list):
            stack.extend(([*parts, str(i)], x) for i, x in enumerate(v))


def validate_job_body(body: Any, root: str = "body") -> Spec:
    reject_non_finite(body, root=root)
    reject_booleans(body, root=root)
    return validate_spec(body)


def _dedupe_key(user: User, digest: str) -> str:
    return f"{user.id}:{provenance.code_key()}:{digest}"


def _digest(spec: Spec) -> str:
    """The registry's spec hash: canonical spec (name included) and the code key."""
    return spec_hash(spec, provenance.code_key())


def find_duplicate(session: Session, user: User, digest: str) -> Job | None:
    return session.scalar(select(Job).where(Job.dedupe_key == _dedupe_key(user, digest)))


def create_job(session: Session, settings: Settings, user: User, spec: Spec, limits: Limits,
               commit: bool = True) -> tuple[Job, bool]:
    """The job for `spec`: an identical one of this user's (queued, running or succeeded, same code
    key) if any, else a new queued job. Returns (job, deduplicated)."""
    digest = _digest(spec)
    existing = find_duplicate(session, user, digest)
    if existing is not None:
        return existing, True
    data = spec.model_dump(mode="json")
    job_id = new_id()
    write_spec(settings.files(job_id).spec, data)
    job = Job(id=job_id, owner_id=user.id, owner=user, name=spec.name, spec=data, spec_hash=digest,
              engine_version=provenance.code_key(), particles=spec.discretization.particles,
              dedupe_key=_dedupe_key(user, digest), wall_time_limit_s=limits.max_wall_time_s)
    session.add(job)
    if not commit:
        session.flush()
        return job, False
    try:
        session.commit()
    except IntegrityError:  # an identical submission won the race
        session.rollback()
        shutil.rmtree(settings.files(job_id).dir, ignore_errors=True)
        existing = find_duplicate(session, user, digest)
        if existing is None:
            raise
        return existing, True
    return job, False


def submit_job(session: Session, settings: Settings, user: User, body: Any) -> tuple[Job, bool]:
    spec = validate_job_body(body)
    limits = limits_for(user, settings)
    check_particles(spec, limits)
    digest = _digest(spec)
    existing = find_duplicate(session, user, digest)
    if existing is not None:
        return existing, True
    check_queue_room(session, user, limits, 1)
    check_quota(session, settings, user, 1)  # after the dedupe: a duplicate stores nothing new
    return create_job(session, settings, user, spec, limits)


def sweep_size(body: Any) -> int | None:
    sweep = body.get("sweep") if isinstance(body, dict) else None
    if not isinstance(sweep, dict):
        return None
    sizes = [len(v) for v in sweep.values() if isinstance(v, list)]
    return math.prod(sizes) if sizes else 0


def submit_study(session: Session, settings: Settings, user: User, body: Any) -> tuple[Study, int]:
    """Validate a study, fan it out into one job per sweep point; returns (study, deduplicated jobs)."""
    reject_non_finite(body)
    reject_booleans(body)
    limits = limits_for(user, settings)
    size = sweep_size(body)
    if size is not None and size > limits.max_sweep_size:
        raise input_error("sweep", size, f"<= {limits.max_sweep_size} jobs",
                          f"sweep expands to {size} jobs; this user's limit is {limits.max_sweep_size}",
                          "limit_exceeded")
    if isinstance(body, dict) and "sweep" not in body:
        raise input_error("sweep", None, "an object of dotted spec paths to lists of values",
                          "a study needs a sweep", "missing")
    study_spec = validate_study(body)
    specs = expand_study(study_spec)
    for s in specs:
        check_particles(s, limits)
    keys = list(study_spec.sweep)
    combos = list(itertools.product(*(study_spec.sweep[k] for k in keys)))
    digests = [_digest(s) for s in specs]
    new = len({d for d in digests if find_duplicate(session, user, d) is None})
    check_queue_room(session, user, limits, new)
    check_quota(session, settings, user, new)  # a study counts as its new points
    base = study_spec.model_dump(mode="json", exclude={"sweep"})
    study = Study(id=new_id(), owner_id=user.id, owner=user, name=study_spec.name, spec=base,
                  sweep={k: list(v) for k, v in study_spec.sweep.items()})
    session.add(study)
    deduplicated = 0
    seen: dict[str, Job] = {}
    created: list[str] = []  # the new jobs' ids: their folders go if the study is refused
    for index, (s, combo, digest) in enumerate(zip(specs, combos, digests, strict=True)):
        if digest in seen:
            job, dup = seen[digest], True
        else:
            job, dup = create_job(session, settings, user, s, limits, commit=False)
            seen[digest] = job
            if not dup:
                created.append(job.id)
        deduplicated += dup
        session.add(StudyPoint(study_id=study.id, index=index, job_id=job.id,
                               params=dict(zip(keys, combo, strict=True))))
    try:
        session.commit()
    except IntegrityError:
        session.rollback()
        for job_id in created:  # never an existing job's folder: its spec and outcome stay
            shutil.rmtree(settings.files(job_id).dir, ignore_errors=True)
        raise InputError([{"field": "body", "loc": ["body"], "value": None, "allowed": "retry",
                           "msg": "an identical job was submitted at the same time; submit the study again",
                           "type": "conflict"}], status_code=409) from None
    return study, deduplicated
