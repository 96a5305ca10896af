// Compare: the ticked runs overlaid by day, their summary and config differences, the
// learned bounds of one edge, and the paper's findings when the runs make its comparison.

import { ApiError, api } from "../api.js";
import { COLORS, FAIL, axis, countAxis, dayAxis, draw, layout, note, placeholder, socAxis } from "../plot.js";
import { writeHash } from "../router.js";
import { state } from "../state.js";
import { $, count, fmt, h } from "../util.js";
import { failureDays, report } from "./run.js";
import { syncTicks } from "./runs.js";

// a trace's name in the legends (plotly renders the <sub>)
const runLabel = (r) => `#${r.id} ${r.preset} P<sub>E</sub> ${r.p_e}${r.replan === "never" ? "" : " re-plan"}`;

// a run by id: the listed one, else asked for (older than the newest 200); null if deleted
async function findRun(id) {
  const listed = state.runs.find((r) => r.id === id);
  if (listed) return listed;
  try {
    return await api(`/runs/${id}`);
  } catch (e) {
    if (e instanceof ApiError && (e.status === 404 || e.status === 422)) return null; // 422: an id no run can have
    throw e;
  }
}

// the ticked runs that still exist, by id: a deleted one (in a shared link, or deleted
// elsewhere meanwhile) leaves the selection and the address without a word
export async function comparedRuns() {
  const ids = [...state.compare];
  const found = await Promise.all(ids.map(findRun));
  const runs = new Map();
  ids.forEach((id, k) => {
    if (found[k]) runs.set(id, found[k]);
    else state.compare.delete(id);
  });
  if (runs.size !== ids.length) { syncTicks(); writeHash(); }
  return runs;
}

// The edge of the compare view, as the run view and the CLI choose it: the user's pick stays;
// else the first run's focus edge once a run on its world drove it; else the edge those runs
// observed most. The focus edge stays in the chooser, marked, while nobody drove it.
function compareEdge(perRun, focus) {
  const total = new Map();
  for (const list of perRun) for (const e of list || []) {
    total.set(`${e.i}-${e.j}`, (total.get(`${e.i}-${e.j}`) || 0) + e.observations);
  }
  const fkey = focus ? `${Math.min(...focus)}-${Math.max(...focus)}` : null;
  const driven = [...total.entries()].filter(([, n]) => n > 0).sort((a, b) => b[1] - a[1]);
  let edge;
  if (state.cmpEdgePicked && state.cmpEdge) edge = state.cmpEdge;
  else if (fkey && total.get(fkey) > 0) edge = fkey;
  else edge = driven.length ? driven[0][0] : fkey;
  state.cmpEdge = edge;
  const options = [...driven];
  if (fkey && !total.get(fkey)) options.unshift([fkey, 0]);
  if (edge && !options.some(([k]) => k === edge)) options.unshift([edge, 0]);
  const sel = $("cmp-edge");
  const sig = options.map(([k, n]) => `${k}:${n}`).join(",");
  if (sel.dataset.sig !== sig) {
    sel.dataset.sig = sig;
    sel.replaceChildren(...options.map(([k, n]) => new Option(`${k.replace("-", "–")}${k === fkey ? " focus" : ""}`
      + (n ? ` (${n} obs.)` : " (not driven)"), k)));
  }
  if (edge) sel.value = edge;
  return { edge, fkey, observed: edge ? total.get(edge) || 0 : 0 };
}

// Config differences of the compared runs, dotted keys with a value per run (as run
// comparison tools list them): only what differs, so the cause of a difference is in view.
function flatConfig(run) {
  const out = { preset: run.preset, continue_from: run.continue_from };
  const walk = (o, pre) => {
    for (const [k, v] of Object.entries(o || {})) {
      if (v && typeof v === "object" && !Array.isArray(v)) walk(v, `${pre}${k}.`);
      else out[`${pre}${k}`] = Array.isArray(v) ? JSON.stringify(v) : v;
    }
  };
  walk(run.config, "");
  return out;
}

// the run's colour in the charts, before its id in the tables
const swatch = (k) => h("span", { class: "swatch", style: `background:${COLORS[k % COLORS.length]}` });

function renderConfigDiff(runs) {
  const box = $("compare-config-box");
  box.hidden = runs.length < 2;
  if (runs.length < 2) return;
  const flats = runs.map(({ run }) => flatConfig(run));
  const keys = [...new Set(flats.flatMap((f) => Object.keys(f)))].sort();
  const differ = keys.filter((k) => new Set(flats.map((f) => JSON.stringify(f[k] ?? null))).size > 1);
  $("compare-config-hint").textContent = differ.length
    ? `(${count(differ.length, "setting")} of ${keys.length} differ)` : `(none of ${keys.length} settings differ)`;
  $("compare-config").querySelector("thead").replaceChildren(h("tr", {}, h("th", {}, "setting"),
    runs.map(({ run }, k) => h("th", {}, swatch(k), `#${run.id}`))));
  $("compare-config").querySelector("tbody").replaceChildren(...differ.map((k) => {
    const tr = document.createElement("tr");
    tr.dataset.key = k;
    const th = document.createElement("td");
    th.textContent = k;
    tr.append(th, ...flats.map((f) => {
      const td = document.createElement("td");
      td.textContent = f[k] === undefined ? "—" : String(f[k]);
      return td;
    }));
    return tr;
  }));
}

export async function renderCompare() {
  const found = await comparedRuns();
  const ids = [...found.keys()].sort((a, b) => a - b);
  const key = `compare-${ids.join(",")}`;
  $("compare-hint").textContent = ids.length < 2
    ? "Tick two or more runs in the list."
    : `Runs ${ids.map((i) => "#" + i).join(", ")} overlaid by day.`;
  $("compare-charts").hidden = ids.length === 0; // no empty axes before a run is ticked
  $("compare-controls").hidden = ids.length === 0;
  const runs = await Promise.all(ids.map(async (id) => ({
    run: found.get(id),
    days: await api(`/runs/${id}/days`),
  })));
  // the edge is one of the first run's world, learned by the runs on that world (on another
  // world the same node ids are another edge)
  const focus = runs.length ? runs[0].run.config.focus_edge : null;
  const world0 = runs.length ? runs[0].run.world_id : null;
  const sameWorld = runs.filter(({ run }) => run.world_id === world0);
  const lists = await Promise.all(sameWorld.map(({ run }) => api(`/runs/${run.id}/edges`).catch(() => [])));
  const chosen = runs.length ? compareEdge(lists, focus) : { edge: null, fkey: null, observed: 0 };
  const [ei, ej] = chosen.edge ? chosen.edge.split("-").map(Number) : [null, null];
  const edges = chosen.observed ? await Promise.all(runs.map(({ run }) => (run.world_id !== world0 ? null
    : api(`/runs/${run.id}/edges/${ei}/${ej}`).catch(() => null)))) : [];
  const otherWorlds = runs.length - sameWorld.length;
  const served = [];
  const minsoc = [];
  const minPlanned = [];
  const failures = [];
  const bounds = [];
  const SYMBOLS = ["circle", "square", "diamond", "triangle-up", "cross", "star"];
  runs.forEach(({ run, days }, k) => {
    const c = COLORS[k % COLORS.length];
    const name = runLabel(run);
    const x = days.map((d) => d.day);
    // later runs drawn thinner with other markers, so identical series stay visible
    const line = { color: c, width: Math.max(1.2, 3 - k * 0.7) };
    const marker = { symbol: SYMBOLS[k % SYMBOLS.length], size: Math.max(5, 10 - 2 * k) };
    served.push({ type: "scatter", mode: "lines+markers", name, legendgroup: name, x,
      y: days.map((d) => d.customers_served), line, marker });
    minsoc.push({ type: "scatter", mode: "lines+markers", name, legendgroup: name, x,
      y: days.map((d) => d.min_soc_actual), line, marker });
    const e = edges[k];
    if (e && e.bounds.length) {
      const bx = e.bounds.map((b) => b.day);
      bounds.push({ type: "scatter", mode: "lines+markers", name, legendgroup: name, x: bx,
        y: e.bounds.map((b) => b.time_hi), line, marker, xaxis: "x", yaxis: "y",
        hovertemplate: "day %{x}: T upper %{y:.2f} s<extra>" + name + "</extra>" });
      bounds.push({ type: "scatter", mode: "lines+markers", name: `${name} energy`, legendgroup: name,
        showlegend: false, x: bx, y: e.bounds.map((b) => b.energy_hi), line, marker, xaxis: "x2",
        yaxis: "y2", hovertemplate: "day %{x}: E upper %{y:.2f} %<extra>" + name + "</extra>" });
    }
    const f = failureDays(days);
    minsoc.push({ type: "scatter", mode: "markers", name: `${name} failures`, legendgroup: name,
      showlegend: false, x: f.map((d) => d.day), y: f.map((d) => d.min_soc_actual ?? 0),
      marker: { symbol: "x", size: 13, color: c, line: { width: 1, color: FAIL } } });
    minPlanned.push({ type: "scatter", mode: "lines+markers", name, legendgroup: name, x,
      y: days.map((d) => d.min_soc_planned), line: { ...line, dash: "dash" }, marker });
    failures.push({ type: "bar", name, legendgroup: name, x, y: days.map((d) => d.failures),
      marker: { color: c } });
  });
  const rows = runs.map(({ run, days }, k) => {
    const tr = document.createElement("tr");
    const sum = (f) => days.reduce((a, d) => a + d[f], 0);
    const socs = days.map((d) => d.min_soc_actual).filter((x) => x != null);
    const td = (...text) => h("td", {}, ...text);
    tr.append(td(swatch(k), `#${run.id} ${run.preset} s${run.seed}`),
      td(run.p_e), td(run.replan), td(days.length),
      td(`${sum("customers_served")} / ${sum("customers_planned")}`), td(sum("failures")),
      td(socs.length ? fmt(Math.min(...socs)) : "—"),
      td(days.length ? fmt(sum("planning_s") / days.length, 3) : "—"));
    return tr;
  });
  $("compare-table").querySelector("tbody").replaceChildren(...rows);
  renderConfigDiff(runs);
  await renderFindings(runs);
  const allDays = runs.flatMap(({ days }) => days.map((d) => d.day));
  const nDays = allDays.length ? Math.max(...allDays) - Math.min(...allDays) + 1 : 1;
  const xa = dayAxis(nDays, "cmp-served");
  const edgeName = chosen.edge ? chosen.edge.replace("-", "–") : null;
  const fname = chosen.fkey ? chosen.fkey.replace("-", "–") : null;
  note("cmp-bounds", !chosen.edge ? "" : (chosen.edge === chosen.fkey
    ? `edge ${edgeName} (focus edge of #${runs[0].run.id})`
    : `edge ${edgeName}` + (fname && !state.cmpEdgePicked
      ? ` (the most observed: the focus edge ${fname} of #${runs[0].run.id} is not driven by these runs)` : ""))
    + (otherWorlds ? `; ${count(otherWorlds, "run")} on other worlds left out` : ""));
  // nothing to draw yet: a message, not empty axes
  if (!allDays.length) {
    const msg = "no finished day yet: the charts start with the first";
    await Promise.all(["cmp-served", "cmp-minsoc", "cmp-failures", "cmp-minsoc-planned", "cmp-bounds"]
      .map((id) => placeholder(id, msg, key)));
    return;
  }
  const boundsChart = bounds.length ? draw("cmp-bounds", bounds, layout({
    grid: { rows: 1, columns: 2, pattern: "independent" },
    xaxis: { ...xa, domain: [0, 0.44] }, xaxis2: { ...xa, domain: [0.56, 1] },
    yaxis: axis("upper time bound T̄ [s]"), yaxis2: axis("upper energy bound Ē [SOC %]"),
  }), key) : placeholder("cmp-bounds", edgeName
    ? `edge ${edgeName} is not driven by these runs yet: pick another edge above`
    : "no edge driven by these runs yet", key);
  await Promise.all([
    draw("cmp-served", served, layout({ xaxis: xa,
      yaxis: countAxis("customers served [count]", served.flatMap((t) => t.y)) }), key),
    draw("cmp-minsoc", minsoc, layout({ xaxis: xa,
      yaxis: socAxis("minimum actual SOC [%]", minsoc.flatMap((t) => t.y)) }), key),
    draw("cmp-failures", failures, layout({ barmode: "group", xaxis: xa,
      yaxis: axis("failures [count]", { rangemode: "tozero", dtick: 1 }) }), key),
    draw("cmp-minsoc-planned", minPlanned, layout({ xaxis: xa,
      yaxis: socAxis("planned minimum SOC [%]", minPlanned.flatMap((t) => t.y)) }), key),
    boundsChart,
  ]);
}

// The paper's findings (GET /findings) when the ticked runs hold a P_E 0.95 and a P_E 0.5 run
// planned once a day on one world (and maybe a P_E 0.5 on_divergence run there too).
async function renderFindings(withDays) {
  const box = $("compare-findings");
  const runs = withDays.map(({ run }) => run);
  const stored = new Map(withDays.map(({ run, days }) => [run.id, days.length]));
  const fromDay1 = runs.filter((r) => r.continue_from == null);
  const pick = (p, mode, world) => fromDay1.find((r) => r.p_e === p && r.replan === mode
    && (world == null || r.world_id === world));
  const high = pick(0.95, "never");
  const low = high && pick(0.5, "never", high.world_id);
  if (!low) {
    box.hidden = true;
    return;
  }
  const div = pick(0.5, "on_divergence", high.world_id);
  const q = new URLSearchParams({ pe095: high.id, pe05: low.id });
  if (div) q.set("on_divergence", div.id);
  // the API answers only once every run of the set has a stored day: until then, not asked
  const waiting = [high, low, div].filter((r) => r && !stored.get(r.id));
  if (waiting.length) {
    $("findings-hint").textContent = `(waiting for the first day of ${waiting.map((r) => `#${r.id}`).join(", ")})`;
    $("findings-list").replaceChildren();
    box.hidden = false;
    return;
  }
  let f;
  try {
    f = await api(`/findings?${q}`);
  } catch (e) {
    if (!(e instanceof ApiError)) throw e;
    // e.g. a run of the pair has no stored day yet: say so, the next poll redraws
    $("findings-hint").textContent = `(${e.message})`;
    $("findings-list").replaceChildren();
    box.hidden = false;
    return;
  }
  const runsRead = Object.entries(f.runs).map(([role, id]) => `${role} #${id}`).join(", ");
  const nDays = `${f.days} day${f.days === 1 ? "" : "s"}`;
  $("findings-hint").textContent = `(world ${f.world_id}, ${nDays}; ${runsRead})`;
  // the checks read the days all the runs have: said next to each result when a run has more
  const read = Object.values(f.runs).map((id) => [id, stored.get(id) ?? f.days]);
  const longer = read.filter(([, n]) => n > f.days);
  const scope = longer.length
    ? `over days 1–${f.days}, the days the runs share (${longer.map(([id, n]) => `#${id} has ${n}`).join(", ")})`
    : `over days 1–${f.days}`;
  const MARK = { true: ["✓", "pass"], false: ["✗", "fail"], null: ["–", "muted"] };
  $("findings-list").replaceChildren(...Object.entries(f.checks).map(([name, what]) => {
    const li = document.createElement("li");
    const [mark, cls] = MARK[f.passed[name]];
    li.dataset.check = name;
    li.dataset.passed = String(f.passed[name]);
    li.append(h("span", { class: `mark ${cls}` }, mark), h("b", {}, name), ` ${what}: `);
    li.append(document.createTextNode(f.measured[name]));
    const sc = document.createElement("span");
    sc.className = "scope muted";
    sc.textContent = ` · ${scope}`;
    li.append(sc);
    return li;
  }));
  box.hidden = false;
}

export function wire() {
  $("cmp-edge").addEventListener("change", (ev) => {
    state.cmpEdge = ev.target.value;
    state.cmpEdgePicked = true;
    renderCompare().catch(report);
  });
}
