"""The one settings class of the service (pydantic-settings).

Locations agree with the workers and every subcommand through `contract.config`: `NACRELAB_DATA_DIR`,
`REDIS_URL`, `DATABASE_URL`. Everything else is `NACRELAB_<FIELD>` (e.g. `NACRELAB_MAX_PARTICLES`).
The service has no secret of its own: tokens are random and stored hashed, so no field is required.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from pydantic import AliasChoices, Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from contract import config as _paths
from contract import tasks
from contract.jobfiles import JobFiles

API_PREFIX = "/api/v1"


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="NACRELAB_", extra="ignore", populate_by_name=True)

    # Locations (None: the shared defaults of contract.config).
    data_dir: Path | None = Field(None, validation_alias=AliasChoices("NACRELAB_DATA_DIR", "data_dir"))
    redis_url: str | None = Field(None, validation_alias=AliasChoices("REDIS_URL", "redis_url"))
    database_url: str | None = Field(None, validation_alias=AliasChoices("DATABASE_URL", "database_url"))

    # Per-user limits (defaults for every user; a user row may lower or raise its own).
    max_queued_jobs: int = Field(1000, ge=1, description="unfinished (queued + running) jobs per user")
    max_particles: int = Field(200_000, ge=1, description="discretization.particles per job")
    max_sweep_size: int = Field(500, ge=1, description="jobs in one study (product of the sweep lists)")
    max_wall_time_s: float = Field(
        tasks.DEFAULT_MAX_WALL_TIME_S, gt=0, description="Celery soft time limit per job [s]",
        # the variables the workers size their time limits and visibility timeout by: one value for both
        validation_alias=AliasChoices(*tasks.MAX_WALL_TIME_ENV, "max_wall_time_s"))
    hard_time_limit_grace_s: float = Field(
        tasks.DEFAULT_HARD_LIMIT_GRACE_S, ge=0, description="hard limit = soft limit + this [s]",
        validation_alias=AliasChoices(tasks.HARD_LIMIT_GRACE_ENV, "hard_time_limit_grace_s"))
    max_body_bytes: int = Field(1_000_000, ge=1024, description="request body size limit [bytes]")
    # A remote worker's checkpoint or result upload (contract.worker_api): streamed to disk, not held in
    # memory, so the limit is the disk's: 16 GiB is a result of several million particles.
    max_upload_bytes: int = Field(16 << 30, ge=1024, description="worker upload size limit [bytes]")

    # The dashboard's static files (served at / when the folder has an index.html).
    frontend_dir: Path = Field(Path(__file__).resolve().parents[2] / "frontend")

    # Scheduling: dispatcher, sync, reaper (one loop; one API process holds it through a Redis lock).
    scheduler_enabled: bool = True
    scheduler_interval_s: float = Field(1.0, gt=0)
    dispatch_window: int = Field(2, ge=1, description="jobs sent to the broker and not yet started; a "
                                 "newcomer's job waits behind at most this many")
    max_attempts: int = Field(3, ge=1, description="deliveries of one job before it is failed")
    heartbeat_grace_s: float = Field(10.0, ge=0, description="missing-heartbeat time before requeue [s]")

    @model_validator(mode="after")
    def _fill_locations(self) -> Settings:
        self.data_dir = _paths.data_dir(self.data_dir)
        self.redis_url = _paths.redis_url(self.redis_url)
        self.database_url = _paths.database_url(self.database_url, self.data_dir)
        return self

    @property
    def data(self) -> Path:
        assert self.data_dir is not None
        return self.data_dir

    def files(self, job_id: str) -> JobFiles:
        """The job's files in the data directory (spec, outcome, result...)."""
        return JobFiles.of(self.data, job_id)

    @classmethod
    def from_overrides(cls, data: str | Path | None = None, redis_url: str | None = None,
                       database_url: str | None = None, **kwargs: object) -> Settings:
        """Settings from CLI flags where given, else the environment (what `nacrelab user add` uses)."""
        given = {"data_dir": data, "redis_url": redis_url, "database_url": database_url}
        return cls(**{k: v for k, v in given.items() if v is not None}, **kwargs)


@lru_cache
def get_settings() -> Settings:
    return Settings()
