// hierctl dashboard: one page over the REST API (/api/v1). No build step; plotly.js from the
// plotly Python package. Every chart div gets data-rendered="<key>" once it shows its data,
// so tests (and people) can tell a stale chart from a fresh one.

const API = "/api/v1";
const $ = (id) => document.getElementById(id);
const ACTIVE = new Set(["queued", "running"]);
const COLORS = ["#2563eb", "#dc2626", "#16a34a", "#9333ea", "#ea580c", "#0891b2", "#db2777",
  "#65a30d", "#475569", "#ca8a04"];
const FAIL = "#b91c1c";
const PLOT_CONFIG = { responsive: true, displaylogo: false };
// plotly.js loads async (4.8 MB): the page paints first, each chart draws once it is there
const plotlyReady = new Promise((resolve, reject) => {
  if (window.Plotly) { resolve(window.Plotly); return; }
  const tag = document.getElementById("plotly-js");
  tag.addEventListener("load", () => resolve(window.Plotly));
  tag.addEventListener("error", () => reject(new Error("plotly.js did not load")));
});
// one column (a phone, a narrow window): the sidebar sits above the views
const NARROW = window.matchMedia("(max-width: 1000px)");

const state = {
  runs: [],
  runId: null,
  run: null,
  world: null,
  days: [],
  edges: [],
  day: null,
  vehicle: 0,
  edge: null, // "i-j"
  edgePicked: false, // the user chose the edge: the focus edge no longer takes over
  compare: new Set(),
  compareActive: false, // a compared run was queued or running at the last poll
  events: null,
  traceCache: new Map(),
  plansCache: new Map(),
  studies: [],
  studyId: null,
  study: null, // GET /studies/{id} of the open study, with its stats
  studyRows: [], // GET /studies/{id}/runs: one row per cell
  studyThreshold: null, // max_fail_rate asked for in the view (null: the study's own)
  studyDrawn: null, // what the study charts show: key + stats, redrawn only when it changes
  studyEta: null, // {t0, d0}: when the page first saw the running study, and its days then
};

class ApiError extends Error {
  constructor(status, body) {
    super(body && body.detail ? body.detail : `HTTP ${status}`);
    this.status = status;
    this.body = body;
  }
}

// failures of background work (polls, event-driven redraws): an API error (a run deleted
// meanwhile, a conflict) is shown in the run's header; anything else is a bug of the page
function report(e) {
  if (e instanceof ApiError) {
    console.warn(e.message);
    if (e.status !== 404) $("run-live").textContent = e.message;
  } else {
    console.error(e);
  }
}

// the status too: POST /studies answers 202 for a new study, 200 for the stored one
async function request(path, opts = {}) {
  const r = await fetch(API + path, {
    headers: { "content-type": "application/json", accept: "application/json" },
    ...opts,
  });
  if (r.status === 204) return { status: 204, body: null };
  const body = await r.json().catch(() => null);
  if (!r.ok) throw new ApiError(r.status, body);
  return { status: r.status, body };
}

async function api(path, opts = {}) {
  return (await request(path, opts)).body;
}

// ---------- chart helpers ----------

function axis(title, extra = {}) {
  return { title: { text: title }, gridcolor: "#eef1f5", zeroline: false, linecolor: "#cbd5e1",
    ticks: "outside", tickcolor: "#cbd5e1", automargin: true, ...extra };
}

// count axes: whole numbers only (plotly would tick 0.2, 0.4 … on a range of all zeros)
function countAxis(title, values) {
  const top = Math.max(0, ...values.filter((x) => x != null));
  return axis(title, { rangemode: "tozero", ...(top <= 10 ? { dtick: 1 } : {}),
    ...(top === 0 ? { range: [0, 1] } : {}) });
}

// Legends above the plot, in rows (a right-hand legend took half of a laptop-width chart and
// all of a phone's); plotly grows the top margin to fit them.
const LEGEND = { orientation: "h", x: 0, xanchor: "left", y: 1.02, yanchor: "bottom",
  font: { size: 11 } };

function layout(extra = {}) {
  return {
    margin: { l: 56, r: 12, t: 8, b: 44 },
    font: { family: "system-ui, 'DejaVu Sans', sans-serif", size: 12, color: "#1d2433" },
    legend: LEGEND,
    hovermode: "closest",
    paper_bgcolor: "#fff",
    plot_bgcolor: "#fff",
    ...extra,
  };
}

async function draw(id, traces, lay, key) {
  const el = $(id);
  await plotlyReady;
  await Plotly.react(el, traces, lay, PLOT_CONFIG);
  el.dataset.rendered = key;
}

// Day axes: upright labels, thinned to 1, 2, 5, 10 … days so that they never overlap at the
// chart's width (20 days on a laptop-width chart printed overlapping rotated labels).
const DAY_STEPS = [1, 2, 5, 10, 20, 50, 100, 200, 500, 1000];
function dayStep(n, width) {
  const room = Math.max(80, width - 80); // the plot area: the chart less the y axis
  return DAY_STEPS.find((s) => Math.ceil(n / s) * 36 <= room) || Math.ceil((36 * n) / room);
}
function dayAxis(n, id, extra = {}) {
  const el = $(id);
  const width = el && el.clientWidth ? el.clientWidth : 600;
  return axis("day", { tickmode: "linear", tick0: 1, dtick: dayStep(Math.max(1, n), width),
    tickangle: 0, ...extra });
}

// a chart's subtitle, in HTML over the chart (an annotation there would collide with the legend)
function note(id, text) {
  const el = $(`${id}-note`);
  if (el) el.textContent = text;
}

function placeholder(id, text, key) {
  return draw(id, [], layout({
    xaxis: { visible: false }, yaxis: { visible: false },
    annotations: [{ text, showarrow: false, xref: "paper", yref: "paper", x: 0.5, y: 0.5,
      font: { color: "#6b7488", size: 13 } }],
  }), key);
}

function dayBand(day) {
  if (day == null) return [];
  return [{ type: "rect", xref: "x", yref: "paper", x0: day - 0.5, x1: day + 0.5, y0: 0, y1: 1,
    fillcolor: "#fde68a", opacity: 0.35, line: { width: 0 }, layer: "below" }];
}

// viridis-like ramp for "over the days" colouring
const RAMP = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
function ramp(f) {
  // NaN when the days and the edges were read on either side of a day's commit
  const x = (Number.isFinite(f) ? Math.min(1, Math.max(0, f)) : 1) * (RAMP.length - 1);
  const k = Math.min(RAMP.length - 2, Math.floor(x));
  const u = x - k;
  const c = RAMP[k].map((a, n) => Math.round(a + (RAMP[k + 1][n] - a) * u));
  return `rgb(${c.join(",")})`;
}

const fmt = (x, d = 1) => (x == null ? "—" : Number(x).toFixed(d));
const count = (n, what) => `${n} ${what}${n === 1 ? "" : "s"}`;
const runLabel = (r) => `#${r.id} ${r.preset} P<sub>E</sub> ${r.p_e}${r.replan === "never" ? "" : " re-plan"}`;

// SOC axes: a flat series (a planned minimum of exactly 0 ± 1e-14) must not zoom to femto-%
function socAxis(title, values) {
  const v = values.filter((x) => x != null);
  if (!v.length) return axis(title);
  let lo = Math.min(...v);
  let hi = Math.max(...v);
  if (hi - lo < 10) { const m = (hi + lo) / 2; lo = m - 5; hi = m + 5; }
  const pad = 0.08 * (hi - lo);
  return axis(title, { range: [lo - pad, hi + pad] });
}

// ---------- address ----------

// The location hash holds what a reload or a shared link must show again: "#run-3" opens
// run 3 (the links of old pages are just that), "&compare=1,4" ticks runs 1 and 4,
// "&view=compare" opens Compare on them, e.g. "#run-3&compare=1,4&view=compare";
// "#study-2" opens the study view on study 2 (the ticks may follow it: "#study-2&compare=1,4").
function parseHash(hash = location.hash) {
  const out = { run: null, compare: null, view: null, study: null };
  for (const part of hash.replace(/^#/, "").split("&")) {
    const run = /^run-(\d+)$/.exec(part);
    const study = /^study-(\d+)$/.exec(part);
    const cmp = /^compare=([\d,]*)$/.exec(part);
    if (run) out.run = Number(run[1]);
    else if (study) out.study = Number(study[1]);
    else if (cmp) out.compare = cmp[1].split(",").filter(Boolean).map(Number);
    else if (part === "view=compare") out.view = "compare";
  }
  return out;
}

// replaceState: ticking runs or switching views is no step back for the browser's history
function writeHash() {
  const parts = [];
  if (!$("view-study").hidden && state.studyId != null) parts.push(`study-${state.studyId}`);
  else if (state.runId != null) parts.push(`run-${state.runId}`);
  const ticked = [...state.compare].sort((a, b) => a - b);
  if (ticked.length) parts.push(`compare=${ticked.join(",")}`);
  if (!$("view-compare").hidden) parts.push("view=compare");
  const hash = parts.length ? `#${parts.join("&")}` : "";
  if (location.hash === hash) return;
  history.replaceState(null, "", hash || location.pathname + location.search);
}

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
async function comparedRuns() {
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

// the list's checkboxes after the selection changed other than by a click on them
function syncTicks() {
  document.querySelectorAll("tr.run-row").forEach((tr) => {
    tr.querySelector("input.cmp").checked = state.compare.has(Number(tr.dataset.runId));
  });
}

// ---------- runs list ----------

async function refreshRuns() {
  const page = await api("/runs?limit=200");
  state.runs = page.items;
  $("runs-total").textContent = `(${page.total})`;
  const body = $("runs-table").querySelector("tbody");
  // rows are updated in place (rebuilding them every 1.5 s lost clicks on them); the body is
  // reordered only when its rows change (a run launched or deleted)
  const ids = new Set(page.items.map((r) => r.id));
  for (const id of [...rowCache.keys()]) if (!ids.has(id)) rowCache.delete(id);
  const rows = page.items.map(runRow);
  if (page.total > page.items.length) {
    let more = body.querySelector("tr.more");
    if (!more) { more = document.createElement("tr"); more.className = "more"; }
    more.innerHTML = `<td colspan="9" class="muted">the newest ${page.items.length} of
      ${page.total} runs; open an older one by its id: <code>#run-ID</code> in the address</td>`;
    rows.push(more);
  }
  const now = [...body.children];
  if (now.length !== rows.length || now.some((tr, k) => tr !== rows[k])) body.replaceChildren(...rows);
  const sel = $("f-continue");
  const keep = sel.value;
  sel.replaceChildren(new Option("— fresh history —", ""),
    ...page.items.filter((r) => !ACTIVE.has(r.status))
      .map((r) => new Option(`#${r.id} ${r.preset} seed ${r.seed}`, String(r.id))));
  sel.value = keep;
  const cur = page.items.find((r) => r.id === state.runId);
  if (cur && state.run) {
    const changed = cur.status !== state.run.status
      || cur.progress.days_done !== state.run.progress.days_done
      || cur.cancel_requested !== state.run.cancel_requested;
    if (changed) await refreshRun();
  }
  // redraw compare while a compared run is active, and once more when the last one ends
  const active = [...state.compare].some((id) => {
    const r = page.items.find((x) => x.id === id);
    return r && ACTIVE.has(r.status);
  });
  const ended = state.compareActive && !active;
  state.compareActive = active;
  if ((active || ended) && !$("view-compare").hidden) await renderCompare();
  return page.items;
}

// A run that ended with a failed vehicle-day is not a plain green "succeeded": the status
// says the engine finished, the failures say the plans did not hold.
function shownStatus(r) {
  if (r.status === "succeeded" && r.failed_vehicle_days > 0) {
    return { text: "completed with failures", cls: "with-failures" };
  }
  return { text: r.status, cls: r.status };
}

// a user's open (click, Enter): on one column the run view is below the list, so go there
function pickRun(id) {
  openRun(id).catch(report);
  if (NARROW.matches) $("view-run").scrollIntoView({ block: "start" });
}

const rowCache = new Map(); // run id → its <tr>, kept across polls

function runRow(r) {
  let tr = rowCache.get(r.id);
  if (!tr) {
    tr = newRunRow(r.id);
    rowCache.set(r.id, tr);
  }
  tr.classList.toggle("selected", r.id === state.runId);
  tr.dataset.status = r.status;
  const st = shownStatus(r);
  const pct = Math.round(100 * r.progress.fraction);
  const p = r.progress;
  // each cell rewritten only when what it shows changed (a focused or hovered one stays)
  const cells = tr.children;
  const set = (k, html) => { if (cells[k].dataset.html !== html) { cells[k].innerHTML = html; cells[k].dataset.html = html; } };
  set(2, `<span title="seed ${r.seed}, ${r.replan}">${r.preset}<span class="muted"> s${r.seed}</span></span>`);
  set(3, String(r.p_e));
  set(4, `<span class="badge ${st.cls}">${st.text}</span>`);
  set(5, `<div class="progress" title="${p.days_done}/${p.days_total} days">
      <span style="width:${pct}%"></span><em>${p.days_done}/${p.days_total}</em></div>`);
  set(6, `<span class="${r.failed_vehicle_days ? "bad" : "muted"}">${r.failed_vehicle_days ?? "—"}</span>`);
  set(7, fmt(r.lowest_soc));
  set(8, ACTIVE.has(r.status) && !r.cancel_requested ? '<button class="cancel">cancel</button>' : "");
  const box = tr.querySelector("input.cmp");
  if (box.checked !== state.compare.has(r.id)) box.checked = state.compare.has(r.id);
  return tr;
}

function newRunRow(id) {
  const tr = document.createElement("tr");
  tr.className = "run-row";
  tr.dataset.runId = id;
  tr.tabIndex = 0; // keyboard: Tab reaches the rows, Enter opens, ↑/↓ move
  tr.innerHTML = `<td><input type="checkbox" class="cmp" title="compare" aria-label="compare run ${id}"></td>
    <td>${id}</td><td></td><td></td><td></td><td></td><td class="num"></td><td class="num"></td><td></td>`;
  tr.addEventListener("click", (ev) => {
    if (ev.target.closest("input.cmp")) return;
    if (ev.target.closest("button.cancel")) { cancelRun(id).catch(report); return; }
    pickRun(id);
  });
  tr.addEventListener("keydown", (ev) => {
    if (ev.target !== tr) return; // the checkbox and the button handle their own keys
    if (ev.key === "Enter" || ev.key === " ") { ev.preventDefault(); pickRun(id); }
    const to = ev.key === "ArrowDown" ? tr.nextElementSibling : ev.key === "ArrowUp" ? tr.previousElementSibling : null;
    if (to && to.classList.contains("run-row")) { ev.preventDefault(); to.focus(); }
  });
  tr.querySelector("input.cmp").addEventListener("change", (ev) => {
    if (ev.target.checked) state.compare.add(id);
    else state.compare.delete(id);
    writeHash();
    if (!$("view-compare").hidden) renderCompare().catch(report);
  });
  return tr;
}

async function cancelRun(id) {
  try {
    const run = await api(`/runs/${id}/cancel`, { method: "POST" });
    if (id === state.runId) {
      $("run-live").textContent = "cancel requested: the run stops at the end of its current day";
      // the header shows the pending cancel at once, from the API's answer (the run may stop
      // before the next read of it)
      if (state.run && state.world) { state.run = { ...state.run, ...run }; renderRunHead(false); }
    }
  } catch (e) {
    $("run-live").textContent = `cancel #${id}: ${e.message}`;
  }
  await refreshRuns();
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

let pollTimer = null;
function schedulePoll() {
  clearTimeout(pollTimer);
  const busy = state.runs.some((r) => ACTIVE.has(r.status));
  pollTimer = setTimeout(async () => {
    try { await refreshRuns(); } catch (e) { report(e); }
    try { await refreshStudies(); } catch (e) { reportStudy(e); }
    schedulePoll();
  }, busy ? 1500 : 5000);
}

// ---------- launch form ----------

// the run form by default; the study form passes its own ids
function clearFormErrors(formId = "run-form", boxId = "form-error") {
  const form = $(formId);
  form.querySelectorAll(".invalid").forEach((el) => el.classList.remove("invalid"));
  form.querySelectorAll(".field-error").forEach((el) => el.remove());
  $(boxId).hidden = true;
  $(boxId).textContent = "";
}

// each error under the input its field names, or under the input of the longest prefix of
// its dotted path: "config.world.grid_size" under the config JSON, "p_e.1" under P_E
function showFormErrors(detail, errors, formId = "run-form", boxId = "form-error") {
  const form = $(formId);
  $(boxId).textContent = detail;
  $(boxId).hidden = false;
  for (const { field, reason } of errors || []) {
    if (!field) continue;
    let input = null;
    const path = field.split(".");
    for (let n = path.length; n > 0 && !input; n--) {
      input = form.querySelector(`[name="${CSS.escape(path.slice(0, n).join("."))}"]`);
    }
    if (!input) continue;
    input.classList.add("invalid");
    const span = document.createElement("span");
    span.className = "field-error";
    span.textContent = reason;
    input.closest("label, details, fieldset").appendChild(span);
    const details = input.closest("details");
    if (details) details.open = true;
  }
}

function formBody() {
  const v = (id) => $(id).value.trim();
  const num = (id) => (v(id) === "" ? undefined : Number(v(id)));
  let config = {};
  if (v("f-config")) {
    try {
      config = JSON.parse(v("f-config"));
    } catch (e) {
      throw new ApiError(0, { detail: `config: not valid JSON (${e.message})`,
        errors: [{ field: "config", reason: "not valid JSON" }] });
    }
  }
  if (num("f-customers") !== undefined) {
    config = { ...config, world: { ...(config.world || {}), n_customers: num("f-customers") } };
  }
  const body = { preset: v("f-preset") || undefined, seed: num("f-seed"), days: num("f-days"),
    p_e: num("f-p_e"), replan: v("f-replan"), config };
  if (v("f-continue")) {
    body.continue_from = Number(v("f-continue"));
    delete body.preset; // a continuation runs on its source's config
    delete body.seed; // ... and on its world (the form shows the source's seed)
  } else if (v("f-world")) {
    // a stored world replaces the preset's generated one (the server refuses both, and a
    // world override beside it: the file is the world)
    body.world_id = Number(v("f-world"));
    delete body.preset;
    if (body.config.world) {
      const { world: _, ...rest } = body.config;
      body.config = rest;
    }
  }
  return body;
}

// The uploaded worlds, newest first, as the launch form's choices; ``select`` picks one.
async function loadWorlds(select) {
  const page = await api("/worlds?uploaded=true&limit=200");
  const keep = select === undefined ? $("f-world").value : String(select);
  $("f-world").replaceChildren(new Option("— generated by the preset —", ""),
    ...page.items.map((w) => {
      const o = new Option(`#${w.id} ${w.name || w.source} (${w.n_customers} customers, `
        + `${w.n_chargers} chargers, ${w.n_vehicles} vehicles)`, String(w.id));
      if (w.warnings.length) o.title = `dropped on import: ${w.warnings.join("; ")}`;
      return o;
    }));
  $("f-world").value = page.items.some((w) => String(w.id) === keep) ? keep : "";
}

// A world file from the disk: stored by the server (validated there), then chosen.
async function uploadWorld() {
  clearFormErrors();
  const file = $("f-world-file").files[0];
  if (!file) return;
  try {
    const w = await api("/worlds", { method: "POST",
      body: JSON.stringify({ text: await file.text(), name: file.name }) });
    await loadWorlds(w.id);
  } catch (e) {
    if (e instanceof ApiError) showFormErrors(e.message, e.body && e.body.errors);
    else showFormErrors(String(e), []);
  } finally {
    $("f-world-file").value = "";
  }
}

async function submitForm(ev) {
  ev.preventDefault();
  clearFormErrors();
  const btn = $("f-submit");
  btn.disabled = true;
  try {
    const run = await api("/runs", { method: "POST", body: JSON.stringify(formBody()) });
    await refreshRuns();
    schedulePoll();
    await openRun(run.id);
  } catch (e) {
    if (e instanceof ApiError) showFormErrors(e.message, e.body && e.body.errors);
    else showFormErrors(String(e), []);
  } finally {
    btn.disabled = false;
  }
}

// The paper's comparison (Sec. VI) from the form: its world and days, the three runs the
// findings read; Compare opens on them and follows them as they run.
const PAIR = [[0.95, "never"], [0.5, "never"], [0.5, "on_divergence"]];

async function launchPair() {
  clearFormErrors();
  const btn = $("f-pair");
  btn.disabled = true;
  try {
    const body = formBody();
    if (body.continue_from !== undefined) {
      throw new ApiError(0, { detail: "continue_from: the comparison learns from day 1; "
        + "choose a fresh history", errors: [{ field: "continue_from", reason: "must be empty" }] });
    }
    if (body.days === undefined && !confirm(
      "Days is empty: launch the three runs for the preset's full length (20 days on the paper preset)?")) {
      return;
    }
    const ids = [];
    for (const [p_e, replan] of PAIR) {
      const run = await api("/runs", { method: "POST", body: JSON.stringify({ ...body, p_e, replan }) });
      ids.push(run.id);
    }
    state.compare = new Set(ids);
    await refreshRuns();
    schedulePoll();
    showView("compare");
  } catch (e) {
    if (e instanceof ApiError) showFormErrors(e.message, e.body && e.body.errors);
    else showFormErrors(String(e), []);
  } finally {
    btn.disabled = false;
  }
}

async function loadPresets() {
  const presets = await api("/presets");
  for (const id of ["f-preset", "sf-preset"]) {
    $(id).replaceChildren(...presets.map((p) => new Option(
      `${p.name} (${p.config.world.n_customers} customers, ${p.config.days} days)`, p.name)));
    if (presets.some((p) => p.name === "paper")) $(id).value = "paper";
  }
}

// ---------- one run ----------

async function openRun(id) {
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
  const es = new EventSource(`${API}/runs/${run.id}/events?tail=1`);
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
async function refreshRun() {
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

function renderRunHead(first) {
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

function failureDays(days) {
  return days.filter((d) => d.failures > 0);
}

const failKind = (v) => (v.stranded ? "out of charge" : v.late ? "late" : "not back");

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
  const kpi = (key, value, label, cls = "") =>
    `<div class="kpi ${cls}" data-kpi="${key}"><b>${value}</b><span>${label}</span></div>`;
  $("run-kpis").innerHTML = [
    kpi("failed", failed, `failed vehicle-days (${sum("stranded")} out of charge)`, failed ? "bad" : "ok"),
    kpi("lowest-soc", socs.length ? fmt(Math.min(...socs)) : "—", "lowest actual SOC [%]"),
    kpi("served", `${sum("customers_served")} / ${sum("customers_planned")}`, "customers served / planned"),
    kpi("last-day", days.length ? `${days[days.length - 1].customers_served}` : "—",
      days.length ? `served on day ${days[days.length - 1].day}` : "served on the last day"),
    kpi("replans", sum("replans"), "re-plans"),
    kpi("planning", days.length ? fmt(sum("planning_s") / days.length, 2) : "—", "mean planning [s]"),
  ].join("");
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

// ---------- compare ----------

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

function renderConfigDiff(runs) {
  const box = $("compare-config-box");
  box.hidden = runs.length < 2;
  if (runs.length < 2) return;
  const flats = runs.map(({ run }) => flatConfig(run));
  const keys = [...new Set(flats.flatMap((f) => Object.keys(f)))].sort();
  const differ = keys.filter((k) => new Set(flats.map((f) => JSON.stringify(f[k] ?? null))).size > 1);
  $("compare-config-hint").textContent = differ.length
    ? `(${count(differ.length, "setting")} of ${keys.length} differ)` : `(none of ${keys.length} settings differ)`;
  $("compare-config").querySelector("thead").innerHTML = `<tr><th>setting</th>${runs.map(({ run }, k) =>
    `<th><span class="swatch" style="background:${COLORS[k % COLORS.length]}"></span>#${run.id}</th>`).join("")}</tr>`;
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

async function renderCompare() {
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
    tr.innerHTML = `<td><span class="swatch" style="background:${COLORS[k % COLORS.length]}"></span>#${run.id} ${run.preset} s${run.seed}</td>
      <td>${run.p_e}</td><td>${run.replan}</td><td>${days.length}</td>
      <td>${sum("customers_served")} / ${sum("customers_planned")}</td><td>${sum("failures")}</td>
      <td>${socs.length ? fmt(Math.min(...socs)) : "—"}</td>
      <td>${days.length ? fmt(sum("planning_s") / days.length, 3) : "—"}</td>`;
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
    li.innerHTML = `<span class="mark ${cls}">${mark}</span><b>${name}</b> ${what}: `;
    li.append(document.createTextNode(f.measured[name]));
    const sc = document.createElement("span");
    sc.className = "scope muted";
    sc.textContent = ` · ${scope}`;
    li.append(sc);
    return li;
  }));
  box.hidden = false;
}

// the study view: a promise of the open study's refresh (it polls while the study runs)
function showView(name) {
  document.querySelectorAll(".tab").forEach((b) => b.classList.toggle("active", b.dataset.view === name));
  $("view-run").hidden = name !== "run";
  $("view-compare").hidden = name !== "compare";
  $("view-study").hidden = name !== "study";
  writeHash();
  if (name === "compare") renderCompare().catch(report);
  else window.dispatchEvent(new Event("resize"));
  if (name === "study") return refreshStudy();
  clearTimeout(studyPoll); // a hidden study is not polled; showing it again refreshes it
  return Promise.resolve();
}

// ---------- studies ----------

const RESUMABLE = new Set(["failed", "cancelled", "interrupted"]);
const POP_SYMBOLS = ["circle", "square", "diamond", "triangle-up", "cross"];
const STUDY_CHARTS = ["study-fail-rate", "study-served", "study-first-failure"];

// failures of background work on studies: an API error shows in the study's header
function reportStudy(e) {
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
const rgba = (rgb, a) => rgb.replace("rgb(", "rgba(").replace(")", `,${a})`);

function duration(s) {
  if (s < 90) return `${Math.round(s)} s`;
  if (s < 90 * 60) return `${Math.round(s / 60)} min`;
  return `${(s / 3600).toFixed(1)} h`;
}

async function refreshStudies() {
  const page = await api("/studies?limit=50");
  state.studies = page.items;
  $("studies-total").textContent = `(${page.total})`;
  const body = $("studies-table").querySelector("tbody");
  body.replaceChildren(...page.items.map(studyRow));
  if (page.total > page.items.length) {
    const more = document.createElement("tr");
    more.innerHTML = `<td colspan="5" class="muted">the newest ${page.items.length} of
      ${page.total} studies; open an older one by its id: <code>#study-ID</code> in the address</td>`;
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
  tr.innerHTML = `
    <td>${s.id}</td>
    <td title="seeds ${seedRanges(sp.seeds)} · P_E ${sp.p_e.join(", ")} · ${sp.replan.join(", ")}${sp.conditioned ? " · + conditioned" : ""}">${sp.preset}<span class="muted">
      ${sp.seeds.length}×${sp.p_e.length}×${sp.replan.length}${sp.conditioned ? "×2" : ""}</span></td>
    <td><span class="badge ${s.status}">${s.status}</span></td>
    <td><div class="progress" title="runs ${p.runs_done}/${p.runs_total} stopped · days ${p.days_done}/${p.days_total}">
      <span style="width:${pct100}%"></span><em>${p.runs_done}/${p.runs_total}</em></div></td>
    <td class="fails ${failing ? "bad" : "muted"}" title="failed runs / failed vehicle-days so far">${p.runs_failed} / ${p.failed_vehicle_days}</td>`;
  tr.addEventListener("click", () => openStudy(s.id).catch(reportStudy));
  return tr;
}

async function openStudy(id) {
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
function refreshStudy() {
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

function renderStudy(study, rows) {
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
  f.innerHTML = `<b>${count(fr, "failed run")}</b> · <b>${count(fv, "failed vehicle-day")}</b>`
    + (fv ? ` in ${count(failingRuns, "run")}` : "") + " so far";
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
    const h = document.createElement("h4");
    h.textContent = `population ${pop}: ${worlds(ps.n_worlds)}`;
    // the cells in numbers: what the charts show, and the paper's "out of charge by day N"
    const table = document.createElement("table");
    table.className = "summary cells";
    table.innerHTML = `<thead><tr><th>P<sub>E</sub></th><th>re-plan</th><th>worlds</th>
      <th>served per day</th><th>served per run</th><th>failed vehicle-days</th>
      <th>worlds failing</th><th>out of charge ≤ ${failBy} d</th></tr></thead>`;
    const tb = document.createElement("tbody");
    for (const [pe, byMode] of Object.entries(ps.cells)) {
      for (const [mode, c] of Object.entries(byMode)) {
        const tr = document.createElement("tr");
        tr.dataset.pe = pe;
        tr.dataset.replan = mode;
        tr.innerHTML = `<td>${pe}</td><td>${mode}</td><td>${c.n_worlds}</td>
          <td>${band(c.served_day_mean)}</td><td>${band(c.customers_served)}</td>
          <td class="${c.fail_rate.k ? "bad" : ""}">${c.fail_rate.k} of ${c.fail_rate.n}: ${pct(c.fail_rate, 1)}</td>
          <td>${c.worlds_failing.k} of ${c.worlds_failing.n}</td><td>${pct(c.fail)}</td>`;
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
    sec.append(h, table, h5a, list, h5b, rec);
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
    tr.innerHTML = `<td><a class="link" href="#run-${r.run_id}">#${r.run_id}</a></td>
      <td>${r.population}</td><td>${r.seed}</td><td>${r.p_e}</td><td>${r.replan}</td>
      <td><span class="badge ${r.status}">${r.status}</span></td>
      <td>${r.days_done}${perRun ? `/${perRun}` : ""}</td>
      <td>${sum(r.served_per_day)} / ${sum(r.planned_per_day)}</td>
      <td class="${r.failed_vehicle_days ? "bad" : ""}">${r.failed_vehicle_days}</td>
      <td>${r.first_failure_day ?? "—"}</td><td>${r.unreachable_day1 ?? "—"}</td><td>${fmt(r.wall_s)}</td>`;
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

// independent panels in a grid, row 0 on top: plotly axis ids and domains; gaps in pixels
function panels(rows, cols, width, height, gapX = 56, gapY = 64) {
  const gx = Math.min(0.2, gapX / width);
  const gy = Math.min(0.4, gapY / height);
  const out = [];
  for (let r = 0; r < rows; r++) {
    for (let c = 0; c < cols; c++) {
      const k = r * cols + c + 1;
      const n = k === 1 ? "" : String(k);
      out.push({ r, c, x: `x${n}`, y: `y${n}`, xaxis: `xaxis${n}`, yaxis: `yaxis${n}`,
        xdom: [c / cols + (c > 0 ? gx / 2 : 0), (c + 1) / cols - (c < cols - 1 ? gx / 2 : 0)],
        ydom: [1 - (r + 1) / rows + (r < rows - 1 ? gy / 2 : 0), 1 - r / rows - (r > 0 ? gy / 2 : 0)] });
    }
  }
  return out;
}

// Plotly.react into another grid of subplots (a P_E or a population more as runs succeed)
// draws NaN paths for the axes it adds: a chart whose grid changes is drawn afresh
function freshGrid(el, grid) {
  if (el.dataset.grid === grid) return;
  if (el.dataset.grid !== undefined || el.data) Plotly.purge(el);
  el.dataset.grid = grid;
}

function panelTitle(p, text) {
  return { text, showarrow: false, xref: "paper", yref: "paper", x: (p.xdom[0] + p.xdom[1]) / 2,
    y: p.ydom[1], xanchor: "center", yanchor: "bottom", font: { size: 12, color: "#374151" } };
}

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

// ---------- wiring ----------

function debounce(fn, ms) {
  let t = null;
  return (...a) => { clearTimeout(t); t = setTimeout(() => fn(...a), ms); };
}

async function main() {
  $("run-form").addEventListener("submit", submitForm);
  // continuing a run: start from its seed (fixed: its world), P_E and re-planning
  $("f-continue").addEventListener("change", (ev) => {
    const src = state.runs.find((r) => r.id === Number(ev.target.value));
    $("f-seed").disabled = Boolean(src);
    if (!src) return;
    $("f-seed").value = src.seed;
    $("f-p_e").value = src.p_e;
    $("f-replan").value = src.replan;
  });
  $("f-pair").addEventListener("click", () => launchPair().catch(report));
  $("f-world-file").addEventListener("change", () => uploadWorld().catch(report));
  document.querySelectorAll(".tab").forEach((b) => b.addEventListener("click", () => {
    // a page opened on a study has no run open yet: the Run tab opens the newest one
    if (b.dataset.view === "run" && state.runId == null && state.runs.length) {
      openRun(state.runs[0].id).catch(report);
      return;
    }
    showView(b.dataset.view).catch(reportStudy);
  }));
  $("study-form").addEventListener("submit", (ev) => submitStudy(ev).catch(reportStudy));
  $("study-cancel").addEventListener("click", () => studyAction("cancel").catch(reportStudy));
  $("study-resume").addEventListener("click", () => studyAction("resume").catch(reportStudy));
  $("study-delete").addEventListener("click", () => deleteStudy().catch(reportStudy));
  $("study-threshold-apply").addEventListener("click", () => applyThreshold().catch(reportStudy));
  $("study-threshold").addEventListener("keydown", (ev) => {
    if (ev.key === "Enter") applyThreshold().catch(reportStudy);
  });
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
  $("run-delete").addEventListener("click", async () => {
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
  });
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
  $("cmp-edge").addEventListener("change", (ev) => {
    state.cmpEdge = ev.target.value;
    state.cmpEdgePicked = true;
    renderCompare().catch(report);
  });
  await loadPresets();
  await loadWorlds();
  const linked = parseHash();
  if (linked.compare) state.compare = new Set(linked.compare); // ticked as the list is drawn
  const runs = await refreshRuns();
  await refreshStudies();
  schedulePoll();
  await comparedRuns(); // drops the deleted ones
  if (linked.study) {
    // "#study-ID": the study view (a run is opened when asked for: the Run tab, a row's link)
    if (linked.run) await openRun(linked.run);
    await openStudy(linked.study);
  } else {
    // the linked run, even if older than the listed newest ones (openRun fetches it by id)
    const pick = linked.run || (runs[0] && runs[0].id);
    if (pick) await openRun(pick);
    if (linked.view === "compare") showView("compare");
    else writeHash();
  }
  document.body.dataset.ready = "1";
}

// a link followed within the page (or the address edited): only the parts it names change,
// so an old "#run-ID" link opens its run and keeps the ticked runs
window.addEventListener("hashchange", () => {
  const linked = parseHash();
  if (linked.compare) {
    state.compare = new Set(linked.compare);
    syncTicks();
  }
  if (linked.run) openRun(linked.run).catch(report); // shows the run view
  if (linked.study) { openStudy(linked.study).catch(reportStudy); return; } // the study view
  // Compare open and no run named: it stays open, redrawn on the new selection
  if (linked.view === "compare" || (!linked.run && !$("view-compare").hidden)) showView("compare");
  else writeHash();
});

window.hierctl = { state, openRun, refreshRuns, renderCompare, showView, openStudy, refreshStudies, dayStep,
  refreshStudy, renderStudy };
main().catch((e) => {
  console.error(e);
  document.body.dataset.ready = "error";
  $("run-live").textContent = String(e);
});
