"""The retention sweep: results of finished jobs purged `NACRELAB_RESULT_RETENTION_DAYS` after they
ended (`jobs.finished`, the time of their outcome), unless pinned.

The sweep purges through `backend.purge.purge_result`, the same code as `DELETE /jobs/{id}/result`,
and measures, once, the stored bytes of finished jobs that have none recorded (jobs of before
revision 0007), so the quota counts them. It runs in a thread of each API process (`Sweeper`): at
start, then every `retention_interval_s` (an hour by default), never in a request. No lock is needed
between API processes: each job's purge is one conditional UPDATE (backend.purge), so two sweeps that
meet purge each job once and a pin set meanwhile wins.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from datetime import datetime, timedelta

from sqlalchemy import false, select
from sqlalchemy.orm import Session

from backend.core.config import Settings
from backend.db import Database
from backend.models import Job
from backend.periodic import Periodic
from backend.purge import purge_result
from backend.quota import measure
from backend.timeutil import now
from contract.states import TERMINAL

log = logging.getLogger("nacrelab.retention")
BATCH = 500  # jobs read per query, so a first sweep over years of jobs holds no long transaction


@dataclass
class SweepReport:
    purged: list[str] = field(default_factory=list)  # ids this sweep purged
    measured: int = 0  # finished jobs whose stored bytes were recorded now


def measure_unrecorded(session: Session, settings: Settings) -> int:
    """Record the stored bytes of finished, unpurged jobs that have none (jobs of before 0007)."""
    n = 0
    while True:
        jobs = session.scalars(select(Job).where(Job.status.in_(TERMINAL), Job.purged.is_(None),
                                                 Job.stored_bytes.is_(None)).limit(BATCH)).all()
        for job in jobs:
            job.stored_bytes = measure(settings, job)
        session.commit()
        n += len(jobs)
        if len(jobs) < BATCH:
            return n


def sweep(session: Session, settings: Settings, at: datetime | None = None) -> SweepReport:
    """One sweep: measure what is unrecorded, then purge every unpinned finished job that ended more
    than `result_retention_days` before `at` (now); nothing is purged without a retention."""
    report = SweepReport(measured=measure_unrecorded(session, settings))
    days = settings.result_retention_days
    if days is None:
        return report
    cutoff = (at or now()) - timedelta(days=days)
    after = ""
    while True:  # by id, so a job another process purged meanwhile is not read again
        jobs = session.scalars(select(Job).where(
            Job.status.in_(TERMINAL), Job.purged.is_(None), Job.pinned == false(), Job.finished < cutoff,
            Job.id > after).order_by(Job.id).limit(BATCH)).all()
        for job in jobs:
            if purge_result(session, settings, job, ended_before=cutoff):
                report.purged.append(job.id)
        if len(jobs) < BATCH:
            break
        after = jobs[-1].id
    if report.purged:
        log.info("retention (%d days): purged the results of %d job(s) that ended before %s",
                 days, len(report.purged), cutoff.isoformat(timespec="seconds"))
    return report


class Sweeper(Periodic):
    """The sweep in a daemon thread of the API process: once at start, then every interval."""

    name = "nacrelab-retention"
    log = log

    def __init__(self, settings: Settings, db: Database) -> None:
        super().__init__()
        self.settings, self.db = settings, db
        self.sweeps = 0

    def interval_s(self) -> float:
        return self.settings.retention_interval_s

    def run_once(self) -> SweepReport | None:
        try:
            with self.db.session() as session:
                return sweep(session, self.settings)
        except Exception:  # a database outage: logged, tried again at the next interval
            log.exception("retention sweep failed")
            return None
        finally:
            self.sweeps += 1

    def round(self) -> None:
        self.run_once()
