// The runs list (polled, rows updated in place, ticks for Compare) and the form that launches
// a run or the paper's comparison.

import { api, ApiError } from "../api.js";
import { writeHash, showView } from "../router.js";
import { ACTIVE, state } from "../state.js";
import { $, clearFormErrors, fmt, h, NARROW, showFormErrors } from "../util.js";
import { renderCompare } from "./compare.js";
import { openRun, refreshRun, renderRunHead, report } from "./run.js";
import { refreshStudies, reportStudy } from "./study.js";

export async function refreshRuns() {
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
    more.replaceChildren(h("td", { colspan: 9, class: "muted" },
      `the newest ${page.items.length} of ${page.total} runs; open an older one by its id: `,
      h("code", {}, "#run-ID"), " in the address"));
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
export function shownStatus(r) {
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
  const set = (k, shown, build) => {
    const sig = JSON.stringify(shown);
    if (cells[k].dataset.shown !== sig) { cells[k].replaceChildren(...build()); cells[k].dataset.shown = sig; }
  };
  set(2, [r.preset, r.seed, r.replan], () => [h("span", { title: `seed ${r.seed}, ${r.replan}` },
    r.preset, h("span", { class: "muted" }, ` s${r.seed}`))]);
  set(3, [r.p_e], () => [String(r.p_e)]);
  set(4, [st.cls, st.text], () => [h("span", { class: `badge ${st.cls}` }, st.text)]);
  set(5, [p.days_done, p.days_total, pct], () => [h("div", { class: "progress",
    title: `${p.days_done}/${p.days_total} days` }, h("span", { style: `width:${pct}%` }),
  h("em", {}, `${p.days_done}/${p.days_total}`))]);
  set(6, [r.failed_vehicle_days], () => [h("span", { class: r.failed_vehicle_days ? "bad" : "muted" },
    r.failed_vehicle_days ?? "—")]);
  set(7, [fmt(r.lowest_soc)], () => [fmt(r.lowest_soc)]);
  const cancellable = ACTIVE.has(r.status) && !r.cancel_requested;
  set(8, [cancellable], () => (cancellable ? [h("button", { class: "cancel" }, "cancel")] : []));
  const box = tr.querySelector("input.cmp");
  if (box.checked !== state.compare.has(r.id)) box.checked = state.compare.has(r.id);
  return tr;
}

function newRunRow(id) {
  const tr = document.createElement("tr");
  tr.className = "run-row";
  tr.dataset.runId = id;
  tr.tabIndex = 0; // keyboard: Tab reaches the rows, Enter opens, ↑/↓ move
  tr.append(h("td", {}, h("input", { type: "checkbox", class: "cmp", title: "compare",
    "aria-label": `compare run ${id}` })), h("td", {}, id), h("td"), h("td"), h("td"), h("td"),
  h("td", { class: "num" }), h("td", { class: "num" }), h("td"));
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

// the list's checkboxes after the selection changed other than by a click on them
export function syncTicks() {
  document.querySelectorAll("tr.run-row").forEach((tr) => {
    tr.querySelector("input.cmp").checked = state.compare.has(Number(tr.dataset.runId));
  });
}

export async function cancelRun(id) {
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

// the lists (runs and studies) are polled: every 1.5 s while a run is active, else every 5 s
let pollTimer = null;
export function schedulePoll() {
  clearTimeout(pollTimer);
  const busy = state.runs.some((r) => ACTIVE.has(r.status));
  pollTimer = setTimeout(async () => {
    try { await refreshRuns(); } catch (e) { report(e); }
    try { await refreshStudies(); } catch (e) { reportStudy(e); }
    schedulePoll();
  }, busy ? 1500 : 5000);
}

// ---------- launch form ----------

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

export async function loadPresets() {
  const presets = await api("/presets");
  for (const id of ["f-preset", "sf-preset"]) {
    $(id).replaceChildren(...presets.map((p) => new Option(
      `${p.name} (${p.config.world.n_customers} customers, ${p.config.days} days)`, p.name)));
    if (presets.some((p) => p.name === "paper")) $(id).value = "paper";
  }
}

// the launch form's own listeners (the world file's upload: views/worlds.js)
export function wire() {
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
}
