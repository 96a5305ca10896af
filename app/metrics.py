"""``GET /metrics``: how the service is, in Prometheus's text format (prometheus-client).

Two kinds of figures, each from where it is true:

- this server process's own: HTTP latency by method, route (its template, e.g.
  ``/api/v1/runs/{run_id}``: bounded labels) and status; the write line of app/admission.py
  (writes handled now, waiting, turned away); ``POST /plan``'s computations by outcome;
- the database's, read at each scrape (every process that serves the database agrees on
  them, whichever is scraped): runs by status (``status="queued"`` is the queue depth), and,
  since this process started, each finished day's wall time (a histogram) and the runs'
  state changes by action (``take_over``: a run resumed by a task after its worker was lost;
  ``resume``: requeued after it stopped; ``fail``, ``interrupt``, ...). The history is read
  incrementally (rows after the last one seen), so a scrape costs what happened since the
  previous one.
"""

from __future__ import annotations

import re
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from prometheus_client import CollectorRegistry, Counter, Histogram
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, Metric
from prometheus_client.registry import Collector
from sqlalchemy import func, select
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker
from starlette.routing import compile_path
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.admission import WriteLine
from app.db.models import DayRow, EventRow, RunRow
from app.status import RunStatus

# a day of the paper preset takes ~1 s of CPU; a 100-customer world's, minutes
DAY_BUCKETS = (0.1, 0.25, 0.5, 1, 2, 5, 10, 30, 60, 120, 300, 900, 1800)
LATENCY_BUCKETS = (0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60)
_TRANSITION_KINDS = ("queued", "run_finished", "run_started")


class HistoryCollector(Collector):
    """The database's figures, read at each scrape (see the module doc)."""

    def __init__(self, factory: sessionmaker[Session]) -> None:
        self.factory = factory
        self._lock = threading.Lock()
        # collected through this collector, after the refresh that brings them up to date
        self.days = Histogram(
            "hierctl_day_duration_seconds",
            "Wall time of each run day stored since this server process started.",
            buckets=DAY_BUCKETS,
            registry=None,
        )
        self.transitions = Counter(
            "hierctl_run_transitions",
            "Runs' state changes stored since this server process started, by action.",
            ["action"],
            registry=None,
        )
        self._after_day = self._after_event = 0
        self._started = False

    def _start(self, s: Session) -> None:
        """Count from now on: the rows stored before this process started are not ours."""
        self._after_day = s.scalar(select(func.max(DayRow.id))) or 0
        self._after_event = s.scalar(select(func.max(EventRow.id))) or 0
        self._started = True

    def refresh(self) -> dict[str, int]:
        """Read what was stored since the last scrape; the runs' count by status."""
        with self._lock, self.factory() as s:
            if not self._started:
                self._start(s)
            days = s.execute(
                select(DayRow.id, DayRow.wall_s).where(DayRow.id > self._after_day)
            ).all()
            for day_id, wall_s in days:
                self.days.observe(wall_s)
                self._after_day = max(self._after_day, day_id)
            # up to the newest event now: the arrivals and the rest between the state
            # changes are not scanned again, and none committed meanwhile is skipped
            newest = s.scalar(select(func.max(EventRow.id))) or self._after_event
            events = s.execute(
                select(EventRow.kind, EventRow.data).where(
                    EventRow.id > self._after_event,
                    EventRow.id <= newest,
                    EventRow.kind.in_(_TRANSITION_KINDS),
                )
            ).all()
            for kind, data in events:
                self.transitions.labels(_action(kind, data)).inc()
            self._after_event = newest
            by_status = dict(
                s.execute(select(RunRow.status, func.count()).group_by(RunRow.status)).all()
            )
        return {st.value: int(by_status.get(st.value, 0)) for st in RunStatus}

    def collect(self) -> Iterator[Metric]:
        runs = GaugeMetricFamily(
            "hierctl_runs", "Runs in the database by status (queued: the queue depth).",
            labels=["status"],
        )  # fmt: skip
        up = GaugeMetricFamily(
            "hierctl_database_up", "Whether the last scrape could read the database."
        )
        try:
            counts = self.refresh()
        except SQLAlchemyError:
            up.add_metric([], 0)
            yield up
            return
        for status, n in counts.items():
            runs.add_metric([status], n)
        up.add_metric([], 1)
        yield from (runs, up, *self.days.collect(), *self.transitions.collect())


def _action(kind: str, data: Any) -> str:
    """The action of a state-change event: ``create`` (a new run), a start is ``claim`` or,
    after a lost worker, ``take_over`` (the runner says which), else the event's action."""
    if kind == "run_started":
        return "take_over" if isinstance(data, dict) and data.get("taken_over") else "claim"
    action = data.get("action") if isinstance(data, dict) else None
    if kind == "queued" and not action:  # lifecycle.create_queued: the run's first event
        return "create"
    return str(action or kind)


class LineCollector(Collector):
    """The write line's state (app/admission.py)."""

    def __init__(self, line: WriteLine) -> None:
        self.line = line

    def collect(self) -> Iterator[Metric]:
        active = GaugeMetricFamily("hierctl_write_line_active", "Writes being handled now.")
        active.add_metric([], self.line.active)
        waiting = GaugeMetricFamily("hierctl_write_line_waiting", "Writes waiting in line.")
        waiting.add_metric([], self.line.waiting)
        rejected = CounterMetricFamily(
            "hierctl_write_line_rejected", "Writes answered 503: the line stayed full."
        )
        rejected.add_metric([], self.line.rejected)
        yield from (active, waiting, rejected)


class Metrics:
    """One server process's registry: its HTTP histogram and the collectors above."""

    def __init__(self, line: WriteLine) -> None:
        self.registry = CollectorRegistry()
        self.http = Histogram(
            "hierctl_http_request_duration_seconds",
            "HTTP requests by method, route template and status.",
            ["method", "route", "status"],
            buckets=LATENCY_BUCKETS,
            registry=self.registry,
        )
        self.plans = Histogram(
            "hierctl_plan_duration_seconds",
            "POST /plan computations by outcome: optimal; stopped at a work bound (labels, "
            "seconds) with the best plan so far; busy (429), failed (503), invalid (422).",
            ["outcome"],
            buckets=LATENCY_BUCKETS,
            registry=self.registry,
        )
        self.registry.register(LineCollector(line))
        self.history: HistoryCollector | None = None

    def watch_history(self, factory: sessionmaker[Session]) -> None:
        """Read the database's figures at each scrape (once the database is open)."""
        if self.history is None:
            self.history = HistoryCollector(factory)
            self.registry.register(self.history)
            self.history.refresh()  # counts start now


class RouteTemplates:
    """The path template a request path matches (``/api/v1/runs/{run_id}``), from the
    application's OpenAPI paths: labels that do not grow with the ids asked for. Read on
    first use (the routes are all in place by then); a path of no route is
    ``<unmatched>``, the dashboard's files ``/static/{path}``."""

    def __init__(self, paths: Callable[[], Iterable[str]]) -> None:
        self._paths = paths
        self._compiled: list[tuple[re.Pattern[str], str]] | None = None

    def __call__(self, path: str) -> str:
        if self._compiled is None:
            self._compiled = [(compile_path(p)[0], p) for p in self._paths()]
        for regex, template in self._compiled:
            if regex.match(path):
                return template
        if path.startswith("/static/"):
            return "/static/{path}"
        return "<unmatched>"


class HttpMetrics:
    """ASGI middleware: every HTTP request's duration into ``metrics.http``."""

    def __init__(self, app: ASGIApp, metrics: Metrics, templates: RouteTemplates) -> None:
        self.app, self.metrics, self.templates = app, metrics, templates

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        t0 = time.perf_counter()
        status = 500  # an exception before the response started

        async def sent(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, sent)
        finally:
            route = self.templates(scope["path"])
            self.metrics.http.labels(scope["method"], route, str(status)).observe(
                time.perf_counter() - t0
            )
