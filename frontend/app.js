// NacreLab dashboard: hash router, login, and the pages (submit, jobs, job, studies, study).
// Plain ES modules, no build step. The API is the source of truth; the page polls it.

import { api, ApiError, captureToken, download, getToken, setToken } from "./api.js";
import {
  ANALYTIC_ROWS, FIELD_BY_PATH, FIELDS, PRESETS, REGIME_TEXT, SUMMARY_ROWS, SWEEPABLE, defaultSpec, fmtNum,
  getPath, rangeText, refreshFromSchema, setPath, specForApi, toDisplay, toSI,
} from "./fields.js";
import { downloadPng, draw, load } from "./plots.js";
import { badge, clear, fill, fmtDuration, fmtTime, h } from "./dom.js";
import { liveText, progressBar } from "./progress.js";
import { queueLine } from "./queue.js";
import { compareHref, pageCompare } from "./compare.js";
import { cellFigure, cellView, drawCell } from "./cell.js";

// Plot names of the API's plot endpoints (backend/plots.py: JOB_PLOTS, STUDY_PLOTS).
export const JOB_PLOTS = { stress: "stress_strain", broken: "broken_bonds", map: "broken_bonds_map" };
export const STUDY_PLOT = "sweep";
export const REGIME_MAP = "regime_map"; // used when the API lists it; else drawn here from the aggregate
const POLL_MS = 1500;
const LIVE_MS = 3000; // the curve so far is fetched at most every 3 s (a report comes about every second)
const TERMINAL = new Set(["succeeded", "failed", "cancelled"]);
const STATUSES = ["queued", "running", "succeeded", "failed", "cancelled"];

const app = document.getElementById("app");
let me = null; // {name, is_admin} when known
let openapi = null; // the API's OpenAPI description: ranges of the form, optional endpoints
let cleanup = null; // the current page's teardown (stops its polling)
let draft = null; // the submit form's state, kept across navigation

function ownerOf(x) {
  return x.owner_name ?? (typeof x.owner === "object" && x.owner ? x.owner.name : x.owner) ?? "–";
}

/** A poller that stops with the page; `fn` returns false to stop early. */
function poller(fn, ms = POLL_MS) {
  let timer = null;
  let stopped = false;
  const tick = async () => {
    if (stopped) return;
    let again = true;
    try {
      again = (await fn()) !== false;
    } catch (err) {
      if (err instanceof ApiError && err.status === 401) again = false;
      else console.warn("poll failed:", err.message || err);
    }
    if (!stopped && again) timer = setTimeout(tick, document.hidden ? ms * 4 : ms);
  };
  tick();
  return () => { stopped = true; clearTimeout(timer); };
}

function errorPanel(err) {
  return h("div", { class: "panel" }, h("h1", { text: err.status === 404 ? "Not found" : "Something went wrong" }),
    h("p", { class: "error-box", text: err.message || String(err) }), h("a", { href: "#/jobs", text: "Back to the jobs" }));
}

// ---- login ------------------------------------------------------------------------------------

function showLogin(message, isError = true) {
  stopPage();
  document.getElementById("nav").hidden = true;
  document.getElementById("who").hidden = true;
  const input = h("input", { id: "token-input", type: "password", placeholder: "nl_…", autocomplete: "off",
    "aria-label": "Access token" });
  const form = h("form", { onsubmit: async (e) => {
    e.preventDefault();
    setToken(input.value.trim());
    await start();
  } }, input, h("button", { type: "submit", id: "token-submit", text: "Sign in" }));
  fill(app, h("div", { class: "panel login", id: "login" },
    h("h1", { text: "Sign in to NacreLab" }),
    h("p", { class: "muted" }, "Paste the access token that ", h("code", { text: "nacrelab serve" }),
      " printed (the link it prints signs you in directly), or one from ", h("code", { text: "nacrelab user add NAME" }), "."),
    message ? h("p", { class: isError ? "form-error" : "notice", id: isError ? "login-error" : "login-note",
      role: isError ? "alert" : "status", text: message }) : null,
    form));
  input.focus();
}

/** Whether the API documents a path (optional endpoints are used only when they exist, so the page
 * never asks for something that is not there). */
function hasPath(path) {
  return Boolean(openapi?.paths?.[path]);
}

/** Names accepted by a plot endpoint, from the enum of its {name} parameter. */
function plotNames(path) {
  const op = openapi?.paths?.[path]?.get;
  const p = (op?.parameters || []).find((x) => x.name === "name");
  const sch = p?.schema || {};
  return sch.enum || (sch.const ? [sch.const] : []) || [];
}

async function whoAmI() {
  for (const path of ["me", "users/me"]) {
    if (hasPath(`/api/v1/${path}`)) return api(path);
  }
  await api("jobs?limit=1"); // no "me" endpoint: the token still has to work (401 otherwise)
  return { name: "signed in" };
}

function signOut() {
  setToken(null);
  me = null;
  draft = null;
  location.hash = "#/jobs";
  showLogin("Signed out: the token is no longer kept in this browser.", false);
}

// ---- router -----------------------------------------------------------------------------------

function stopPage() {
  if (cleanup) cleanup();
  cleanup = null;
}

function route() {
  if (!me) return;
  stopPage();
  const hash = location.hash.replace(/^#\/?/, "");
  const [path, query] = hash.split("?");
  const params = new URLSearchParams(query || "");
  const parts = path.split("/").filter(Boolean);
  const section = parts[0] || "jobs";
  for (const a of document.querySelectorAll("#nav a")) a.classList.toggle("active", a.dataset.nav === section);
  window.scrollTo(0, 0);
  clear(app);
  try {
    if (section === "submit") cleanup = pageSubmit(params);
    else if (section === "compare") cleanup = pageCompare(app, (params.get("ids") || "").split(",").filter(Boolean), { errorPanel });
    else if (section === "jobs" && parts[1]) cleanup = pageJob(decodeURIComponent(parts[1]));
    else if (section === "studies" && parts[1]) cleanup = pageStudy(decodeURIComponent(parts[1]), params);
    else if (section === "studies") cleanup = pageStudies();
    else cleanup = pageJobs(params);
  } catch (err) {
    console.error(err);
    app.append(errorPanel(err));
  }
}

async function start() {
  if (!openapi) {
    try {
      openapi = await api("/openapi.json");
      refreshFromSchema(openapi);
    } catch { /* the fallback ranges of fields.js stay */ }
  }
  if (!getToken()) return showLogin();
  try {
    me = await whoAmI();
  } catch (err) {
    me = null;
    if (err.status === 401) {
      setToken(null);
      return showLogin("That token was not accepted. Check it, or ask for a new one with nacrelab user add.");
    }
    return showLogin(`The service did not answer: ${err.message}`);
  }
  document.getElementById("nav").hidden = false;
  document.getElementById("who").hidden = false;
  document.getElementById("user-name").textContent = (me.name || "") + (me.is_admin && me.name !== "admin" ? " (admin)" : "");
  route();
}

window.addEventListener("hashchange", route);
window.addEventListener("nacrelab:unauthorized", () => {
  if (me) {
    me = null;
    setToken(null);
    showLogin("Your session ended (the token is no longer accepted).");
  }
});
document.getElementById("sign-out").addEventListener("click", signOut);
captureToken();
start();

// ---- submit page --------------------------------------------------------------------------------

function newDraft() {
  return { spec: defaultSpec(), mode: "job", sweep: [], seeds: "1" };
}

/** Parse "50, 200, 800" or "50:4000:8" (linear) or "50:4000:8 log" into numbers (display units). */
export function parseValues(text) {
  const t = (text || "").trim();
  if (!t) return [];
  const m = t.match(/^(-?[\d.eE+-]+)\s*:\s*(-?[\d.eE+-]+)\s*:\s*(\d+)\s*(log)?$/i);
  if (m) {
    const [a, b, n] = [Number(m[1]), Number(m[2]), Number(m[3])];
    if (!Number.isFinite(a) || !Number.isFinite(b) || n < 1 || n > 1000) return null;
    if (n === 1) return [a];
    const out = [];
    for (let i = 0; i < n; i++) {
      const s = i / (n - 1);
      out.push(m[4] ? (a <= 0 || b <= 0 ? NaN : a * (b / a) ** s) : a + (b - a) * s);
    }
    return out.some(Number.isNaN) ? null : out.map((v) => Number(v.toPrecision(6)));
  }
  const vals = t.split(/[\s,;]+/).filter(Boolean).map(Number);
  return vals.some((v) => !Number.isFinite(v)) ? null : vals;
}

function pageSubmit(params) {
  if (!draft) draft = newDraft();
  const from = params.get("from");
  const presetId = params.get("preset");
  const root = h("div", { id: "page-submit" });
  app.append(root);
  const errorsBox = h("div", { id: "form-errors" });
  const form = h("form", { id: "spec-form", novalidate: true, autocomplete: "off" });
  const builder = h("div", { id: "study-builder" });
  const submitBtn = h("button", { type: "submit", id: "submit-button", form: "spec-form", text: "Submit" });
  const countEl = h("div", { class: "job-count", id: "job-count" });
  const status = h("p", { class: "small muted", id: "submit-status" });

  root.append(
    h("div", { class: "page-head" }, h("h1", { class: "grow", text: "New simulation" }),
      h("span", { class: "muted small", text: "Units: GPa for moduli, MPa for strengths; sent to the API in SI." })),
    h("div", { class: "panel" }, h("h2", { text: "Start from a preset" }),
      h("div", { class: "presets", id: "presets" }, PRESETS.map((p) => h("button", {
        type: "button", class: "preset", id: `preset-${p.id}`, title: p.note || p.text, onclick: () => applyPreset(p),
      }, h("span", { class: "tag", text: p.kind }), h("strong", { text: p.title }), h("span", { text: p.text }))))),
    h("div", { class: "submit-layout" },
      h("div", { class: "panel" }, errorsBox, form),
      h("div", { class: "panel sticky" }, h("div", { class: "mode", role: "tablist" },
        h("button", { type: "button", id: "mode-job", onclick: () => setMode("job"), text: "Single job" }),
        h("button", { type: "button", id: "mode-study", onclick: () => setMode("study"), text: "Study (sweep)" })),
      builder, countEl, h("div", { class: "submit-bar" }, submitBtn,
        h("button", { type: "button", class: "secondary", onclick: () => { draft = newDraft(); renderAll(); },
          text: "Reset to defaults" })), status)));

  const inputs = {}; // path -> {row, input, error}

  function fieldRow(f) {
    const id = `f-${f.path.replace(/\./g, "-")}`;
    const v = getPath(draft.spec, f.path);
    let input;
    if (f.kind === "select") {
      input = h("select", { id, name: f.path }, f.options.map(([val, text]) => h("option", { value: val, text })));
      input.value = v ?? f.def;
    } else if (f.kind === "directions") {
      const set = new Set(v || []);
      input = h("div", { class: "checks", id }, ["axial", "transverse"].map((d) => h("label", {},
        h("input", { type: "checkbox", name: `${f.path}.${d}`, value: d, checked: set.has(d) }), ` ${d}`)));
    } else if (f.kind === "triple") {
      input = h("input", { id, name: f.path, type: "text", value: (v || f.def).join(", ") });
    } else if (f.kind === "text") {
      input = h("input", { id, name: f.path, type: "text", value: v ?? "" });
    } else {
      input = h("input", { id, name: f.path, type: "text", inputmode: "decimal", value: toDisplay(f, v),
        placeholder: f.placeholder || "" });
    }
    const error = h("small", { class: "error", id: `${id}-error`, role: "alert" });
    error.hidden = true;
    const row = h("div", { class: "field", dataset: { path: f.path } },
      h("label", { for: id, text: f.label }),
      h("div", { class: "input" }, input, f.unit ? h("span", { class: "unit", text: f.unit }) : null),
      h("small", { class: "range", text: `allowed ${rangeText(f)}${f.help ? " · " + f.help : ""}` }),
      error);
    const onChange = () => {
      readForm();
      row.classList.remove("invalid");
      error.hidden = true;
      if (f.path === "geometry.type") renderForm();
      renderBuilder();
    };
    input.addEventListener("change", onChange);
    input.addEventListener("input", () => { row.classList.remove("invalid"); error.hidden = true; showDerived(); });
    inputs[f.path] = { row, input, error, f };
    return row;
  }

  function renderForm() {
    clear(form);
    for (const k of Object.keys(inputs)) delete inputs[k];
    const geo = getPath(draft.spec, "geometry.type") || "brick_and_mortar";
    const groups = new Map();
    for (const f of FIELDS) {
      if (f.only && f.only !== geo) continue;
      const key = f.advanced ? `${f.group}:adv` : f.group;
      if (!groups.has(f.group)) groups.set(f.group, { main: [], adv: [] });
      groups.get(f.group)[key.endsWith(":adv") ? "adv" : "main"].push(f);
    }
    for (const [group, { main, adv }] of groups) {
      const fs = h("fieldset", {}, h("legend", { text: group }), h("div", { class: "fields" }, main.map(fieldRow)));
      if (adv.length) {
        fs.append(h("details", { class: "advanced" }, h("summary", { text: `More ${group.toLowerCase()} controls` }),
          h("div", { class: "fields" }, adv.map(fieldRow))));
      }
      if (group === "Interface" || group === "Geometry") fs.append(h("p", { class: "derived small", dataset: { group } }));
      form.append(fs);
    }
    markSwept();
    showDerived();
  }

  /** The dimensionless groups the paper plots against (Figs 8, 11, 15), from the values typed. */
  function showDerived() {
    const num = (p) => {
      const r = inputs[p];
      if (!r) return NaN;
      const t = r.input.value.trim();
      return t === "" ? NaN : Number(t) * (r.f.scale || 1);
    };
    const ratio = (a, b) => (Number.isFinite(a / b) ? fmtNum(a / b, 3) : "–");
    for (const el of form.querySelectorAll(".derived")) {
      el.textContent = el.dataset.group === "Geometry"
        ? `ρ0 = kρ = ${ratio(num("geometry.overlap_ratio") * num("geometry.aspect_ratio"), 1)}`
        : `E_i/E_t = ${ratio(num("interface.young_modulus"), num("tablet.young_modulus"))} · Σ_i/Σ_t = ${
          ratio(num("interface.strength"), num("tablet.strength"))} · Σ_i/E_i = ${
          ratio(num("interface.strength"), num("interface.young_modulus"))}`;
    }
  }

  function readForm() {
    const spec = draft.spec;
    for (const [path, { input, f }] of Object.entries(inputs)) {
      if (f.kind === "directions") {
        setPath(spec, path, [...input.querySelectorAll("input:checked")].map((x) => x.value));
      } else if (f.kind === "select" || f.kind === "text") {
        setPath(spec, path, input.value);
      } else if (f.kind === "triple") {
        const vals = input.value.split(/[\s,;]+/).filter(Boolean).map(Number);
        setPath(spec, path, vals.every(Number.isFinite) ? vals : input.value);
      } else {
        const t = input.value.trim();
        if (t === "") setPath(spec, path, f.nullable ? null : undefined);
        else if (Number.isFinite(Number(t))) setPath(spec, path, toSI(f, t));
        else setPath(spec, path, t); // let the API say what is wrong with it
      }
    }
  }

  /** The spec to send: only the fields of the chosen geometry, empty fields left to the defaults. */
  function specToSend() {
    readForm();
    return specForApi(draft.spec);
  }

  function sweepSI() {
    const sweep = {};
    let bad = false;
    for (const row of draft.sweep) {
      const f = FIELD_BY_PATH[row.path];
      const vals = parseValues(row.text);
      if (!f || !vals || vals.length === 0) { bad = true; continue; }
      sweep[row.path] = vals.map((v) => toSI(f, v));
    }
    const seeds = parseValues(draft.seeds);
    if (!seeds || seeds.length === 0 || seeds.some((s) => !Number.isInteger(s))) bad = true;
    else sweep["discretization.seed"] = seeds;
    return { sweep, bad };
  }

  function markSwept() {
    const swept = new Set(draft.mode === "study" ? draft.sweep.map((r) => r.path) : []);
    if (draft.mode === "study") swept.add("discretization.seed");
    for (const [path, { row, input }] of Object.entries(inputs)) {
      const on = swept.has(path);
      row.classList.toggle("swept", on);
      if (input.tagName === "INPUT") input.readOnly = on;
      let note = row.querySelector(".swept-note");
      if (on && !note) row.append(h("small", { class: "swept-note", text: "swept by the study builder" }));
      if (!on && note) note.remove();
    }
  }

  function renderBuilder() {
    clear(builder);
    document.getElementById("mode-job").classList.toggle("on", draft.mode === "job");
    document.getElementById("mode-study").classList.toggle("on", draft.mode === "study");
    if (draft.mode === "job") {
      builder.append(h("p", { class: "muted small", text: "One simulation with the values on the left. Switch to "
        + "Study to sweep parameters over lists of values and seeds." }));
      countEl.textContent = "";
      countEl.append("Will submit ", h("strong", { text: "1" }), " job");
      submitBtn.textContent = "Submit job";
      submitBtn.disabled = false;
      markSwept();
      return;
    }
    const geo = getPath(draft.spec, "geometry.type");
    const choices = SWEEPABLE.filter((f) => !f.only || f.only === geo);
    builder.append(h("h2", { text: "Parameters to sweep" }));
    draft.sweep.forEach((row, i) => {
      const f = FIELD_BY_PATH[row.path];
      const vals = parseValues(row.text);
      const sel = h("select", { "aria-label": "swept parameter", class: "sweep-param", onchange: (e) => {
        row.path = e.target.value; row.text = ""; renderBuilder();
      } }, choices.map((c) => h("option", { value: c.path, text: `${c.label}${c.unit ? " [" + c.unit + "]" : ""}` })));
      sel.value = row.path;
      const text = h("input", { type: "text", class: "sweep-values", value: row.text,
        placeholder: "e.g. 50, 200, 800  or  50:4000:8 log", "aria-label": `values of ${f?.label}` });
      const preview = h("div", { class: "preview" });
      const showPreview = () => {
        const v = parseValues(row.text);
        preview.className = v ? "preview" : "preview bad";
        preview.textContent = v === null ? "cannot read these values" : v.length === 0 ? "enter values"
          : `${v.length} value${v.length > 1 ? "s" : ""}: ${v.map((x) => fmtNum(x, 4)).join(", ")}${f?.unit ? " " + f.unit : ""}`
            + (row.path === "geometry.overlap_ratio" ? `  · ρ0 = kρ: ${v.map((x) => fmtNum(x * (getPath(draft.spec,
              "geometry.aspect_ratio") || 0), 3)).join(", ")}` : "") + `  · allowed ${rangeText(f)}`;
      };
      text.addEventListener("input", () => { row.text = text.value; showPreview(); updateCount(); });
      showPreview();
      builder.append(h("div", { class: "sweep-row", dataset: { index: String(i) } },
        h("div", { class: "top" }, sel, h("button", { type: "button", class: "small secondary", title: "remove",
          "aria-label": "remove this parameter", onclick: () => { draft.sweep.splice(i, 1); renderBuilder(); }, text: "✕" })),
        text, preview));
    });
    const unused = choices.filter((c) => !draft.sweep.some((r) => r.path === c.path));
    builder.append(h("button", { type: "button", class: "secondary small", id: "add-sweep", disabled: unused.length === 0,
      onclick: () => { draft.sweep.push({ path: unused[0].path, text: "" }); renderBuilder(); },
      text: "+ Add a parameter" }));
    const seeds = h("input", { type: "text", id: "seeds", value: draft.seeds, "aria-label": "seeds",
      placeholder: "1, 2, 3  or  1:5:5" });
    seeds.addEventListener("input", () => { draft.seeds = seeds.value; updateCount(); });
    builder.append(h("h3", { text: "Seeds (packings per point)" }), seeds,
      h("div", { class: "small muted", text: "Results are averaged over seeds (mean ± standard deviation)." }));
    markSwept();
    updateCount();
  }

  function updateCount() {
    if (draft.mode !== "study") return;
    const parts = [];
    let n = 1;
    for (const row of draft.sweep) {
      const v = parseValues(row.text);
      const k = v ? v.length : 0;
      n *= k;
      parts.push(`${k} ${FIELD_BY_PATH[row.path]?.sym || FIELD_BY_PATH[row.path]?.label || row.path}`);
    }
    const s = parseValues(draft.seeds);
    const ns = s ? s.length : 0;
    n *= ns;
    parts.push(`${ns} seed${ns === 1 ? "" : "s"}`);
    fill(countEl, "Will submit ", h("strong", { id: "job-count-n", text: String(n) }),
      ` job${n === 1 ? "" : "s"}`, h("div", { class: "small muted", text: parts.join(" × ") }));
    const { bad } = sweepSI();
    submitBtn.textContent = `Submit study (${n} job${n === 1 ? "" : "s"})`;
    submitBtn.disabled = bad || n === 0;
  }

  function setMode(mode) {
    readForm();
    draft.mode = mode;
    renderBuilder();
  }

  function applyPreset(p) {
    draft = newDraft();
    for (const [path, v] of Object.entries(p.values)) setPath(draft.spec, path, structuredClone(v));
    if (p.kind === "study") {
      draft.mode = "study";
      draft.sweep = Object.entries(p.sweep).map(([path, vals]) => ({
        path, text: vals.map((v) => toDisplay(FIELD_BY_PATH[path], v)).join(", "),
      }));
      draft.seeds = p.seeds.join(", ");
    }
    renderAll();
    status.textContent = `Preset loaded: ${p.title}.${p.note ? " " + p.note : ""}`;
  }

  function renderAll() {
    clear(errorsBox);
    renderForm();
    renderBuilder();
  }

  function showErrors(err) {
    clear(errorsBox);
    const loose = [];
    for (const item of err.items.length ? err.items : [{ field: "", msg: err.message }]) {
      const field = String(item.field || "");
      // the longest form path that the error's field ends with (studies may prefix "spec." or a point)
      const match = Object.keys(inputs).filter((p) => field === p || field.endsWith(`.${p}`) || field.startsWith(`${p}.`))
        .sort((a, b) => b.length - a.length)[0];
      const text = item.msg || item.message || String(item);
      if (match) {
        const { row, error } = inputs[match];
        row.classList.add("invalid");
        error.hidden = false;
        error.textContent = error.textContent && row.dataset.errShown === "1" ? `${error.textContent} · ${text}` : text;
        row.dataset.errShown = "1";
      } else {
        loose.push(field ? `${field}: ${text}` : text);
      }
    }
    for (const { row } of Object.values(inputs)) delete row.dataset.errShown;
    if (loose.length) {
      errorsBox.append(h("div", { class: "form-error", role: "alert" }, h("strong", { text: "The API refused this:" }),
        h("ul", {}, loose.map((t) => h("li", { text: t })))));
    }
    const first = form.querySelector(".field.invalid");
    (first || errorsBox).scrollIntoView({ block: "center" });
  }

  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    for (const { row, error } of Object.values(inputs)) { row.classList.remove("invalid"); error.hidden = true; error.textContent = ""; }
    clear(errorsBox);
    const spec = specToSend();
    submitBtn.disabled = true;
    status.textContent = "Submitting…";
    try {
      if (draft.mode === "study") {
        const { sweep } = sweepSI();
        const res = await api("studies", { method: "POST", body: { ...spec, sweep } });
        status.textContent = "";
        location.hash = `#/studies/${encodeURIComponent(res.id)}`;
      } else {
        const res = await api("jobs", { method: "POST", body: spec });
        status.textContent = "";
        location.hash = `#/jobs/${encodeURIComponent(res.id)}`;
      }
    } catch (err) {
      status.textContent = err.status === 422 || err.status === 413 ? "Not submitted: see the fields marked in red." : "";
      showErrors(err);
    } finally {
      submitBtn.disabled = false;
      if (draft.mode === "study") updateCount();
    }
  });

  renderAll();
  if (presetId) {
    const p = PRESETS.find((x) => x.id === presetId);
    if (p) applyPreset(p);
  }
  if (from) {
    api(`jobs/${encodeURIComponent(from)}`).then((job) => {
      draft = newDraft();
      for (const f of FIELDS) {
        const v = getPath(job.spec, f.path);
        if (v !== undefined) setPath(draft.spec, f.path, v);
      }
      renderAll();
      status.textContent = `Loaded the spec of job ${from}: change what you need and submit.`;
    }).catch((err) => { status.textContent = `Could not load job ${from}: ${err.message}`; });
  }
  return () => { readForm(); };
}

// ---- jobs page ----------------------------------------------------------------------------------

function pageJobs(params) {
  const state = { status: params.get("status") || "", q: params.get("q") || "", offset: 0,
    limit: Math.max(1, Math.min(1000, Number(params.get("limit")) || 20)) };
  const sizeSel = h("select", { id: "page-size", "aria-label": "jobs per page", onchange: (e) => {
    state.limit = Number(e.target.value); state.offset = 0; refresh();
  } }, [...new Set([10, 20, 50, 100, state.limit])].sort((x, y) => x - y).map((n) => h("option", { value: String(n), text: `${n} per page` })));
  sizeSel.value = String(state.limit);
  const tbody = h("tbody", { id: "jobs-body" });
  const pagerText = h("span", { id: "pager-text", class: "small muted" });
  const prev = h("button", { type: "button", class: "secondary small", id: "prev-page", text: "‹ Prev",
    onclick: () => { state.offset = Math.max(0, state.offset - state.limit); refresh(); } });
  const next = h("button", { type: "button", class: "secondary small", id: "next-page", text: "Next ›",
    onclick: () => { state.offset += state.limit; refresh(); } });
  const statusSel = h("select", { id: "filter-status", "aria-label": "status filter", onchange: (e) => {
    state.status = e.target.value; state.offset = 0; refresh();
  } }, h("option", { value: "", text: "all statuses" }), STATUSES.map((s) => h("option", { value: s, text: s })));
  statusSel.value = state.status;
  const search = h("input", { type: "search", id: "filter-name", placeholder: "filter by name", value: state.q,
    "aria-label": "filter by name" });
  let typing = null;
  search.addEventListener("input", () => {
    clearTimeout(typing);
    typing = setTimeout(() => { state.q = search.value.trim(); state.offset = 0; refresh(); }, 250);
  });
  const note = h("p", { class: "small muted", id: "jobs-note" });

  // compare: finished jobs ticked here (kept across pages and polls), opened as #/compare?ids=...
  const picked = new Set();
  const compareBtn = h("button", { type: "button", class: "secondary small", id: "compare-selected", disabled: true,
    onclick: () => { location.hash = compareHref([...picked]); }, text: "Compare" });
  const onPick = (jobId, on) => {
    if (on) picked.add(jobId); else picked.delete(jobId);
    compareBtn.disabled = picked.size < 2;
    compareBtn.textContent = picked.size ? `Compare ${picked.size}` : "Compare";
  };
  const queue = hasPath("/api/v1/queue") ? queueLine() : null;
  app.append(h("div", { id: "page-jobs" },
    h("div", { class: "page-head" }, h("h1", { class: "grow", text: "Jobs" }),
      h("a", { class: "button", href: "#/submit", text: "New simulation" })),
    queue ? h("div", { class: "panel slim" }, queue.el) : null,
    h("div", { class: "panel" },
      h("div", { class: "toolbar" }, statusSel, search, compareBtn,
        h("span", { class: "small muted", text: "updates live · tick finished jobs to compare them" })),
      h("div", { class: "table-wrap" }, h("table", { class: "cards", id: "jobs-table" },
        h("thead", {}, h("tr", {}, ["Name", "Status", "Progress", "Owner", "Created", "Wall time", "", "Compare"].map((t, i) =>
          h("th", { class: i === 5 ? "num" : null, text: t })))), tbody)),
      h("div", { class: "pager" }, note, sizeSel, pagerText, prev, next))));

  let last = "";
  async function refresh() {
    const q = new URLSearchParams({ limit: String(state.limit), offset: String(state.offset) });
    if (state.status) q.set("status", state.status);
    if (state.q) q.set("name", state.q);
    const res = await api(`jobs?${q}`);
    const rows = res.data ?? res.jobs ?? res.items ?? (Array.isArray(res) ? res : []);
    const count = res.count ?? res.total ?? rows.length;
    const key = JSON.stringify([rows, count]);
    if (key === last) return true;
    last = key;
    if (rows.length === 0) {
      fill(tbody, h("tr", {}, h("td", { colspan: "8", class: "muted", text: state.status || state.q
        ? "No job matches the filter." : "No jobs yet: start one from New simulation." })));
    } else {
      patchRows(tbody, rows.map((job) => jobRow(job, refresh, picked, onPick)));
    }
    const end = Math.min(state.offset + rows.length, count);
    pagerText.textContent = count ? `${state.offset + 1}–${end} of ${count}` : "";
    prev.disabled = state.offset === 0;
    next.disabled = end >= count;
    return true;
  }
  const stop = poller(refresh);
  return () => { stop(); clearTimeout(typing); if (queue) queue.stop(); };
}

/**
 * Bring the rows of tbody to `fresh` (rows with data-id) without replacing what did not change.
 * A row whose job changed gets its cells swapped, except a cell marked `data-keep` that is still
 * marked so: the Cancel button stays the same element while its job runs. Replacing the whole
 * table on every poll would swap the button between a user's mouse-down and mouse-up, and the
 * browser then fires no click: the cancel would be silently lost (seen in CI).
 */
function patchRows(tbody, fresh) {
  const old = new Map([...tbody.querySelectorAll(":scope > tr[data-id]")].map((tr) => [tr.dataset.id, tr]));
  const wanted = new Set(fresh.map((tr) => tr.dataset.id));
  for (const tr of [...tbody.children]) if (!wanted.has(tr.dataset.id)) tr.remove();
  fresh.forEach((tr, i) => {
    let row = old.get(tr.dataset.id);
    if (!row) row = tr;
    else if (row.dataset.key !== tr.dataset.key) {
      Object.assign(row.dataset, tr.dataset);
      [...tr.cells].forEach((cell, j) => {
        const mine = row.cells[j];
        if (mine && mine.dataset.keep && mine.dataset.keep === cell.dataset.keep) return;
        if (mine) mine.replaceWith(cell); else row.append(cell);
      });
    }
    if (tbody.children[i] !== row) tbody.insertBefore(row, tbody.children[i] || null);
  });
}

function jobRow(job, refresh, picked = new Set(), onPick = () => {}) {
  const active = !TERMINAL.has(job.status);
  const asked = Boolean(job.cancel_requested);
  const cancel = active ? h("button", { type: "button", class: "danger small", "data-action": "cancel",
    disabled: asked, title: asked ? "cancel requested: the worker stops at its next progress report" : null,
    onclick: async (e) => {
      const btn = e.currentTarget;
      btn.disabled = true;
      try { await api(`jobs/${encodeURIComponent(job.id)}`, { method: "DELETE" }); }
      catch (err) { btn.disabled = false; alert(err.message); }
      refresh();
    }, text: asked ? "Cancelling…" : "Cancel" }) : null;
  return h("tr", { dataset: { id: job.id, status: job.status, key: JSON.stringify(job) } },
    h("td", { "data-label": "Name" }, h("a", { href: `#/jobs/${encodeURIComponent(job.id)}`, text: job.name || job.id })),
    h("td", { "data-label": "Status" }, badge(job.status)),
    h("td", { "data-label": "Progress" }, progressBar(job)),
    h("td", { "data-label": "Owner", text: ownerOf(job) }),
    h("td", { "data-label": "Created", title: job.created || "", text: fmtTime(job.created) }),
    h("td", { "data-label": "Wall time", class: "num", text: fmtDuration(job.wall_time_s ?? job.summary?.wall_time_s) }),
    h("td", { "data-label": "", dataset: { keep: active ? `cancel:${asked}` : "" } }, cancel),
    h("td", { "data-label": "Compare", class: "pick" }, job.status === "succeeded" ? h("input", { type: "checkbox",
      "data-action": "compare", "aria-label": `compare ${job.name || job.id}`, checked: picked.has(job.id),
      onchange: (e) => onPick(job.id, e.target.checked) }) : null));
}

// ---- job page -----------------------------------------------------------------------------------

function plotCard(title, id, { tall = false, note = "" } = {}) {
  const div = h("div", { class: tall ? "plot tall" : "plot", id, dataset: { state: "waiting" } },
    h("div", { class: "plot-wait", text: note || "waiting for data…" }));
  const png = h("button", { type: "button", class: "secondary small", "data-png": id, text: "PNG",
    title: "download this plot as PNG", onclick: () => downloadPng(div, id) });
  return { card: h("div", { class: "panel plot-card" }, h("div", { class: "plot-head" }, h("h2", { text: title }), png), div), div };
}

function relDiff(sim, model) {
  if (typeof sim !== "number" || typeof model !== "number" || model === 0) return null;
  return (sim - model) / Math.abs(model);
}

function diffCell(d) {
  if (d === null) return h("td", { class: "num", text: "–" });
  const a = Math.abs(d);
  const cls = a <= 0.1 ? "good" : a <= 0.25 ? "fair" : "poor";
  return h("td", { class: `num diff ${cls}`, text: `${d >= 0 ? "+" : "−"}${(a * 100).toFixed(1)} %` });
}

function summaryPanel(s) {
  const dl = h("dl", { class: "kv", id: "summary" });
  for (const [key, label, unit, scale] of SUMMARY_ROWS) {
    if (typeof s[key] !== "number") continue;
    dl.append(h("dt", { text: label }), h("dd", { dataset: { key }, text: `${fmtNum(s[key] / scale, 4)} ${unit}` }));
  }
  const err = s.elastic_route_error; // solver.elastic_check = "static": explicit slopes vs the static solve
  if (err && typeof err === "object" && (typeof err.E_x === "number" || typeof err.E_y === "number")) {
    const pct = (v) => (typeof v === "number" ? `${v >= 0 ? "+" : ""}${fmtNum(100 * v, 2)} %` : "n/a");
    dl.append(h("dt", { text: "Explicit moduli vs static solve" }),
      h("dd", { dataset: { key: "elastic_route_error" }, text: `E_x ${pct(err.E_x)} · E_y ${pct(err.E_y)}` }));
  }
  const bb = s.broken_bonds;
  if (bb && typeof bb === "object") {
    dl.append(h("dt", { text: "Broken bonds" }), h("dd", { text:
      `${bb.interface ?? 0} interface · ${bb.tablet ?? 0} tablet · ${bb.mixed ?? 0} mixed` }));
  }
  const box = h("div", {}, h("h2", { text: "Summary" }), dl);
  const nBroken = bb && typeof bb === "object" ? (bb.interface ?? 0) + (bb.tablet ?? 0) + (bb.mixed ?? 0) : null;
  if (s.regime && nBroken === 0) {
    box.append(h("p", { class: "regime", id: "regime" }, h("strong", { text: "No failure yet" }),
      "No bond broke: the loading stopped in the elastic part (the strain cap of the spec), so the failure "
      + "regime cannot be told. Load further, or until failure, to see it."));
  } else if (s.regime) {
    box.append(h("div", { class: `regime r${s.regime}`, id: "regime" }, h("strong", { text: `Regime ${s.regime}` }),
      REGIME_TEXT[s.regime] || ""));
  } else if (s.regime === null && s.E !== undefined) {
    box.append(h("p", { class: "small muted", text: "A bulk sample has no failure regime." }));
  }
  return box;
}

function analyticPanel(s) {
  const a = s.analytic || {};
  const body = h("tbody");
  for (const [simKey, modelKey, label, unit, scale] of ANALYTIC_ROWS) {
    const model = a[modelKey];
    if (typeof model !== "number") continue;
    // E_x, E_y are the static solve's (moduli_source "static"), also for a direction the run did not load
    const fromStatic = typeof s[`${simKey}_static`] === "number"
      && (s.moduli_source === "static" || typeof s[simKey] !== "number");
    const sim = typeof s[simKey] === "number" ? s[simKey] : s[`${simKey}_static`];
    const printed = a[`${modelKey}_printed`];
    body.append(h("tr", { dataset: { model: modelKey } },
      h("td", { text: fromStatic ? `${label} (static solve)` : label }),
      h("td", { class: "num", text: typeof sim === "number" ? `${fmtNum(sim / scale, 4)}` : "–" }),
      h("td", { class: "num", text: fmtNum(model / scale, 4) }),
      diffCell(relDiff(sim, model)),
      h("td", { class: "num muted", text: typeof printed === "number" ? fmtNum(printed / scale, 4) : "–" }),
      h("td", { class: "muted", text: unit })));
  }
  if (!body.children.length) return h("div", {}, h("h2", { text: "Analytic models" }),
    h("p", { class: "muted small", text: "No analytic value for this spec." }));
  return h("div", {}, h("h2", { text: "Simulation against the analytic models" }),
    h("div", { class: "table-wrap" }, h("table", { id: "analytic" },
      h("thead", {}, h("tr", {}, ["Quantity", "Simulated", "Model", "Difference", "Printed form", ""].map((t, i) =>
        h("th", { class: i > 0 && i < 5 ? "num" : null, text: t })))), body)),
    h("p", { class: "small muted", text: "Model: the consistent form of PHYSICS.md; printed form: as printed in the paper. "
      + "Difference = (simulated − model) / model." }));
}

function costPanel(job) {
  const s = job.summary || {};
  const t = s.timings || {};
  const rows = [
    ["Particles", s.particles ?? job.particles], ["Bonds", s.bonds], ["Bond coordination Z_b", s.bond_coordination],
    ["Density D", s.density], ["Interface thickness", s.interface_thickness_diameters !== undefined
      ? `${fmtNum(s.interface_thickness_diameters, 3)} particle diameters` : undefined],
    ["Route", s.route ? (s.route_reason ? `${s.route}: ${s.route_reason}` : s.route) : undefined],
    [s.route === "implicit" || s.route === "sequential_linear" ? "Linear solves" : "Steps", s.steps],
    ["Wall time", fmtDuration(s.wall_time_s ?? job.wall_time_s)],
    ["Timings", Object.keys(t).length ? Object.entries(t).map(([k, v]) => `${k} ${fmtDuration(v)}`).join(" · ") : undefined],
    ["Engine", s.engine_version ?? job.engine_version], ["Attempts", job.attempts],
  ];
  return h("div", {}, h("h2", { text: "Cost" }), h("dl", { class: "kv", id: "cost" }, rows.filter(([, v]) => v !== undefined && v !== null)
    .flatMap(([k, v]) => [h("dt", { text: k }), h("dd", { text: typeof v === "number" ? v.toLocaleString("en") : v })])));
}

function pageJob(id) {
  const enc = encodeURIComponent(id);
  const root = h("div", { id: "page-job", dataset: { id } });
  app.append(root);
  const head = h("div", { class: "page-head" });
  const progressBox = h("div", { id: "job-progress" });
  const live = h("p", { class: "small muted", id: "job-live" });
  const stress = plotCard("Stress–strain", "plot-stress");
  const broken = plotCard("Broken bonds by phase", "plot-broken");
  const map = plotCard("Broken bonds per particle (Fig. 14)", "plot-map", { tall: true,
    note: "shown when the job has succeeded" });
  const mapBtn = h("button", { type: "button", id: "open-map", class: "secondary", text: "Show the broken-bond map", disabled: true });
  const cell = cellView(id, plotCard); // the particles at Σ_max and at the end, beside the map
  const cellBtn = h("button", { type: "button", id: "open-cell", class: "secondary", text: "Show the deformed cell", disabled: true });
  const summaryBox = h("div", { class: "panel", id: "summary-panel" }, h("h2", { text: "Summary" }),
    h("p", { class: "muted", text: "The summary appears when the job has finished." }));
  const analyticBox = h("div", { class: "panel", id: "analytic-panel" });
  const costBox = h("div", { class: "panel", id: "cost-panel" });
  const downloads = h("div", { class: "downloads", id: "downloads" });
  const specBox = h("pre", { class: "spec mono", id: "spec-json" });
  const plotsRow = h("div", { class: "grid-2" }, stress.card, broken.card);
  const mapRow = h("div", {}, h("div", { class: "toolbar", style: "margin-bottom:.6rem" }, mapBtn, cellBtn),
    h("div", { class: "grid-maps" }, map.card, cell.card));
  root.append(head, h("div", { class: "panel" }, progressBox, live, downloads), plotsRow,
    h("div", { class: "grid-2" }, summaryBox, h("div", {}, analyticBox, costBox)), mapRow,
    h("details", { class: "panel" }, h("summary", { text: "Spec (SI units, defaults filled)" }), specBox));
  map.card.hidden = true;
  cell.card.hidden = true;

  let job = null;
  let lastPlot = 0;
  let queue = null; // the queue line while the job waits
  let mapOpen = false;
  let finalDrawn = false;
  const ui = (name) => `job:${id}:${name}`; // fixed uirevision: zoom survives the live updates

  mapBtn.addEventListener("click", () => {
    mapOpen = !mapOpen;
    map.card.hidden = !mapOpen;
    mapBtn.textContent = mapOpen ? "Hide the broken-bond map" : "Show the broken-bond map";
    if (mapOpen && job?.status === "succeeded") load(map.div, `jobs/${enc}/plots/${JOB_PLOTS.map}`, ui("map"));
  });
  let cellOpen = false;
  cellBtn.addEventListener("click", () => {
    cellOpen = !cellOpen;
    cell.card.hidden = !cellOpen;
    cellBtn.textContent = cellOpen ? "Hide the deformed cell" : "Show the deformed cell";
    if (cellOpen && job?.status === "succeeded") cell.open(job.spec?.loading?.directions || []);
  });

  let headKey = "";
  function renderHead() {
    // Only when it changes: re-rendering on every poll would swap the Cancel button under the
    // user's mouse (no click fires when mouse-down and mouse-up land on different elements).
    const key = JSON.stringify([job.name, job.status, ownerOf(job), job.created, job.cancel_requested]);
    if (key === headKey) return;
    headKey = key;
    fill(head, h("h1", { class: "grow" }, job.name || id, " ", badge(job.status)),
      h("span", { class: "small muted", text: `owner ${ownerOf(job)} · created ${fmtTime(job.created)}` }),
      h("a", { class: "button secondary small", href: `#/submit?from=${enc}`, text: "Edit and resubmit" }),
      TERMINAL.has(job.status) ? null : h("button", { type: "button", class: "danger small", id: "cancel-job",
        text: job.cancel_requested ? "Cancelling…" : "Cancel", disabled: Boolean(job.cancel_requested),
        onclick: async (e) => {
          const btn = e.currentTarget;
          btn.disabled = true;
          try { await api(`jobs/${enc}`, { method: "DELETE" }); } catch (err) { btn.disabled = false; alert(err.message); }
        } }));
  }

  function renderDownloads() {
    const done = job.status === "succeeded";
    const btn = (label, idd, fn, enabled = done) => h("button", { type: "button", class: "secondary small", id: idd,
      disabled: !enabled, onclick: async (e) => {
        e.target.disabled = true;
        try { await fn(); } catch (err) { alert(`Download failed: ${err.message}`); } finally { e.target.disabled = false; }
      }, text: label });
    fill(downloads, 
      btn("HDF5 result", "dl-h5", () => download(`jobs/${enc}/result.h5`, `${id}.h5`)),
      btn("Curves (CSV)", "dl-csv", () => download(`jobs/${enc}/curves.csv`, `${id}-curves.csv`)),
      btn("Summary (JSON)", "dl-json", () => download(`jobs/${enc}/summary.json`, `${id}-summary.json`)),
      // one particle state (docs/results.md): the peak for ParaView, the end for LAMMPS / OVITO
      btn("Particles at Σ_max (VTU)", "dl-vtu", () => download(`jobs/${enc}/export.vtu?state=peak`, `${id}-peak.vtu`)),
      btn("Final state (LAMMPS)", "dl-lammps",
        () => download(`jobs/${enc}/export.data?state=final`, `${id}-final.data`)),
      btn("Stress–strain (PNG)", "dl-png", async () => downloadPng(stress.div, `${id}-stress-strain`),
        stress.div.dataset.state === "ready"));
  }

  function renderProgress() {
    fill(progressBox, progressBar(job));
    live.className = "small muted";
    if (job.status === "running") live.textContent = liveText(job);
    else if (job.status === "failed") {
      live.textContent = `Failed: ${job.error || "no reason given"}`;
      live.className = "small error-box";
    } else if (job.status === "queued") live.textContent = "Queued: waiting for a worker.";
    else live.textContent = "";
    if (job.status === "queued" && !queue && hasPath("/api/v1/queue")) {
      queue = queueLine(id);
      live.after(queue.el);
    } else if (job.status !== "queued" && queue) {
      queue.stop();
      queue.el.remove();
      queue = null;
    }
  }

  // While a job runs the result file does not exist yet: the API serves the curve so far from the
  // worker's trace (every progress report since the start, every direction), as figures to draw.
  let livePoints = 0;
  function liveWanted() {
    return job.status === "running" && hasPath("/api/v1/jobs/{job_id}/live") && Date.now() - lastPlot > LIVE_MS;
  }

  async function drawLive() {
    lastPlot = Date.now();
    const res = await api(`jobs/${enc}/live`);
    livePoints = res.points;
    root.dataset.livePoints = String(res.points);
    if (!res.points || finalDrawn) return; // nothing reported yet (the sample is being built), or done meanwhile
    draw(stress.div, res.plots.stress_strain, ui("stress"));
    draw(broken.div, res.plots.broken_bonds, ui("broken"));
  }

  async function drawPlots() {
    lastPlot = Date.now();
    await Promise.all([
      load(stress.div, `jobs/${enc}/plots/${JOB_PLOTS.stress}`, ui("stress")),
      load(broken.div, `jobs/${enc}/plots/${JOB_PLOTS.broken}`, ui("broken")),
    ]);
    finalDrawn = true;
  }

  async function refresh() {
    job = await api(`jobs/${enc}`);
    root.dataset.status = job.status;
    renderHead();
    renderProgress();
    if (job.status === "succeeded" && !finalDrawn) await drawPlots();
    else if (liveWanted()) await drawLive();
    renderDownloads();
    specBox.textContent = JSON.stringify(job.spec ?? {}, null, 2);
    if (job.status === "succeeded" && job.summary) {
      mapBtn.disabled = false;
      cellBtn.disabled = false;
      if (!summaryBox.dataset.filled) {
        summaryBox.dataset.filled = "1";
        fill(summaryBox, summaryPanel(job.summary));
        fill(analyticBox, analyticPanel(job.summary));
      }
    } else if (TERMINAL.has(job.status)) {
      fill(summaryBox, h("h2", { text: "Summary" }), h("p", { class: "muted",
        text: job.status === "failed" ? `No result: ${job.error || "the job failed"}.` : "No result: the job was cancelled." }));
      analyticBox.hidden = true;
      mapRow.hidden = true;
      if (!livePoints && hasPath("/api/v1/jobs/{job_id}/live")) await drawLive(); // a cancelled run keeps its curve so far
      plotsRow.hidden = livePoints === 0;
    }
    if (!analyticBox.firstChild) analyticBox.append(h("h2", { text: "Simulation against the analytic models" }),
      h("p", { class: "muted small", text: "Appears with the summary." }));
    fill(costBox, costPanel(job));
    return !TERMINAL.has(job.status) || !finalDrawn && job.status === "succeeded";
  }

  const stop = poller(async () => {
    try {
      return await refresh();
    } catch (err) {
      if (!job) { fill(root, errorPanel(err)); return false; }
      throw err;
    }
  });
  return () => { stop(); if (queue) queue.stop(); };
}

// ---- studies ------------------------------------------------------------------------------------

function pageStudies() {
  const tbody = h("tbody", { id: "studies-body" });
  app.append(h("div", { id: "page-studies" },
    h("div", { class: "page-head" }, h("h1", { class: "grow", text: "Studies" }),
      h("a", { class: "button", href: "#/submit?preset=fig15", text: "New study" })),
    h("div", { class: "panel" }, h("div", { class: "table-wrap" }, h("table", { class: "cards" },
      h("thead", {}, h("tr", {}, ["Name", "Status", "Swept", "Jobs", "Progress", "Owner", "Created"].map((t) => h("th", { text: t })))),
      tbody)))));
  let last = "";
  return poller(async () => {
    const res = await api("studies?limit=50");
    const rows = res.data ?? res.studies ?? (Array.isArray(res) ? res : []);
    const key = JSON.stringify(rows);
    if (key === last) return true;
    last = key;
    clear(tbody);
    if (!rows.length) tbody.append(h("tr", {}, h("td", { colspan: "7", class: "muted",
      text: "No studies yet: pick a study preset or switch the form to Study." })));
    for (const s of rows) {
      const c = studyCounts(s);
      tbody.append(h("tr", { dataset: { id: s.id } },
        h("td", { "data-label": "Name" }, h("a", { href: `#/studies/${encodeURIComponent(s.id)}`, text: s.name || s.id })),
        h("td", { "data-label": "Status" }, badge(s.status || "queued")),
        h("td", { "data-label": "Swept", text: Object.entries(s.sweep || {}).map(([p, v]) =>
          `${v.length} ${FIELD_BY_PATH[p]?.sym || (p === "discretization.seed" ? "seeds" : p)}`).join(" × ") }),
        h("td", { "data-label": "Jobs", class: "num", text: String(c.total) }),
        h("td", { "data-label": "Progress" }, progressBar({ status: c.done === c.total && c.total ? "succeeded" : "running",
          progress: { fraction: c.total ? c.done / c.total : 0 } })),
        h("td", { "data-label": "Owner", text: ownerOf(s) }),
        h("td", { "data-label": "Created", text: fmtTime(s.created) })));
    }
    return true;
  }, 3000);
}

function studyCounts(s) {
  const counts = s.counts || {};
  const total = Object.values(counts).reduce((x, y) => x + y, 0) || (s.jobs || []).length;
  const done = ["succeeded", "failed", "cancelled"].reduce((x, k) => x + (counts[k] || 0), 0);
  return { total, done, counts };
}

// Summary values offered on the study page first (others found in the summaries follow).
export const Y_CHOICES = [
  ["sigma_max", "Strength Σ_max"], ["sigma_init", "Initiation stress Σ_init"], ["E_x", "Axial modulus E_x"],
  ["E_y", "Transverse modulus E_y"], ["dissipated_energy", "Dissipated energy"], ["strain_at_max", "Strain at Σ_max"],
  ["broken_bonds.interface", "Broken interface bonds"], ["broken_bonds.tablet", "Broken tablet bonds"],
  ["broken_bonds.mixed", "Broken mixed bonds"], ["E", "Young's modulus E (bulk)"], ["nu", "Poisson's ratio ν (bulk)"],
];
const Y_SKIP = /^(timings|calibration|analytic)\.|^(steps|wall_time_s|particles|bonds|regime)$/;

function numericKeys(obj, prefix = "", out = new Set()) {
  for (const [k, v] of Object.entries(obj || {})) {
    const key = prefix + k;
    if (typeof v === "number") out.add(key);
    else if (v && typeof v === "object" && !Array.isArray(v)) numericKeys(v, `${key}.`, out);
  }
  return out;
}

function paramLabel(path) {
  const f = FIELD_BY_PATH[path];
  return f ? `${f.label}${f.unit ? " [" + f.unit + "]" : ""}` : path;
}

function paramValue(path, v) {
  const f = FIELD_BY_PATH[path];
  return typeof v === "number" && f ? `${fmtNum(v / (f.scale || 1), 4)}${f.unit ? " " + f.unit : ""}` : String(v);
}

const REGIME_COLORS = { 1: "#1f77b4", 2: "#ff7f0e", 3: "#2ca02c" }; // as backend/plots.py

/** The regime over two swept parameters, from the study's aggregate (used when the API has no such plot). */
function regimeMapFigure(study, [px, py]) {
  const byRegime = {};
  for (const pt of study.aggregate || []) {
    if (!pt.n_succeeded) continue;
    const r = pt.regime ?? "none";
    (byRegime[r] = byRegime[r] || []).push(pt);
  }
  const fx = FIELD_BY_PATH[px];
  const fy = FIELD_BY_PATH[py];
  const sx = fx?.scale || 1;
  const sy = fy?.scale || 1;
  const data = Object.entries(byRegime).map(([r, pts]) => ({
    type: "scatter", mode: "markers+text", name: r === "none" ? "no regime" : `regime ${r}`,
    x: pts.map((p) => p.params[px] / sx), y: pts.map((p) => p.params[py] / sy),
    text: pts.map(() => (r === "none" ? "–" : String(r))), textfont: { color: "#fff" },
    marker: { size: 26, symbol: "square", color: REGIME_COLORS[r] || "#7f7f7f" },
    hovertemplate: `${fx?.sym || px} %{x}<br>${fy?.sym || py} %{y}<br>${r === "none" ? "no regime" : "regime " + r}<extra></extra>`,
  }));
  const logx = (study.sweep[px] || []).every((v) => v > 0) && Math.max(...study.sweep[px]) / Math.min(...study.sweep[px]) > 50;
  const logy = (study.sweep[py] || []).every((v) => v > 0) && Math.max(...study.sweep[py]) / Math.min(...study.sweep[py]) > 50;
  return { data, layout: { title: { text: "Failure regime (most frequent over seeds)" }, template: "plotly_white",
    xaxis: { title: { text: paramLabel(px) }, type: logx ? "log" : "linear" },
    yaxis: { title: { text: paramLabel(py) }, type: logy ? "log" : "linear" }, margin: { t: 50, r: 20 } } };
}

function pageStudy(id, params = new URLSearchParams()) {
  const enc = encodeURIComponent(id);
  const root = h("div", { id: "page-study", dataset: { id } });
  app.append(root);
  const head = h("div", { class: "page-head" });
  const progressBox = h("div", { id: "study-progress" });
  const ySel = h("select", { id: "study-y", "aria-label": "summary value" });
  const xSel = h("select", { id: "study-x", "aria-label": "swept parameter" });
  const plot = plotCard("Summary value against the swept parameter", "plot-study", { tall: true,
    note: "appears when the first job has finished" });
  const regime = plotCard("Regime map", "plot-regime", { note: "appears when the first job has finished" });
  regime.card.hidden = true;
  const jobsBody = h("tbody", { id: "study-jobs" });
  const cancelBtn = h("button", { type: "button", class: "danger small", id: "cancel-study", text: "Cancel the study",
    onclick: async (e) => {
      e.target.disabled = true;
      try { await api(`studies/${enc}`, { method: "DELETE" }); } catch (err) { alert(err.message); }
    } });
  root.append(head, h("div", { class: "panel" }, progressBox,
    h("div", { class: "toolbar", style: "margin-top:.6rem" }, h("label", { for: "study-y", text: "Show" }), ySel,
      h("label", { for: "study-x", text: "against" }), xSel,
      h("span", { class: "small muted", text: "mean ± std over seeds · analytic model dashed · colour = regime" }))),
  plot.card, regime.card,
  h("details", { class: "panel", id: "study-jobs-panel" }, h("summary", { text: "Jobs of this study" }),
    h("div", { class: "table-wrap" }, h("table", { class: "cards" }, h("thead", {}, h("tr", {},
      ["Point", "Seed", "Status", "Σ_max", "Regime"].map((t) => h("th", { text: t })))), jobsBody))));

  let study = null;
  let lastPlot = 0;
  let finalDrawn = false;
  const serverRegimeMap = plotNames("/api/v1/studies/{study_id}/plots/{name}").includes(REGIME_MAP);

  function fillY() {
    const known = new Set();
    for (const j of study.jobs || []) numericKeys(j.summary, "", known);
    const have = new Set([...ySel.options].map((o) => o.value));
    const wanted = [...Y_CHOICES.filter(([k]) => known.has(k)),
      ...[...known].filter((k) => !Y_CHOICES.some(([c]) => c === k) && !Y_SKIP.test(k)).sort().map((k) => [k, k])];
    for (const [k, label] of wanted) if (!have.has(k)) ySel.append(h("option", { value: k, text: label }));
    return known;
  }

  const plotPath = () => {
    const q = new URLSearchParams({ y: ySel.value });
    if (xSel.value) q.set("x", xSel.value);
    return `studies/${enc}/plots/${STUDY_PLOT}?${q}`;
  };
  const drawAll = async () => {
    if (!ySel.value) return;
    lastPlot = Date.now();
    const tasks = [load(plot.div, plotPath(), `study:${id}:${ySel.value}:${xSel.value}`)];
    if (!regime.card.hidden) {
      if (serverRegimeMap) tasks.push(load(regime.div, `studies/${enc}/plots/${REGIME_MAP}`, `study:${id}:regime`));
      else draw(regime.div, regimeMapFigure(study, study.parameters), `study:${id}:regime`);
    }
    await Promise.all(tasks);
  };
  // the choice lives in the address (#/studies/<id>?y=E_x&x=...): a reload or a shared link keeps it
  const remember = () => {
    history.replaceState(null, "", `#/studies/${enc}?${new URLSearchParams({ y: ySel.value, x: xSel.value })}`);
    drawAll();
  };
  ySel.addEventListener("change", remember);
  xSel.addEventListener("change", remember);

  async function refresh() {
    study = await api(`studies/${enc}`);
    root.dataset.status = study.status;
    const swept = study.parameters || Object.keys(study.sweep || {}).filter((k) => k !== "discretization.seed");
    const first = !xSel.options.length;
    if (first) {
      for (const p of swept.length ? swept : ["discretization.seed"]) xSel.append(h("option", { value: p, text: paramLabel(p) }));
      if (params.get("x") && swept.includes(params.get("x"))) xSel.value = params.get("x");
    }
    const known = fillY();
    if (params.get("y") && known.has(params.get("y")) && !ySel.dataset.fromUrl) {
      ySel.value = params.get("y");
      ySel.dataset.fromUrl = "1";
    }
    const c = studyCounts(study);
    const seeds = (study.sweep?.["discretization.seed"] || [1]).length;
    const active = c.done < c.total;
    fill(head, h("h1", { class: "grow" }, study.name || id, " ", badge(study.status)),
      h("span", { class: "small muted", text: `owner ${ownerOf(study)} · created ${fmtTime(study.created)} · ${
        swept.map((p) => `${(study.sweep[p] || []).length} ${FIELD_BY_PATH[p]?.sym || p}`).join(" × ")} × ${seeds} seed${seeds === 1 ? "" : "s"}` }),
      active ? cancelBtn : null);
    fill(progressBox, h("div", { class: "small", id: "study-count", text: `${c.done} of ${c.total} jobs finished` +
      (c.counts.running ? ` · ${c.counts.running} running` : "") + (c.counts.failed ? ` · ${c.counts.failed} failed` : "") }),
    progressBar({ status: active ? "running" : "succeeded", progress: { fraction: c.total ? c.done / c.total : 0 } }));

    const key = JSON.stringify((study.jobs || []).map((j) => [j.status, j.summary?.sigma_max, j.summary?.regime]));
    if (jobsBody.dataset.key !== key) {
      jobsBody.dataset.key = key;
      clear(jobsBody);
      for (const j of study.jobs || []) {
        const params = { ...(j.params || {}) };
        const seed = params["discretization.seed"];
        delete params["discretization.seed"];
        const label = Object.entries(params).map(([k, v]) => `${FIELD_BY_PATH[k]?.sym || k.split(".").pop()} = ${paramValue(k, v)}`).join(", ");
        jobsBody.append(h("tr", { dataset: { status: j.status } },
          h("td", { "data-label": "Point" }, h("a", { href: `#/jobs/${encodeURIComponent(j.job_id)}`, text: label || j.job_id })),
          h("td", { "data-label": "Seed", text: seed ?? "–" }),
          h("td", { "data-label": "Status" }, badge(j.status)),
          h("td", { "data-label": "Σ_max", text: typeof j.summary?.sigma_max === "number" ? `${fmtNum(j.summary.sigma_max / 1e6, 4)} MPa` : "–" }),
          h("td", { "data-label": "Regime", text: j.summary?.regime ?? "–" })));
      }
    }
    const anyRegime = (study.jobs || []).some((j) => typeof j.summary?.regime === "number");
    regime.card.hidden = swept.length !== 2 || !anyRegime;
    if (known.size) {
      if (!active && !finalDrawn) {
        finalDrawn = true;
        await drawAll();
      } else if (active && Date.now() - lastPlot > 5000) {
        await drawAll();
      }
    }
    return active || !finalDrawn && known.size > 0;
  }

  return poller(async () => {
    try {
      return await refresh();
    } catch (err) {
      if (!study) { fill(root, errorPanel(err)); return false; }
      throw err;
    }
  }, 2000);
}

// for the console and the tests
window.nacrelab = { draw, drawCell, cellFigure, parseValues, FIELDS };
