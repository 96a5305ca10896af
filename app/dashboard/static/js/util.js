// Small DOM and formatting helpers shared by the views (no state, no requests).

export const $ = (id) => document.getElementById(id);

// one column (a phone, a narrow window): the sidebar sits above the views
export const NARROW = window.matchMedia("(max-width: 1000px)");

// An element from its tag, attributes and children, never from HTML: data from the API lands
// in text nodes and attribute values, where no markup in it can run or reshape the page.
// Attributes: "class", "dataset" (an object) and any other as set by setAttribute; a null,
// undefined or false value leaves the attribute out. Children: nodes, or strings and numbers
// as text; null, undefined and false are skipped.
export function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v == null || v === false) continue;
    if (k === "class") el.className = v;
    else if (k === "dataset") Object.assign(el.dataset, v);
    else el.setAttribute(k, v === true ? "" : String(v));
  }
  el.append(...children.flat().filter((c) => c != null && c !== false)
    .map((c) => (c instanceof Node ? c : String(c))));
  return el;
}

// "P<sub>E</sub>" as nodes, for the headers and labels that print the paper's symbol
export const PE = () => ["P", h("sub", {}, "E")];

export const fmt = (x, d = 1) => (x == null ? "—" : Number(x).toFixed(d));
export const count = (n, what) => `${n} ${what}${n === 1 ? "" : "s"}`;

export function duration(s) {
  if (s < 90) return `${Math.round(s)} s`;
  if (s < 90 * 60) return `${Math.round(s / 60)} min`;
  return `${(s / 3600).toFixed(1)} h`;
}

export function debounce(fn, ms) {
  let t = null;
  return (...a) => { clearTimeout(t); t = setTimeout(() => fn(...a), ms); };
}

// ---------- form errors (the run form, a world's upload, the study form) ----------

// the run form by default; the study form passes its own ids
export function clearFormErrors(formId = "run-form", boxId = "form-error") {
  const form = $(formId);
  form.querySelectorAll(".invalid").forEach((el) => el.classList.remove("invalid"));
  form.querySelectorAll(".field-error").forEach((el) => el.remove());
  $(boxId).hidden = true;
  $(boxId).textContent = "";
}

// each error under the input its field names, or under the input of the longest prefix of
// its dotted path: "config.world.grid_size" under the config JSON, "p_e.1" under P_E
export function showFormErrors(detail, errors, formId = "run-form", boxId = "form-error") {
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
