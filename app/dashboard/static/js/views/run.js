// One run: its header (status, KPIs, failures, actions), the live line of its events, the
// day / vehicle / edge choosers and its charts (Fig. 3, 4, 5, SOC traces, learned bounds).

import { API, ApiError, api, events } from "../api.js";
import { COLORS, FAIL, RAMP, axis, countAxis, dayAxis, dayBand, dayStep, draw, layout, note,
  placeholder, ramp, socAxis } from "../plot.js";
import { showView, writeHash } from "../router.js";
import { ACTIVE, state } from "../state.js";
import { $, count, debounce, duration, fmt, h } from "../util.js";
import { cancelRun, refreshRuns, schedulePoll, shownStatus } from "./runs.js";

// failures of background work (polls, event-driven redraws): an API error (a run deleted
// meanwhile, a conflict) is shown in the run's header; anything else is a bug of the page
export function report(e) {
  if (e instanceof ApiError) {
    console.warn(e.message);
    if (e.status !== 404) $("run-live").textContent = e.message;
  } else {
    console.error(e);
  }
}


// extend / resume the open run; the API's 409/422 message shows in the run's header
async function runAction(action, body) {
  const id = state.runId;
  try {
    await api(`/runs/${id}/${action}`, { method: "POST", body: body ? JSON.stringify(body) : undefined });
    $("run-live").textContent = `${action} requested`;
  } catch (e) {
    $("run-live").textContent = `${action} #${id}: ${e.message}`;
  }
  await refreshRuns();
  schedulePoll();
  await refreshRun();
}

export async function openRun(id) {
  showView("run");
  if (state.runId !== id) {
    state.runId = id;
    state.run = null;
    state.world = null;
    state.day = null;
    state.edge = null;
    state.edgePicked = false;
    state.edgeDir = null;
    stopPlay();
    state.vehicle = 0;
    state.vehiclePicked = false;
    state.traceCache.clear();
    state.plansCache.clear();
    closeEvents();
    $("run-live").textContent = "";
  }
  writeHash();
  document.querySelectorAll("tr.run-row").forEach((tr) =>
    tr.classList.toggle("selected", Number(tr.dataset.runId) === id));
  await refreshRun();
}

function closeEvents() {
  if (state.events) state.events.close();
  state.events = null;
}

function followEvents(run) {
  if (!ACTIVE.has(run.status)) { closeEvents(); return; }
  if (state.events) return;
  // join with the latest event only: the page already shows the stored days
  const es = events(run.id, "?tail=1");
  state.events = es;
  const live = $("run-live");
  const on = (kind, fn) => es.addEventListener(kind, (m) => {
    if (state.runId !== run.id) return;
    fn(JSON.parse(m.data));
  });
  on("run_started", (d) => { live.textContent = `running days ${d.from_day}–${d.to_day}…`; });
  on("arrival", (d) => {
    live.textContent = `day ${d.day}: vehicle ${d.vehicle} reached node ${d.node} at ${fmt(d.t)} s, SOC ${fmt(d.soc)} % (planned ${fmt(d.planned_soc)} %)`;
  });
  on("replan", (d) => { live.textContent = `day ${d.day}: vehicle ${d.vehicle} re-planned (${d.cause || "divergence"})`; });
  on("failure", (d) => { live.textContent = `day ${d.day}: vehicle ${d.vehicle} failed (${d.reason || d.kind})`; });
  on("day_finished", (d) => {
    live.textContent = `day ${d.day} finished: ${d.customers_served ?? "?"} customers served`;
    refreshRun().catch(report);
  });
  on("run_finished", (d) => {
    // the latest stored event may be the run_finished of an earlier part (an extended or
    // resumed run that has not started its new days yet): the stream
    // is closed by loadRun once the run itself is no longer active
    live.textContent = `run ${d.status || "finished"}`;
    refreshRun().catch(report);
    refreshRuns().catch(report);
  });
}

let refreshing = null;
export async function refreshRun() {
  // one refresh at a time; a request arriving meanwhile runs once after it
  if (refreshing) { refreshing.again = true; return refreshing.promise; }
  const ctl = { again: false };
  ctl.promise = (async () => {
    do {
      ctl.again = false;
      await loadRun();
    } while (ctl.again);
  })().finally(() => { refreshing = null; });
  refreshing = ctl;
  return ctl.promise;
}

// the open run is gone (deleted elsewhere, or a link to an id that never existed)
function showMissing(id) {
  state.runId = null;
  state.run = null;
  closeEvents();
  $("run-info").hidden = true;
  $("run-charts").hidden = true;
  $("run-empty").hidden = false;
  $("run-empty").textContent = `Run #${id} does not exist (deleted?). Launch a run or pick one from the list.`;
  document.querySelectorAll("tr.run-row.selected").forEach((tr) => tr.classList.remove("selected"));
}

async function loadRun() {
  const id = state.runId;
  if (id == null) return;
  let run;
  try {
    run = await api(`/runs/${id}`);
  } catch (e) {
    if (e instanceof ApiError && e.status === 404 && id === state.runId) { showMissing(id); return; }
    throw e;
  }
  if (id !== state.runId) return;
  const first = state.run == null;
  state.run = run;
  if (!state.world) state.world = await api(`/runs/${id}/world`);
  const [days, edges] = await Promise.all([api(`/runs/${id}/days`), api(`/runs/${id}/edges`)]);
  if (id !== state.runId) return;
  state.days = days;
  state.edges = edges;
  renderRunHead(first);
  followEvents(run);
  $("run-charts").hidden = false;
  await Promise.all([renderPerDay(), renderDayCharts(), renderEdgeCharts()]);
}

export function renderRunHead(first) {
  const run = state.run;
  $("run-empty").hidden = true;
  $("run-empty").textContent = "Launch a run or pick one from the list.";
  $("run-info").hidden = false;
  $("run-title").textContent = `Run #${run.id}`;
  const badge = $("run-status");
  const st = shownStatus({ ...run,
    failed_vehicle_days: state.days.reduce((a, d) => a + d.failures, 0) });
  badge.textContent = st.text;
  badge.className = `badge ${st.cls}`;
  renderKpis();
  renderDayProgress();
  const w = state.world.config;
  $("run-meta").textContent = `${run.preset} · seed ${run.seed} · P_E ${run.p_e} · re-plan ${run.replan}`
    + ` · ${count(w.n_customers, "customer")}, ${count(w.n_chargers, "charger")}, `
    + `${count(w.n_vehicles, "vehicle")}`
    + ` · day ${run.progress.days_done}/${run.progress.days_total}`
    + (run.continue_from ? ` · continues #${run.continue_from}` : "")
    + (run.cancel_requested ? " · cancel requested (at the end of the current day)" : "")
    + (run.error ? ` · error: ${run.error}` : "");
  // failures stay in view: the live line shows each event only until the next one
  // each one a button: it opens that day and vehicle (map, SOC trace and their marks)
  const fails = state.days.flatMap((d) => d.vehicles.filter((v) => v.failed).map((v) =>
    ({ day: d.day, vehicle: v.vehicle, text: `day ${d.day} v${v.vehicle} ${failKind(v)}` })));
  const box = $("run-failures");
  box.hidden = !fails.length;
  const sig = fails.map((f) => f.text).join("|");
  if (box.dataset.sig !== sig) {
    box.dataset.sig = sig;
    const items = [];
    fails.slice(0, 12).forEach((f, k) => {
      const b = document.createElement("button");
      b.type = "button";
      b.className = "fail-link";
      b.dataset.day = f.day;
      b.dataset.vehicle = f.vehicle;
      b.textContent = f.text;
      b.addEventListener("click", () => showDay(f.day, f.vehicle));
      items.push(...(k ? [", ", b] : [b]));
    });
    box.replaceChildren(`${count(fails.length, "vehicle-day")} failed: `, ...items,
      fails.length > 12 ? ", …" : "");
  }
  // day slider over the stored days; follow the newest day while the run executes
  const slider = $("day-slider");
  const dayNums = state.days.map((d) => d.day);
  if (dayNums.length) {
    const lo = dayNums[0];
    const hi = dayNums[dayNums.length - 1];
    const atEnd = state.day == null || state.day === Number(slider.max);
    slider.min = lo;
    slider.max = hi;
    slider.disabled = lo === hi;
    if (atEnd || state.day < lo || state.day > hi) state.day = hi;
    slider.value = state.day;
  } else {
    slider.disabled = true;
    state.day = null;
  }
  $("day-label").textContent = state.day ?? "–";
  const active = ACTIVE.has(run.status);
  $("run-cancel").hidden = !active || run.cancel_requested;
  $("extend-box").hidden = active;
  $("run-resume").hidden = !["interrupted", "cancelled", "failed"].includes(run.status)
    || run.progress.days_done >= run.progress.days_total;
  $("run-delete").hidden = active;
  $("run-json").href = `${API}/runs/${run.id}`;
  updateLinks();
  if (!state.vehiclePicked && state.days.length) {
    state.vehiclePicked = true;
    // open on the busiest vehicle of the newest day (an idle one has a flat trace)
    const vs = state.days[state.days.length - 1].vehicles;
    const busiest = vs.reduce((a, b) => (b.customers_served > a.customers_served ? b : a), vs[0]);
    if (busiest) state.vehicle = busiest.vehicle;
  }
  if (first || $("vehicle-select").options.length !== w.n_vehicles) {
    $("vehicle-select").replaceChildren(...Array.from({ length: w.n_vehicles },
      (_, v) => new Option(`vehicle ${v}`, String(v))));
  }
  $("vehicle-select").value = String(state.vehicle);
  const sel = $("edge-select");
  const edges = [...state.edges].sort((a, b) => b.observations - a.observations);
  state.edge = chooseEdge(edges, run.config.focus_edge);
  sel.replaceChildren(...edges.map((e) => new Option(
    `${e.i}–${e.j} (${e.observations} obs.)`, `${e.i}-${e.j}`)));
  if (state.edge) sel.value = state.edge;
}

// The edge of the bounds and Fig. 5 panels, on every refresh: the user's pick stays; else the
// run's focus edge as soon as it has been driven (that may be on a later day than the ones
// first shown: followed live, or after an extend), else the stand-in chosen before (so the
// panels do not jump as the counts change), else the most observed edge.
function chooseEdge(edges, focus) {
  if (state.edgePicked && state.edge) return state.edge;
  const key = (e) => `${e.i}-${e.j}`;
  const f = focus && edges.find((e) => e.i === Math.min(...focus) && e.j === Math.max(...focus));
  if (f && f.observations > 0) return key(f);
  if (state.edge && edges.some((e) => key(e) === state.edge)) return state.edge;
  return edges.length ? key(edges[0]) : null;
}

// Play over the days: the slider steps through the stored days (from the first when at the
// end), each step drawn before the next; any other choice of day stops it.
let playTimer = null;
function stopPlay() {
  clearTimeout(playTimer);
  playTimer = null;
  const b = $("day-play");
  b.textContent = "▶ play days";
  b.setAttribute("aria-pressed", "false");
}
function startPlay() {
  const days = state.days.map((d) => d.day);
  if (days.length < 2) return;
  const b = $("day-play");
  b.textContent = "❚❚ pause";
  b.setAttribute("aria-pressed", "true");
  const step = async () => {
    const k = days.indexOf(state.day);
    const next = k < 0 || k >= days.length - 1 ? days[0] : days[k + 1];
    await showDay(next, null);
    if (!playTimer) return;
    if (next === days[days.length - 1]) { stopPlay(); return; }
    playTimer = setTimeout(step, 700);
  };
  playTimer = setTimeout(step, 0);
}

function updateLinks() {
  const a = $("trace-csv");
  a.hidden = state.day == null;
  if (state.day != null) {
    a.href = `${API}/runs/${state.runId}/days/${state.day}/vehicles/${state.vehicle}/trace?format=csv`;
    a.download = `run${state.runId}-day${state.day}-vehicle${state.vehicle}.csv`;
  }
}

export function failureDays(days) {
  return days.filter((d) => d.failures > 0);
}

export const failKind = (v) => (v.stranded ? "out of charge" : v.late ? "late" : "not back");

// open a day and a vehicle (a failure's button): slider, chooser, charts
function showDay(day, vehicle) {
  state.day = day;
  if (vehicle != null) { state.vehicle = vehicle; state.vehiclePicked = true; }
  $("day-slider").value = day;
  $("day-label").textContent = day;
  $("vehicle-select").value = String(state.vehicle);
  updateLinks();
  return Promise.all([renderDayCharts(), renderPerDay(), renderEdgeCharts()]).catch(report);
}

// what a researcher reads first: failures, lowest SOC, served of planned, over the stored days
function renderKpis() {
  const days = state.days;
  const sum = (f) => days.reduce((a, d) => a + d[f], 0);
  const socs = days.map((d) => d.min_soc_actual).filter((x) => x != null);
  const failed = sum("failures");
  const kpi = (key, value, label, cls = "") => h("div", { class: `kpi ${cls}`, dataset: { kpi: key } },
    h("b", {}, value), h("span", {}, label));
  $("run-kpis").replaceChildren(
    kpi("failed", failed, `failed vehicle-days (${sum("stranded")} out of charge)`, failed ? "bad" : "ok"),
    kpi("lowest-soc", socs.length ? fmt(Math.min(...socs)) : "—", "lowest actual SOC [%]"),
    kpi("served", `${sum("customers_served")} / ${sum("customers_planned")}`, "customers served / planned"),
    kpi("last-day", days.length ? `${days[days.length - 1].customers_served}` : "—",
      days.length ? `served on day ${days[days.length - 1].day}` : "served on the last day"),
    kpi("replans", sum("replans"), "re-plans"),
    kpi("planning", days.length ? fmt(sum("planning_s") / days.length, 2) : "—", "mean planning [s]"),
  );
}

// Progress within the day being simulated: a day's events arrive only when it is committed,
// so this is the time since the page saw the previous day end against the mean wall time of
// the stored days (an estimate, said to be one).
let dayTick = null;
function renderDayProgress() {
  const run = state.run;
  const box = $("run-dayprogress");
  clearInterval(dayTick);
  if (!run || run.status !== "running" || run.progress.days_done >= run.progress.days_total) {
    box.hidden = true;
    return;
  }
  const done = run.progress.days_done;
  if (!state.dayClock || state.dayClock.run !== run.id || state.dayClock.done !== done) {
    state.dayClock = { run: run.id, done, t0: Date.now() };
  }
  const walls = state.days.map((d) => d.wall_s).filter((x) => x > 0);
  const mean = walls.length ? walls.reduce((a, x) => a + x, 0) / walls.length : null;
  const day = run.progress.first_day + done;
  const last = run.progress.last_day;
  const tick = () => {
    const t = (Date.now() - state.dayClock.t0) / 1000;
    box.querySelector("span").style.width = mean ? `${Math.min(95, (100 * t) / mean)}%` : "0%";
    box.querySelector("em").textContent = `day ${day} of ${last} in progress: ${duration(t)}`
      + (mean ? ` of ≈ ${duration(mean)} (the mean of the stored days)` : " (the first day: no estimate yet)");
  };
  tick();
  box.hidden = false;
  dayTick = setInterval(() => { if (state.run === run) tick(); else clearInterval(dayTick); }, 1000);
}

function renderPerDay() {
  const days = state.days;
  const key = `run-${state.runId}-days-${days.length}`;
  if (!days.length) {
    return Promise.all([placeholder("chart-served", "no finished day yet", key),
      placeholder("chart-minsoc", "no finished day yet", key)]);
  }
  const x = days.map((d) => d.day);
  const nv = state.world.config.n_vehicles;
  const bars = Array.from({ length: nv }, (_, v) => ({
    type: "bar", name: `vehicle ${v} served`, x,
    y: days.map((d) => (d.vehicles.find((u) => u.vehicle === v) || {}).customers_served ?? 0),
    marker: { color: COLORS[v % COLORS.length], opacity: 0.75 },
    hovertemplate: `day %{x}: vehicle ${v} served %{y}<extra></extra>`,
  }));
  const fails = failureDays(days);
  const served = [
    ...bars,
    { type: "scatter", mode: "lines+markers", name: "served (total)", x,
      y: days.map((d) => d.customers_served), line: { color: "#111827", width: 2 },
      marker: { size: 6 } },
    { type: "scatter", mode: "lines+markers", name: "planned", x,
      y: days.map((d) => d.customers_planned), line: { color: "#6b7488", dash: "dash" },
      marker: { symbol: "circle-open", size: 7 } },
    { type: "scatter", mode: "markers", name: "failure (stranded / late)", x: fails.map((d) => d.day),
      y: fails.map((d) => d.customers_served),
      marker: { symbol: "x", size: 13, color: FAIL, line: { width: 1, color: FAIL } },
      hovertemplate: "day %{x}: %{text}<extra></extra>",
      text: fails.map((d) => `${d.failures} failure(s), ${d.stranded} stranded`) },
  ];
  const reserve = state.world.config.reserve ?? 0;
  const minsoc = [
    { type: "scatter", mode: "lines+markers", name: "planned min SOC", x,
      y: days.map((d) => d.min_soc_planned), line: { color: "#2563eb", dash: "dash" },
      marker: { symbol: "circle-open", size: 7 } },
    { type: "scatter", mode: "lines+markers", name: "actual min SOC", x,
      y: days.map((d) => d.min_soc_actual), line: { color: "#ea580c", width: 2 }, marker: { size: 6 } },
    { type: "scatter", mode: "markers", name: "failure", x: fails.map((d) => d.day),
      y: fails.map((d) => d.min_soc_actual ?? 0),
      marker: { symbol: "x", size: 13, color: FAIL } },
  ];
  const xa = dayAxis(x[x.length - 1] - x[0] + 1, "chart-served");
  const shapes = dayBand(state.day);
  const resLine = { type: "line", xref: "paper", x0: 0, x1: 1, y0: reserve, y1: reserve,
    line: { color: FAIL, width: 1, dash: "dot" } };
  return Promise.all([
    draw("chart-served", served, layout({ barmode: "stack", xaxis: xa, shapes,
      yaxis: countAxis("customers served [count]", days.map((d) => d.customers_planned)) }), key),
    draw("chart-minsoc", minsoc, layout({ xaxis: xa, shapes: [...shapes, resLine],
      yaxis: socAxis("minimum SOC [%]", [reserve, ...minsoc.flatMap((t) => t.y)]) }), key),
  ]);
}

async function dayPlans(day) {
  const k = `${state.runId}/${day}`;
  if (!state.plansCache.has(k)) state.plansCache.set(k, api(`/runs/${state.runId}/days/${day}/plans`));
  return state.plansCache.get(k);
}

async function trace(day, vehicle, query) {
  const k = `${state.runId}/${day}/${vehicle}?${query}`;
  if (!state.traceCache.has(k)) {
    const p = api(`/runs/${state.runId}/days/${day}/vehicles/${vehicle}/trace?${query}`);
    p.catch(() => state.traceCache.delete(k));
    state.traceCache.set(k, p);
  }
  return state.traceCache.get(k);
}

async function dayData(day) {
  const nv = state.world.config.n_vehicles;
  const [plans, traces] = await Promise.all([dayPlans(day), Promise.all(Array.from({ length: nv },
    (_, u) => trace(day, u, "fields=z,y,soc&max_points=1500").catch(() => null)))]);
  return { plans, traces };
}

async function renderDayCharts() {
  const day = state.day;
  const v = state.vehicle;
  if (day == null) {
    const key = `run-${state.runId}-none`;
    return Promise.all(["chart-map-first", "chart-map", "chart-soc", "chart-soc-all"]
      .map((id) => placeholder(id, "no finished day yet", key)));
  }
  const runId = state.runId;
  const first = state.days[0].day; // Fig. 3: the first day beside the chosen one
  const [cur, d1] = await Promise.all([dayData(day), dayData(first)]);
  if (runId !== state.runId || day !== state.day) return;
  await Promise.all([renderMap("chart-map", day, cur.plans, cur.traces, true),
    renderMap("chart-map-first", first, d1.plans, d1.traces, true),
    renderSoc(day, v, cur.plans, cur.traces[v]), renderSocAll(day, cur.traces)]);
}

// where a failed vehicle stopped: the last executed point of its trace, with its SOC and time
function failurePoints(day, traces) {
  const summary = state.days.find((d) => d.day === day);
  if (!summary) return [];
  return summary.vehicles.filter((u) => u.failed && traces[u.vehicle]).map((u) => {
    const ex = traces[u.vehicle].executed;
    const k = ex.t.length - 1;
    return { vehicle: u.vehicle, kind: failKind(u), x: ex.z[k], y: ex.y[k], t: ex.t[k], soc: ex.soc[k] };
  });
}

function renderMap(id, day, plans, traces, legend) {
  const nodes = state.world.nodes;
  const pos = (n) => nodes[n];
  const summary = state.days.find((d) => d.day === day);
  const missed = [["unserved", summary ? summary.unserved : [], "x-open"],
    ["unservable (beyond battery or time limit)", summary ? summary.unservable : [], "circle-x-open"]];
  const out = [];
  for (const vp of plans.vehicles) {
    const c = COLORS[vp.vehicle % COLORS.length];
    for (const p of vp.plans) {
      if (p.stops.length < 2) continue;
      out.push({ type: "scatter", mode: "lines", x: p.stops.map((s) => pos(s.node).x),
        y: p.stops.map((s) => pos(s.node).y),
        name: p.seq === 0 ? `vehicle ${vp.vehicle} π1 planned` : `vehicle ${vp.vehicle} re-plan ${p.seq} (${p.cause})`,
        legendgroup: `v${vp.vehicle}`, line: { color: c, dash: p.seq === 0 ? "dash" : "dot", width: 1.6 },
        opacity: 0.85, hoverinfo: "name" });
    }
    const tr = traces[vp.vehicle];
    if (tr && tr.executed.z.length > 1) {
      out.push({ type: "scatter", mode: "lines", x: tr.executed.z, y: tr.executed.y,
        name: `vehicle ${vp.vehicle} executed`, legendgroup: `v${vp.vehicle}`,
        line: { color: c, width: 2.6 },
        customdata: tr.executed.soc, hovertemplate: `vehicle ${vp.vehicle}<br>(%{x:.1f}, %{y:.1f}) m<br>SOC %{customdata:.1f} %<extra></extra>` });
    }
  }
  const kindTrace = (kind, name, symbol, color, size, labelled = true) => {
    const ns = nodes.filter((n) => n.kind === kind);
    return { type: "scatter", mode: labelled ? "markers+text" : "markers", name,
      x: ns.map((n) => n.x), y: ns.map((n) => n.y),
      text: ns.map((n) => String(n.id)), textposition: "top center", textfont: { size: 11, color: "#374151" },
      marker: { symbol, size, color, line: { width: 1.5, color: "#111827" } },
      customdata: ns.map((n) => n.id),
      hovertemplate: `${kind} %{customdata}<br>(%{x:.1f}, %{y:.1f}) m<extra></extra>` };
  };
  out.push(kindTrace("depot", "depot", "square", "#dc2626", 15, false)); // the paper's red; labelled below
  out.push(kindTrace("customer", "customer", "circle", "#93c5fd", 11));
  out.push(kindTrace("charger", "charger", "triangle-up", "#4ade80", 15));
  for (const [name, ids, symbol] of missed) {
    if (!ids.length) continue;
    const ns = nodes.filter((n) => ids.includes(n.id));
    out.push({ type: "scatter", mode: "markers", name, x: ns.map((n) => n.x), y: ns.map((n) => n.y),
      marker: { symbol, size: 19, color: FAIL, line: { width: 2 } }, hoverinfo: "name" });
  }
  // customers in a vehicle's day-start π1 that it did not reach (a failure's cost)
  const missedIds = [];
  for (const vp of plans.vehicles) {
    const seen = new Set(vp.visits.map((s) => s.node));
    const plan0 = vp.plans.find((p) => p.seq === 0);
    if (plan0) missedIds.push(...plan0.served.filter((n) => !seen.has(n)).map((n) => [n, vp.vehicle]));
  }
  if (missedIds.length) {
    out.push({ type: "scatter", mode: "markers", name: "missed (planned, not reached)",
      x: missedIds.map(([n]) => pos(n).x), y: missedIds.map(([n]) => pos(n).y),
      customdata: missedIds.map(([n, v]) => `customer ${n}: planned for vehicle ${v}, not reached`),
      marker: { symbol: "square-open", size: 23, color: FAIL, line: { width: 2.5 } },
      hovertemplate: "%{customdata}<extra></extra>" });
  }
  const fp = failurePoints(day, traces);
  if (fp.length) {
    out.push({ type: "scatter", mode: "markers+text", name: "failure: where the vehicle stopped",
      x: fp.map((f) => f.x), y: fp.map((f) => f.y),
      text: fp.map((f) => `v${f.vehicle} ${f.kind}`), textposition: "bottom center",
      textfont: { color: FAIL, size: 12 },
      customdata: fp.map((f) => `vehicle ${f.vehicle} ${f.kind} at t ${fmt(f.t)} s, SOC ${fmt(f.soc)} %`),
      marker: { symbol: "x", size: 20, color: FAIL, line: { width: 2, color: "#7f1d1d" } },
      hovertemplate: "%{customdata}<extra></extra>" });
  }
  const g = state.world.config.grid_size;
  return draw(id, out, layout({
    xaxis: axis("x [m]", { range: [-0.05 * g, 1.05 * g], constrain: "domain" }),
    yaxis: axis("y [m]", { range: [-0.05 * g, 1.05 * g], scaleanchor: "x", scaleratio: 1 }),
    showlegend: legend,
    margin: { l: 50, r: 8, t: legend ? 8 : 24, b: 44 },
    annotations: [{ text: `day ${day}`, xref: "paper", yref: "paper", x: 1, y: 1, xanchor: "right",
      yanchor: "top", showarrow: false, font: { size: 13, color: "#6b7488" } },
    ...nodes.filter((n) => n.kind === "depot").map(depotLabel)],
  }), `run-${state.runId}-day-${day}`);
}

// every vehicle's executed SOC over the chosen day, failures marked where they stopped
function renderSocAll(day, traces) {
  const out = [];
  traces.forEach((tr, v) => {
    if (!tr) return;
    out.push({ type: "scatter", mode: "lines", name: `vehicle ${v}`, x: tr.executed.t,
      y: tr.executed.soc, line: { color: COLORS[v % COLORS.length], width: 2 },
      hovertemplate: `vehicle ${v}<br>t %{x:.1f} s<br>SOC %{y:.1f} %<extra></extra>` });
  });
  const fp = failurePoints(day, traces);
  if (fp.length) out.push(failureMarks(fp));
  const tl = state.world.config.time_limit;
  note("chart-soc-all", `day ${day} · dotted: time limit ${tl} s`);
  return draw("chart-soc-all", out, layout({
    xaxis: axis("time of day [s]"), yaxis: axis("SOC [%]", { range: [-5, 105] }),
    shapes: [timeLimit(tl), ...fp.map(failLine)],
  }), `run-${state.runId}-day-${day}`);
}

const timeLimit = (tl) => ({ type: "line", x0: tl, x1: tl, yref: "paper", y0: 0, y1: 1,
  line: { color: FAIL, width: 1, dash: "dot" } });
const failLine = (f) => ({ type: "line", x0: f.t, x1: f.t, yref: "paper", y0: 0, y1: 1,
  line: { color: FAIL, width: 1.5 } });
function failureMarks(fp) {
  return { type: "scatter", mode: "markers+text", name: "failure", x: fp.map((f) => f.t),
    y: fp.map((f) => f.soc), text: fp.map((f) => `v${f.vehicle} ${f.kind}`),
    textposition: "top left", textfont: { color: FAIL, size: 12 },
    marker: { symbol: "x", size: 16, color: FAIL, line: { width: 2, color: "#7f1d1d" } },
    hovertemplate: "%{text}<br>t %{x:.1f} s, SOC %{y:.1f} %<extra></extra>" };
}

// The depot's id as an annotation, not as its trace's text: a trace's text is painted under
// every later trace (customers, chargers, the larger unserved ✕), where the routes all meet;
// annotations are painted over all traces. Shifted clear of the 15 px square and its outline,
// on a white backing so that the routes leaving the depot do not cross the digits.
function depotLabel(n) {
  return { text: String(n.id), x: n.x, y: n.y, xref: "x", yref: "y", showarrow: false,
    xanchor: "center", yanchor: "bottom", yshift: 10, borderpad: 1,
    bgcolor: "rgba(255,255,255,0.9)", font: { size: 11, color: "#374151" } };
}

function renderSoc(day, v, plans, tr) {
  const key = `run-${state.runId}-day-${day}-v${v}`;
  if (!tr) return placeholder("chart-soc", `no trace of vehicle ${v} on day ${day}`, key);
  const out = [{ type: "scatter", mode: "lines", name: "executed SOC", x: tr.executed.t,
    y: tr.executed.soc, line: { color: "#ea580c", width: 2.4 },
    hovertemplate: "t %{x:.1f} s<br>SOC %{y:.1f} %<extra>executed</extra>" }];
  const px = [];
  const py = [];
  for (const p of tr.planned.pi0) { px.push(...p.t, null); py.push(...p.soc, null); }
  if (px.length) {
    out.push({ type: "scatter", mode: "lines", name: "π0 planned (batch plan at departure)", x: px, y: py,
      line: { color: "#2563eb", dash: "dash", width: 1.6 }, connectgaps: false,
      hovertemplate: "t %{x:.1f} s<br>SOC %{y:.1f} %<extra>π0</extra>" });
  }
  for (const p of tr.planned.pi1) {
    out.push({ type: "scatter", mode: "markers+lines", name: p.seq === 0 ? "π1 stops (k_ref, SOC_ref)" : `π1 re-plan ${p.seq} (${p.cause})`,
      x: p.stops.map((s) => s.k_ref), y: p.stops.map((s) => s.soc_ref),
      text: p.stops.map((s) => `node ${s.node}`),
      line: { color: "#6b7488", width: 1, dash: "dot" },
      marker: { symbol: p.seq === 0 ? "diamond" : "diamond-open", size: 9, color: "#1d4ed8" },
      hovertemplate: "%{text}<br>k_ref %{x:.1f} s<br>SOC_ref %{y:.1f} %<extra></extra>" });
  }
  const vp = plans.vehicles.find((u) => u.vehicle === v);
  if (vp && vp.visits.length) {
    out.push({ type: "scatter", mode: "markers", name: "arrivals (executed)",
      x: vp.visits.map((s) => s.time), y: vp.visits.map((s) => s.soc),
      text: vp.visits.map((s) => `node ${s.node}`),
      marker: { symbol: "circle", size: 8, color: "#ea580c", line: { width: 1, color: "#7c2d12" } },
      hovertemplate: "%{text}<br>t %{x:.1f} s<br>SOC %{y:.1f} %<extra>arrival</extra>" });
  }
  const fp = failurePoints(day, { [v]: tr }).filter((f) => f.vehicle === v);
  if (fp.length) out.push(failureMarks(fp));
  const tl = state.world.config.time_limit;
  note("chart-soc", `day ${day}, vehicle ${v} · dotted: time limit ${tl} s`
    + (fp.length ? ` · ✕ ${fp[0].kind} at ${fmt(fp[0].t)} s` : ""));
  return draw("chart-soc", out, layout({
    xaxis: axis("time of day [s]"),
    yaxis: axis("SOC [%]", { range: [Math.min(-5, ...tr.executed.soc.filter((x) => x != null)) , 105] }),
    shapes: [timeLimit(tl), ...fp.map(failLine)],
  }), key);
}

async function renderEdgeCharts() {
  const runId = state.runId;
  const edgeKey = state.edge;
  const key = `run-${runId}-edge-${edgeKey}-days-${state.days.length}`;
  if (!edgeKey) {
    return Promise.all([placeholder("chart-bounds", "no edge observed yet", key),
      placeholder("chart-edge-soc", "no edge observed yet", key)]);
  }
  const [i, j] = edgeKey.split("-").map(Number);
  const edge = await api(`/runs/${runId}/edges/${i}/${j}`);
  if (runId !== state.runId || edgeKey !== state.edge) return;
  await Promise.all([renderBounds(edge, key), renderEdgeSoc(edge, key)]);
}

function renderBounds(edge, key) {
  const b = edge.bounds;
  const x = b.map((r) => r.day);
  const band = (lo, hi, name, color, ax) => [
    { type: "scatter", mode: "lines", x, y: b.map((r) => r[lo]), name: `${name} lower`,
      line: { color, width: 1 }, xaxis: "x", yaxis: ax, legendgroup: name, showlegend: false,
      hovertemplate: `day %{x}: ${name} lower %{y:.2f}<extra></extra>` },
    { type: "scatter", mode: "lines+markers", x, y: b.map((r) => r[hi]), name: `${name} bounds (eq. pe)`,
      line: { color, width: 2 }, fill: "tonexty", fillcolor: color.replace("rgb", "rgba").replace(")", ",0.15)"),
      marker: { size: 5 }, xaxis: "x", yaxis: ax, legendgroup: name,
      hovertemplate: `day %{x}: ${name} upper %{y:.2f}<extra></extra>` },
  ];
  const own = edge.observations.filter((o) => !o.inherited);
  const inh = edge.observations.filter((o) => o.inherited);
  const obs = (list, field, ax, name, symbol, show, group = name) => ({
    type: "scatter", mode: "markers", x: list.map((o) => o.day), y: list.map((o) => o[field]),
    name, xaxis: "x", yaxis: ax, showlegend: show, legendgroup: group,
    text: list.map((o) => `vehicle ${o.vehicle}, ${o.from_node}→${o.to_node}`),
    marker: { symbol, size: 8, color: "#111827", opacity: 0.8 },
    hovertemplate: `day %{x}: %{y:.2f}<br>%{text}<extra>${name}</extra>` });
  const traces = [
    ...band("time_lo", "time_hi", "time", "rgb(37,99,235)", "y"),
    ...band("energy_lo", "energy_hi", "energy", "rgb(234,88,12)", "y2"),
    obs(own, "time", "y", "observations", "circle", true),
    obs(own, "energy", "y2", "energy observations", "circle", false, "observations"),
  ];
  if (inh.length) {
    traces.push(obs(inh, "time", "y", "inherited observations", "circle-open", true),
      obs(inh, "energy", "y2", "energy inherited observations", "circle-open", false,
        "inherited observations"));
  }
  note("chart-bounds", `edge ${edge.i}–${edge.j} · band: [lower, upper] bound after each day`);
  const span = x.length ? x[x.length - 1] - x[0] + 1 : 1;
  return draw("chart-bounds", traces, layout({
    xaxis: dayAxis(span, "chart-bounds", { anchor: "y2" }),
    yaxis: axis("time T [s]", { domain: [0.55, 1] }),
    yaxis2: axis("energy E [SOC %]", { domain: [0, 0.45] }),
    shapes: dayBand(state.day),
  }), key);
}

// Fig. 5 is one direction of the edge (the paper: (0, 20)): both directions together mix
// two different climbs. Default: the direction driven most; the user's pick stays for the edge.
function edgeDirections(edge) {
  const own = edge.observations.filter((o) => !o.inherited);
  const n = (a, b) => own.filter((o) => o.from_node === a && o.to_node === b).length;
  const dirs = [[edge.i, edge.j, n(edge.i, edge.j)], [edge.j, edge.i, n(edge.j, edge.i)]]
    .filter((d) => d[2] > 0).sort((a, b) => b[2] - a[2]);
  const sel = $("edge-dir");
  const keyOf = (d) => `${d[0]}-${d[1]}`;
  if (!state.edgeDir || !dirs.some((d) => keyOf(d) === state.edgeDir)) {
    state.edgeDir = dirs.length ? keyOf(dirs[0]) : null;
  }
  const sig = dirs.map((d) => `${keyOf(d)}:${d[2]}`).join(",");
  if (sel.dataset.sig !== sig) {
    sel.dataset.sig = sig;
    sel.replaceChildren(...dirs.map((d) => new Option(`${d[0]}→${d[1]} (${d[2]}×)`, keyOf(d))));
  }
  if (state.edgeDir) sel.value = state.edgeDir;
  return state.edgeDir ? state.edgeDir.split("-").map(Number) : null;
}

async function renderEdgeSoc(edge, key) {
  const runId = state.runId;
  const dir = edgeDirections(edge);
  // the latest traversals (at most 15) of the edge by this run, in the chosen direction
  const obs = dir ? edge.observations.filter((o) => !o.inherited && o.from_node === dir[0]
    && o.to_node === dir[1]).slice(-15) : [];
  if (!obs.length) {
    note("chart-edge-soc", "");
    return placeholder("chart-edge-soc", "this run has not driven the edge yet", key);
  }
  const days = state.days.map((d) => d.day);
  const d0 = days[0];
  const dN = days[days.length - 1];
  const span = Math.max(1, dN - d0);
  const curves = await Promise.all(obs.map(async (o) => {
    // full resolution (every = 1): a traversal's rows are trace_start (departure, edge set)
    // to trace_end (the arrival row) inclusive
    const tr = await trace(o.day, o.vehicle, "fields=t,soc&every=1").catch(() => null);
    if (!tr) return null;
    const ex = tr.executed;
    const trav = tr.traversals.filter((t) => t.from_node === o.from_node && t.to_node === o.to_node);
    // the traversal this observation came from: executed time equal to the observed one
    const t = trav.find((u) => Math.abs(u.executed_time - o.time) < 1e-6) || trav[0];
    if (!t) return null;
    const rows = ex.t.slice(t.trace_start, t.trace_end + 1);
    const x = rows.map((u) => u - t.depart_time);
    const y = ex.soc.slice(t.trace_start, t.trace_end + 1);
    const plan = tr.planned.pi0.find((p) => p.from_node === o.from_node && p.to_node === o.to_node
      && Math.abs(p.t[0] - t.depart_time) < 1e-6);
    return { o, x, y, plan: plan ? { x: plan.t.map((u) => u - t.depart_time), y: plan.soc } : null };
  }));
  if (runId !== state.runId) return;
  // the paper's styles: planned (π0) solid, executed dashed; the day as colour, with its bar
  const out = [];
  for (const c of curves) {
    if (!c || !c.x.length) continue;
    const col = ramp((c.o.day - d0) / span);
    const name = `day ${c.o.day} · v${c.o.vehicle} ${c.o.from_node}→${c.o.to_node}`;
    if (c.plan) {
      out.push({ type: "scatter", mode: "lines", name: `${name} π0`, x: c.plan.x, y: c.plan.y,
        legendgroup: "planned", showlegend: false, line: { color: col, width: 2 },
        hovertemplate: `${name}<br>%{x:.1f} s, SOC %{y:.1f} %<extra>π0 planned</extra>` });
    }
    out.push({ type: "scatter", mode: "lines", name, x: c.x, y: c.y, legendgroup: "executed",
      showlegend: false, line: { color: col, width: 2, dash: "dash" },
      hovertemplate: `${name}<br>%{x:.1f} s, SOC %{y:.1f} %<extra>executed</extra>` });
  }
  // legend entries for the two styles, and the colour bar of the days (no data of their own)
  const legendOnly = (name, dash) => ({ type: "scatter", mode: "lines", name, x: [null], y: [null],
    line: { color: "#374151", width: 2, dash }, hoverinfo: "skip" });
  out.push(legendOnly("π0 planned (solid)", "solid"), legendOnly("executed (dashed)", "dash"));
  out.push({ type: "scatter", mode: "markers", name: "day (colour)", x: [null], y: [null],
    showlegend: false, hoverinfo: "skip",
    marker: { color: [d0], cmin: d0, cmax: d0 + span, showscale: true,
      colorscale: RAMP.map((c, k) => [k / (RAMP.length - 1), `rgb(${c.join(",")})`]),
      colorbar: { title: { text: "day", side: "top" }, thickness: 9, xpad: 4, len: 0.9,
        tickmode: "linear", tick0: d0, dtick: dayStep(span + 1, 260) } } });
  note("chart-edge-soc", `edge ${edge.i}–${edge.j}, ${dir[0]}→${dir[1]} · `
    + `the latest ${count(obs.length, "traversal")} of days ${obs[0].day}–${obs[obs.length - 1].day}`);
  await draw("chart-edge-soc", out, layout({
    xaxis: axis("time since departure [s]"),
    yaxis: axis("SOC [%]"),
    margin: { l: 56, r: 8, t: 8, b: 44 },
  }), key);
  $("chart-edge-soc").dataset.dir = `${dir[0]}-${dir[1]}`;
}

async function deleteRun() {
  const id = state.runId;
  if (!confirm(`Delete run #${id} and all its stored history?`)) return;
  try {
    await api(`/runs/${id}`, { method: "DELETE" });
  } catch (e) {
    $("run-live").textContent = `delete #${id}: ${e.message}`;
    return;
  }
  state.compare.delete(id);
  state.runId = null;
  closeEvents();
  $("run-info").hidden = true;
  $("run-empty").hidden = false;
  $("run-charts").hidden = true;
  writeHash();
  try {
    const runs = await refreshRuns();
    if (runs.length) await openRun(runs[0].id);
  } catch (e) {
    report(e);
  }
}

// the run view's own listeners: its actions and its choosers
export function wire() {
  const redrawDay = debounce(() => {
    renderDayCharts().catch(report);
    renderPerDay().catch(report);
    renderEdgeCharts().catch(report);
  }, 120);
  $("run-cancel").addEventListener("click",
    () => cancelRun(state.runId).then(refreshRun).catch(report));
  $("run-extend").addEventListener("click", () => runAction("extend",
    { days: Number($("extend-days").value) }).catch(report));
  $("run-resume").addEventListener("click", () => runAction("resume").catch(report));
  $("run-delete").addEventListener("click", deleteRun);
  $("day-slider").addEventListener("input", (ev) => {
    stopPlay();
    state.day = Number(ev.target.value);
    $("day-label").textContent = state.day;
    updateLinks();
    redrawDay();
  });
  $("vehicle-select").addEventListener("change", (ev) => {
    state.vehicle = Number(ev.target.value);
    updateLinks();
    renderDayCharts().catch(report);
  });
  $("edge-select").addEventListener("change", (ev) => {
    state.edge = ev.target.value;
    state.edgePicked = true;
    state.edgeDir = null;
    renderEdgeCharts().catch(report);
  });
  $("edge-dir").addEventListener("change", (ev) => {
    state.edgeDir = ev.target.value;
    renderEdgeCharts().catch(report);
  });
  $("day-play").addEventListener("click", () => (playTimer ? stopPlay() : startPlay()));
}
