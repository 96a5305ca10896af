"""SQLAlchemy 2.x models of the run history. Alembic owns the schema (``migrations/``).

A run lives on a world (config + seed); its history is one row per finished day, per vehicle
and day, per plan the vehicle received (with its stops), one trace per vehicle and day, one
row per edge observation (the memory of SA1's learning) and per edge bounds by day, and the
events the stream serves. Child rows go with their run (``ON DELETE CASCADE``).
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any, ClassVar

from sqlalchemy import (
    JSON,
    BigInteger,
    Boolean,
    CheckConstraint,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
)
from sqlalchemy.engine import Dialect
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

from app.status import RunStatus, status_check_sql

DB_INT_MAX = 2**63 - 1  # the largest INTEGER SQLite (and BIGINT) holds: ids, seeds, days


# Ids, seeds, days, vehicles and nodes are 64-bit, as SQLite's integers are: the API accepts
# them up to 2^63 − 1 and PostgreSQL's INTEGER (and SERIAL ids) end at 2^31 − 1, where a
# lookup of a larger id failed instead of giving 404. SQLite keeps INTEGER: only "INTEGER
# PRIMARY KEY" is its rowid, the id the database hands out. (worker_pid, generation and
# attempt stay Integer: pids and claim counts.)
BigInt = BigInteger().with_variant(Integer(), "sqlite")


def utcnow() -> datetime:
    """Now, aware, in UTC: the only clock the service stores (:class:`UTCDateTime`)."""
    return datetime.now(UTC)


class UTCDateTime(TypeDecorator[datetime]):
    """A UTC instant: binds aware datetimes, always gives back aware UTC datetimes.

    PostgreSQL stores ``TIMESTAMP WITH TIME ZONE``; SQLite, which has no time zones, keeps
    the naive UTC text it always held (``2026-01-01 00:00:00.000000``), so existing files
    stay valid. A naive datetime is refused (``ValueError``): whether it meant UTC or local
    time cannot be known, and guessing would shift stored instants silently.
    """

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None or value.utcoffset() is None:
            raise ValueError(f"naive datetime {value!r}: give an aware one (app.db.models.utcnow)")
        value = value.astimezone(UTC)
        return value.replace(tzinfo=None) if dialect.name == "sqlite" else value

    def process_result_value(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


class Base(DeclarativeBase):
    type_annotation_map: ClassVar = {
        dict[str, Any]: JSON,
        list[Any]: JSON,
        int: BigInt,
        datetime: UTCDateTime,
    }


class WorldRow(Base):
    """A world: generated (its config and seed; regenerated from them) or uploaded (a world
    file or instance, ``seed`` NULL: each run draws the edges the file leaves out with its
    own seed). Migration 0006 added the uploaded kind."""

    __tablename__ = "worlds"
    __table_args__ = (UniqueConstraint("key", name="uq_worlds_key"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    key: Mapped[str] = mapped_column(String(64))  # sha256 of (config, seed) or of the upload
    seed: Mapped[int | None] = mapped_column(BigInt, nullable=True)
    config: Mapped[dict[str, Any]] = mapped_column(JSON)  # the WorldConfig (with its layout)
    n_nodes: Mapped[int] = mapped_column(BigInt)
    positions: Mapped[list[Any]] = mapped_column(JSON)
    kinds: Mapped[list[Any]] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    # "generated", or the uploaded file's format: toml, json, evrp, evrptw
    source: Mapped[str] = mapped_column(String(16), default="generated", server_default="generated")
    name: Mapped[str | None] = mapped_column(String(200), nullable=True)
    description: Mapped[str | None] = mapped_column(Text, nullable=True)
    text: Mapped[str | None] = mapped_column(Text, nullable=True)  # the upload as sent
    warnings: Mapped[list[Any] | None] = mapped_column(JSON, nullable=True)


class RunRow(Base):
    """One run: its config, status and progress. Days are numbered first_day .. last_day."""

    __tablename__ = "runs"
    # AUTOINCREMENT: a deleted run's id is never handed out again (migration 0003)
    __table_args__ = (
        Index("ix_runs_status", "status"),
        CheckConstraint(status_check_sql(), name="ck_runs_status"),  # migration 0008
        {"sqlite_autoincrement": True},
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    world_id: Mapped[int] = mapped_column(ForeignKey("worlds.id"))
    status: Mapped[str] = mapped_column(String(16), default=RunStatus.QUEUED.value)
    preset: Mapped[str] = mapped_column(String(64))
    seed: Mapped[int] = mapped_column(BigInt)
    p_e: Mapped[float] = mapped_column(Float)
    replan: Mapped[str] = mapped_column(String(32))
    config: Mapped[dict[str, Any]] = mapped_column(JSON)  # the full RunConfig
    first_day: Mapped[int] = mapped_column(BigInt, default=1)
    last_day: Mapped[int] = mapped_column(BigInt)  # the day the run runs to (inclusive)
    days_done: Mapped[int] = mapped_column(BigInt, default=0)
    continue_from_id: Mapped[int | None] = mapped_column(
        ForeignKey("runs.id", ondelete="SET NULL"), nullable=True
    )
    cancel_requested: Mapped[bool] = mapped_column(Boolean, default=False)
    # token of the worker execution that owns the run while it is running: a worker left
    # behind by a dead server finds it changed and stops without writing
    claim: Mapped[str | None] = mapped_column(String(36), nullable=True)
    worker_pid: Mapped[int | None] = mapped_column(Integer, nullable=True)
    # the run's lease, renewed by the worker executing it (migration 0004)
    lease_expires_at: Mapped[datetime | None] = mapped_column(UTCDateTime, nullable=True)
    day_started_at: Mapped[datetime | None] = mapped_column(UTCDateTime, nullable=True)
    worker: Mapped[str | None] = mapped_column(String(255), nullable=True)  # its Dask address
    # bumped each time the run is queued; attempt: claims of the run in this generation
    generation: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    attempt: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime, nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime, nullable=True)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow, onupdate=utcnow)

    world: Mapped[WorldRow] = relationship()


class DayRow(Base):
    """One finished day of a run: the summary row of the CLI's table."""

    __tablename__ = "days"
    __table_args__ = (UniqueConstraint("run_id", "day", name="uq_days_run_day"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))
    day: Mapped[int] = mapped_column(BigInt)
    customers_planned: Mapped[int] = mapped_column(BigInt)
    customers_served: Mapped[int] = mapped_column(BigInt)
    failures: Mapped[int] = mapped_column(BigInt)
    stranded: Mapped[int] = mapped_column(BigInt)
    replans: Mapped[int] = mapped_column(BigInt)
    min_soc_planned: Mapped[float | None] = mapped_column(Float, nullable=True)
    min_soc_actual: Mapped[float | None] = mapped_column(Float, nullable=True)
    unserved: Mapped[list[Any]] = mapped_column(JSON)
    unservable: Mapped[list[Any]] = mapped_column(JSON)
    planning_s: Mapped[float] = mapped_column(Float)
    wall_s: Mapped[float] = mapped_column(Float)
    finished_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    # Level 0's record of the day (sim.quality.day_quality; migration 0007); NULL on days
    # stored before it
    level0: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)


class VehicleDayRow(Base):
    """One vehicle on one day: served counts, min SOC, failure flags, visits."""

    __tablename__ = "vehicle_days"
    __table_args__ = (UniqueConstraint("run_id", "day", "vehicle", name="uq_vehicle_days"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))
    day: Mapped[int] = mapped_column(BigInt)
    vehicle: Mapped[int] = mapped_column(BigInt)
    customers_planned: Mapped[int] = mapped_column(BigInt)
    customers_served: Mapped[int] = mapped_column(BigInt)
    min_soc_planned: Mapped[float | None] = mapped_column(Float, nullable=True)
    min_soc_actual: Mapped[float | None] = mapped_column(Float, nullable=True)
    stranded: Mapped[bool] = mapped_column(Boolean)
    late: Mapped[bool] = mapped_column(Boolean)
    returned: Mapped[bool] = mapped_column(Boolean)
    failed: Mapped[bool] = mapped_column(Boolean)
    end_time: Mapped[float] = mapped_column(Float)
    visits: Mapped[list[Any]] = mapped_column(JSON)
    divergences: Mapped[list[Any]] = mapped_column(JSON)


class PlanRow(Base):
    """π1,i as the vehicle received it: at the day start (seq 0) or as a re-plan."""

    __tablename__ = "plans"
    __table_args__ = (Index("ix_plans_run_day", "run_id", "day"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))
    day: Mapped[int] = mapped_column(BigInt)
    vehicle: Mapped[int] = mapped_column(BigInt)
    seq: Mapped[int] = mapped_column(BigInt)
    time: Mapped[float] = mapped_column(Float)
    cause: Mapped[str] = mapped_column(Text)
    feasible: Mapped[bool] = mapped_column(Boolean)
    served: Mapped[list[Any]] = mapped_column(JSON)

    stops: Mapped[list[PlanStopRow]] = relationship(
        order_by="PlanStopRow.seq", cascade="all, delete-orphan", passive_deletes=True
    )


class PlanStopRow(Base):
    """One stop of a plan (eq. planagenti): node, SOC_ref, k_ref and the charge time there."""

    __tablename__ = "plan_stops"

    id: Mapped[int] = mapped_column(primary_key=True)
    plan_id: Mapped[int] = mapped_column(ForeignKey("plans.id", ondelete="CASCADE"), index=True)
    seq: Mapped[int] = mapped_column(BigInt)
    node: Mapped[int] = mapped_column(BigInt)
    soc_ref: Mapped[float] = mapped_column(Float)
    k_ref: Mapped[float] = mapped_column(Float)
    charge_time: Mapped[float] = mapped_column(Float)


class TraceRow(Base):
    """Executed trace of a vehicle-day (npz of its columns) and its traversals with π0."""

    __tablename__ = "traces"
    __table_args__ = (UniqueConstraint("run_id", "day", "vehicle", name="uq_traces"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))
    day: Mapped[int] = mapped_column(BigInt)
    vehicle: Mapped[int] = mapped_column(BigInt)
    n_steps: Mapped[int] = mapped_column(BigInt)
    data: Mapped[bytes | None] = mapped_column(LargeBinary, nullable=True)
    traversals: Mapped[list[Any]] = mapped_column(JSON)


class EdgeObservationRow(Base):
    """ô1: one arrival's edge totals (T, E). ``inherited`` rows came with ``continue_from``."""

    __tablename__ = "edge_observations"
    __table_args__ = (Index("ix_edge_obs_run_edge", "run_id", "i", "j"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))
    day: Mapped[int] = mapped_column(BigInt)
    vehicle: Mapped[int] = mapped_column(BigInt)
    i: Mapped[int] = mapped_column(BigInt)  # undirected key: i < j
    j: Mapped[int] = mapped_column(BigInt)
    from_node: Mapped[int] = mapped_column(BigInt)
    to_node: Mapped[int] = mapped_column(BigInt)
    time: Mapped[float] = mapped_column(Float)
    energy: Mapped[float] = mapped_column(Float)
    arrival_time: Mapped[float] = mapped_column(Float)
    inherited: Mapped[bool] = mapped_column(Boolean, default=False)
    source_run_id: Mapped[int | None] = mapped_column(BigInt, nullable=True)


class EdgeBoundRow(Base):
    """m̂1 of one edge at the end of a day (eq. pe); day first_day − 1 is the starting model."""

    __tablename__ = "edge_bounds"
    __table_args__ = (
        UniqueConstraint("run_id", "day", "i", "j", name="uq_edge_bounds"),
        Index("ix_edge_bounds_run_edge_day", "run_id", "i", "j", "day"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))
    day: Mapped[int] = mapped_column(BigInt)
    i: Mapped[int] = mapped_column(BigInt)
    j: Mapped[int] = mapped_column(BigInt)
    count: Mapped[int] = mapped_column(BigInt)
    time_lo: Mapped[float] = mapped_column(Float)
    time_hi: Mapped[float] = mapped_column(Float)
    energy_lo: Mapped[float] = mapped_column(Float)
    energy_hi: Mapped[float] = mapped_column(Float)


class EventRow(Base):
    """What the event stream serves: run start/end, day finished, arrival, re-plan, failure."""

    __tablename__ = "events"
    __table_args__ = (Index("ix_events_run_id", "run_id", "id"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))
    kind: Mapped[str] = mapped_column(String(32))
    day: Mapped[int | None] = mapped_column(BigInt, nullable=True)
    data: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class StudyRow(Base):
    """A study: a grid of runs over worlds, P_E and re-planning modes (migration 0005)."""

    __tablename__ = "studies"
    __table_args__ = (
        UniqueConstraint("key", name="uq_studies_key"),
        {"sqlite_autoincrement": True},
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    key: Mapped[str] = mapped_column(String(64))  # sha256 of the spec: the same study twice
    spec: Mapped[dict[str, Any]] = mapped_column(JSON)
    n_runs: Mapped[int] = mapped_column(BigInt)  # distinct runs (a shared world counts once)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)

    cells: Mapped[list[StudyRunRow]] = relationship(
        order_by="StudyRunRow.id", cascade="all, delete-orphan", passive_deletes=True
    )


class StudyRunRow(Base):
    """One cell of a study (population, seed, P_E, replan) and the run that fills it."""

    __tablename__ = "study_runs"
    __table_args__ = (
        UniqueConstraint(
            "study_id", "population", "seed", "p_e", "replan", name="uq_study_runs_cell"
        ),
        Index("ix_study_runs_run_id", "run_id"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"))
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))
    population: Mapped[str] = mapped_column(String(16))  # "all" or "conditioned"
    seed: Mapped[int] = mapped_column(BigInt)
    p_e: Mapped[float] = mapped_column(Float)
    replan: Mapped[str] = mapped_column(String(32))


class DatabaseIdentityRow(Base):
    """The database's one identity row, drawn at its creation (migration 0009)."""

    __tablename__ = "database_identity"

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class IdempotencyKeyRow(Base):
    """An ``Idempotency-Key`` of a create request and what it created (migration 0009)."""

    __tablename__ = "idempotency_keys"
    __table_args__ = (
        UniqueConstraint("endpoint", "key", name="uq_idempotency_keys_endpoint_key"),
        Index("ix_idempotency_keys_run_id", "run_id"),
        Index("ix_idempotency_keys_study_id", "study_id"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    endpoint: Mapped[str] = mapped_column(String(32))  # "POST /runs", "POST /studies"
    key: Mapped[str] = mapped_column(String(255))
    request_hash: Mapped[str] = mapped_column(String(64))  # sha256 of the body's JSON
    run_id: Mapped[int | None] = mapped_column(
        ForeignKey("runs.id", ondelete="CASCADE"), nullable=True
    )
    study_id: Mapped[int | None] = mapped_column(
        ForeignKey("studies.id", ondelete="CASCADE"), nullable=True
    )
    status: Mapped[int] = mapped_column(Integer)  # the first answer's HTTP status
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
