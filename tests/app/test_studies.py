"""Studies on the database (app/studies.py), SQLite and PostgreSQL: a grid of ordinary runs,
found again by its spec, shared where conditioning left a world as drawn, cancelled, resumed
and deleted through the run state machine, its statistics computed from the stored days."""

from __future__ import annotations

import pytest
from sqlalchemy import func, select

from app.db.migrate import upgrade
from app.db.models import DayRow, RunRow, StudyRunRow
from app.db.session import make_engine, make_session_factory
from app.errors import Conflict, InvalidInput
from app.execution.runner import WorkerConfig, execute_run
from app.schemas.studies import StudyCreate
from app.settings import Settings
from app.studies import (
    cancel_study,
    create_study,
    delete_study,
    resume_study,
    run_ids,
    study_out,
    study_stats,
    study_table,
)
from sim.presets import preset
from sim.world import generate_world

SMALL = {"preset": "small", "days": 2, "p_e": [0.5, 0.95], "replan": ["never"]}


@pytest.fixture
def factory(db_url):
    upgrade(db_url)
    engine = make_engine(db_url)
    yield db_url, make_session_factory(engine)
    engine.dispose()


def _create(factory, **fields):
    with factory.begin() as s:
        study, new = create_study(s, StudyCreate(**{**SMALL, **fields}), Settings())
        return study.id, new, run_ids(s, study.id)


def test_a_study_is_a_grid_of_queued_runs_found_again_by_its_spec(factory) -> None:
    _, f = factory
    sid, new, ids = _create(f, seeds="0-2")
    assert new and len(ids) == 3 * 2
    with f() as s:
        cells = s.execute(
            select(StudyRunRow.seed, StudyRunRow.p_e, RunRow.seed, RunRow.p_e, RunRow.status)
            .join(RunRow, RunRow.id == StudyRunRow.run_id)
            .where(StudyRunRow.study_id == sid)
        ).all()
        out = study_out(s, _study(s, sid), with_stats=False)
    assert sorted((c[0], c[1]) for c in cells) == [(k, p) for k in range(3) for p in (0.5, 0.95)]
    assert all(c[0] == c[2] and c[1] == c[3] and c[4] == "queued" for c in cells)
    assert out.status == "running" and out.progress.runs_total == 6
    assert out.progress.days_total == 12 and out.progress.days_done == 0
    # the same spec (seeds written otherwise, a threshold given) is the same study
    again, new2, ids2 = _create(f, seeds=[2, 1, 0, 1], max_fail_rate=0.1)
    assert (again, new2, ids2) == (sid, False, ids)
    other, new3, _ = _create(f, seeds="0-2", days=3)
    assert new3 and other != sid


def _study(s, sid):
    from app.studies import get_study

    return get_study(s, sid)


def test_bad_specs_are_refused_naming_the_field_and_store_nothing(factory) -> None:
    _, f = factory
    with pytest.raises(InvalidInput) as e, f.begin() as s:
        create_study(s, StudyCreate(**SMALL, seeds="0-300"), Settings(max_study_runs=500))
    assert e.value.field == "seeds" and "602 runs; at most 500" in str(e.value)
    with pytest.raises(InvalidInput) as e:
        _create(f, seeds="0", config={"world": {"n_customers": 0}})
    assert e.value.field == "config.world.n_customers"
    with pytest.raises(InvalidInput) as e:
        _create(f, seeds="0", preset="nope")
    assert e.value.field == "preset"
    with f() as s:
        assert s.scalar(select(func.count()).select_from(RunRow)) == 0
    with pytest.raises(ValueError, match="between 0 and 1"):
        StudyCreate(**{**SMALL, "p_e": [0.5, 1.0]}, seeds=[0])
    with pytest.raises(ValueError, match="not a seed or a range"):
        StudyCreate(**SMALL, seeds="0-x")


def test_the_conditioned_population_shares_the_runs_of_worlds_left_as_drawn(factory) -> None:
    _, f = factory
    world = preset("small").world
    cond = world.model_copy(update={"resample_unreachable": True})
    redrawn = {k: generate_world(cond, k).draw > 0 for k in range(6)}
    assert any(redrawn.values()) and not all(redrawn.values()), redrawn  # both kinds here
    sid, _, ids = _create(f, seeds="0-5", p_e=[0.5], conditioned=True)
    with f() as s:
        cells = {
            (c.population, c.seed): c.run_id
            for c in s.scalars(select(StudyRunRow).where(StudyRunRow.study_id == sid))
        }
        cond_cfg = {
            k: s.get(RunRow, cells["conditioned", k]).config["world"]["resample_unreachable"]
            for k in range(6)
        }
    for k in range(6):
        shared = cells["all", k] == cells["conditioned", k]
        assert shared is not redrawn[k], k
        assert cond_cfg[k] is redrawn[k]  # a shared run is the unconditioned one
    assert len(ids) == 6 + sum(redrawn.values())


def test_cancel_resume_and_delete_go_through_the_run_state_machine(factory) -> None:
    url, f = factory
    sid, _, ids = _create(f, seeds="0-1")
    # one run finishes for real, the others stay queued
    with f() as s:
        generation = s.get(RunRow, ids[0]).generation
    assert execute_run(ids[0], WorkerConfig(url), generation=generation, attempt=0) == "succeeded"
    with pytest.raises(Conflict, match="3 active runs; cancel it first"), f.begin() as s:
        delete_study(s, sid)
    with f.begin() as s:
        assert cancel_study(s, sid) == 3
    with f() as s:
        statuses = [s.get(RunRow, i).status for i in ids]
        assert statuses == ["succeeded", "cancelled", "cancelled", "cancelled"]
        assert study_out(s, _study(s, sid), with_stats=False).status == "cancelled"
    with f.begin() as s:
        assert resume_study(s, sid) == ids[1:]  # the succeeded run stays as stored
    with f() as s:
        assert [s.get(RunRow, i).status for i in ids][1:] == ["queued"] * 3
    with f.begin() as s:
        cancel_study(s, sid)
    with f.begin() as s:
        delete_study(s, sid)
    with f() as s:
        assert s.scalar(select(func.count()).select_from(RunRow)) == 0
        assert s.scalar(select(func.count()).select_from(StudyRunRow)) == 0


def test_resume_skips_a_run_deleted_meanwhile(factory, monkeypatch) -> None:
    """A stopped run of the study deleted (DELETE /runs/{id}) after resume_study read the
    ids and before it re-reads that run: session.get finds no row, and the rest resume."""
    _, f = factory
    sid, _, ids = _create(f, seeds="0")
    with f.begin() as s:
        cancel_study(s, sid)
    with f.begin() as s:
        real_get = s.get

        def get(cls, ident, **kw):  # the row of ids[0] gone, as on another connection
            return None if cls is RunRow and ident == ids[0] else real_get(cls, ident, **kw)

        monkeypatch.setattr(s, "get", get)
        assert resume_study(s, sid) == ids[1:]


def test_statistics_are_computed_from_the_stored_days(factory) -> None:
    url, f = factory
    sid, _, ids = _create(f, seeds="0-1")
    for run_id in ids[:3]:
        assert execute_run(run_id, WorkerConfig(url), generation=0, attempt=0) == "succeeded"
    with f() as s:
        stats = study_stats(s, _study(s, sid))
        table = study_table(s, sid)
        served = {
            r: [d.customers_served for d in s.scalars(
                select(DayRow).where(DayRow.run_id == r).order_by(DayRow.day))]
            for r in ids
        }  # fmt: skip
    assert not stats["complete"] and stats["cells_analysed"] == 3
    by_run = {row["run_id"]: row for row in table}
    assert [by_run[r]["served_per_day"] for r in ids] == [served[r] for r in ids]
    assert by_run[ids[3]]["status"] == "queued" and by_run[ids[3]]["served_per_day"] == []
    # the mean served per day at P_E 0.5 is over the succeeded runs of that cell
    cell = stats["populations"]["all"]["cells"]["0.5"]["never"]
    runs05 = [r for r in ids[:3] if by_run[r]["p_e"] == 0.5]
    for day, band in enumerate(cell["served_per_day"]):
        want = sum(served[r][day] for r in runs05) / len(runs05)
        assert band["mean"] == pytest.approx(want)
    assert execute_run(ids[3], WorkerConfig(url), generation=0, attempt=0) == "succeeded"
    with f() as s:
        assert study_stats(s, _study(s, sid))["complete"]
