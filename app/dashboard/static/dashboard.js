// hierctl dashboard: one page over the REST API (/api/v1), as ES modules with no build step
// (plotly.js from the plotly Python package). This entry wires the views and opens what the
// address names; the modules under js/:
//   api.js: the one API client      plot.js: the one plotting helper (plotly)
//   router.js: views and address    state.js: what the page shows   util.js: DOM, formats
//   views/runs.js: runs list, launch form    views/run.js: one run    views/compare.js
//   views/study.js: studies    views/worlds.js: uploaded worlds

import { dayStep } from "./js/plot.js";
import { parseHash, showView, writeHash } from "./js/router.js";
import { state } from "./js/state.js";
import { $ } from "./js/util.js";
import * as compare from "./js/views/compare.js";
import * as run from "./js/views/run.js";
import * as runs from "./js/views/runs.js";
import * as study from "./js/views/study.js";
import * as worlds from "./js/views/worlds.js";

const { comparedRuns, renderCompare } = compare;
const { openRun, report } = run;
const { loadPresets, refreshRuns, schedulePoll, syncTicks } = runs;
const { openStudy, refreshStudies, refreshStudy, renderStudy, reportStudy } = study;

async function main() {
  runs.wire();
  worlds.wire();
  document.querySelectorAll(".tab").forEach((b) => b.addEventListener("click", () => {
    // a page opened on a study has no run open yet: the Run tab opens the newest one
    if (b.dataset.view === "run" && state.runId == null && state.runs.length) {
      openRun(state.runs[0].id).catch(report);
      return;
    }
    showView(b.dataset.view).catch(reportStudy);
  }));
  study.wire();
  run.wire();
  compare.wire();
  await loadPresets();
  await worlds.loadWorlds();
  const linked = parseHash();
  if (linked.compare) state.compare = new Set(linked.compare); // ticked as the list is drawn
  const listed = await refreshRuns();
  await refreshStudies();
  schedulePoll();
  await comparedRuns(); // drops the deleted ones
  if (linked.study) {
    // "#study-ID": the study view (a run is opened when asked for: the Run tab, a row's link)
    if (linked.run) await openRun(linked.run);
    await openStudy(linked.study);
  } else {
    // the linked run, even if older than the listed newest ones (openRun fetches it by id)
    const pick = linked.run || (listed[0] && listed[0].id);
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

// what the browser tests (and a console) drive the page with
window.hierctl = { state, openRun, refreshRuns, renderCompare, showView, openStudy, refreshStudies, dayStep,
  refreshStudy, renderStudy };
main().catch((e) => {
  console.error(e);
  document.body.dataset.ready = "error";
  $("run-live").textContent = String(e);
});
