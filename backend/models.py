"""The job registry (SQLAlchemy 2): users, hashed tokens, jobs, studies and their points.

The registry is the source of truth: Redis only carries the broker messages, progress, heartbeats
and cancel flags, all of which can be lost and rebuilt (see `backend.dispatcher`, `backend.reaper`).
"""

from __future__ import annotations

import uuid
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import JSON, BigInteger, Boolean, DateTime, Float, ForeignKey, Index, Integer, String, Text, false
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

from contract.states import QUEUED, TERMINAL


def utcnow() -> datetime:
    return datetime.now(UTC)


def new_id() -> str:
    return uuid.uuid4().hex


class Base(DeclarativeBase):
    type_annotation_map = {dict[str, Any]: JSON, list[Any]: JSON}


class User(Base):
    __tablename__ = "users"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(100), unique=True)
    is_admin: Mapped[bool] = mapped_column(Boolean, default=False)
    created: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    # Per-user overrides of the Settings limits (None: the service default).
    max_queued_jobs: Mapped[int | None] = mapped_column(Integer, default=None)
    max_particles: Mapped[int | None] = mapped_column(Integer, default=None)
    max_sweep_size: Mapped[int | None] = mapped_column(Integer, default=None)
    max_wall_time_s: Mapped[float | None] = mapped_column(Float, default=None)
    # stored result bytes at or above which this user's new jobs are refused (`nacrelab user quota`;
    # None: Settings.user_quota_bytes). Revision 0007.
    quota_bytes: Mapped[int | None] = mapped_column(BigInteger, default=None)
    # No token of a disabled user is accepted until the user is enabled again (`nacrelab user disable`).
    # server_default: the rows of a registry from before revision 0002 are enabled users.
    disabled: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false())
    # The last authenticated request, to the minute (backend.tokens.LAST_USED_RESOLUTION_S).
    last_used: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), default=None)

    tokens: Mapped[list[Token]] = relationship(back_populates="user", cascade="all, delete-orphan")


class Token(Base):
    """An API token, stored as its SHA-256 hex digest only (the token itself is shown once)."""

    __tablename__ = "tokens"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    created: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    # Not accepted from this instant on (None: never expires).
    expires: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), default=None)
    # Who issued it, where that matters: "serve" is `nacrelab serve`'s login token, replaced at every
    # start (backend.accounts.SERVE_LABEL); None for the tokens of `nacrelab user add` / `user token`.
    label: Mapped[str | None] = mapped_column(String(32), default=None)

    user: Mapped[User] = relationship(back_populates="tokens")


class WorkerToken(Base):
    """A worker's credential (`nacrelab worker-token add NAME`): accepted on the worker endpoints
    (`contract.worker_api.PREFIX`) only, as a user token is accepted everywhere but there. Stored as its
    SHA-256 hex digest only; revoking deletes the row, disabling keeps it (and its name) until enabled."""

    __tablename__ = "worker_tokens"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(100), unique=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    created: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    # the last request made with it, to the minute (as users.last_used)
    last_used: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), default=None)
    # Not accepted from this instant on (None: never expires; every token made before revision 0006).
    expires: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), default=None)
    # Not accepted until enabled again (`nacrelab worker-token disable | enable NAME`).
    disabled: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false())


class Job(Base):
    __tablename__ = "jobs"

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    owner_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    name: Mapped[str] = mapped_column(String(200), default="")
    status: Mapped[str] = mapped_column(String(16), default=QUEUED, index=True)
    spec: Mapped[dict[str, Any]] = mapped_column(JSON)
    spec_hash: Mapped[str] = mapped_column(String(128), index=True)
    engine_version: Mapped[str] = mapped_column(String(32))
    particles: Mapped[int] = mapped_column(Integer, default=0)
    # "<owner>:<engine version>:<spec hash>" while the job may still give a result; NULL once it
    # failed or was cancelled. Unique, so concurrent identical submissions cannot both be accepted.
    dedupe_key: Mapped[str | None] = mapped_column(String(200), unique=True, default=None)
    wall_time_limit_s: Mapped[float] = mapped_column(Float)

    progress: Mapped[dict[str, Any] | None] = mapped_column(JSON, default=None)
    summary: Mapped[dict[str, Any] | None] = mapped_column(JSON, default=None)
    error: Mapped[str | None] = mapped_column(Text, default=None)
    attempts: Mapped[int] = mapped_column(Integer, default=0)  # deliveries sent to the broker
    cancel_requested: Mapped[bool] = mapped_column(Boolean, default=False)

    created: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow, index=True)
    dispatched: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), default=None)
    broker_epoch: Mapped[str | None] = mapped_column(String(32), default=None)
    task_id: Mapped[str | None] = mapped_column(String(64), default=None)
    started: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), default=None)
    heartbeat_seen: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), default=None)
    finished: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), default=None)
    wall_time_s: Mapped[float | None] = mapped_column(Float, default=None)
    # SHA-256 (hex) of D/results/<id>.h5 as the worker wrote it (its outcome.json); None: no result, or
    # one written before revision 0003. `nacrelab verify` re-checks the file against it.
    result_sha256: Mapped[str | None] = mapped_column(String(64), default=None)
    # when DELETE /jobs/{id}/result removed the job's result and checkpoint files (None: not purged);
    # the record, its summary and its hash stay
    purged: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), default=None)
    # the retention sweep skips a pinned job (PUT /jobs/{id}/pin); revision 0007
    pinned: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false())
    # bytes the job's files take once it ended (result + trace; backend.quota.measure), recorded when
    # the registry takes its outcome; None: not measured yet (a job of before 0007 until the first
    # sweep measures it) or unfinished. A user's usage is the sum over their unpurged jobs.
    stored_bytes: Mapped[int | None] = mapped_column(BigInteger, default=None)

    owner: Mapped[User] = relationship()

    __table_args__ = (Index("ix_jobs_status_dispatched", "status", "dispatched"),)

    @property
    def terminal(self) -> bool:
        return self.status in TERMINAL


class Study(Base):
    __tablename__ = "studies"

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    owner_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    name: Mapped[str] = mapped_column(String(200), default="")
    spec: Mapped[dict[str, Any]] = mapped_column(JSON)   # the base spec
    sweep: Mapped[dict[str, Any]] = mapped_column(JSON)  # {"dotted.path": [values...]}
    created: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow, index=True)

    owner: Mapped[User] = relationship()
    points: Mapped[list[StudyPoint]] = relationship(back_populates="study", order_by="StudyPoint.index",
                                                    cascade="all, delete-orphan")


class StudyPoint(Base):
    """One point of a study's sweep and its job (a job may serve several points or studies)."""

    __tablename__ = "study_points"

    study_id: Mapped[str] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"), primary_key=True)
    index: Mapped[int] = mapped_column(Integer, primary_key=True)
    job_id: Mapped[str] = mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"), index=True)
    params: Mapped[dict[str, Any]] = mapped_column(JSON)  # {"dotted.path": value} of this point

    study: Mapped[Study] = relationship(back_populates="points")
    job: Mapped[Job] = relationship()
