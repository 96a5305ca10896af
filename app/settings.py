"""Service settings, read from ``HIERCTL_*`` environment variables (pydantic-settings).

``HIERCTL_DATABASE_URL`` takes any SQLAlchemy URL; without it the history is one SQLite file
``hierctl.db`` in ``HIERCTL_DATA_DIR`` (default ``./data``).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Everything the service needs to start; every field is an ``HIERCTL_<NAME>`` variable."""

    model_config = SettingsConfigDict(env_prefix="HIERCTL_", extra="ignore")

    data_dir: Path = Field(Path("data"), description="Directory of the default SQLite file.")
    database_url: str | None = Field(
        None, description="Any SQLAlchemy URL; default: sqlite:///<data_dir>/hierctl.db."
    )
    scheduler: str | None = Field(
        None,
        description="Address of a Dask scheduler (tcp://HOST:8786) that executes the runs; "
        "default: an embedded LocalCluster of run_workers processes.",
    )
    run_workers: int = Field(
        2, ge=1, le=64, description="Worker processes of the embedded cluster (one thread each)."
    )
    lease_s: float = Field(
        30.0,
        gt=0,
        description="A run's lease: renewed by its worker every third of this; a lease not "
        "renewed for this long has expired and the run resumes on another worker [s].",
    )
    run_attempts: int = Field(
        3,
        ge=1,
        description="Claims of a run per start (its first and each take-over after a lost "
        "worker): losing its worker this many times fails it (resumable).",
    )
    run_worker_nice: int = Field(
        0,
        ge=0,
        le=19,
        description="Niceness added to the run workers: > 0 gives request handling the CPU "
        "first (for a dedicated machine; on a shared one it starves the runs).",
    )
    day_timeout_s: float = Field(
        1800.0,
        ge=0,
        description="A run whose day has not been stored this long after it began is failed "
        "(resumable) and its worker restarted: a hung solver or worker [s]; 0: no limit.",
    )
    sqlite_busy_timeout_ms: int = Field(
        30_000, ge=0, description="How long a SQLite writer waits for the lock [ms]."
    )
    db_pool_size: int = Field(
        10, ge=1, le=1000, description="Database connections each server process keeps open."
    )
    db_max_overflow: int = Field(
        10, ge=0, le=1000, description="Connections a server process may open beyond the pool."
    )
    db_pool_timeout_s: float = Field(
        10.0,
        gt=0,
        description="How long a request waits for a free database connection before it is "
        "a 503 with Retry-After [s].",
    )
    write_concurrency: int = Field(
        8,
        ge=1,
        le=1000,
        description="Writing requests (POST, PATCH, DELETE but /plan) a server process "
        "handles at once; more wait in line, so reads keep connections (keep it below "
        "db_pool_size).",
    )
    write_wait_s: float = Field(
        10.0,
        ge=0,
        description="How long a writing request waits in line for its turn before it is a "
        "503 with Retry-After, having changed nothing [s].",
    )
    log_format: Literal["text", "json"] = Field(
        "text",
        description="The server's and its run tasks' log lines: text, or one JSON object "
        "per line with time, level, logger, message, run_id and day (app/logs.py).",
    )
    max_days: int = Field(365, ge=1, description="Cap on the days of one run (incl. extensions).")
    max_customers: int = Field(60, ge=1, description="Cap on customers of a run's world.")
    max_vehicles: int = Field(10, ge=1, description="Cap on the fleet size of a run's world.")
    max_plan_customers: int = Field(
        30, ge=1, description="Cap on customers of a POST /plan graph (the exact router)."
    )
    startup_tasks: bool = Field(
        True,
        description="Upgrade the database on start (hierctl serve does it once itself when it "
        "starts several server processes).",
    )
    page_size_max: int = Field(500, ge=1, description="Largest page of GET /runs.")
    max_study_runs: int = Field(
        500, ge=1, description="Cap on the runs of one study (seeds × P_E × modes × populations)."
    )
    max_body_bytes: int = Field(
        1 << 20,
        ge=1024,
        description="Largest request body: a larger one is a 413 before it is read [bytes].",
    )
    max_run_steps: int = Field(
        10_000_000,
        ge=1,
        description="Cap on a run's estimated size: control steps × vehicles × days, each "
        "vehicle-day counted as time_limit / level0.dt steps (the trace rows it may store).",
    )
    plan_concurrency: int = Field(
        2,
        ge=1,
        le=64,
        description="POST /plan computations at once per server process; "
        "one more is a 429 with Retry-After.",
    )
    plan_timeout_s: float = Field(
        30.0,
        gt=0,
        le=3600,
        description="Wall-clock limit of one POST /plan computation: "
        "past it the planner process is killed and the request is a 503 [s].",
    )
    plan_memory_mb: int = Field(
        2048,
        ge=256,
        description="Address-space limit (RLIMIT_AS) of a POST /plan planner "
        "process: beyond it the plan is a 503, the server's own memory untouched [MiB].",
    )
    plan_work_labels: int = Field(
        500_000,
        ge=1000,
        description="Work budget of each exact route search in POST /plan "
        "(labels, as Route.work counts them): past it the search returns the best route it "
        "reached and the plan says optimal: false.",
    )
    plan_work_s: float = Field(
        20.0,
        gt=0,
        description="Soft time budget of one POST /plan: past it every route "
        "search stops at its best so far (optimal: false); keep it below plan_timeout_s [s].",
    )
    shutdown_grace_s: float = Field(
        10.0,
        ge=0,
        description="On SIGTERM, how long requests still in progress may finish "
        "before they are cancelled (uvicorn's graceful-shutdown timeout) [s].",
    )
    events_poll_s: float = Field(
        0.25, gt=0, description="How often the event stream looks for new events [s]."
    )
    auto_resumes: int = Field(
        3,
        ge=0,
        description="Automatic resumes of a run the Dask scheduler's loss interrupted, once "
        "a scheduler answers again, per queueing by the API; 0: resume by hand only.",
    )

    @field_validator("database_url", "scheduler")
    @classmethod
    def _unset_if_empty(cls, v: str | None) -> str | None:
        """``HIERCTL_DATABASE_URL=`` (empty) means unset, everywhere it is read (and so for
        ``HIERCTL_SCHEDULER``)."""
        return v or None

    def url(self) -> str:
        """The database URL in force (creates the data directory for the SQLite default)."""
        if self.database_url:
            return self.database_url
        self.data_dir.mkdir(parents=True, exist_ok=True)
        return f"sqlite:///{(self.data_dir / 'hierctl.db').resolve()}"


@lru_cache
def get_settings() -> Settings:
    return Settings()
