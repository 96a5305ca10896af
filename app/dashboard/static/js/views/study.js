// Studies: the list, one study's progress, statistics (paired comparisons, recommendation),
// its runs and its three charts (sim/figures/study.py drawn live), and the study form.

import { API, ApiError, api, request } from "../api.js";
import { COLORS, axis, draw, freshGrid, layout, panelTitle, panels, placeholder, ramp, rgba } from "../plot.js";
import { showView, writeHash } from "../router.js";
import { state } from "../state.js";
import { $, PE, clearFormErrors, count, duration, fmt, h, showFormErrors } from "../util.js";
import { refreshRun } from "./run.js";
import { refreshRuns, schedulePoll } from "./runs.js";

const RESUMABLE = new Set(["failed", "cancelled", "interrupted"]);
const POP_SYMBOLS = ["circle", "square", "diamond", "triangle-up", "cross"];
const STUDY_CHARTS = ["study-fail-rate", "study-served", "study-first-failure"];

// failures of background work on studies: an API error shows in the study's header
export function reportStudy(e) {
  if (e instanceof ApiError) {
    console.warn(e.message);
    if (e.status !== 404) $("study-live").textContent = e.message;
  } else {
    console.error(e);
  }
}

// sorted seeds as ranges: [0, 1, 2, 3, 9] → "0–3, 9"
function seedRanges(seeds) {
  const out = [];
  let a = null;
  let b = null;
  const flush = () => { if (a != null) out.push(a === b ? `${a}` : `${a}–${b}`); };
  for (const s of seeds) {
    if (a != null && s === b + 1) { b = s; continue; }
    flush();
    a = s;
    b = s;
  }
  flush();
  return out.join(", ");
}

const worlds = (n) => count(n, "world");
// as sim/study.py writes them: 2 significant digits, a rate in % with its interval
const pval = (p) => (p == null ? "–" : String(Number(p.toPrecision(2))));
const pct = (r, d = 0) => (r.rate == null ? "– (none decided)"
  : `${(100 * r.rate).toFixed(d)} % [${(100 * r.lo).toFixed(d)}, ${(100 * r.hi).toFixed(d)}]`);
const band = (b, d = 1) => (b.mean == null ? "–" : `${b.mean.toFixed(d)} [${b.lo.toFixed(d)}, ${b.hi.toFixed(d)}]`);

export async function refreshStudies() {
  const page = await api("/studies?limit=50");
  state.studies = page.items;
  $("studies-total").textContent = `(${page.total})`;
  const body = $("studies-table").querySelector("tbody");
  body.replaceChildren(...page.items.map(studyRow));
  if (page.total > page.items.length) {
    const more = document.createElement("tr");
    more.append(h("td", { colspan: 5, class: "muted" },
      `the newest ${page.items.length} of ${page.total} studies; open an older one by its id: `,
      h("code", {}, "#study-ID"), " in the address"));
    body.appendChild(more);
  }
  // the open study started or stopped elsewhere (resumed by the CLI, another tab): follow it
  const cur = page.items.find((s) => s.id === state.studyId);
  if (cur && state.study && cur.status !== state.study.status && !$("view-study").hidden) {
    await refreshStudy();
  }
  return page.items;
}

function studyRow(s) {
  const tr = document.createElement("tr");
  tr.className = "study-row" + (s.id === state.studyId ? " selected" : "");
  tr.dataset.studyId = s.id;
  tr.dataset.status = s.status;
  const sp = s.spec;
  const p = s.progress;
  const pct100 = Math.round(100 * p.fraction);
  const failing = p.runs_failed > 0 || p.failed_vehicle_days > 0;
  const grid = `${sp.seeds.length}×${sp.p_e.length}×${sp.replan.length}${sp.conditioned ? "×2" : ""}`;
  tr.append(
    h("td", {}, s.id),
    h("td", { title: `seeds ${seedRanges(sp.seeds)} · P_E ${sp.p_e.join(", ")} · ${sp.replan.join(", ")}`
      + (sp.conditioned ? " · + conditioned" : "") }, sp.preset, h("span", { class: "muted" }, ` ${grid}`)),
    h("td", {}, h("span", { class: `badge ${s.status}` }, s.status)),
    h("td", {}, h("div", { class: "progress",
      title: `runs ${p.runs_done}/${p.runs_total} stopped · days ${p.days_done}/${p.days_total}` },
    h("span", { style: `width:${pct100}%` }), h("em", {}, `${p.runs_done}/${p.runs_total}`))),
    h("td", { class: `fails ${failing ? "bad" : "muted"}`, title: "failed runs / failed vehicle-days so far" },
      `${p.runs_failed} / ${p.failed_vehicle_days}`));
  tr.addEventListener("click", () => openStudy(s.id).catch(reportStudy));
  return tr;
}

export async function openStudy(id) {
  if (state.studyId !== id) {
    state.studyId = id;
    state.study = null;
    state.studyRows = [];
    state.studyThreshold = null;
    state.studyDrawn = null;
    state.studyEta = null;
    $("study-live").textContent = "";
    $("study-threshold").value = "";
    $("study-threshold-error").hidden = true;
  }
  document.querySelectorAll("tr.study-row").forEach((tr) =>
    tr.classList.toggle("selected", Number(tr.dataset.studyId) === id));
  await showView("study"); // writes the address, loads the study, polls it while it runs
}

// one refresh at a time; a request arriving meanwhile runs once after it
let studyRefreshing = null;
export function refreshStudy() {
  if (studyRefreshing) { studyRefreshing.again = true; return studyRefreshing.promise; }
  const ctl = { again: false };
  ctl.promise = (async () => {
    do {
      ctl.again = false;
      await loadStudy();
    } while (ctl.again);
  })().finally(() => { studyRefreshing = null; });
  studyRefreshing = ctl;
  return ctl.promise;
}

function showStudyEmpty(text = "Launch a study or pick one from the list.") {
  $("study-empty").textContent = text;
  $("study-empty").hidden = false;
  $("study-info").hidden = true;
  $("study-body").hidden = true;
}

let studyPoll = null;
// a hidden study is not polled (showView stops it; showing the study again refreshes it)
export function stopStudyPoll() {
  clearTimeout(studyPoll);
}

async function loadStudy() {
  clearTimeout(studyPoll);
  const id = state.studyId;
  if (id == null) { showStudyEmpty(); return; }
  const q = state.studyThreshold != null ? `?max_fail_rate=${encodeURIComponent(state.studyThreshold)}` : "";
  let study;
  let rows;
  try {
    [study, rows] = await Promise.all([api(`/studies/${id}${q}`), api(`/studies/${id}/runs`)]);
  } catch (e) {
    // gone (deleted elsewhere), or a link to an id no study can have (422)
    if (e instanceof ApiError && [404, 422].includes(e.status) && id === state.studyId) {
      state.studyId = null;
      state.study = null;
      writeHash();
      showStudyEmpty(`Study #${id} does not exist (deleted?). Launch a study or pick one from the list.`);
      document.querySelectorAll("tr.study-row.selected").forEach((tr) => tr.classList.remove("selected"));
      return;
    }
    throw e;
  }
  if (id !== state.studyId) return;
  const ended = state.study && state.study.status === "running" && study.status !== "running";
  state.study = study;
  state.studyRows = rows;
  await renderStudy(study, rows);
  if (ended) refreshStudies().catch(reportStudy);
  if (study.status === "running" && !$("view-study").hidden && id === state.studyId) {
    clearTimeout(studyPoll);
    studyPoll = setTimeout(() => refreshStudy().catch(reportStudy), 2000);
  }
}

// what the charts show: the study, the cells analysed, the risk threshold (tests wait on it)
function studyKey(study) {
  const s = study.stats || { cells_analysed: 0, max_fail_rate: null };
  return `study-${study.id}-runs-${s.cells_analysed}`
    + (s.max_fail_rate != null ? `-limit-${s.max_fail_rate}` : "");
}

export function renderStudy(study, rows) {
  $("study-empty").hidden = true;
  $("study-info").hidden = false;
  $("study-body").hidden = false;
  renderStudyHead(study, rows);
  renderStudyText(study.stats, rows);
  renderStudyRuns(rows, study);
  const key = studyKey(study);
  const drawn = key + JSON.stringify(study.stats);
  if (state.studyDrawn === drawn) return Promise.resolve(); // nothing new: no flicker, hover kept
  state.studyDrawn = drawn;
  return renderStudyCharts(study.stats, key);
}

function renderStudyHead(study, rows) {
  const sp = study.spec;
  const p = study.progress;
  $("study-title").textContent = `Study #${study.id}`;
  const badge = $("study-status");
  badge.textContent = study.status;
  badge.className = `badge ${study.status}`;
  const perRun = p.runs_total ? Math.round(p.days_total / p.runs_total) : sp.days;
  $("study-meta").textContent = `${sp.preset} · seeds ${seedRanges(sp.seeds)} (${worlds(sp.seeds.length)})`
    + ` · P_E ${sp.p_e.join(", ")} · re-plan ${sp.replan.join(", ")} · ${count(perRun ?? 0, "day")} per run`
    + (sp.conditioned ? " · populations all + conditioned" : "")
    + (sp.max_fail_rate != null ? ` · max fail rate ${sp.max_fail_rate}` : "")
    + (Object.keys(sp.config || {}).length ? ` · config ${JSON.stringify(sp.config)}` : "");
  // failures first, in the header's largest type: failed runs, failed vehicle-days
  const fr = p.runs_failed;
  const fv = p.failed_vehicle_days;
  const failingRuns = new Set(rows.filter((r) => r.failed_vehicle_days > 0).map((r) => r.run_id)).size;
  const f = $("study-failures");
  f.className = `study-failures ${fr || fv ? "bad" : "ok"}`;
  f.dataset.failedRuns = fr;
  f.dataset.failedVehicleDays = fv;
  f.replaceChildren(h("b", {}, count(fr, "failed run")), " · ", h("b", {}, count(fv, "failed vehicle-day")),
    (fv ? ` in ${count(failingRuns, "run")}` : "") + " so far");
  const frac = Math.round(100 * p.fraction);
  $("study-bar").style.width = `${frac}%`;
  $("study-bar-text").textContent = `${p.runs_done}/${p.runs_total} runs`;
  let eta = "";
  if (study.status === "running") {
    const now = Date.now();
    if (!state.studyEta || p.days_done < state.studyEta.d0) state.studyEta = { t0: now, d0: p.days_done };
    const e = state.studyEta;
    const perS = (p.days_done - e.d0) / Math.max(1e-3, (now - e.t0) / 1000);
    eta = perS > 0 ? ` · ETA ≈ ${duration((p.days_total - p.days_done) / perS)}` : " · ETA: after the next day";
  } else {
    state.studyEta = null;
  }
  $("study-progress").textContent = `days ${p.days_done}/${p.days_total} · `
    + `${p.runs_succeeded} succeeded, ${p.runs_active} active${eta}`;
  $("study-cancel").hidden = study.status !== "running";
  $("study-resume").hidden = !RESUMABLE.has(study.status);
  $("study-json").href = `${API}/studies/${study.id}`;
  const t = $("study-threshold");
  if (document.activeElement !== t && state.studyThreshold == null) t.value = sp.max_fail_rate ?? "";
  const s = study.stats;
  $("study-stats-hint").textContent = !s ? ""
    : `(${s.cells_analysed} of ${count(rows.length, "cell")} analysed${s.complete ? ", complete" : ": the runs that succeeded so far"})`;
}

function renderStudyText(stats, rows) {
  const box = $("study-comparisons");
  if (!stats || !stats.cells_analysed || !Object.keys(stats.populations).length) {
    const p = document.createElement("p");
    p.className = "muted";
    p.textContent = "No run of the study has succeeded yet: the statistics start with the first.";
    box.replaceChildren(p);
    return;
  }
  const failBy = stats.fail_by;
  const [lo, hi] = stats.fast_days;
  const out = [];
  const li = (cls, text, data = {}) => {
    const el = document.createElement("li");
    el.className = cls;
    el.textContent = text;
    Object.assign(el.dataset, data);
    return el;
  };
  for (const [pop, ps] of Object.entries(stats.populations)) {
    const sec = document.createElement("section");
    sec.className = "study-pop";
    sec.dataset.population = pop;
    const title = document.createElement("h4");
    title.textContent = `population ${pop}: ${worlds(ps.n_worlds)}`;
    // the cells in numbers: what the charts show, and the paper's "out of charge by day N"
    const table = document.createElement("table");
    table.className = "summary cells";
    table.append(h("thead", {}, h("tr", {}, h("th", {}, PE()),
      ["re-plan", "worlds", "served per day", "served per run", "failed vehicle-days", "worlds failing",
        `out of charge ≤ ${failBy} d`].map((text) => h("th", {}, text)))));
    const tb = document.createElement("tbody");
    for (const [pe, byMode] of Object.entries(ps.cells)) {
      for (const [mode, c] of Object.entries(byMode)) {
        const tr = document.createElement("tr");
        tr.dataset.pe = pe;
        tr.dataset.replan = mode;
        const td = (text, cls) => h("td", { class: cls }, text);
        tr.append(td(pe), td(mode), td(c.n_worlds), td(band(c.served_day_mean)), td(band(c.customers_served)),
          td(`${c.fail_rate.k} of ${c.fail_rate.n}: ${pct(c.fail_rate, 1)}`, c.fail_rate.k ? "bad" : ""),
          td(`${c.worlds_failing.k} of ${c.worlds_failing.n}`), td(pct(c.fail)));
        tb.appendChild(tr);
      }
    }
    table.appendChild(tb);
    const comp = ps.comparisons;
    const list = document.createElement("ul");
    list.className = "comparisons";
    for (const [mode, t] of Object.entries(comp.fail)) {
      list.appendChild(li("", `out of charge ≤${failBy} d, P_E ${t.x} vs ${t.y}, ${mode}: only at `
        + `${t.x} in ${worlds(t.x_only)}, only at ${t.y} in ${t.y_only}; p = ${pval(t.p)} `
        + `(exact McNemar, ${worlds(t.n)})`, { kind: "fail", key: mode }));
    }
    for (const [mode, t] of Object.entries(comp.fast)) {
      list.appendChild(li("", `Σ planned days ${lo}–${hi}, P_E ${t.x} vs ${t.y}, ${mode}: `
        + `${fmt(t.mean_x)} vs ${fmt(t.mean_y)}; p = ${pval(t.p)} (Wilcoxon, ${worlds(t.n)}); `
        + `${t.x} faster in ${pct(t.fast)}`, { kind: "fast", key: mode }));
    }
    for (const [pe, t] of Object.entries(comp.ondiv)) {
      list.appendChild(li("", `failed vehicle-days per world, P_E ${pe}, ${t.x} vs ${t.y}: `
        + `${fmt(t.mean_x, 2)} vs ${fmt(t.mean_y, 2)}; p = ${pval(t.p)} (Wilcoxon, ${worlds(t.n)}); `
        + `fewer with ${t.x} in ${pct(t.ondiv)}`, { kind: "ondiv", key: pe }));
    }
    if (!list.children.length) {
      list.appendChild(li("muted", "no paired comparison: it takes P_E 0.5 and 0.95 (per re-plan "
        + "mode) or both re-plan modes (per P_E)"));
    }
    const rec = document.createElement("ul");
    rec.className = "recommendation";
    for (const [mode, r] of Object.entries(ps.recommendation)) {
      rec.appendChild(li(r.p_e == null ? "bad" : "ok", r.statement, { mode }));
    }
    if (!rec.children.length) {
      rec.appendChild(li("muted", "no recommendation: give a risk threshold (max fail rate)"));
    }
    const h5a = document.createElement("h5");
    h5a.textContent = "paired by world";
    const h5b = document.createElement("h5");
    h5b.textContent = stats.max_fail_rate != null
      ? `recommendation (max fail rate ${stats.max_fail_rate})` : "recommendation";
    sec.append(title, table, h5a, list, h5b, rec);
    out.push(sec);
  }
  box.replaceChildren(...out);
}

function renderStudyRuns(rows, study) {
  // failed runs first, then the runs with failed vehicle-days (most first), then as stored
  const rank = (r) => (r.status === "failed" ? 0 : r.failed_vehicle_days > 0 ? 1 : 2);
  const sorted = rows.map((r, k) => [r, k])
    .sort(([a, i], [b, j]) => rank(a) - rank(b) || b.failed_vehicle_days - a.failed_vehicle_days || i - j)
    .map(([r]) => r);
  const p = study.progress;
  const perRun = p.runs_total ? Math.round(p.days_total / p.runs_total) : null;
  const sum = (xs) => xs.reduce((a, x) => a + x, 0);
  $("study-runs").querySelector("tbody").replaceChildren(...sorted.map((r) => {
    const tr = document.createElement("tr");
    tr.className = "study-run" + (rank(r) < 2 ? " failing" : "");
    tr.dataset.runId = r.run_id;
    tr.dataset.status = r.status;
    const td = (text, cls) => h("td", { class: cls }, text);
    tr.append(td(h("a", { class: "link", href: `#run-${r.run_id}` }, `#${r.run_id}`)),
      td(r.population), td(r.seed), td(r.p_e), td(r.replan),
      td(h("span", { class: `badge ${r.status}` }, r.status)),
      td(`${r.days_done}${perRun ? `/${perRun}` : ""}`),
      td(`${sum(r.served_per_day)} / ${sum(r.planned_per_day)}`),
      td(r.failed_vehicle_days, r.failed_vehicle_days ? "bad" : ""),
      td(r.first_failure_day ?? "—"), td(r.unreachable_day1 ?? "—"), td(fmt(r.wall_s)));
    tr.addEventListener("click", (ev) => {
      if (ev.target.closest("a")) return; // the link itself
      location.hash = `#run-${r.run_id}`;
    });
    return tr;
  }));
  const runs = new Set(rows.map((r) => r.run_id)).size;
  $("study-runs-hint").textContent = `(${count(rows.length, "cell")}`
    + (runs !== rows.length ? ` on ${count(runs, "run")}: worlds left as drawn share their runs between the populations` : "")
    + "; failed ones first; click one to open its run)";
}

// ----- the three charts (sim/figures/study.py drawn live) -----

function renderStudyCharts(stats, key) {
  for (const id of STUDY_CHARTS) $(id).style.height = "";
  // one population: failure rate and served side by side; more: each over the full width
  const wide = Boolean(stats && Object.keys(stats.populations).length > 1);
  for (const id of ["study-fail-rate", "study-served"]) $(id).closest("figure").classList.toggle("wide", wide);
  if (!stats || !stats.cells_analysed || !Object.keys(stats.populations).length) {
    const text = "no run of the study has succeeded yet";
    for (const id of STUDY_CHARTS) freshGrid($(id), "none");
    return Promise.all(STUDY_CHARTS.map((id) => placeholder(id, text, key)));
  }
  return Promise.all([drawFailRate(stats, key), drawServed(stats, key), drawFirstFailure(stats, key)]);
}

// (a) failed vehicle-days [%] per P_E (evenly spaced categories: the values crowd near 1),
// 95 % bars on the world as the unit (Wilson at the effective vehicle-days, sim.study.clustered_rate); a line per re-plan mode (colour) and population (marker, dash), side by side
function drawFailRate(stats, key) {
  const pes = stats.p_e;
  const modes = stats.replan;
  const pops = Object.keys(stats.populations);
  const lines = Math.max(1, modes.length * pops.length);
  const width = Math.min(0.3 / lines, 0.12);
  const traces = [];
  pops.forEach((pop, j) => modes.forEach((mode, m) => {
    const x = [];
    const y = [];
    const plus = [];
    const minus = [];
    const custom = [];
    pes.forEach((pe, i) => {
      const c = (stats.populations[pop].cells[pe] || {})[mode];
      if (!c || c.fail_rate.rate == null) return;
      const r = c.fail_rate;
      x.push(i + (j * modes.length + m - (lines - 1) / 2) * width);
      y.push(100 * r.rate);
      plus.push(100 * (r.hi - r.rate));
      minus.push(100 * (r.rate - r.lo));
      custom.push([pe, r.k, r.n, 100 * r.lo, 100 * r.hi, c.n_worlds]);
    });
    if (!x.length) return;
    const color = COLORS[m % COLORS.length];
    traces.push({ type: "scatter", mode: "lines+markers", name: `${pop}, ${mode}`, x, y,
      customdata: custom, meta: { population: pop, replan: mode },
      line: { color, width: 2, dash: j === 0 ? "solid" : "dash" },
      marker: { symbol: POP_SYMBOLS[j % POP_SYMBOLS.length], size: 8, color },
      error_y: { type: "data", symmetric: false, array: plus, arrayminus: minus, color,
        thickness: 1.4, width: 5 },
      hovertemplate: "P_E %{customdata[0]}: %{y:.1f} % [%{customdata[3]:.1f}, %{customdata[4]:.1f}]"
        + "<br>%{customdata[1]} of %{customdata[2]} vehicle-days, %{customdata[5]} worlds"
        + `<extra>${pop}, ${mode}</extra>` });
  }));
  const limit = stats.max_fail_rate;
  const shapes = limit == null ? [] : [{ type: "line", xref: "paper", x0: 0, x1: 1, y0: 100 * limit,
    y1: 100 * limit, line: { color: "#111827", width: 1, dash: "dot" } }];
  const annotations = limit == null ? [] : [{ text: `limit ${+(100 * limit).toPrecision(6)} %`,
    xref: "paper", yref: "y", x: 1, y: 100 * limit, xanchor: "right", yanchor: "bottom",
    showarrow: false, font: { size: 11, color: "#111827" } }];
  const top = Math.max(100 * (limit ?? 0), ...traces.flatMap((t) => t.y.map((v, k) => v + t.error_y.array[k])));
  return draw("study-fail-rate", traces, layout({
    height: 320,
    xaxis: axis("P<sub>E</sub>", { tickmode: "array", tickvals: pes.map((_, i) => i), ticktext: pes,
      range: [-0.5, Math.max(pes.length, 1) - 0.5] }),
    yaxis: axis("failed vehicle-days [%]", { range: [0, Math.max(1, 1.08 * top)] }),
    shapes, annotations,
  }), key);
}

// (b) mean customers served per day (fleet) with the 95 % band: a panel per population
// (rows) and re-plan mode (columns), a line per P_E
function drawServed(stats, key) {
  const pops = Object.keys(stats.populations);
  const modes = stats.replan;
  const pes = stats.p_e;
  const height = 70 + 250 * pops.length;
  const el = $("study-served");
  el.style.height = `${height}px`;
  freshGrid(el, `${pops.length}x${modes.length}`);
  const grid = panels(pops.length, modes.length, el.clientWidth || 700, height);
  const traces = [];
  const lay = { height, annotations: [], margin: { l: 60, r: 16, t: 28, b: 48 } };
  const shown = new Set();
  let days = 1;
  for (const p of grid) {
    const pop = pops[p.r];
    const mode = modes[p.c];
    lay[p.xaxis] = axis(p.r === pops.length - 1 ? "day" : "", { domain: p.xdom, anchor: p.y });
    lay[p.yaxis] = axis(p.c === 0 ? `${pops.length > 1 ? `${pop}: ` : ""}customers served (fleet)` : "",
      { domain: p.ydom, anchor: p.x });
    lay.annotations.push(panelTitle(p, `${pop}, ${mode}`));
    let any = false;
    pes.forEach((pe, i) => {
      const c = (stats.populations[pop].cells[pe] || {})[mode];
      if (!c) return;
      const pts = c.served_per_day.map((b, d) => [d + 1, b]).filter(([, b]) => b.mean != null);
      if (!pts.length) return;
      any = true;
      days = Math.max(days, pts.length);
      const color = ramp(0.85 * (i / Math.max(pes.length - 1, 1)));
      const x = pts.map(([d]) => d);
      const meta = { population: pop, replan: mode, p_e: pe };
      const common = { type: "scatter", x, xaxis: p.x, yaxis: p.y, legendgroup: `pe-${pe}` };
      traces.push({ ...common, mode: "lines", name: `${pop}, ${mode}, P_E ${pe}: 95 % low`,
        y: pts.map(([, b]) => b.lo), line: { width: 0, color }, showlegend: false,
        hoverinfo: "skip", meta: { ...meta, role: "lo" } });
      traces.push({ ...common, mode: "lines", name: `${pop}, ${mode}, P_E ${pe}: 95 % high`,
        y: pts.map(([, b]) => b.hi), line: { width: 0, color }, fill: "tonexty",
        fillcolor: rgba(color, 0.18), showlegend: false, hoverinfo: "skip",
        meta: { ...meta, role: "hi" } });
      traces.push({ ...common, mode: "lines+markers", name: `P<sub>E</sub> ${pe}`, y: pts.map(([, b]) => b.mean),
        line: { color, width: 2 }, marker: { size: 6, color }, showlegend: !shown.has(pe),
        meta: { ...meta, role: "mean" },
        customdata: pts.map(([, b]) => [b.lo, b.hi, b.n]),
        hovertemplate: `P_E ${pe}, day %{x}: %{y:.1f} [%{customdata[0]:.1f}, %{customdata[1]:.1f}]`
          + `<br>mean of %{customdata[2]} worlds<extra>${pop}, ${mode}</extra>` });
      shown.add(pe);
    });
    if (!any) {
      lay.annotations.push({ text: "no served counts", showarrow: false, xref: "paper", yref: "paper",
        x: (p.xdom[0] + p.xdom[1]) / 2, y: (p.ydom[0] + p.ydom[1]) / 2, font: { color: "#6b7488" } });
    }
  }
  for (const p of grid) lay[p.xaxis].dtick = days > 25 ? undefined : 1;
  return draw("study-served", traces, layout(lay), key);
}

// (c) worlds by the first day a vehicle failed: a histogram per P_E (rows) and population
// and re-plan mode (columns), the worlds without any failure counted in each panel
function drawFirstFailure(stats, key) {
  const pops = Object.keys(stats.populations);
  const modes = stats.replan;
  const pes = stats.p_e;
  const cols = pops.flatMap((pop) => modes.map((mode) => [pop, mode]));
  const cells = pes.flatMap((pe) => cols.map(([pop, mode]) => (stats.populations[pop].cells[pe] || {})[mode]))
    .filter(Boolean);
  const days = Math.max(1, ...cells.map((c) => c.planned_per_day.length));
  const top = Math.max(1, ...cells.flatMap((c) => Object.values(c.first_failure_day.days)));
  const height = 60 + 150 * pes.length;
  const el = $("study-first-failure");
  el.style.height = `${height}px`;
  freshGrid(el, `${pes.length}x${cols.length}`);
  const grid = panels(pes.length, cols.length, el.clientWidth || 1200, height, 56, 44);
  const traces = [];
  const lay = { height, annotations: [], showlegend: false, bargap: 0.2,
    margin: { l: 70, r: 16, t: 28, b: 48 } };
  for (const p of grid) {
    const pe = pes[p.r];
    const [pop, mode] = cols[p.c];
    lay[p.xaxis] = axis(p.r === pes.length - 1 ? "first day a vehicle failed" : "", { domain: p.xdom,
      anchor: p.y, range: [0.4, days + 0.6], ...(days <= 25 ? { dtick: 1 } : {}) });
    lay[p.yaxis] = axis(p.c === 0 ? `P<sub>E</sub> ${pe}<br>worlds` : "", { domain: p.ydom, anchor: p.x,
      range: [0, 1.3 * top], ...(top <= 10 ? { dtick: 1 } : {}) });
    if (p.r === 0) lay.annotations.push(panelTitle(p, `${pop}, ${mode}`));
    const c = (stats.populations[pop].cells[pe] || {})[mode];
    const mid = (p.xdom[0] + p.xdom[1]) / 2;
    if (!c) {
      lay.annotations.push({ text: "not in the study", showarrow: false, xref: "paper", yref: "paper",
        x: mid, y: (p.ydom[0] + p.ydom[1]) / 2, font: { color: "#6b7488" } });
      continue;
    }
    const hist = c.first_failure_day;
    const ds = Object.keys(hist.days).map(Number).sort((a, b) => a - b);
    traces.push({ type: "bar", name: `${pop}, ${mode}, P_E ${pe}`, x: ds, y: ds.map((d) => hist.days[String(d)]),
      xaxis: p.x, yaxis: p.y, marker: { color: COLORS[modes.indexOf(mode) % COLORS.length] },
      meta: { population: pop, replan: mode, p_e: pe, none: hist.none, n_worlds: c.n_worlds },
      hovertemplate: `P_E ${pe}: %{y} world(s) first failed on day %{x}<extra>${pop}, ${mode}</extra>` });
    lay.annotations.push({ text: `no failure: ${hist.none} of ${worlds(c.n_worlds)}`, showarrow: false,
      xref: "paper", yref: "paper", x: p.xdom[1], y: p.ydom[1], xanchor: "right", yanchor: "top",
      font: { size: 11, color: hist.none === c.n_worlds ? "#15803d" : "#374151" },
      bgcolor: "rgba(255,255,255,0.85)" });
  }
  return draw("study-first-failure", traces, layout(lay), key);
}

// ----- launch, cancel, resume, delete -----

function studyBody() {
  const v = (id) => $(id).value.trim();
  const num = (id) => (v(id) === "" ? undefined : Number(v(id)));
  // a P_E the browser cannot read goes as null: the API names it (p_e.1: a valid number)
  const pes = v("sf-p_e") === "" ? undefined
    : v("sf-p_e").split(/[\s,;]+/).filter(Boolean).map((x) => (Number.isFinite(Number(x)) ? Number(x) : null));
  const replan = ["never", "on_divergence"].filter((m) => $(`sf-replan-${m}`).checked);
  return { preset: v("sf-preset") || undefined, seeds: v("sf-seeds") === "" ? undefined : v("sf-seeds"),
    p_e: pes, replan, days: num("sf-days"), conditioned: $("sf-conditioned").checked,
    max_fail_rate: num("sf-max_fail_rate") };
}

async function submitStudy(ev) {
  ev.preventDefault();
  clearFormErrors("study-form", "sf-error");
  const btn = $("sf-submit");
  btn.disabled = true;
  try {
    const body = studyBody();
    const { status, body: study } = await request("/studies", { method: "POST", body: JSON.stringify(body) });
    await refreshStudies();
    schedulePoll();
    await openStudy(study.id);
    if (status === 200) {
      // the same spec is the stored study; its threshold is the stored one unless asked anew
      let note = `Study #${study.id} has this spec already: opened as stored (resume it to run what stopped short)`;
      const want = body.max_fail_rate ?? null;
      if (want != null && want !== study.spec.max_fail_rate) {
        $("study-threshold").value = want;
        await applyThreshold();
        note += `; the recommendation uses max fail rate ${want} here (stored: ${study.spec.max_fail_rate ?? "none"})`;
      }
      $("study-live").textContent = note;
    }
  } catch (e) {
    if (e instanceof ApiError) showFormErrors(e.message, e.body && e.body.errors, "study-form", "sf-error");
    else showFormErrors(String(e), [], "study-form", "sf-error");
  } finally {
    btn.disabled = false;
  }
}

// the recommendation under another risk threshold (GET /studies/{id}?max_fail_rate=): the
// API checks the value; empty goes back to the study's own
async function applyThreshold() {
  const id = state.studyId;
  const v = $("study-threshold").value.trim();
  const err = $("study-threshold-error");
  err.hidden = true;
  $("study-threshold").classList.remove("invalid");
  if (v !== "") {
    try {
      await api(`/studies/${id}?max_fail_rate=${encodeURIComponent(v)}`);
    } catch (e) {
      if (!(e instanceof ApiError)) throw e;
      err.textContent = e.body && e.body.errors ? e.body.errors.map((x) => x.reason).join("; ") : e.message;
      err.hidden = false;
      $("study-threshold").classList.add("invalid");
      return;
    }
  }
  if (id !== state.studyId) return;
  state.studyThreshold = v === "" ? null : v;
  await refreshStudy();
}

async function studyAction(action) {
  const id = state.studyId;
  try {
    await api(`/studies/${id}/${action}`, { method: "POST" });
    $("study-live").textContent = action === "cancel"
      ? "cancel requested: queued runs stop at once, running ones at the end of their current day"
      : "resume requested: the runs that stopped short are queued again, from their last stored day";
  } catch (e) {
    if (!(e instanceof ApiError)) throw e;
    $("study-live").textContent = `${action} study #${id}: ${e.message}`;
  }
  await Promise.all([refreshStudy(), refreshStudies(), refreshRuns()]);
  schedulePoll();
}

async function deleteStudy() {
  const id = state.studyId;
  const study = state.study;
  const runIds = new Set(state.studyRows.map((r) => r.run_id));
  const what = study ? ` and its ${count(study.progress.runs_total, "run")}` : "";
  if (!confirm(`Delete study #${id}${what} with all their stored history?`)) return;
  try {
    await api(`/studies/${id}`, { method: "DELETE" });
  } catch (e) {
    if (!(e instanceof ApiError)) throw e;
    $("study-live").textContent = `delete study #${id}: ${e.message}`; // 409 while runs are active
    return;
  }
  clearTimeout(studyPoll);
  state.studyId = null;
  state.study = null;
  state.studyRows = [];
  showStudyEmpty(`Study #${id} deleted.`);
  writeHash();
  for (const rid of runIds) state.compare.delete(rid);
  await refreshStudies();
  await refreshRuns();
  if (runIds.has(state.runId)) await refreshRun(); // the open run was one of them: say it is gone
}

// the study view's own listeners: the form, the actions, the risk threshold
export function wire() {
  $("study-form").addEventListener("submit", (ev) => submitStudy(ev).catch(reportStudy));
  $("study-cancel").addEventListener("click", () => studyAction("cancel").catch(reportStudy));
  $("study-resume").addEventListener("click", () => studyAction("resume").catch(reportStudy));
  $("study-delete").addEventListener("click", () => deleteStudy().catch(reportStudy));
  $("study-threshold-apply").addEventListener("click", () => applyThreshold().catch(reportStudy));
  $("study-threshold").addEventListener("keydown", (ev) => {
    if (ev.key === "Enter") applyThreshold().catch(reportStudy);
  });
}
