// What the page shows, shared by the views: one object, read and written by each of them
// (and by the browser tests, through window.hierctl.state).

export const ACTIVE = new Set(["queued", "running"]);

export const state = {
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
