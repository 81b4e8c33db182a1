// The submit page (#/submit?preset=&from=): presets, the spec form (submit_form.js), the study
// builder (submit_study.js), and the submission of a job or a study. The draft is kept across
// navigation (until sign-out), so leaving the page and coming back keeps what was typed.

import { api } from "../api.js";
import { clear, h } from "../dom.js";
import { FIELD_BY_PATH, FIELDS, PRESETS, defaultSpec, getPath, setPath, toDisplay } from "../fields.js";
import { sweepSI } from "../sweep.js";
import { specForm } from "./submit_form.js";
import { studyBuilder } from "./submit_study.js";

const store = { draft: null }; // the form's state: {spec, mode, sweep: [{path, text}], seeds}

function newDraft() {
  return { spec: defaultSpec(), mode: "job", sweep: [], seeds: "1" };
}

/** Forget what was typed (sign-out). */
export function forgetDraft() {
  store.draft = null;
}

/** The draft of a preset: its values, and for a study preset its sweep and seeds (display units). */
function presetDraft(p) {
  const draft = newDraft();
  for (const [path, v] of Object.entries(p.values)) setPath(draft.spec, path, structuredClone(v));
  if (p.kind === "study") {
    draft.mode = "study";
    draft.sweep = Object.entries(p.sweep).map(([path, vals]) => ({
      path, text: vals.map((v) => toDisplay(FIELD_BY_PATH[path], v)).join(", "),
    }));
    draft.seeds = p.seeds.join(", ");
  }
  return draft;
}

/** The draft of an existing job's spec (Edit and resubmit). */
function jobDraft(job) {
  const draft = newDraft();
  for (const f of FIELDS) {
    const v = getPath(job.spec, f.path);
    if (v !== undefined) setPath(draft.spec, f.path, v);
  }
  return draft;
}

/** POST the draft as a job or a study; resolves to the address of the new job's or study's page. */
async function submitDraft(spec) {
  if (store.draft.mode === "study") {
    const { sweep } = sweepSI(store.draft);
    const res = await api("studies", { method: "POST", body: { ...spec, sweep } });
    return `#/studies/${encodeURIComponent(res.id)}`;
  }
  const res = await api("jobs", { method: "POST", body: spec });
  return `#/jobs/${encodeURIComponent(res.id)}`;
}

export function pageSubmit(app, params) {
  if (!store.draft) store.draft = newDraft();
  const from = params.get("from");
  const presetId = params.get("preset");
  const root = h("div", { id: "page-submit" });
  app.append(root);
  const errorsBox = h("div", { id: "form-errors" });
  const submitBtn = h("button", { type: "submit", id: "submit-button", form: "spec-form", text: "Submit" });
  const countEl = h("div", { class: "job-count", id: "job-count" });
  const status = h("p", { class: "small muted", id: "submit-status" });
  const formView = specForm(store, { onChange: () => builder.render(), errorsBox });
  const builder = studyBuilder(store, { countEl, submitBtn, markSwept: formView.markSwept });

  const renderAll = () => {
    clear(errorsBox);
    formView.render();
    builder.render();
  };
  const setMode = (mode) => {
    formView.read();
    store.draft.mode = mode;
    builder.render();
  };
  const applyPreset = (p) => {
    store.draft = presetDraft(p);
    renderAll();
    status.textContent = `Preset loaded: ${p.title}.${p.note ? " " + p.note : ""}`;
  };

  root.append(
    h("div", { class: "page-head" }, h("h1", { class: "grow", text: "New simulation" }),
      h("span", { class: "muted small", text: "Units: GPa for moduli, MPa for strengths; sent to the API in SI." })),
    h("div", { class: "panel" }, h("h2", { text: "Start from a preset" }),
      h("div", { class: "presets", id: "presets" }, PRESETS.map((p) => h("button", {
        type: "button", class: "preset", id: `preset-${p.id}`, title: p.note || p.text, onclick: () => applyPreset(p),
      }, h("span", { class: "tag", text: p.kind }), h("strong", { text: p.title }), h("span", { text: p.text }))))),
    h("div", { class: "submit-layout" },
      h("div", { class: "panel" }, errorsBox, formView.form),
      h("div", { class: "panel sticky" }, h("div", { class: "mode", role: "tablist" },
        h("button", { type: "button", id: "mode-job", onclick: () => setMode("job"), text: "Single job" }),
        h("button", { type: "button", id: "mode-study", onclick: () => setMode("study"), text: "Study (sweep)" })),
      builder.el, countEl, h("div", { class: "submit-bar" }, submitBtn,
        h("button", { type: "button", class: "secondary", onclick: () => { store.draft = newDraft(); renderAll(); },
          text: "Reset to defaults" })), status)));

  formView.form.addEventListener("submit", async (e) => {
    e.preventDefault();
    formView.clearErrors();
    submitBtn.disabled = true;
    status.textContent = "Submitting…";
    try {
      const next = await submitDraft(formView.specToSend());
      status.textContent = "";
      location.hash = next;
    } catch (err) {
      const quota = err.status === 409 && (err.items || []).some((item) => item.type === "quota_exceeded");
      status.textContent = quota ? "Not submitted: at your storage quota (see the message at the top of the form)."
        : err.status === 422 || err.status === 413 ? "Not submitted: see the fields marked in red." : "";
      formView.showErrors(err);
    } finally {
      submitBtn.disabled = false;
      if (store.draft.mode === "study") builder.updateCount();
    }
  });

  renderAll();
  const preset = presetId ? PRESETS.find((x) => x.id === presetId) : null;
  if (preset) applyPreset(preset);
  if (from) {
    api(`jobs/${encodeURIComponent(from)}`).then((job) => {
      store.draft = jobDraft(job);
      renderAll();
      status.textContent = `Loaded the spec of job ${from}: change what you need and submit.`;
    }).catch((err) => { status.textContent = `Could not load job ${from}: ${err.message}`; });
  }
  return () => { formView.read(); };
}
