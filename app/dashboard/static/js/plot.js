// The one plotting helper: plotly.js (loaded async by index.html from the plotly Python
// package), the page's common layout and axes, and draw(), which marks each chart div with
// data-rendered="<key>" once it shows its data, so tests (and people) can tell a stale chart
// from a fresh one.

import { $ } from "./util.js";

export const COLORS = ["#2563eb", "#dc2626", "#16a34a", "#9333ea", "#ea580c", "#0891b2", "#db2777",
  "#65a30d", "#475569", "#ca8a04"];
export const FAIL = "#b91c1c";
const PLOT_CONFIG = { responsive: true, displaylogo: false };
// plotly.js loads async (4.8 MB): the page paints first, each chart draws once it is there
const plotlyReady = new Promise((resolve, reject) => {
  if (window.Plotly) { resolve(window.Plotly); return; }
  const tag = document.getElementById("plotly-js");
  tag.addEventListener("load", () => resolve(window.Plotly));
  tag.addEventListener("error", () => reject(new Error("plotly.js did not load")));
});

export function axis(title, extra = {}) {
  return { title: { text: title }, gridcolor: "#eef1f5", zeroline: false, linecolor: "#cbd5e1",
    ticks: "outside", tickcolor: "#cbd5e1", automargin: true, ...extra };
}

// count axes: whole numbers only (plotly would tick 0.2, 0.4 … on a range of all zeros)
export function countAxis(title, values) {
  const top = Math.max(0, ...values.filter((x) => x != null));
  return axis(title, { rangemode: "tozero", ...(top <= 10 ? { dtick: 1 } : {}),
    ...(top === 0 ? { range: [0, 1] } : {}) });
}

// Legends above the plot, in rows (a right-hand legend took half of a laptop-width chart and
// all of a phone's); plotly grows the top margin to fit them.
const LEGEND = { orientation: "h", x: 0, xanchor: "left", y: 1.02, yanchor: "bottom",
  font: { size: 11 } };

export function layout(extra = {}) {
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

export async function draw(id, traces, lay, key) {
  const el = $(id);
  await plotlyReady;
  await Plotly.react(el, traces, lay, PLOT_CONFIG);
  el.dataset.rendered = key;
}

// Day axes: upright labels, thinned to 1, 2, 5, 10 … days so that they never overlap at the
// chart's width (20 days on a laptop-width chart printed overlapping rotated labels).
const DAY_STEPS = [1, 2, 5, 10, 20, 50, 100, 200, 500, 1000];
export function dayStep(n, width) {
  const room = Math.max(80, width - 80); // the plot area: the chart less the y axis
  return DAY_STEPS.find((s) => Math.ceil(n / s) * 36 <= room) || Math.ceil((36 * n) / room);
}
export function dayAxis(n, id, extra = {}) {
  const el = $(id);
  const width = el && el.clientWidth ? el.clientWidth : 600;
  return axis("day", { tickmode: "linear", tick0: 1, dtick: dayStep(Math.max(1, n), width),
    tickangle: 0, ...extra });
}

// a chart's subtitle, in HTML over the chart (an annotation there would collide with the legend)
export function note(id, text) {
  const el = $(`${id}-note`);
  if (el) el.textContent = text;
}

export function placeholder(id, text, key) {
  return draw(id, [], layout({
    xaxis: { visible: false }, yaxis: { visible: false },
    annotations: [{ text, showarrow: false, xref: "paper", yref: "paper", x: 0.5, y: 0.5,
      font: { color: "#6b7488", size: 13 } }],
  }), key);
}

export function dayBand(day) {
  if (day == null) return [];
  return [{ type: "rect", xref: "x", yref: "paper", x0: day - 0.5, x1: day + 0.5, y0: 0, y1: 1,
    fillcolor: "#fde68a", opacity: 0.35, line: { width: 0 }, layer: "below" }];
}

// viridis-like ramp for "over the days" colouring
export const RAMP = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
export function ramp(f) {
  // NaN when the days and the edges were read on either side of a day's commit
  const x = (Number.isFinite(f) ? Math.min(1, Math.max(0, f)) : 1) * (RAMP.length - 1);
  const k = Math.min(RAMP.length - 2, Math.floor(x));
  const u = x - k;
  const c = RAMP[k].map((a, n) => Math.round(a + (RAMP[k + 1][n] - a) * u));
  return `rgb(${c.join(",")})`;
}

// SOC axes: a flat series (a planned minimum of exactly 0 ± 1e-14) must not zoom to femto-%
export function socAxis(title, values) {
  const v = values.filter((x) => x != null);
  if (!v.length) return axis(title);
  let lo = Math.min(...v);
  let hi = Math.max(...v);
  if (hi - lo < 10) { const m = (hi + lo) / 2; lo = m - 5; hi = m + 5; }
  const pad = 0.08 * (hi - lo);
  return axis(title, { range: [lo - pad, hi + pad] });
}

export const rgba = (rgb, a) => rgb.replace("rgb(", "rgba(").replace(")", `,${a})`);

// independent panels in a grid, row 0 on top: plotly axis ids and domains; gaps in pixels
export function panels(rows, cols, width, height, gapX = 56, gapY = 64) {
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
export function freshGrid(el, grid) {
  if (el.dataset.grid === grid) return;
  if (el.dataset.grid !== undefined || el.data) Plotly.purge(el);
  el.dataset.grid = grid;
}

export function panelTitle(p, text) {
  return { text, showarrow: false, xref: "paper", yref: "paper", x: (p.xdom[0] + p.xdom[1]) / 2,
    y: p.ydom[1], xanchor: "center", yanchor: "bottom", font: { size: 12, color: "#374151" } };
}
