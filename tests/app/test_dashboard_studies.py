"""The dashboard's studies in headless Chromium against a real ``hierctl serve`` (SQLite): a
tiny study launched from the sidebar's form and watched to the end in the study view, the
three charts read back and compared with ``GET /studies/{id}``, the address ``#study-<id>``
after a reload, the API's 422 under the field, cancel and delete (its 409 first) from the
view, and the charts drawn from :func:`sim.study.analyse` output for layouts a tiny study
does not reach (two populations, both modes, failures, a risk threshold; one P_E).

Screenshots go to the test's temporary directory.
"""

from __future__ import annotations

import time

import pytest

from sim.findings import RunOutline
from sim.study import StudyRun, analyse
from tests.app.test_dashboard import TIMEOUT_MS, api, browser, open_page, page  # noqa: F401

SERVER_BACKENDS = ["sqlite"]
PAUSED = 5  # a run of this seed pauses after day 1 until cancelled (app/execution/faults.py)
SERVER_ENV = {"HIERCTL_TEST_FAULT": f"pause@day=1@seed={PAUSED}"}
CHARTS = ("study-fail-rate", "study-served", "study-first-failure")
SPEC = {"preset": "small", "seeds": "0-1", "p_e": [0.5, 0.95], "replan": ["never"], "days": 2}


def key_of(stats: dict, sid: int) -> str:
    """The chart key the page writes for these statistics (data-rendered)."""
    key = f"study-{sid}-runs-{stats['cells_analysed']}"
    return key if stats["max_fail_rate"] is None else f"{key}-limit-{stats['max_fail_rate']:g}"


def plotted(pg, el: str, key: str) -> dict:
    """Traces (name, x, y, meta, error bars, type) and layout annotations/shapes of ``el``."""
    pg.wait_for_selector(f"#{el}[data-rendered='{key}']", timeout=TIMEOUT_MS)
    return pg.evaluate(
        """el => { const d = document.getElementById(el);
        return { traces: d.data.map(t => ({ name: t.name, type: t.type, meta: t.meta ?? null,
            x: Array.from(t.x || []), y: Array.from(t.y || []),
            plus: t.error_y ? Array.from(t.error_y.array) : null,
            minus: t.error_y ? Array.from(t.error_y.arrayminus) : null })),
          annotations: (d.layout.annotations || []).map(a => a.text),
          shapes: (d.layout.shapes || []).map(s => [s.y0, s.y1]),
          ticktext: d.layout.xaxis && d.layout.xaxis.ticktext
            ? Array.from(d.layout.xaxis.ticktext) : null,
          marks: d.querySelectorAll('.scatterlayer .point').length,
          bars: d.querySelectorAll('.barlayer .point').length,
          errorbars: d.querySelectorAll('.errorbar').length }; }""",
        el,
    )


def near(a: list, b: list, tol: float = 1e-9) -> bool:
    return len(a) == len(b) and all(abs(x - y) <= tol for x, y in zip(a, b, strict=True))


def check_charts(pg, stats: dict, key: str) -> None:
    """The three charts show ``stats`` (sim.study.analyse's layout): series, points, bars."""
    pops = list(stats["populations"])
    modes, pes = stats["replan"], stats["p_e"]

    def cell(pop: str, pe: str, mode: str) -> dict | None:
        return stats["populations"][pop]["cells"].get(pe, {}).get(mode)

    # (a) failure rate: a series per (population, mode), a point (and Wilson bar) per P_E
    fr = plotted(pg, "study-fail-rate", key)
    assert fr["ticktext"] == pes
    want = {
        (pop, mode): [
            cell(pop, pe, mode)["fail_rate"]
            for pe in pes
            if cell(pop, pe, mode) and cell(pop, pe, mode)["fail_rate"]["rate"] is not None
        ]
        for pop in pops
        for mode in modes
    }
    want = {k: v for k, v in want.items() if v}
    got = {(t["meta"]["population"], t["meta"]["replan"]): t for t in fr["traces"]}
    assert len(fr["traces"]) == len(got) == len(want) and got.keys() == want.keys()
    for k, rates in want.items():
        t = got[k]
        assert t["name"] == f"{k[0]}, {k[1]}"
        assert near(t["y"], [100 * r["rate"] for r in rates])
        assert near(t["plus"], [100 * (r["hi"] - r["rate"]) for r in rates])
        assert near(t["minus"], [100 * (r["rate"] - r["lo"]) for r in rates])
    n_points = sum(len(v) for v in want.values())
    assert fr["marks"] == n_points and fr["errorbars"] == n_points
    limit = stats["max_fail_rate"]
    assert fr["shapes"] == ([] if limit is None else [[100 * limit, 100 * limit]])

    # (b) served per day: a panel per (population, mode), per P_E a mean line and its band
    sv = plotted(pg, "study-served", key)
    titles = [f"{p}, {m}" for p in pops for m in modes]
    assert [a for a in sv["annotations"] if a in titles] == titles
    means = [t for t in sv["traces"] if t["meta"]["role"] == "mean"]
    cells = [(pop, mode, pe) for pop in pops for mode in modes for pe in pes if cell(pop, pe, mode)]
    assert [
        (t["meta"]["population"], t["meta"]["replan"], t["meta"]["p_e"]) for t in means
    ] == cells
    assert len(sv["traces"]) == 3 * len(cells)  # mean, 95 % low, 95 % high
    for t in sv["traces"]:
        m = t["meta"]
        bands = cell(m["population"], m["p_e"], m["replan"])["served_per_day"]
        field = {"mean": "mean", "lo": "lo", "hi": "hi"}[m["role"]]
        assert t["x"] == [d + 1 for d, b in enumerate(bands) if b["mean"] is not None]
        assert near(t["y"], [b[field] for b in bands if b["mean"] is not None])
    assert sv["marks"] == sum(len(t["x"]) for t in means)

    # (c) first failure day: a panel per P_E and (population, mode), a bar per failure day
    ff = plotted(pg, "study-first-failure", key)
    bars = {
        (t["meta"]["population"], t["meta"]["replan"], t["meta"]["p_e"]): t for t in ff["traces"]
    }
    assert len(bars) == len(ff["traces"]) == len(cells)
    notes = []
    for pop, mode, pe in cells:
        hist = cell(pop, pe, mode)["first_failure_day"]
        days = sorted(int(d) for d in hist["days"])
        assert bars[pop, mode, pe]["x"] == days
        assert bars[pop, mode, pe]["y"] == [hist["days"][str(d)] for d in days]
        n = cell(pop, pe, mode)["n_worlds"]
        notes.append(f"no failure: {hist['none']} of {n} world{'s' if n != 1 else ''}")
    assert sorted(a for a in ff["annotations"] if a.startswith("no failure")) == sorted(notes)
    assert ff["bars"] == sum(len(hist_days["x"]) for hist_days in bars.values())


def check_text(pg, stats: dict) -> None:
    """The paired comparisons (one line each) and the recommendation statements, verbatim."""
    for pop, ps in stats["populations"].items():
        sec = f"#study-comparisons section[data-population='{pop}']"
        shown = pg.eval_on_selector_all(
            f"{sec} ul.comparisons li[data-kind]",
            "els => els.map(e => [e.dataset.kind, e.dataset.key])",
        )
        want = [(kind, k) for kind in ("fail", "fast", "ondiv") for k in ps["comparisons"][kind]]
        assert [tuple(x) for x in shown] == want
        for kind, k in want:
            t = ps["comparisons"][kind][k]
            text = pg.inner_text(f"{sec} li[data-kind='{kind}'][data-key='{k}']")
            assert f"P_E {t['x']} vs {t['y']}" in text or f"{t['x']} vs {t['y']}" in text
            assert f"{t['n']} world" in text
        recs = pg.eval_on_selector_all(
            f"{sec} ul.recommendation li", "els => els.map(e => e.textContent)"
        )
        if ps["recommendation"]:
            assert recs == [r["statement"] for r in ps["recommendation"].values()]
        else:
            assert recs == ["no recommendation: give a risk threshold (max fail rate)"]
        rows = pg.locator(f"{sec} table.cells tbody tr").count()
        assert rows == sum(len(by_mode) for by_mode in ps["cells"].values())


def wait_study(c, sid: int, pred, timeout: float = 120.0) -> dict:
    t0 = time.monotonic()
    while True:
        study = c.get(f"/studies/{sid}").json()
        if pred(study):
            return study
        assert time.monotonic() - t0 < timeout, study
        time.sleep(0.2)


@pytest.fixture(scope="module")
def launched(browser, server, tmp_path_factory) -> dict:  # noqa: F811
    """The tiny study launched from the sidebar's form and watched to the end, no reload."""
    pg = open_page(browser, server)
    pg.evaluate("window.__sameDocument = 42")
    pg.evaluate(
        """() => { window.__keys = [];
        new MutationObserver(() => window.__keys.push(
            document.getElementById('study-fail-rate').dataset.rendered)).observe(
            document.getElementById('study-fail-rate'), {attributes: true,
            attributeFilter: ['data-rendered']}); }"""
    )
    pg.click("#study-launch summary")
    pg.select_option("#sf-preset", "small")
    pg.fill("#sf-seeds", "0-1")
    pg.fill("#sf-p_e", "0.5,0.95")
    pg.uncheck("#sf-replan-on_divergence")
    pg.check("#sf-replan-never")
    pg.fill("#sf-days", "2")
    pg.click("#sf-submit")
    pg.wait_for_selector("#study-title:has-text('Study #')", timeout=30_000)
    sid = int(pg.inner_text("#study-title").removeprefix("Study #"))
    seen = set()
    for _ in range(TIMEOUT_MS // 100):
        status = pg.inner_text("#study-status")
        seen.add(status)
        if status != "running":
            break
        pg.wait_for_timeout(100)
    pg.wait_for_selector("#study-status:has-text('succeeded')", timeout=TIMEOUT_MS)
    assert pg.evaluate("window.__sameDocument") == 42  # updated in place, never reloaded
    shots = tmp_path_factory.mktemp("study-screens")
    yield {"id": sid, "page": pg, "seen": seen, "shots": shots}
    pg.close()
    assert not pg.errors, pg.errors


def test_a_study_launched_from_the_form_is_followed_to_the_end(launched, server) -> None:
    pg, sid = launched["page"], launched["id"]
    with api(server) as c:
        study = c.get(f"/studies/{sid}").json()
        rows = c.get(f"/studies/{sid}/runs").json()
    assert study["status"] == "succeeded"
    spec = study["spec"]
    assert (spec["preset"], spec["seeds"], spec["p_e"], spec["replan"], spec["days"]) == (
        "small",
        [0, 1],
        [0.5, 0.95],
        ["never"],
        2,
    )
    assert spec["conditioned"] is False and spec["max_fail_rate"] is None
    assert "running" in launched["seen"], launched["seen"]  # seen while it ran
    assert pg.evaluate("location.hash") == f"#study-{sid}"
    key = key_of(study["stats"], sid)
    keys = pg.evaluate("window.__keys")
    assert keys[-1] == key
    analysed = [int(k.split("-runs-")[1]) for k in keys]
    assert analysed == sorted(analysed)  # only ever more cells, as the runs succeed
    p = study["progress"]
    assert pg.get_attribute("#study-failures", "data-failed-runs") == str(p["runs_failed"])
    assert pg.get_attribute("#study-failures", "data-failed-vehicle-days") == str(
        p["failed_vehicle_days"]
    )
    assert pg.inner_text("#study-bar-text") == f"{p['runs_done']}/{p['runs_total']} runs"
    assert f"days {p['days_done']}/{p['days_total']}" in pg.inner_text("#study-progress")
    assert not pg.is_visible("#study-cancel") and not pg.is_visible("#study-resume")
    # the sidebar's list: the study with its status and runs done
    row = f"tr.study-row[data-study-id='{sid}']"
    pg.wait_for_selector(f"{row}[data-status='succeeded']", timeout=TIMEOUT_MS)
    assert pg.inner_text(f"{row} .progress em") == f"{p['runs_done']}/{p['runs_total']}"
    assert pg.inner_text(f"{row} td.fails") == f"{p['runs_failed']} / {p['failed_vehicle_days']}"
    # the runs of the study: one row per cell, failed ones first, each linking to its run
    links = pg.eval_on_selector_all(
        "#study-runs tbody tr", "els => els.map(e => e.querySelector('a').getAttribute('href'))"
    )
    rank = sorted(
        range(len(rows)),
        key=lambda k: (
            0 if rows[k]["status"] == "failed" else 1 if rows[k]["failed_vehicle_days"] else 2,
            -rows[k]["failed_vehicle_days"],
            k,
        ),
    )
    assert links == [f"#run-{rows[k]['run_id']}" for k in rank]
    pg.screenshot(path=str(launched["shots"] / "study.png"), full_page=True)
    assert not pg.errors, pg.errors


def test_the_three_charts_and_the_text_show_the_apis_statistics(launched, server) -> None:
    pg, sid = launched["page"], launched["id"]
    with api(server) as c:
        stats = c.get(f"/studies/{sid}").json()["stats"]
    assert stats["complete"] and stats["cells_analysed"] == 4
    check_charts(pg, stats, key_of(stats, sid))
    check_text(pg, stats)
    assert not pg.errors, pg.errors
    assert "4 of 4 cells analysed, complete" in pg.inner_text("#study-stats-hint")


def test_the_address_reopens_the_study_and_run_links_still_work(launched, server) -> None:
    pg, sid = launched["page"], launched["id"]
    with api(server) as c:
        stats = c.get(f"/studies/{sid}").json()["stats"]
        rows = c.get(f"/studies/{sid}/runs").json()
    pg.reload()
    pg.wait_for_selector("body[data-ready='1']", timeout=30_000)
    assert pg.evaluate("location.hash") == f"#study-{sid}"
    assert pg.is_visible("#view-study") and not pg.is_visible("#view-run")
    assert pg.inner_text("#study-title") == f"Study #{sid}"
    check_charts(pg, stats, key_of(stats, sid))
    assert not pg.errors, ("reload", pg.errors)
    # a row's link opens its run (the #run-<id> scheme); back returns to the study
    rid = rows[-1]["run_id"]
    pg.click(f"#study-runs a[href='#run-{rid}']")
    pg.wait_for_selector(f"#run-title:has-text('Run #{rid}')", timeout=30_000)
    assert pg.is_visible("#view-run") and not pg.is_visible("#view-study")
    assert pg.evaluate("location.hash") == f"#run-{rid}"
    assert not pg.errors, ("run", pg.errors)
    pg.go_back()
    pg.wait_for_selector("#view-study:not([hidden])", timeout=30_000)
    assert pg.evaluate("location.hash") == f"#study-{sid}"
    # the Study tab comes back to the open study, the Run tab to the open run
    pg.click("#tab-run")
    assert pg.evaluate("location.hash") == f"#run-{rid}"
    pg.click("#tab-study")
    assert pg.evaluate("location.hash") == f"#study-{sid}"
    assert not pg.errors, ("tabs", pg.errors)


def test_a_link_to_a_missing_study_says_so(page, server) -> None:  # noqa: F811
    page.evaluate("() => { location.hash = '#study-987654'; }")
    page.wait_for_selector("#study-empty:has-text('Study #987654 does not exist')", timeout=30_000)
    assert not page.is_visible("#study-info") and not page.is_visible("#study-body")


def test_a_bad_study_shows_the_apis_message_under_the_field(page, server, tmp_path) -> None:  # noqa: F811
    with api(server) as c:
        before = c.get("/studies").json()["total"]
        bad_pe = c.post("/studies", json={**SPEC, "p_e": [0.5, 1.5]}).json()
        no_mode = c.post("/studies", json={**SPEC, "replan": []}).json()
    page.click("#study-launch summary")
    page.select_option("#sf-preset", "small")
    page.fill("#sf-seeds", "0-1")
    page.fill("#sf-p_e", "0.5, 1.5")
    page.uncheck("#sf-replan-on_divergence")
    page.fill("#sf-days", "2")
    page.click("#sf-submit")
    page.wait_for_selector("#sf-error:not([hidden])", timeout=30_000)
    assert page.inner_text("#sf-error") == bad_pe["detail"]
    reason = bad_pe["errors"][0]["reason"]
    assert page.inner_text("label:has(#sf-p_e) .field-error") == reason
    assert "invalid" in page.get_attribute("#sf-p_e", "class")
    page.screenshot(path=str(tmp_path / "bad-study-p_e.png"), full_page=True)
    # no re-plan mode ticked: the API's reason under the modes
    page.fill("#sf-p_e", "0.5")
    page.uncheck("#sf-replan-never")
    page.click("#sf-submit")
    page.wait_for_selector(f"#sf-error:has-text('{no_mode['detail']}')", timeout=30_000)
    assert page.inner_text("#sf-replan .field-error") == no_mode["errors"][0]["reason"]
    assert page.locator("#study-form .field-error").count() == 1  # the P_E error went away
    with api(server) as c:
        assert c.get("/studies").json()["total"] == before  # nothing was launched


def test_cancel_and_delete_from_the_study_view(page, server, tmp_path) -> None:  # noqa: F811
    with api(server) as c:
        body = {**SPEC, "seeds": str(PAUSED), "p_e": [0.5], "days": 3}
        sid = c.post("/studies", json=body).json()["id"]
        wait_study(c, sid, lambda s: s["progress"]["days_done"] >= 1)
        conflict = c.delete(f"/studies/{sid}")
        assert conflict.status_code == 409
    page.evaluate(f"() => {{ location.hash = '#study-{sid}'; }}")
    page.wait_for_selector("#study-status:has-text('running')", timeout=30_000)
    assert page.is_visible("#study-cancel")
    # delete asks first; while runs are active the API refuses, and says why
    asked = []
    page.once("dialog", lambda d: (asked.append(d.message), d.accept()))
    page.click("#study-delete")
    page.wait_for_selector(f"#study-live:has-text('{conflict.json()['detail']}')", timeout=30_000)
    assert asked and f"study #{sid}" in asked[0]
    page.click("#study-cancel")
    page.wait_for_selector("#study-live:has-text('cancel requested')", timeout=30_000)
    page.wait_for_selector("#study-status:has-text('cancelled')", timeout=TIMEOUT_MS)
    assert page.is_visible("#study-resume") and not page.is_visible("#study-cancel")
    page.screenshot(path=str(tmp_path / "study-cancelled.png"), full_page=True)
    with api(server) as c:
        rows = c.get(f"/studies/{sid}/runs").json()
        assert all(r["status"] == "cancelled" for r in rows)
    page.once("dialog", lambda d: d.accept())
    page.click("#study-delete")
    page.wait_for_selector(f"#study-empty:has-text('Study #{sid} deleted')", timeout=30_000)
    page.wait_for_selector(f"tr.study-row[data-study-id='{sid}']", state="detached")
    assert not page.evaluate("location.hash").startswith("#study-")
    with api(server) as c:
        assert c.get(f"/studies/{sid}").status_code == 404
        assert c.get(f"/runs/{rows[0]['run_id']}").status_code == 404


def _run(seed: int, p_e: float, replan: str, population: str, failures: list[int]) -> StudyRun:
    served = [5 - f for f in failures]
    return StudyRun(
        seed=seed,
        p_e=p_e,
        replan=replan,
        population=population,
        outline=RunOutline(
            planned=[5] * len(failures),
            day1=[3, 2],
            strands=failures,
            failures=failures,
            served=served,
        ),
        n_vehicles=2,
    )


def _fake_study(stats: dict, analysed: int) -> dict:
    return {
        "id": 999999,
        "status": "succeeded",
        "spec": {
            "preset": "small",
            "seeds": [0, 1, 2],
            "p_e": [0.2, 0.5, 0.95],
            "replan": ["never", "on_divergence"],
            "days": 4,
            "config": {},
            "conditioned": True,
            "max_fail_rate": stats["max_fail_rate"],
        },
        "progress": {
            "runs_total": 3,
            "runs_done": 3,
            "runs_succeeded": 3,
            "runs_failed": 0,
            "runs_active": 0,
            "days_done": 12,
            "days_total": 12,
            "failed_vehicle_days": 3,
            "fraction": 1.0,
        },
        "created_at": "2026-01-01T00:00:00+00:00",
        "stats": {"complete": True, "cells_analysed": analysed, **stats},
    }


@pytest.mark.parametrize("shape", ["two-populations-both-modes", "one-p_e-one-mode", "no-runs"])
def test_the_charts_for_any_grid_of_the_study(page, server, shape, tmp_path) -> None:  # noqa: F811
    """Layouts a tiny study does not reach, from sim.study.analyse on made-up runs."""
    if shape == "two-populations-both-modes":
        runs = [
            _run(seed, p_e, mode, pop, fails)
            for pop in ("all", "conditioned")
            for seed in range(3)
            for p_e, mode, fails in (
                (0.2, "never", [0, 1, 0, 1] if seed else [0, 0, 2, 0]),
                (0.2, "on_divergence", [0, 0, 0, 1] if seed == 2 else [0, 0, 0, 0]),
                (0.5, "never", [0, 0, 1, 0] if seed == 1 else [0, 0, 0, 0]),
                (0.5, "on_divergence", [0, 0, 0, 0]),
                (0.95, "never", [0, 0, 0, 0]),
            )
            if not (pop == "conditioned" and seed == 0)  # a world with no conditioned draw
        ]
        stats = analyse(runs, max_fail_rate=0.1)
        # drawn first as it stood with one P_E and one population: the grids grow live
        first = [r for r in runs if r.p_e == 0.2 and r.population == "all"]
        page.evaluate(
            "async ([s]) => { await window.hierctl.showView('study');"
            " await window.hierctl.renderStudy(s, []); }",
            [_fake_study(analyse(first, max_fail_rate=0.1), len(first))],
        )
    elif shape == "one-p_e-one-mode":
        stats = analyse([_run(s, 0.8, "on_divergence", "all", [0, 1, 0]) for s in range(2)])
    else:
        stats = analyse([])
    study = _fake_study(stats, {"no-runs": 0}.get(shape, 42))
    rows = [
        {
            "population": "all",
            "seed": s,
            "p_e": 0.5,
            "replan": "never",
            "run_id": 100 + s,
            "status": status,
            "days_done": 4,
            "served_per_day": [5, 5],
            "planned_per_day": [5, 5],
            "failed_vehicle_days": fv,
            "first_failure_day": 1 if fv else None,
            "unreachable_day1": 0,
            "wall_s": 1.0,
        }
        for s, status, fv in (
            (0, "succeeded", 0),
            (1, "succeeded", 1),
            (2, "failed", 0),
            (3, "succeeded", 3),
        )
    ]
    page.evaluate(
        """async ([study, rows]) => { await window.hierctl.showView('study');
        await window.hierctl.renderStudy(study, rows); }""",
        [study, rows],
    )
    key = key_of(study["stats"], study["id"])
    if shape == "no-runs":
        for el in CHARTS:
            p = plotted(page, el, key)
            assert p["traces"] == []
            assert p["annotations"] == ["no run of the study has succeeded yet"]
        assert "No run of the study has succeeded yet" in page.inner_text("#study-comparisons")
    else:
        check_charts(page, study["stats"], key)
        check_text(page, study["stats"])
    links = page.eval_on_selector_all(
        "#study-runs tbody tr a", "els => els.map(e => e.getAttribute('href'))"
    )
    assert links == ["#run-102", "#run-103", "#run-101", "#run-100"]  # failed, then most failures
    page.screenshot(path=str(tmp_path / f"study-{shape}.png"), full_page=True)
