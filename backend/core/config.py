"""The one settings class of the service (pydantic-settings).

Locations agree with the workers and every subcommand through `contract.config`: `NACRELAB_DATA_DIR`,
`REDIS_URL`, `DATABASE_URL`. Everything else is `NACRELAB_<FIELD>` (e.g. `NACRELAB_MAX_PARTICLES`).
The service has no secret of its own: tokens are random and stored hashed, so no field is required.
"""

from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path

from pydantic import AliasChoices, Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from contract import config as _paths
from contract import tasks
from contract.jobfiles import JobFiles

API_PREFIX = "/api/v1"
RETENTION_ENV = "NACRELAB_RESULT_RETENTION_DAYS"
QUOTA_ENV = "NACRELAB_USER_QUOTA_BYTES"
RETENTION_DAYS_RANGE = (1, 36_500)
QUOTA_BYTES_MAX = 1 << 60  # 1 EiB: far above any disk, below every database's BIGINT
NONE_WORDS = ("", "none", "null", "off", "never", "unlimited")
_UNITS = {"": 1, "b": 1, "k": 10**3, "kb": 10**3, "m": 10**6, "mb": 10**6, "g": 10**9, "gb": 10**9,
          "t": 10**12, "tb": 10**12, "kib": 1 << 10, "mib": 1 << 20, "gib": 1 << 30, "tib": 1 << 40}
_SIZE = re.compile(r"^\s*([0-9]+(?:\.[0-9]+)?)\s*([a-z]*)\s*$")


def parse_retention_days(value: object, name: str = RETENTION_ENV) -> int | None:
    """A retention in whole days, or None (keep forever: unset, empty, `none`). ValueError naming
    `name`, the value and the allowed range otherwise."""
    if value is None or (isinstance(value, str) and value.strip().lower() in NONE_WORDS):
        return None
    lo, hi = RETENTION_DAYS_RANGE
    text = str(value).strip()
    if isinstance(value, bool) or not (isinstance(value, int) or text.isdigit()) or not lo <= int(text) <= hi:
        raise ValueError(f"{name} = {value!r}: allowed are whole days from {lo} to {hi}, "
                         f"or none (keep results forever)")
    return int(text)


def parse_bytes(value: object, name: str = QUOTA_ENV, none: str = "no quota") -> int | None:
    """A size in bytes, or None (no quota: unset, empty, `none`): an integer, or a number with a unit
    (k, M, G, T: powers of 1000; KiB, MiB, GiB, TiB: powers of 1024; case-insensitive). ValueError
    naming `name`, the value and the allowed range otherwise."""
    if value is None or (isinstance(value, str) and value.strip().lower() in NONE_WORDS):
        return None
    allowed = (f"allowed are 0 to {QUOTA_BYTES_MAX} bytes, as an integer or with a unit (50G, 500MiB), "
               f"or none ({none})")
    if isinstance(value, bool):
        raise ValueError(f"{name} = {value!r}: {allowed}")
    if isinstance(value, int):
        n = value
    else:
        m = _SIZE.match(str(value).lower())
        if m is None or m.group(2) not in _UNITS:
            raise ValueError(f"{name} = {value!r}: {allowed}")
        n = int(float(m.group(1)) * _UNITS[m.group(2)])
    if not 0 <= n <= QUOTA_BYTES_MAX:
        raise ValueError(f"{name} = {value!r}: {allowed}")
    return n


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

    # Durability (docs/operations.md, "Retention, quota and pins"): None keeps results forever and
    # sets no quota. Read from the environment by the names below; a bad value stops the start with
    # an error naming the variable, the value and the allowed range (`_retention_days`, `_quota`).
    result_retention_days: int | None = Field(
        None, description="purge the result of a finished, unpinned job this many days after it ended "
                          f"({RETENTION_DAYS_RANGE[0]} to {RETENTION_DAYS_RANGE[1]}; None: keep forever)",
        validation_alias=AliasChoices(RETENTION_ENV, "result_retention_days"))
    user_quota_bytes: int | None = Field(
        None, description="stored result bytes per user at or above which new jobs are refused (409); "
                          "a user row may set its own (`nacrelab user quota`); None: no quota",
        validation_alias=AliasChoices(QUOTA_ENV, "user_quota_bytes"))
    retention_interval_s: float = Field(3600.0, gt=0, description="time between two retention sweeps [s]")

    # The dashboard's static files (served at / when the folder has an index.html).
    frontend_dir: Path = Field(Path(__file__).resolve().parents[2] / "frontend")

    # Scheduling: dispatcher, sync, reaper (one loop; one API process holds it through a Redis lock).
    scheduler_enabled: bool = True
    scheduler_interval_s: float = Field(1.0, gt=0)
    dispatch_window: int = Field(2, ge=1, description="jobs sent to the broker and not yet started; a "
                                 "newcomer's job waits behind at most this many")
    max_attempts: int = Field(3, ge=1, description="deliveries of one job before it is failed")
    heartbeat_grace_s: float = Field(10.0, ge=0, description="missing-heartbeat time before requeue [s]")

    @field_validator("result_retention_days", mode="before")
    @classmethod
    def _retention_days(cls, value: object) -> int | None:
        return parse_retention_days(value, RETENTION_ENV)

    @field_validator("user_quota_bytes", mode="before")
    @classmethod
    def _quota(cls, value: object) -> int | None:
        return parse_bytes(value, QUOTA_ENV)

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


def settings_error_lines(exc: Exception) -> list[str] | None:
    """The lines that say what is wrong with a bad NACRELAB_* setting (the validators' own text: the
    variable, the value and the range), one per field; None if `exc` is not a Settings error."""
    from pydantic import ValidationError

    if not isinstance(exc, ValidationError) or exc.title != "Settings":
        return None
    return [f"configuration: {err['msg'].removeprefix('Value error, ')}" for err in exc.errors()]
