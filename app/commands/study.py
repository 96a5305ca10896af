"""`hierctl study`: the paper's findings as rates over many worlds (every run a Dask task).

The study and its runs are stored in the database (``HIERCTL_DATABASE_URL``, default the
SQLite file of ``hierctl serve``) as ordinary runs, so the API and the dashboard show them and
the same command after a kill resumes: succeeded runs are skipped, the others go on from their
last stored day. The statistics are computed from the stored days (app/studies.py,
sim/study.py) and written with the per-run table and three figures to ``--out``.
"""

from __future__ import annotations

import csv
import json
import sys
import time
from contextlib import ExitStack
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from pydantic import ValidationError

from app.commands import checks
from app.commands.checks import bad, output_dir
from app.schemas.studies import StudyCreate
from app.study_files import CSV_COLUMNS, csv_row
from sim.config_file import read_config_file

if TYPE_CHECKING:
    from sqlalchemy.orm import Session, sessionmaker

    from app.bootstrap import Database
    from app.settings import Settings

POLL_S = 1.0


def _floats(text: str, option: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise bad(option, f"{text!r} is not a comma-separated list of numbers") from None


def _overrides(path: Path | None) -> dict[str, Any]:
    """The config file as overrides (JSON or TOML); validated with the study."""
    if path is None:
        return {}
    try:
        return read_config_file(path)
    except ValueError as e:
        raise bad("--config", str(e)) from None


def _spec(**fields: Any) -> StudyCreate:
    try:
        return StudyCreate(**fields)
    except ValidationError as e:
        err = e.errors()[0]
        field = ".".join(str(p) for p in err["loc"]) or "study"
        option = {"p_e": "--pe", "seeds": "--seeds", "replan": "--replan"}.get(
            field.split(".")[0], f"--{field.split('.')[0].replace('_', '-')}"
        )
        raise bad(option, str(err["msg"]).removeprefix("Value error, ")) from None


def _eta(done: int, total: int, done0: int, elapsed: float) -> str:
    """Remaining time from the days stored since this command started (not before)."""
    rate = (done - done0) / elapsed if elapsed > 0 else 0.0
    if done >= total:
        return "0 s"
    if rate <= 0:
        return "?"
    left = (total - done) / rate
    return f"{left / 60:.0f} min" if left >= 120 else f"{left:.0f} s"


def study(
    ctx: typer.Context,
    seeds: Annotated[str | None, typer.Option(help="Worlds: e.g. 0-49 or 0,3,7.")] = None,
    preset_name: Annotated[str, typer.Option("--preset", help="Named preset.")] = "paper",
    pe: Annotated[str, typer.Option("--pe", help="P_E values, comma-separated.")] = "0.5,0.95",
    replan: Annotated[
        str, typer.Option(help="Re-plan modes, comma-separated: never, on_divergence.")
    ] = "never,on_divergence",
    days: Annotated[int | None, typer.Option(min=1, help="Days per run.")] = None,
    config: Annotated[
        Path | None, typer.Option("--config", help="JSON/TOML file overriding the preset.")
    ] = None,
    conditioned: Annotated[
        bool,
        typer.Option(
            "--conditioned",
            help="Also the conditioned population (worlds redrawn until every customer is "
            "reachable under the priors), reported beside the unconditioned one.",
        ),
    ] = False,
    max_fail_rate: Annotated[
        float | None,
        typer.Option(
            help="Risk threshold: recommend the P_E serving the most customers "
            "whose failed vehicle-day rate stays under it (upper 95 % bound)."
        ),
    ] = None,
    out: Annotated[Path, typer.Option(help="Output directory.")] = Path("out/study"),
    jobs: Annotated[
        int, typer.Option(min=1, help="Worker processes of the embedded Dask cluster.")
    ] = 2,
    scheduler: Annotated[
        str | None,
        typer.Option(
            envvar="HIERCTL_SCHEDULER",
            help="Run on this Dask scheduler (tcp://HOST:8786; its workers need hierctl and "
            "to reach the database at its URL) instead of an embedded cluster of --jobs "
            "processes.",
        ),
    ] = None,
    database_url: Annotated[
        str | None, typer.Option(help="SQLAlchemy URL (default: HIERCTL_DATABASE_URL / SQLite).")
    ] = None,
) -> None:
    """Every (seed, P_E, replan) run as one task; rates with 95 % intervals, paired tests,
    figures. Resumable: the same command skips what is stored. `hierctl study compare A B`
    tests two studies for equivalence."""
    if ctx.invoked_subcommand is not None:
        return
    if seeds is None:
        raise bad("--seeds", "required: the worlds of the study, e.g. --seeds 0-49")

    req = _spec(
        preset=preset_name,
        seeds=seeds,
        p_e=_floats(pe, "--pe"),
        replan=[m.strip() for m in replan.split(",") if m.strip()],
        days=days,
        config=_overrides(config),
        conditioned=conditioned,
        max_fail_rate=max_fail_rate,
    )
    given = {} if database_url is None else {"database_url": database_url}
    settings = checks.load_settings(given)
    # the server's cap on a study's runs guards a shared service; this is the user's own.
    # The study's cluster: --scheduler, else an embedded one of --jobs processes; its
    # database is upgraded first, whatever HIERCTL_STARTUP_TASKS says
    settings = settings.model_copy(
        update={
            "max_study_runs": 10**6,
            "scheduler": scheduler,
            "run_workers": jobs,
            "startup_tasks": True,
        }
    )
    _study(req, settings, given, out)


def _study(req: StudyCreate, settings: Settings, given: dict[str, str], out: Path) -> None:
    url = checks.database_url(settings, given)
    output_dir(out)  # before any run: a bad --out must not cost them
    from app.bootstrap import open_database
    from app.errors import InvalidInput
    from app.studies import create_study, resume_study, run_ids

    with ExitStack() as stack:
        with checks.database_errors(url):
            db = stack.enter_context(open_database(settings))
        try:
            with db.factory.begin() as s:
                row, new = create_study(s, req, settings)
                resumed = [] if new else resume_study(s, row.id)
                study_id, ids = row.id, run_ids(s, row.id)
        except InvalidInput as e:
            option = {"preset": "--preset"}.get(e.field or "", "--config")
            raise bad(option, f"{e.field}: {e}" if e.field else str(e)) from None
        how = "new" if new else f"stored; {len(resumed)} runs resumed"
        typer.echo(f"study {study_id} ({how}): {len(ids)} runs, database {_shown(url)}")
        workers = _execute(db, settings, study_id, ids)
        _report(db.factory, study_id, req.max_fail_rate, out, workers)


def _shown(url: str) -> str:
    from sqlalchemy.engine import make_url

    return make_url(url).render_as_string(hide_password=True)


def _execute(db: Database, settings: Settings, study_id: int, ids: list[int]) -> int | None:
    """Supervise the study's runs on the cluster until none is active; a progress line.
    The cluster's workers (None: nothing was left to run)."""
    from app.bootstrap import ServiceSettings, open_service
    from app.execution.batch import kill_embedded_workers
    from app.execution.cluster import SchedulerUnreachable
    from app.studies import get_study, study_out

    with db.factory() as s:
        p = study_out(s, get_study(s, study_id), with_stats=False).progress
    if p.runs_active == 0:
        return None
    config = ServiceSettings(settings, watch_s=POLL_S, runs=frozenset(ids), first_tick=True)
    with ExitStack() as stack:
        try:
            service = stack.enter_context(open_service(config, db))
        except SchedulerUnreachable as e:
            raise bad("--scheduler", str(e)) from None
        supervisor, client = service.supervisor, service.client
        try:
            _follow(db.factory, study_id, p.days_done)
        except KeyboardInterrupt:
            supervisor.stop()
            if not settings.scheduler:
                supervisor.interrupt_submitted()
                kill_embedded_workers(client)
            else:
                from app.studies import cancel_study

                with db.factory.begin() as s:
                    cancel_study(s, study_id)
            typer.echo("\ninterrupted: the same command resumes the study from its stored days")
            raise typer.Exit(130) from None
        supervisor.stop()
        return len(client.scheduler_info()["workers"])


def _follow(factory: sessionmaker[Session], study_id: int, days0: int) -> None:
    """Until no run is active: a bar (a terminal) or a line per finished run (a log)."""
    from app.studies import get_study, study_out

    t0, tty, shown = time.monotonic(), sys.stdout.isatty(), -1
    while True:
        with factory() as s:
            p = study_out(s, get_study(s, study_id), with_stats=False).progress
        eta = _eta(p.days_done, p.days_total, days0, time.monotonic() - t0)
        line = (
            f"runs {p.runs_done}/{p.runs_total} done, {p.runs_failed} failed; "
            f"failed vehicle-days {p.failed_vehicle_days}; days {p.days_done}/{p.days_total}; "
            f"ETA {eta}"
        )
        if tty:
            typer.echo("\r" + line.ljust(100), nl=False)
        elif p.runs_done != shown:
            typer.echo(f"{line} ({time.monotonic() - t0:.0f} s)")
        shown = p.runs_done
        if p.runs_active == 0:
            if tty:
                typer.echo()
            return
        time.sleep(POLL_S)


def _report(
    factory: sessionmaker[Session],
    study_id: int,
    max_fail_rate: float | None,
    out: Path,
    workers: int | None,
) -> None:
    """study.json, study.csv, the figures, and the summary on the terminal."""
    from app.studies import get_study, study_out, study_span_s, study_stats, study_table
    from sim.figures import study as study_figures
    from sim.study import summary_lines

    with factory() as s:
        row = get_study(s, study_id)
        progress = study_out(s, row, with_stats=False)
        stats = study_stats(s, row, max_fail_rate)
        table = study_table(s, study_id)
        span_s = study_span_s(s, study_id)
    record = {
        "study": study_id,
        **progress.model_dump(mode="json", exclude={"stats"}),
        "span_s": span_s,  # first run started to last finished, over every invocation
        "workers": workers,  # of this invocation's cluster (None: nothing was left to run)
        "stats": stats,
        "runs": table,
    }
    (out / "study.json").write_text(json.dumps(record, indent=2, ensure_ascii=False))
    with (out / "study.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, CSV_COLUMNS)
        w.writeheader()
        for r in table:
            w.writerow(csv_row(r))
    figures = study_figures.plot(stats, out)
    for line in summary_lines(stats):
        typer.echo(line)
    if not stats["complete"]:
        typer.echo(f"{progress.progress.runs_total - progress.progress.runs_succeeded} runs did "
                   "not succeed (see study.csv); the same command resumes them")  # fmt: skip
    names = ", ".join(p.name for p in figures)
    typer.echo(f"wrote {out / 'study.json'}, {out / 'study.csv'}, {names}")
