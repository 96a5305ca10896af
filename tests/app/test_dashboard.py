"""The dashboard in headless Chromium (Debian's package, driven by Playwright) against a real
``hierctl serve`` and SQLite file: runs launched from the form, watched to the end without a
reload, every chart's data read back from the page and compared with the API's JSON.

Screenshots of each view go to the test's temporary directory.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from tests.app.conftest import Server, finished, wait_for
from tests.worlds import TINY_RUN, TINY_WORLD

sync_api = pytest.importorskip("playwright.sync_api")

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
# Without the background-networking flags Chromium's connections are refused on a closed network.
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
# The page against one store: the browser tests check what the page shows; the store and
# the API behind it are tested on SQLite and PostgreSQL by test_store, test_api and the rest.
SERVER_BACKENDS = ["sqlite"]
PAUSED = 904  # a run of this seed pauses after day 1 until cancelled (app/execution/faults.py)
# the run launched from the form pauses after day 1 until the page has drawn that day: the
# check that its chart grows day by day must not depend on how fast a day is computed
LAUNCHED_SEED = 906
GO = Path(tempfile.gettempdir()) / f"hierctl-dashboard-go-{os.getpid()}"
SERVER_ENV = {
    "HIERCTL_TEST_FAULT": f"pause@day=1@seed={PAUSED},pause@day=1@seed={LAUNCHED_SEED}@until={GO}"
}
SMALL = {**TINY_RUN, "days": 2}
# P_E 0.2 learns bounds so tight that a vehicle fails within 4 days (same seed: same days)
FAILING = {"preset": "small", "seed": 1, "days": 4, "p_e": 0.2}
DAYS = 3  # of the run launched from the form
TIMEOUT_MS = 120_000

if not Path(CHROMIUM).exists():
    if os.environ.get("CI"):
        raise RuntimeError(f"chromium not found at {CHROMIUM}: .ci/run installs Debian's package")
    pytest.skip(
        "Debian's chromium is not installed (apt-get install chromium)", allow_module_level=True
    )


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[object]:
    with sync_api.sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")),
            executable_path=CHROMIUM,
            args=CHROMIUM_ARGS,
            headless=True,
            viewport={"width": 1600, "height": 1300},
        )
        yield ctx
        ctx.close()


def open_page(browser, server: Server, path: str = "/"):
    """A new tab on the dashboard (at ``path``, e.g. ``/#run-3``), ready (presets and runs
    loaded); page errors collected."""
    pg = browser.new_page()
    pg.errors = []
    pg.on("pageerror", lambda e: pg.errors.append(str(e)))
    # console errors of the page's code; an HTTP 4xx the page asked for (a 422 the form
    # shows) is logged by Chromium as "Failed to load resource" and is not one
    pg.on(
        "console",
        lambda m: (
            m.type == "error"
            and not m.text.startswith("Failed to load resource")
            and pg.errors.append(m.text)
        ),
    )
    pg.goto(server.url + path)
    try:
        pg.wait_for_selector("body[data-ready='1']", timeout=60_000)
    except sync_api.TimeoutError:
        state = pg.get_attribute("body", "data-ready")
        raise AssertionError(f"page not ready ({state}): {pg.errors}") from None
    return pg


@pytest.fixture
def page(browser, server: Server):
    pg = open_page(browser, server)
    yield pg
    pg.close()
    assert not pg.errors, pg.errors


def api(server: Server) -> httpx.Client:
    return server.client()


def chart(page, el: str, key: str) -> dict[str, dict]:
    """The traces plotted in chart ``el`` once it shows ``key``, by name; drawn points too."""
    page.wait_for_selector(f"#{el}[data-rendered='{key}']", timeout=TIMEOUT_MS)
    traces = page.evaluate(
        """el => document.getElementById(el).data.map(t => ({
            name: t.name, x: Array.from(t.x || []), y: Array.from(t.y || [])}))""",
        el,
    )
    out: dict[str, dict] = {}
    for t in traces:
        assert t["name"] not in out, f"two traces named {t['name']!r} in {el}"
        out[t["name"]] = t
    return out


def drawn(page, el: str, selector: str = ".point, .js-line, path.point") -> int:
    """How many SVG marks (markers, lines, bars) the chart really drew."""
    return page.evaluate(
        "([el, sel]) => document.getElementById(el).querySelectorAll(sel).length", [el, selector]
    )


def close(a: list, b: list, tol: float = 1e-6) -> bool:
    assert len(a) == len(b), (len(a), len(b))
    return all(
        (x is None and y is None) or (x is not None and y is not None and abs(x - y) <= tol)
        for x, y in zip(a, b, strict=True)
    )


def fill_form(page, **values: str) -> None:
    page.select_option("#f-preset", values.pop("preset", "small"))
    for field, value in values.items():
        if field == "config":
            page.click("details summary")
        page.fill(f"#f-{field}", value)


@pytest.fixture(scope="module")
def launched(browser, server: Server, tmp_path_factory) -> dict:
    """A 2-day run launched from the form and watched to the end, without a page reload."""
    pg = open_page(browser, server)
    pg.evaluate("window.__sameDocument = 42")
    # every state the per-day chart shows, as it happens (live updates, not only the end)
    pg.evaluate(
        """() => { window.__served = [];
        new MutationObserver(() => window.__served.push(
            document.getElementById('chart-served').dataset.rendered)).observe(
            document.getElementById('chart-served'), {attributes: true,
            attributeFilter: ['data-rendered']}); }"""
    )
    GO.unlink(missing_ok=True)
    fill_form(
        pg,
        seed=str(LAUNCHED_SEED),
        days=str(DAYS),
        customers="4",
        # focus edge (0, 1): driven on this world (the small preset's (0, 3) is not)
        config='{"world": {"grid_size": 100, "time_limit": 300}, "focus_edge": [0, 1]}',
    )
    pg.click("#f-submit")
    pg.wait_for_selector("#run-title:has-text('Run #')", timeout=30_000)
    run_id = int(pg.inner_text("#run-title").removeprefix("Run #"))
    seen = set()
    row = f"tr[data-run-id='{run_id}']"
    for _ in range(TIMEOUT_MS // 100):
        status = pg.get_attribute(row, "data-status")
        seen.add(status)
        if status not in ("queued", "running"):
            break
        if f"run-{run_id}-days-1" in pg.evaluate("window.__served"):
            GO.touch()  # day 1 drawn while the run waits: let it go on
        pg.wait_for_timeout(100)
    pg.wait_for_selector("#run-status:has-text('succeeded')", timeout=TIMEOUT_MS)
    assert pg.evaluate("window.__sameDocument") == 42  # updated in place, never reloaded
    shots = tmp_path_factory.mktemp("screens")
    pg.wait_for_selector(
        f"#chart-edge-soc[data-rendered^='run-{run_id}-edge-']", timeout=TIMEOUT_MS
    )
    pg.screenshot(path=str(shots / "run.png"), full_page=True)
    progress = pg.inner_text(f"{row} .progress em")
    served_keys = pg.evaluate("window.__served")
    assert not pg.errors, pg.errors
    yield {
        "id": run_id,
        "page": pg,
        "seen": seen,
        "shots": shots,
        "progress": progress,
        "served_keys": served_keys,
    }
    pg.close()
    GO.unlink(missing_ok=True)


@pytest.fixture(scope="module")
def failing(server: Server) -> dict:
    """A run of FAILING (a vehicle out of charge within 4 days), shared by the tests of failures."""
    with api(server) as c:
        rid = c.post("/runs", json=FAILING).json()["id"]
        wait_for(c, rid, finished, timeout=300)
        days = c.get(f"/runs/{rid}/days").json()
    assert any(d["failures"] for d in days), f"{FAILING} no longer fails: choose a config that does"
    return {"id": rid, "days": days}


@pytest.fixture(scope="module")
def small_pair(server: Server) -> list[int]:
    """P_E 0.95 and 0.5 on SMALL's world (2 days): its focus edge (0, 3) is never driven."""
    with api(server) as c:
        ids = [c.post("/runs", json={**SMALL, "p_e": p}).json()["id"] for p in (0.95, 0.5)]
        for rid in ids:
            wait_for(c, rid, finished, timeout=120)
    return ids


def test_launch_from_the_form_and_watch_it_finish(launched, server) -> None:
    with api(server) as c:
        run = c.get(f"/runs/{launched['id']}").json()
    assert run["status"] == "succeeded", run["error"]
    assert run["preset"] == "small" and run["seed"] == LAUNCHED_SEED
    assert run["config"]["world"]["n_customers"] == 4
    assert run["config"]["world"]["grid_size"] == 100.0
    assert launched["progress"] == f"{DAYS}/{DAYS}"
    assert launched["seen"] & {"queued", "running"}, launched["seen"]  # seen while active
    # the per-day chart grew day by day while the run executed
    rid = launched["id"]
    keys = set(launched["served_keys"])
    assert f"run-{rid}-days-{DAYS}" in keys
    assert keys & {f"run-{rid}-days-{k}" for k in range(1, DAYS)}, keys
    assert (launched["shots"] / "run.png").stat().st_size > 50_000


def test_per_day_charts_show_the_runs_days(launched, server) -> None:
    pg, rid = launched["page"], launched["id"]
    with api(server) as c:
        days = c.get(f"/runs/{rid}/days").json()
    key = f"run-{rid}-days-{len(days)}"
    served = chart(pg, "chart-served", key)
    x = [d["day"] for d in days]
    assert served["served (total)"]["x"] == x == list(range(1, DAYS + 1))
    assert served["served (total)"]["y"] == [d["customers_served"] for d in days]
    assert served["planned"]["y"] == [d["customers_planned"] for d in days]
    for v in range(2):
        want = [d["vehicles"][v]["customers_served"] for d in days]
        assert served[f"vehicle {v} served"]["y"] == want
    fails = [d["day"] for d in days if d["failures"]]
    assert served["failure (stranded / late)"]["x"] == fails
    assert drawn(pg, "chart-served", ".bars path") >= 2
    assert drawn(pg, "chart-served", ".scatterlayer .point") >= 4

    minsoc = chart(pg, "chart-minsoc", key)
    assert close(minsoc["actual min SOC"]["y"], [d["min_soc_actual"] for d in days])
    assert close(minsoc["planned min SOC"]["y"], [d["min_soc_planned"] for d in days])
    assert drawn(pg, "chart-minsoc", ".scatterlayer .point") >= 4


def test_map_shows_nodes_and_planned_and_executed_routes(launched, server) -> None:
    pg, rid = launched["page"], launched["id"]
    with api(server) as c:
        world = c.get(f"/runs/{rid}/world").json()
        plans = {d: c.get(f"/runs/{rid}/days/{d}/plans").json() for d in (1, DAYS)}
        n_vehicles = world["config"]["n_vehicles"]
        traces = {
            (d, v): c.get(
                f"/runs/{rid}/days/{d}/vehicles/{v}/trace",
                params={"fields": "z,y,soc", "max_points": 1500},
            ).json()
            for d in (1, DAYS)
            for v in range(n_vehicles)
        }
    nodes = world["nodes"]
    moving = 0
    for day in (DAYS, 1):  # the newest day first, then move the slider back
        if day == 1:
            pg.fill("#day-slider", "1")
            pg.dispatch_event("#day-slider", "input")
        m = chart(pg, "chart-map", f"run-{rid}-day-{day}")
        for kind in ("depot", "customer", "charger"):
            want = [n for n in nodes if n["kind"] == kind]
            assert close(m[kind]["x"], [n["x"] for n in want]) and m[kind]["x"]
            assert close(m[kind]["y"], [n["y"] for n in want])
        for v in range(n_vehicles):
            pi1 = plans[day]["vehicles"][v]["plans"][0]
            ex = traces[(day, v)]["executed"]
            if len(pi1["stops"]) < 2:  # an idle vehicle: no route to draw
                assert f"vehicle {v} π1 planned" not in m and len(ex["z"]) == 1
                continue
            planned = m[f"vehicle {v} π1 planned"]
            assert close(planned["x"], [nodes[s["node"]]["x"] for s in pi1["stops"]])
            assert close(planned["y"], [nodes[s["node"]]["y"] for s in pi1["stops"]])
            executed = m[f"vehicle {v} executed"]
            assert close(executed["x"], ex["z"]) and close(executed["y"], ex["y"])
            assert len(executed["x"]) > 10
            moving += 1
        assert drawn(pg, "chart-map", ".scatterlayer .point") >= len(nodes)
        assert drawn(pg, "chart-map", ".scatterlayer .js-line") >= 2
    assert moving >= 2  # a route on each of the two days
    pg.screenshot(path=str(launched["shots"] / "run-day1.png"), full_page=True)


def test_the_depots_label_clears_its_marker(launched, server) -> None:
    # the depot's id: clear of its marker (stroke included), inside the plot, and painted over
    # every marker of the map (a later trace's marker, e.g. an unserved ✕, cannot cover it)
    pg, rid = launched["page"], launched["id"]
    with api(server) as c:
        depot = next(n for n in c.get(f"/runs/{rid}/world").json()["nodes"] if n["kind"] == "depot")
    pg.wait_for_selector(f"#chart-map[data-rendered^='run-{rid}-day-']", timeout=TIMEOUT_MS)
    got = pg.evaluate(
        """id => {
        const el = document.getElementById('chart-map');
        const k = el.data.findIndex((t) => t.name === 'depot');
        const trace = el.querySelectorAll('.scatterlayer .trace')[k];
        const box = (e, pad = 0) => { const r = e.getBoundingClientRect();
            return [r.left - pad, r.top - pad, r.right + pad, r.bottom + pad]; };
        const labels = [...trace.querySelectorAll('.textpoint text'),
            ...el.querySelectorAll('.annotation-text')].filter((e) => e.textContent === id);
        const s = el._fullLayout._size;
        const o = el.getBoundingClientRect();
        const marks = [...el.querySelectorAll('.scatterlayer .point')];
        return {
            labels: labels.map((e) => box(e)),
            marker: box(trace.querySelector('.point'), el.data[k].marker.line.width / 2),
            plot: [o.left + s.l, o.top + s.t, o.left + s.l + s.w, o.top + s.t + s.h],
            under: labels.length ? marks.filter((m) => labels[0].compareDocumentPosition(m)
                & Node.DOCUMENT_POSITION_FOLLOWING).length : null,
        }; }""",
        str(depot["id"]),
    )
    assert len(got["labels"]) == 1, got
    (ll, lt, lr, lb), (ml, mt, mr, mb) = got["labels"][0], got["marker"]
    assert lr <= ml or mr <= ll or lb <= mt or mb <= lt, got  # the boxes do not overlap
    pl, pt, pr, pb = got["plot"]
    assert pl <= ll and lr <= pr and pt <= lt and lb <= pb, got  # not clipped by the axes
    assert got["under"] == 0, got  # no marker painted after (over) the label
    pad = 30
    pg.screenshot(
        path=str(launched["shots"] / "map-depot.png"),
        clip={
            "x": ml - pad,
            "y": lt - pad,
            "width": mr - ml + 2 * pad,
            "height": mb - lt + 2 * pad,
        },
    )


def test_soc_trace_planned_against_executed(launched, server) -> None:
    pg, rid = launched["page"], launched["id"]
    day = int(pg.input_value("#day-slider"))
    v = int(pg.input_value("#vehicle-select"))
    with api(server) as c:
        tr = c.get(
            f"/runs/{rid}/days/{day}/vehicles/{v}/trace",
            params={"fields": "z,y,soc", "max_points": 1500},
        ).json()
        visits = c.get(f"/runs/{rid}/days/{day}/plans").json()["vehicles"][v]["visits"]
    s = chart(pg, "chart-soc", f"run-{rid}-day-{day}-v{v}")
    assert close(s["executed SOC"]["x"], tr["executed"]["t"])
    assert close(s["executed SOC"]["y"], tr["executed"]["soc"])
    stops = tr["planned"]["pi1"][0]["stops"]
    assert close(s["π1 stops (k_ref, SOC_ref)"]["x"], [p["k_ref"] for p in stops])
    assert close(s["π1 stops (k_ref, SOC_ref)"]["y"], [p["soc_ref"] for p in stops])
    pi0 = s["π0 planned (batch plan at departure)"]
    want_soc = [y for p in tr["planned"]["pi0"] for y in [*p["soc"], None]]
    assert close(pi0["y"], want_soc)
    assert close(s["arrivals (executed)"]["y"], [v["soc"] for v in visits])
    assert drawn(pg, "chart-soc", ".scatterlayer .point") >= len(stops) + len(visits)
    # the trace CSV link follows the chosen day and vehicle
    href = pg.get_attribute("#trace-csv", "href")
    assert href == f"/api/v1/runs/{rid}/days/{day}/vehicles/{v}/trace?format=csv"
    csv = httpx.get(server.url + href)
    assert csv.headers["content-type"].startswith("text/csv") and csv.text.startswith("t,")


def test_edge_bounds_and_time_vs_soc_along_the_edge(launched, server) -> None:
    pg, rid = launched["page"], launched["id"]
    edge = pg.input_value("#edge-select")
    i, j = map(int, edge.split("-"))
    with api(server) as c:
        e = c.get(f"/runs/{rid}/edges/{i}/{j}").json()
        n_days = len(c.get(f"/runs/{rid}/days").json())
    key = f"run-{rid}-edge-{edge}-days-{n_days}"
    b = chart(pg, "chart-bounds", key)
    assert b["time bounds (eq. pe)"]["x"] == [r["day"] for r in e["bounds"]]
    assert close(b["time bounds (eq. pe)"]["y"], [r["time_hi"] for r in e["bounds"]])
    assert close(b["time lower"]["y"], [r["time_lo"] for r in e["bounds"]])
    assert close(b["energy bounds (eq. pe)"]["y"], [r["energy_hi"] for r in e["bounds"]])
    assert close(b["energy lower"]["y"], [r["energy_lo"] for r in e["bounds"]])
    obs = [o for o in e["observations"] if not o["inherited"]]
    assert obs
    assert close(b["observations"]["y"], [o["time"] for o in obs])
    assert close(b["energy observations"]["y"], [o["energy"] for o in obs])
    assert b["observations"]["x"] == [o["day"] for o in obs]
    assert drawn(pg, "chart-bounds", ".scatterlayer .point") >= 2 * len(obs)

    # Fig. 5: one direction of the edge (the one driven most), one executed curve per
    # traversal; it lasts the observed time and uses the observed energy (ô1 is what SA1
    # learned from, so the page and the learning agree)
    f5 = chart(pg, "chart-edge-soc", key)
    a, b = map(int, pg.get_attribute("#chart-edge-soc", "data-dir").split("-"))
    n_dir = {
        (u, w): sum((o["from_node"], o["to_node"]) == (u, w) for o in obs)
        for u, w in ((i, j), (j, i))
    }
    assert n_dir[(a, b)] == max(n_dir.values())
    assert pg.input_value("#edge-dir") == f"{a}-{b}"
    mine = [o for o in obs if (o["from_node"], o["to_node"]) == (a, b)][-15:]
    curves = {
        k: v for k, v in f5.items() if k.startswith("day ") and " · v" in k and not k.endswith("π0")
    }
    assert len(curves) == len(mine)
    for o in mine:
        c = curves[f"day {o['day']} · v{o['vehicle']} {a}→{b}"]
        assert abs(c["x"][0]) < 1e-6 and abs(c["x"][-1] - o["time"]) < 1e-6
        assert abs((c["y"][0] - c["y"][-1]) - o["energy"]) < 1e-6
    assert drawn(pg, "chart-edge-soc", ".scatterlayer .js-line") >= len(curves)
    # the paper's styles (planned solid, executed dashed) and a colour bar over the days
    styles = pg.evaluate(
        """() => document.getElementById('chart-edge-soc').data.map(t => [t.name,
            (t.line || {}).dash || 'solid', !!(t.marker && t.marker.showscale),
            t.marker && t.marker.cmin, t.marker && t.marker.cmax])"""
    )
    for name, dash, *_ in styles:
        if name.startswith("day ") and " · v" in name:
            assert dash == ("solid" if name.endswith("π0") else "dash"), (name, dash)
    bar = [s for s in styles if s[2]]
    assert len(bar) == 1 and (bar[0][3], bar[0][4]) == (1, n_days)
    assert pg.locator("#chart-edge-soc .colorbar").count() == 1


def test_the_focus_edge_is_chosen_once_driven_unless_an_edge_was_picked(
    page, server, browser
) -> None:
    # on this world (SMALL's with 5 customers) edge (3, 4) is first driven on day 3: days 1-2
    # show a stand-in edge
    config = {"world": {**TINY_WORLD, "n_customers": 5}, "focus_edge": [3, 4]}
    with api(server) as c:
        rid = c.post("/runs", json={**SMALL, "config": config}).json()["id"]
        wait_for(c, rid, finished, timeout=120)
        edges = {
            f"{e['i']}-{e['j']}": e["observations"] for e in c.get(f"/runs/{rid}/edges").json()
        }
    assert not edges.get("3-4") and len(edges) >= 2, f"(3, 4) driven by day 2 now: {edges}"
    page.evaluate("() => window.hierctl.refreshRuns()")
    page.evaluate(f"() => window.hierctl.openRun({rid})")
    page.wait_for_selector(
        f"#chart-edge-soc[data-rendered^='run-{rid}-edge-'][data-rendered$='-days-2']",
        timeout=TIMEOUT_MS,
    )
    stand_in = page.input_value("#edge-select")
    assert stand_in in edges and stand_in != "3-4"
    # a second tab where the user picks an edge themselves: that choice stays
    picked = open_page(browser, server, f"/#run-{rid}")
    try:
        picked.wait_for_selector(
            f"#chart-edge-soc[data-rendered^='run-{rid}-edge-'][data-rendered$='-days-2']",
            timeout=TIMEOUT_MS,
        )
        mine = next(e for e in edges if e != stand_in)
        picked.select_option("#edge-select", mine)
        picked.wait_for_selector(
            f"#chart-edge-soc[data-rendered='run-{rid}-edge-{mine}-days-2']", timeout=TIMEOUT_MS
        )
        with api(server) as c:
            assert c.post(f"/runs/{rid}/extend", json={"days": 2}).status_code == 202
            wait_for(c, rid, finished, timeout=120)
            assert c.get(f"/runs/{rid}/edges/3/4").json()["observations"]  # driven on day 3/4
        # followed live (no reload): the focus edge once it has data, the user's pick kept
        page.wait_for_selector(
            f"#chart-edge-soc[data-rendered^='run-{rid}-edge-'][data-rendered$='-days-4']",
            timeout=TIMEOUT_MS,
        )
        assert (
            page.get_attribute("#chart-edge-soc", "data-rendered") == f"run-{rid}-edge-3-4-days-4"
        )
        assert page.input_value("#edge-select") == "3-4"
        f5 = chart(page, "chart-edge-soc", f"run-{rid}-edge-3-4-days-4")
        f5 = [n for n in f5 if n.startswith("day ") and " · v" in n]
        assert f5 and all(" 3→4" in n or " 4→3" in n for n in f5)
        picked.wait_for_selector(
            f"#chart-edge-soc[data-rendered^='run-{rid}-edge-'][data-rendered$='-days-4']",
            timeout=TIMEOUT_MS,
        )
        want = f"run-{rid}-edge-{mine}-days-4"
        assert picked.get_attribute("#chart-edge-soc", "data-rendered") == want
        assert picked.input_value("#edge-select") == mine
    finally:
        picked.close()
    assert not picked.errors, picked.errors


def test_a_bad_form_value_shows_the_apis_message(page, server, tmp_path) -> None:
    for field, value, body in (
        ("days", "0", {"days": 0}),
        ("p_e", "1.5", {"p_e": 1.5}),
        ("customers", "61", {"config": {"world": {"n_customers": 61}}}),
    ):
        page.reload()
        page.wait_for_selector("body[data-ready='1']", timeout=30_000)
        fill_form(page, **{field: value})
        page.click("#f-submit")
        page.wait_for_selector("#form-error:not([hidden])", timeout=30_000)
        with api(server) as c:
            r = c.post(
                "/runs", json={"preset": "small", "seed": 0, "p_e": 0.95, "replan": "never", **body}
            )
        assert r.status_code == 422
        err = r.json()
        assert page.inner_text("#form-error") == err["detail"]
        reason = err["errors"][0]["reason"]
        assert page.inner_text(f"label:has(#f-{field}) .field-error") == reason
        assert "invalid" in page.get_attribute(f"#f-{field}", "class")
        page.screenshot(path=str(tmp_path / f"bad-{field}.png"), full_page=True)
    with api(server) as c:
        n = c.get("/runs").json()["total"]
    page.reload()
    page.wait_for_selector("body[data-ready='1']", timeout=30_000)
    fill_form(page, config="{not json")
    page.click("#f-submit")
    page.wait_for_selector("#form-error:not([hidden])")
    assert "config: not valid JSON" in page.inner_text("#form-error")
    with api(server) as c:
        assert c.get("/runs").json()["total"] == n  # nothing was launched


def test_compare_overlays_the_per_day_charts(page, server, launched, failing, tmp_path) -> None:
    other = failing["id"]
    with api(server) as c:
        ids = sorted([launched["id"], other])
        days = {i: c.get(f"/runs/{i}/days").json() for i in ids}
    fail_days = [d["day"] for d in days[other] if d["failures"]]
    assert fail_days, f"{FAILING} no longer fails: choose a config that does"
    page.evaluate("() => window.hierctl.refreshRuns()")
    for i in ids:
        page.check(f"tr[data-run-id='{i}'] input.cmp")
    page.click("#tab-compare")
    key = "compare-" + ",".join(map(str, ids))
    served = chart(page, "cmp-served", key)
    minsoc = chart(page, "cmp-minsoc", key)
    assert len(served) == 2
    for name, t in served.items():
        rid = int(name.split()[0].removeprefix("#"))
        assert t["y"] == [d["customers_served"] for d in days[rid]]
        assert close(minsoc[name]["y"], [d["min_soc_actual"] for d in days[rid]])
    assert any("P<sub>E</sub> 0.2" in n for n in served)
    failing = next(n for n in served if n.startswith(f"#{other} "))
    assert minsoc[f"{failing} failures"]["x"] == fail_days
    assert drawn(page, "cmp-failures", ".bars path") >= 1
    # the first run's focus edge as each run on its world learned it (on another world the
    # same node ids are another edge: left out, and the chart says so)
    i, j = sorted(launched_focus(server, ids[0]))
    bounds = chart(page, "cmp-bounds", key)
    with api(server) as c:
        world = {rid: c.get(f"/runs/{rid}").json()["world_id"] for rid in ids}
        assert world[ids[0]] != world[ids[1]]  # the small preset's world, and a 4-customer one
        for name in served:
            rid = int(name.split()[0].removeprefix("#"))
            e = c.get(f"/runs/{rid}/edges/{i}/{j}").json()["bounds"]
            if not e or world[rid] != world[ids[0]]:  # not drawn for it
                assert name not in bounds
                continue
            assert close(bounds[name]["y"], [b["time_hi"] for b in e])
            assert close(bounds[f"{name} energy"]["y"], [b["energy_hi"] for b in e])
    assert bounds  # the first run drove its own focus edge
    note = page.inner_text("#cmp-bounds-note")
    assert note.startswith(f"edge {i}–{j} (focus edge of #{ids[0]})")
    assert note.endswith("1 run on other worlds left out")
    assert drawn(page, "cmp-served", ".scatterlayer .point") >= 4
    rows = page.locator("#compare-table tbody tr")
    assert rows.count() == 2
    page.screenshot(path=str(tmp_path / "compare.png"), full_page=True)

    # the failing run on its own: failure days marked on both Fig. 4 charts
    page.click(f"tr[data-run-id='{other}'] td:nth-child(2)")
    key = f"run-{other}-days-{len(days[other])}"
    served1 = chart(page, "chart-served", key)
    minsoc1 = chart(page, "chart-minsoc", key)
    assert served1["failure (stranded / late)"]["x"] == fail_days
    assert minsoc1["failure"]["x"] == fail_days
    want = [d["min_soc_actual"] for d in days[other] if d["failures"]]
    assert close(minsoc1["failure"]["y"], [0 if w is None else w for w in want])
    page.screenshot(path=str(tmp_path / "failing-run.png"), full_page=True)


def test_compare_shows_the_papers_findings_for_a_pair_on_one_world(page, server, tmp_path) -> None:
    # /findings is asked only once every run has a day (it answered 422 before, 31 times)
    asked: list[int] = []
    page.on("response", lambda r: "/api/v1/findings" in r.url and asked.append(r.status))
    # every state of the served chart as it happens: points or a message, never empty axes
    page.evaluate(
        """() => { window.__cmp = []; const el = document.getElementById('cmp-served');
        new MutationObserver(() => window.__cmp.push([el.dataset.rendered,
            (el.data || []).reduce((a, t) => a + (t.x || []).length, 0),
            ((el.layout || {}).annotations || []).map(a => a.text).join(' ')])).observe(el,
            {attributes: true, attributeFilter: ['data-rendered']}); }"""
    )
    # the form's "paper's comparison": three runs on its world, Compare follows them live
    fill_form(page, seed="3", days="2", config='{"world": {"grid_size": 100, "time_limit": 300}}')
    page.click("#f-pair")
    page.wait_for_selector("#view-compare:not([hidden])", timeout=30_000)
    with api(server) as c:
        newest = c.get("/runs", params={"limit": 3}).json()["items"]
        roles = {(0.95, "never"): "pe095", (0.5, "never"): "pe05",
                 (0.5, "on_divergence"): "on_divergence"}  # fmt: skip
        ids = {roles[r["p_e"], r["replan"]]: r["id"] for r in newest}
        assert len(ids) == 3 and {r["seed"] for r in newest} == {3}
        for rid in ids.values():
            wait_for(c, rid, finished, timeout=120)
        want = c.get("/findings", params=ids).json()
    assert want["days"] == 2
    # the last poll redraws once more when the runs end: the findings of both days
    page.wait_for_selector("#findings-hint:has-text('2 days')", timeout=TIMEOUT_MS)
    page.wait_for_function(
        "n => document.querySelectorAll('#findings-list li').length === n", arg=len(want["checks"])
    )
    shown = page.eval_on_selector_all(
        "#findings-list li",
        "els => els.map(e => [e.dataset.check, e.dataset.passed, e.textContent])",
    )
    assert [c for c, _, _ in shown] == list(want["checks"])
    for check, passed, text in shown:
        assert passed == {True: "true", False: "false", None: "null"}[want["passed"][check]]
        assert want["measured"][check] in text
    assert f"on_divergence #{ids['on_divergence']}" in page.inner_text("#findings-hint")
    # next to each result: the days it was read over
    scopes = page.eval_on_selector_all(
        "#findings-list li .scope", "els => els.map(e => e.textContent)"
    )
    assert len(scopes) == len(want["checks"]) and all("over days 1–2" in x for x in scopes)
    # ondiv with no failure in either run is undecided (–), as fail is
    with api(server) as c:
        failed = {r: sum(d["failures"] for d in c.get(f"/runs/{ids[r]}/days").json())
                  for r in ("pe05", "on_divergence")}  # fmt: skip
    if not any(failed.values()):
        assert want["passed"]["ondiv"] is None
        assert page.inner_text("#findings-list li[data-check='ondiv'] .mark") == "–"
    assert asked and all(s == 200 for s in asked), asked
    states = page.evaluate("window.__cmp")
    assert states and all(n > 0 or "no finished day yet" in text for _, n, text in states), states
    page.screenshot(path=str(tmp_path / "compare-findings.png"), full_page=True)
    # without the P_E 0.5 run planned once a day there is no pair: the findings go away
    page.uncheck(f"tr[data-run-id='{ids['pe05']}'] input.cmp")
    page.wait_for_selector("#compare-findings", state="hidden", timeout=TIMEOUT_MS)


def test_extend_and_delete_from_the_run_view(page, server) -> None:
    with api(server) as c:
        rid = c.post("/runs", json={**SMALL, "days": 1}).json()["id"]
        wait_for(c, rid, finished, timeout=120)
    page.evaluate("() => window.hierctl.refreshRuns()")
    page.click(f"tr[data-run-id='{rid}'] td:nth-child(2)")
    chart(page, "chart-served", f"run-{rid}-days-1")
    page.fill("#extend-days", "1")
    page.click("#run-extend")
    # the new day arrives while the page stays put: slider, chart and status follow it
    served = chart(page, "chart-served", f"run-{rid}-days-2")
    page.wait_for_selector("#run-status:has-text('succeeded')", timeout=TIMEOUT_MS)
    assert page.get_attribute("#day-slider", "max") == "2"
    with api(server) as c:
        days = c.get(f"/runs/{rid}/days").json()
        assert served["served (total)"]["y"] == [d["customers_served"] for d in days]
        page.fill("#extend-days", "0")
        page.click("#run-extend")
        r = c.post(f"/runs/{rid}/extend", json={"days": 0})
        page.wait_for_selector(f"#run-live:has-text('{r.json()['detail']}')")
        page.once("dialog", lambda d: d.accept())
        page.click("#run-delete")
        page.wait_for_selector(f"tr[data-run-id='{rid}']", state="detached")
        assert c.get(f"/runs/{rid}").status_code == 404


def launched_focus(server: Server, run_id: int) -> list[int]:
    with api(server) as c:
        return c.get(f"/runs/{run_id}").json()["config"]["focus_edge"]


def test_cancel_from_the_list(page, server) -> None:
    with api(server) as c:
        rid = c.post("/runs", json={**SMALL, "seed": PAUSED, "days": 3}).json()["id"]
    page.evaluate("() => window.hierctl.refreshRuns()")
    button = page.locator(f"tr[data-run-id='{rid}'] button.cancel")
    button.click()
    page.wait_for_selector(f"tr[data-run-id='{rid}'][data-status='cancelled']", timeout=TIMEOUT_MS)
    with api(server) as c:
        run = c.get(f"/runs/{rid}").json()
    assert run["status"] == "cancelled" and run["progress"]["days_done"] <= 1


def test_an_active_run_offers_cancel_not_extend_and_shows_a_pending_cancel(page, server) -> None:
    with api(server) as c:
        rid = c.post("/runs", json={**SMALL, "days": 200}).json()["id"]
        wait_for(c, rid, lambda r: r["status"] == "running", timeout=120)
    page.evaluate("() => window.hierctl.refreshRuns()")
    page.evaluate(f"() => window.hierctl.openRun({rid})")
    page.wait_for_selector("#run-status:has-text('running')", timeout=TIMEOUT_MS)
    # progress within the day being simulated, while the list is polled every 1.5 s
    page.wait_for_selector("#run-dayprogress:not([hidden])", timeout=TIMEOUT_MS)
    assert "of 200 in progress" in page.inner_text("#run-dayprogress em")
    # the rows are updated in place, not rebuilt: a row, its box and clicks on it survive polls
    row = f"tr[data-run-id='{rid}']"
    page.evaluate(
        f'() => {{ const tr = document.querySelector("{row}"); tr.__kept = 1;'
        " tr.querySelector('input.cmp').__kept = 1; }"
    )
    done0 = page.inner_text(f"{row} .progress em")
    page.wait_for_function(
        f'd => document.querySelector("{row} .progress em").textContent !== d',
        arg=done0,
        timeout=TIMEOUT_MS,
    )  # a poll redrew the row's progress
    for _ in range(11):
        page.click(f"{row} input.cmp")
        page.wait_for_timeout(250)  # 11 clicks over ≈ 3 s: two polls at least
    assert page.evaluate(f'() => document.querySelector("{row}").__kept') == 1
    assert page.evaluate(f'() => document.querySelector("{row} input.cmp").__kept') == 1
    assert page.is_checked(f"{row} input.cmp")
    assert page.evaluate(f"window.hierctl.state.compare.has({rid})")
    page.uncheck(f"{row} input.cmp")
    assert page.is_visible("#run-cancel")
    assert not page.is_visible("#extend-box")  # was shown: CSS display:flex beat [hidden]
    assert not page.is_visible("#run-delete")
    page.click("#run-cancel")
    page.wait_for_selector("#run-meta:has-text('cancel requested')", timeout=TIMEOUT_MS)
    page.wait_for_selector("#run-status:has-text('cancelled')", timeout=TIMEOUT_MS)
    assert page.is_visible("#extend-box")  # stopped: it can be extended now


def test_a_failed_vehicle_day_stays_in_view(page, server, failing) -> None:
    rid, days = failing["id"], failing["days"]
    fails = [(d["day"], v["vehicle"]) for d in days for v in d["vehicles"] if v["stranded"]]
    assert fails, f"{FAILING} no longer fails: choose a config that does"
    page.evaluate("() => window.hierctl.refreshRuns()")
    page.evaluate(f"() => window.hierctl.openRun({rid})")
    day, vehicle = fails[0]
    page.wait_for_selector(
        f"#run-failures:has-text('day {day} v{vehicle} out of charge')", timeout=TIMEOUT_MS
    )


def test_a_link_to_a_missing_run_clears_the_view(page, server) -> None:
    page.evaluate("() => { location.hash = '#run-987654'; }")
    page.wait_for_selector("#run-empty:has-text('Run #987654 does not exist')", timeout=30_000)
    assert not page.is_visible("#run-info") and not page.is_visible("#run-charts")


def test_continue_from_fills_in_the_sources_seed_p_e_and_replan(page, server) -> None:
    with api(server) as c:
        src = c.post("/runs", json={**FAILING, "days": 1, "replan": "on_divergence"}).json()
        wait_for(c, src["id"], finished, timeout=300)
    page.evaluate("() => window.hierctl.refreshRuns()")
    page.wait_for_selector(f"#f-continue option[value='{src['id']}']", state="attached")
    page.select_option("#f-continue", str(src["id"]))
    assert page.input_value("#f-p_e") == "0.2" and page.input_value("#f-replan") == "on_divergence"
    assert page.input_value("#f-seed") == "1" and page.is_disabled("#f-seed")
    page.fill("#f-days", "1")
    page.click("#f-submit")
    page.wait_for_selector("#run-meta:has-text('continues #')", timeout=30_000)
    rid = int(page.inner_text("#run-title").removeprefix("Run #"))
    with api(server) as c:
        run = c.get(f"/runs/{rid}").json()
        assert (run["p_e"], run["replan"], run["seed"]) == (0.2, "on_divergence", 1)
        assert run["continue_from"] == src["id"]
        wait_for(c, rid, finished, timeout=300)
    page.select_option("#f-continue", "")
    assert not page.is_disabled("#f-seed")


def test_compare_with_nothing_ticked_shows_no_empty_charts(page, server) -> None:
    page.evaluate(
        "() => { window.hierctl.state.compare.clear(); window.hierctl.showView('compare'); }"
    )
    page.evaluate("() => window.hierctl.renderCompare()")
    assert page.inner_text("#compare-hint").startswith("Tick two or more runs")
    assert not page.is_visible("#compare-charts")


def test_the_compare_selection_survives_a_reload_and_a_shared_link(page, server, browser) -> None:
    with api(server) as c:
        a, b, gone = (c.post("/runs", json={**SMALL, "days": 1}).json()["id"] for _ in range(3))
        for rid in (a, b, gone):
            wait_for(c, rid, finished, timeout=120)
        assert c.delete(f"/runs/{gone}").status_code == 204
    page.evaluate("() => window.hierctl.refreshRuns()")
    page.click(f"tr[data-run-id='{a}'] td:nth-child(2)")
    page.wait_for_selector(f"#chart-served[data-rendered='run-{a}-days-1']", timeout=TIMEOUT_MS)
    for rid in (b, a):
        page.check(f"tr[data-run-id='{rid}'] input.cmp")
    page.click("#tab-compare")
    key = f"compare-{a},{b}"
    page.wait_for_selector(f"#cmp-served[data-rendered='{key}']", timeout=TIMEOUT_MS)
    # the open run, the ticked runs and the view are in the address; "#run-ID" leads it
    assert page.evaluate("location.hash") == f"#run-{a}&compare={a},{b}&view=compare"

    def restored(pg) -> None:
        pg.wait_for_selector(f"#cmp-served[data-rendered='{key}']", timeout=TIMEOUT_MS)
        assert pg.is_visible("#view-compare") and not pg.is_visible("#view-run")
        for rid in (a, b):
            assert pg.is_checked(f"tr[data-run-id='{rid}'] input.cmp")
        assert pg.evaluate("[...window.hierctl.state.compare].sort((x, y) => x - y)") == [a, b]
        assert pg.evaluate("window.hierctl.state.runId") == a

    page.reload()
    page.wait_for_selector("body[data-ready='1']", timeout=30_000)
    restored(page)
    # a shared link naming a deleted run: it is dropped from the selection and the address
    other = open_page(browser, server, f"/#run-{a}&compare={a},{gone},{b}&view=compare")
    try:
        restored(other)
        assert other.evaluate("location.hash") == f"#run-{a}&compare={a},{b}&view=compare"
        other.click("#tab-run")
        assert other.evaluate("location.hash") == f"#run-{a}&compare={a},{b}"
        # an old link followed in the page opens its run and keeps the ticks
        other.evaluate(f"() => {{ location.hash = '#run-{b}'; }}")
        other.wait_for_selector(f"#run-title:has-text('Run #{b}')", timeout=30_000)
        assert other.evaluate("location.hash") == f"#run-{b}&compare={a},{b}"
    finally:
        other.close()
    assert not other.errors, other.errors
    # ... and opened afresh, the run with nothing ticked, as before
    fresh = open_page(browser, server, f"/#run-{b}")
    try:
        fresh.wait_for_selector(f"#run-title:has-text('Run #{b}')", timeout=30_000)
        assert fresh.is_visible("#view-run") and not fresh.is_checked(
            f"tr[data-run-id='{a}'] input.cmp"
        )
        assert fresh.evaluate("location.hash") == f"#run-{b}"
    finally:
        fresh.close()
    assert not fresh.errors, fresh.errors


def test_the_comparison_with_days_empty_asks_first(page, server) -> None:
    with api(server) as c:
        before = c.get("/runs").json()["total"]
    page.fill("#f-days", "")
    asked = []
    page.once("dialog", lambda d: (asked.append(d.message), d.dismiss()))
    page.click("#f-pair")
    page.wait_for_timeout(500)
    assert asked and "full length" in asked[0]
    with api(server) as c:
        assert c.get("/runs").json()["total"] == before  # dismissed: nothing launched


def test_count_axes_tick_whole_numbers(launched, server) -> None:
    pg = launched["page"]
    dtick = pg.evaluate("() => document.getElementById('chart-served').layout.yaxis.dtick")
    assert dtick == 1  # a few customers: one tick per customer, no 0.2, 0.4 …


def test_page_and_assets_are_served(server) -> None:
    r = httpx.get(server.url + "/")
    assert r.status_code == 200 and "text/html" in r.headers["content-type"]
    tag = next(t for t in r.text.split("<script")[1:] if 'id="plotly-js"' in t).split(">")[0]
    src = tag.split('src="')[1].split('"')[0]
    js = httpx.get(server.url + src)  # httpx asks for gzip and decodes it
    assert js.status_code == 200 and js.headers["content-encoding"] == "gzip"
    assert "plotly.js" in js.text[:200] and "immutable" in js.headers["cache-control"]
    assert httpx.get(server.url + "/dashboard/static/dashboard.js").status_code == 200
    # JSON too is served gzip-compressed to a client that asks (GZipMiddleware)
    presets = httpx.get(server.url + "/api/v1/presets")
    assert presets.headers["content-encoding"] == "gzip" and presets.json()
    assert " async " in tag  # plotly does not block the first paint
    assert "/" not in httpx.get(server.url + "/openapi.json").json()["paths"]


# ---- issue 22: failures first, comparisons that always show something, day 1 against day N


def shots(tmp_path: Path) -> Path:
    """Where screenshots go: $HIERCTL_SCREENSHOTS if set (to look at them), else the test's
    temporary directory; never the repository."""
    out = Path(os.environ.get("HIERCTL_SCREENSHOTS") or tmp_path)
    out.mkdir(parents=True, exist_ok=True)
    return out


def at_size(browser, server: Server, path: str, width: int, height: int):
    pg = open_page(browser, server, path)
    pg.set_viewport_size({"width": width, "height": height})
    return pg


def test_failures_come_first_in_the_list_the_header_the_map_and_the_soc(
    page, server, launched, failing, browser, tmp_path
) -> None:
    rid, days = failing["id"], failing["days"]
    failed = sum(d["failures"] for d in days)
    lowest = min(d["min_soc_actual"] for d in days if d["min_soc_actual"] is not None)
    page.evaluate("() => window.hierctl.refreshRuns()")
    row = f"tr[data-run-id='{rid}']"
    # the list: not a plain green "succeeded", with its failed vehicle-days and lowest SOC
    page.wait_for_selector(f"{row} .badge.with-failures", timeout=TIMEOUT_MS)
    assert page.inner_text(f"{row} .badge") == "completed with failures"
    assert page.get_attribute(row, "data-status") == "succeeded"  # the API's status, kept
    assert page.inner_text(f"{row} td:nth-child(7)") == str(failed)
    assert page.inner_text(f"{row} td:nth-child(8)") == f"{lowest:.1f}"
    with api(server) as c:
        clean = c.get(f"/runs/{launched['id']}").json()
        listed = {r["id"]: r for r in c.get("/runs").json()["items"]}
    assert (listed[rid]["failed_vehicle_days"], listed[rid]["lowest_soc"]) == (failed, lowest)
    want = "completed with failures" if clean["failed_vehicle_days"] else "succeeded"
    assert page.inner_text(f"tr[data-run-id='{launched['id']}'] .badge") == want
    # the header: the same state and a KPI strip led by the failures
    page.click(f"{row} td:nth-child(2)")
    page.wait_for_selector(f"#run-title:has-text('Run #{rid}')")
    page.wait_for_selector("#run-status.with-failures")
    assert page.inner_text("#run-status") == "completed with failures"
    assert page.inner_text("[data-kpi='failed'] b") == str(failed)
    assert "bad" in page.get_attribute("[data-kpi='failed']", "class")
    assert page.inner_text("[data-kpi='lowest-soc'] b") == f"{lowest:.1f}"
    served = sum(d["customers_served"] for d in days)
    planned = sum(d["customers_planned"] for d in days)
    assert page.inner_text("[data-kpi='served'] b") == f"{served} / {planned}"
    # a failure's button opens its day and vehicle: the map marks where it stopped and the
    # customers its π1 planned but it never reached; both SOC charts mark the failure
    day, v = next((d["day"], u["vehicle"]) for d in days for u in d["vehicles"] if u["failed"])
    page.click(f"#run-failures .fail-link[data-day='{day}'][data-vehicle='{v}']")
    assert page.input_value("#day-slider") == str(day)
    assert page.input_value("#vehicle-select") == str(v)
    with api(server) as c:
        plans = c.get(f"/runs/{rid}/days/{day}/plans").json()
        world = c.get(f"/runs/{rid}/world").json()
        trs = {
            u: c.get(
                f"/runs/{rid}/days/{day}/vehicles/{u}/trace",
                params={"fields": "z,y,soc", "max_points": 1500},
            ).json()["executed"]
            for u in range(world["config"]["n_vehicles"])
        }
    summary = next(d for d in days if d["day"] == day)
    stopped = [u["vehicle"] for u in summary["vehicles"] if u["failed"]]
    m = chart(page, "chart-map", f"run-{rid}-day-{day}")
    strand = m["failure: where the vehicle stopped"]
    assert close(strand["x"], [trs[u]["z"][-1] for u in stopped])
    assert close(strand["y"], [trs[u]["y"][-1] for u in stopped])
    nodes = world["nodes"]
    missed = [
        n
        for vp in plans["vehicles"]
        for n in next(p for p in vp["plans"] if p["seq"] == 0)["served"]
        if n not in {s["node"] for s in vp["visits"]}
    ]
    if missed:  # FAILING's vehicle strands on its way home: every customer reached
        got = m["missed (planned, not reached)"]
        assert close(got["x"], [nodes[n]["x"] for n in missed])
        assert close(got["y"], [nodes[n]["y"] for n in missed])
    else:
        assert "missed (planned, not reached)" not in m
    soc = chart(page, "chart-soc", f"run-{rid}-day-{day}-v{v}")
    with api(server) as c:
        tr = c.get(
            f"/runs/{rid}/days/{day}/vehicles/{v}/trace",
            params={"fields": "z,y,soc", "max_points": 1500},
        ).json()["executed"]
    assert close(soc["failure"]["x"], [tr["t"][-1]]) and close(soc["failure"]["y"], [tr["soc"][-1]])
    every = chart(page, "chart-soc-all", f"run-{rid}-day-{day}")
    for u, t in trs.items():
        assert close(every[f"vehicle {u}"]["y"], t["soc"])
    assert close(every["failure"]["x"], [trs[u]["t"][-1] for u in stopped])
    for w, h in ((1400, 900), (390, 844)):
        pg = at_size(browser, server, f"/#run-{rid}", w, h)
        try:
            pg.click(f"#run-failures .fail-link[data-day='{day}'][data-vehicle='{v}']")
            pg.wait_for_selector(f"#chart-soc[data-rendered='run-{rid}-day-{day}-v{v}']")
            pg.wait_for_selector(f"#chart-map[data-rendered='run-{rid}-day-{day}']")
            pg.screenshot(path=str(shots(tmp_path) / f"failed-day-{w}.png"), full_page=True)
        finally:
            pg.close()
        assert not pg.errors, pg.errors


def test_compare_picks_a_driven_edge_says_what_is_not_driven_and_diffs_the_configs(
    page, server, small_pair, browser, tmp_path
) -> None:
    a, b = small_pair
    with api(server) as c:
        lists = [c.get(f"/runs/{rid}/edges").json() for rid in small_pair]
        focus = c.get(f"/runs/{a}").json()["config"]["focus_edge"]
    obs: dict[str, int] = {}
    for e in (e for lst in lists for e in lst):
        obs[f"{e['i']}-{e['j']}"] = obs.get(f"{e['i']}-{e['j']}", 0) + e["observations"]
    fkey = "-".join(map(str, sorted(focus)))
    assert not obs.get(fkey), f"focus edge {fkey} driven on SMALL's world now: {obs}"
    page.evaluate("() => window.hierctl.refreshRuns()")
    for rid in small_pair:
        page.check(f"tr[data-run-id='{rid}'] input.cmp")
    page.click("#tab-compare")
    key = f"compare-{a},{b}"
    bounds = chart(page, "cmp-bounds", key)
    # the run view's fallback: the most observed edge stands in, and the note says why
    edge = page.input_value("#cmp-edge")
    assert obs[edge] == max(obs.values())
    i, j = map(int, edge.split("-"))
    note = page.inner_text("#cmp-bounds-note")
    assert note.startswith(f"edge {i}–{j} (the most observed")
    assert f"focus edge {fkey.replace('-', '–')} of #{a} is not driven" in note
    with api(server) as c:
        for rid in small_pair:
            e = c.get(f"/runs/{rid}/edges/{i}/{j}").json()["bounds"]
            name = next(n for n in bounds if n.startswith(f"#{rid} ") and "energy" not in n)
            assert close(bounds[name]["y"], [r["time_hi"] for r in e])
    assert drawn(page, "cmp-bounds", ".scatterlayer .point") >= 2
    # the undriven focus edge picked: a message where the axes were, no empty axes
    assert page.locator(f"#cmp-edge option[value='{fkey}']").inner_text().endswith("(not driven)")
    page.select_option("#cmp-edge", fkey)
    page.wait_for_function(
        "() => { const el = document.getElementById('cmp-bounds');"
        " return el.layout && (el.layout.annotations || []).some("
        "a => a.text.includes('not driven')); }",
        timeout=TIMEOUT_MS,
    )
    assert page.evaluate("() => document.getElementById('cmp-bounds').data.length") == 0
    assert not page.evaluate("() => document.getElementById('cmp-bounds').layout.xaxis.visible")
    # the config diff: what differs, one column per run; what is equal is not listed
    page.wait_for_selector("#compare-config tr[data-key='p_e']")
    cells = page.eval_on_selector_all(
        "#compare-config tr[data-key='p_e'] td", "els => els.map(e => e.textContent)"
    )
    assert cells == ["p_e", "0.95", "0.5"]
    keys = page.eval_on_selector_all(
        "#compare-config tbody tr", "els => els.map(e => e.dataset.key)"
    )
    assert "seed" not in keys and "world.n_customers" not in keys
    for w, h in ((1400, 900), (390, 844)):
        pg = at_size(browser, server, f"/#run-{a}&compare={a},{b}&view=compare", w, h)
        try:
            pg.wait_for_selector(f"#cmp-bounds[data-rendered='{key}']", timeout=TIMEOUT_MS)
            pg.screenshot(path=str(shots(tmp_path) / f"compare-{w}.png"), full_page=True)
        finally:
            pg.close()
        assert not pg.errors, pg.errors


def plot_share(pg, ids: list[str]) -> dict[str, tuple[int, float, str, float]]:
    """Per chart: its width, the share of it the plot area gets, the legend's orientation, the
    plot area's height."""
    return pg.evaluate(
        """ids => Object.fromEntries(ids.map(id => { const el = document.getElementById(id);
            return [id, [el.clientWidth, el._fullLayout._size.w / el.clientWidth,
                el._fullLayout.legend ? el._fullLayout.legend.orientation : 'none',
                el._fullLayout._size.h]]; }))""",
        ids,
    )


RUN_CHARTS = ["chart-map-first", "chart-map", "chart-served", "chart-minsoc", "chart-soc",
              "chart-soc-all", "chart-bounds", "chart-edge-soc"]  # fmt: skip


def test_charts_give_the_plot_the_width_at_laptop_and_phone_sizes(
    browser, server, failing, tmp_path
) -> None:
    rid = failing["id"]
    n = len(failing["days"])
    for w, h, min_w in ((1400, 900, 400), (1680, 1000, 450), (390, 844, 330)):
        pg = at_size(browser, server, f"/#run-{rid}", w, h)
        try:
            pg.evaluate(f"() => window.hierctl.openRun({rid})")  # drawn at this size
            pg.wait_for_selector(f"#chart-edge-soc[data-rendered^='run-{rid}-edge-']")
            pg.wait_for_selector(f"#chart-soc-all[data-rendered='run-{rid}-day-{n}']")
            for el, (width, share, legend, height) in plot_share(pg, RUN_CHARTS).items():
                assert width >= min_w, (w, el, width)
                assert height >= 170, (w, el, height)  # the legend's rows leave room for data
                # was 123 px of 447 beside a legend; Fig. 5 keeps a colour bar of the days
                assert share >= (0.7 if el == "chart-edge-soc" else 0.75), (w, el, share)
                assert legend in ("h", "none"), (w, el, legend)
            # day ticks: upright, and thinned so that 20 or 60 days never overlap
            for days in (20, 60):
                got = pg.evaluate(
                    """n => { const src = document.getElementById('chart-served');
                    const div = document.createElement('div');
                    div.style.width = src.clientWidth + 'px'; div.style.height = '300px';
                    document.body.appendChild(div);
                    const x = Array.from({length: n}, (_, k) => k + 1);
                    const dtick = window.hierctl.dayStep(n, src.clientWidth);
                    return Plotly.newPlot(div, [{x, y: x}], {xaxis: {tickmode: 'linear',
                        tick0: 1, dtick, tickangle: 0}}).then(() => {
                    const boxes = [...div.querySelectorAll('.xtick text')].map(
                        t => t.getBoundingClientRect()).filter(r => r.width > 0);
                    const rot = [...div.querySelectorAll('.xtick text')].some(
                        t => (t.getAttribute('transform') || '').includes('rotate'));
                    div.remove();
                    return {n: boxes.length, rot, overlap: boxes.some((b, k) => k > 0
                        && b.left < boxes[k - 1].right + 2)}; }); }""",
                    days,
                )
                assert got["n"] >= 4 and not got["rot"] and not got["overlap"], (w, days, got)
            tick = pg.evaluate("() => document.getElementById('chart-served').layout.xaxis")
            assert tick["tickangle"] == 0 and tick["dtick"] >= 1
            pg.screenshot(path=str(shots(tmp_path) / f"run-{w}.png"), full_page=True)
            if w == 390:
                # tapping a run in the list (above the views on a phone) goes to the run
                pg.evaluate("() => window.scrollTo(0, 0)")
                pg.click(f"tr[data-run-id='{rid}'] td:nth-child(2)")
                pg.wait_for_function(
                    "() => Math.abs(document.getElementById('view-run')"
                    ".getBoundingClientRect().top) < 40",
                    timeout=10_000,
                )
        finally:
            pg.close()
        assert not pg.errors, pg.errors


def test_the_page_paints_before_plotly_arrives(browser, server, failing) -> None:
    pg = browser.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    held = []
    pg.route("**/dashboard/vendor/plotly-*", lambda route: held.append(route))
    try:
        pg.goto(server.url + f"/#run-{failing['id']}", wait_until="commit")
        # the form, the runs list and the run's header are there while plotly is held back
        pg.wait_for_selector(f"tr[data-run-id='{failing['id']}']", timeout=30_000)
        pg.wait_for_selector("#run-title:has-text('Run #')", timeout=30_000)
        assert held and pg.evaluate("typeof window.Plotly") == "undefined"
        assert (
            pg.evaluate(
                "() => getComputedStyle(document.getElementById('chart-served')).animationName"
            )
            == "skeleton"
        )
        held[0].continue_()
        pg.wait_for_selector("body[data-ready='1']", timeout=60_000)
        pg.wait_for_selector(f"#chart-served[data-rendered^='run-{failing['id']}-days-']")
        assert (
            pg.evaluate(
                "() => getComputedStyle(document.getElementById('chart-served')).animationName"
            )
            == "none"
        )
    finally:
        pg.close()
    assert not errors, errors


def test_day_one_beside_day_n_and_play_over_the_days(launched, server) -> None:
    pg, rid = launched["page"], launched["id"]
    pg.fill("#day-slider", str(DAYS))
    pg.dispatch_event("#day-slider", "input")
    first = chart(pg, "chart-map-first", f"run-{rid}-day-1")
    last = chart(pg, "chart-map", f"run-{rid}-day-{DAYS}")
    with api(server) as c:
        ex = {
            d: c.get(
                f"/runs/{rid}/days/{d}/vehicles/0/trace",
                params={"fields": "z,y,soc", "max_points": 1500},
            ).json()["executed"]
            for d in (1, DAYS)
        }
    for m, d in ((first, 1), (last, DAYS)):
        if len(ex[d]["z"]) > 1:
            assert close(m["vehicle 0 executed"]["x"], ex[d]["z"])
    boxes = pg.evaluate(
        """() => ['chart-map-first', 'chart-map'].map(id => {
            const r = document.getElementById(id).getBoundingClientRect();
            return [r.left, r.top, r.width]; })"""
    )
    assert boxes[0][0] + boxes[0][2] <= boxes[1][0] and abs(boxes[0][1] - boxes[1][1]) < 2
    # play: from the last day it starts over at day 1 and steps to the last, then stops
    pg.evaluate(
        """() => { window.__days = []; new MutationObserver(() => window.__days.push(
            document.getElementById('day-label').textContent)).observe(
            document.getElementById('day-label'), {childList: true, characterData: true,
            subtree: true}); }"""
    )
    pg.click("#day-play")
    pg.wait_for_function(
        "() => document.getElementById('day-play').getAttribute('aria-pressed') === 'false'",
        timeout=TIMEOUT_MS,
    )
    seen = [int(d) for d in pg.evaluate("window.__days")]
    assert [d for k, d in enumerate(seen) if k == 0 or d != seen[k - 1]] == list(range(1, DAYS + 1))
    chart(pg, "chart-map", f"run-{rid}-day-{DAYS}")


def test_keyboard_opens_runs_and_ticks_them(page, server, launched, failing) -> None:
    page.evaluate("() => window.hierctl.refreshRuns()")
    a, b = launched["id"], failing["id"]
    page.focus(f"tr[data-run-id='{a}']")
    page.keyboard.press("Enter")
    page.wait_for_selector(f"#run-title:has-text('Run #{a}')")
    ids = page.eval_on_selector_all("tr.run-row", "els => els.map(e => Number(e.dataset.runId))")
    page.focus(f"tr[data-run-id='{ids[0]}']")
    page.keyboard.press("ArrowDown")
    assert page.evaluate("document.activeElement.dataset.runId") == str(ids[1])
    page.focus(f"tr[data-run-id='{b}']")
    page.keyboard.press("Enter")
    page.wait_for_selector(f"#run-title:has-text('Run #{b}')")
    page.keyboard.press("Tab")  # into the row: its compare box
    assert page.evaluate("document.activeElement.classList.contains('cmp')")
    page.keyboard.press("Space")
    assert page.evaluate(f"window.hierctl.state.compare.has({b})")
    page.keyboard.press("Space")
    assert not page.evaluate(f"window.hierctl.state.compare.has({b})")
    # the day slider and the choosers are plain controls: the keyboard moves them
    page.focus("#day-slider")
    before = int(page.input_value("#day-slider"))
    page.keyboard.press("Home")
    assert int(page.input_value("#day-slider")) == 1 <= before
    chart(page, "chart-served", f"run-{b}-days-{len(failing['days'])}")


def test_the_launch_form_uploads_a_world_file_and_runs_on_it(browser, server, tmp_path) -> None:
    # issue 20: the form picks a stored world; a file from the disk is uploaded first. The page
    # starts on no run (a missing one), so what it draws is this test's run only.
    page = open_page(browser, server, "/#run-999999")
    worlds = Path(__file__).resolve().parents[1] / "data" / "worlds"
    bad = tmp_path / "bad.toml"
    bad.write_text((worlds / "tiny.toml").read_text().replace('kind = "depot"', 'kind = "dpt"'))
    page.set_input_files("#f-world-file", str(bad))
    page.wait_for_selector("#form-error:not([hidden])", timeout=TIMEOUT_MS)
    assert "line" in page.inner_text("#form-error") and "kind" in page.inner_text("#form-error")
    assert page.input_value("#f-world") == ""  # nothing stored, nothing chosen
    page.set_input_files("#f-world-file", str(worlds / "tiny.toml"))
    page.wait_for_function("document.getElementById('f-world').value !== ''", timeout=TIMEOUT_MS)
    world_id = int(page.input_value("#f-world"))
    with api(server) as c:
        stored = c.get(f"/worlds/{world_id}").json()
    assert stored["name"] == "tiny.toml" and stored["n_customers"] == 4
    assert "4 customers" in page.inner_text(f"#f-world option[value='{world_id}']")
    page.fill("#f-days", "1")
    page.fill("#f-customers", "9")  # a world override: the file is the world, so it is dropped
    page.click("#f-submit")
    page.wait_for_selector("#run-meta", timeout=TIMEOUT_MS)
    page.wait_for_function(
        "document.getElementById('run-meta').textContent.startsWith('world:')",
        timeout=TIMEOUT_MS,
    )
    with api(server) as c:
        run = c.get("/runs").json()["items"][0]
        assert run["preset"] == f"world:{world_id}"
        assert c.get(f"/runs/{run['id']}/world").json()["nodes"] == stored["nodes"]
        wait_for(c, run["id"], finished, timeout=120)
    page.reload()
    page.wait_for_selector("body[data-ready='1']", timeout=30_000)
    assert page.locator(f"#f-world option[value='{world_id}']").count() == 1  # listed again
    # the finished run on the file's world draws like any other (the page's errors fail it)
    page.wait_for_selector(f"#chart-served[data-rendered^='run-{run['id']}']", timeout=TIMEOUT_MS)
    page.wait_for_selector(f"#chart-edge-soc[data-rendered^='run-{run['id']}-edge-']",
                           timeout=TIMEOUT_MS)  # fmt: skip
    page.close()
    assert not page.errors, page.errors
