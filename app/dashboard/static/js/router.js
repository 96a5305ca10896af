// The views and the address: which view shows (Run, Compare, Study), and the location hash
// that a reload or a shared link reads back.

import { state } from "./state.js";
import { $ } from "./util.js";
import { renderCompare } from "./views/compare.js";
import { report } from "./views/run.js";
import { refreshStudy, stopStudyPoll } from "./views/study.js";

// The location hash holds what a reload or a shared link must show again: "#run-3" opens
// run 3 (the links of old pages are just that), "&compare=1,4" ticks runs 1 and 4,
// "&view=compare" opens Compare on them, e.g. "#run-3&compare=1,4&view=compare";
// "#study-2" opens the study view on study 2 (the ticks may follow it: "#study-2&compare=1,4").
export function parseHash(hash = location.hash) {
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
export function writeHash() {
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

// the study view: a promise of the open study's refresh (it polls while the study runs)
export function showView(name) {
  document.querySelectorAll(".tab").forEach((b) => b.classList.toggle("active", b.dataset.view === name));
  $("view-run").hidden = name !== "run";
  $("view-compare").hidden = name !== "compare";
  $("view-study").hidden = name !== "study";
  writeHash();
  if (name === "compare") renderCompare().catch(report);
  else window.dispatchEvent(new Event("resize"));
  if (name === "study") return refreshStudy();
  stopStudyPoll(); // a hidden study is not polled; showing it again refreshes it
  return Promise.resolve();
}
