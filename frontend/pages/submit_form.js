// The submit page's spec form: one row per field of fields.js (in display units), grouped, with the
// dimensionless groups shown as typed; reading it back into the draft's spec (SI), marking the fields
// a study sweeps, and putting the API's error messages on the fields they name.

import { clear, h } from "../dom.js";
import { FIELDS, fmtNum, getPath, rangeText, setPath, specForApi, toDisplay, toSI } from "../fields.js";

/** The input of field `f` (element id `id`) showing `v`, the spec's value in SI. */
function fieldInput(f, id, v) {
  if (f.kind === "select") {
    const input = h("select", { id, name: f.path }, f.options.map(([val, text]) => h("option", { value: val, text })));
    input.value = v ?? f.def;
    return input;
  }
  if (f.kind === "directions") {
    const set = new Set(v || []);
    return h("div", { class: "checks", id }, ["axial", "transverse"].map((d) => h("label", {},
      h("input", { type: "checkbox", name: `${f.path}.${d}`, value: d, checked: set.has(d) }), ` ${d}`)));
  }
  if (f.kind === "triple") return h("input", { id, name: f.path, type: "text", value: (v || f.def).join(", ") });
  if (f.kind === "text") return h("input", { id, name: f.path, type: "text", value: v ?? "" });
  return h("input", { id, name: f.path, type: "text", inputmode: "decimal", value: toDisplay(f, v),
    placeholder: f.placeholder || "" });
}

/** The value of field `f` as typed in `input`, for the spec (SI); what cannot be read is sent as typed. */
function fieldValue(f, input) {
  if (f.kind === "directions") return [...input.querySelectorAll("input:checked")].map((x) => x.value);
  if (f.kind === "select" || f.kind === "text") return input.value;
  if (f.kind === "triple") {
    const vals = input.value.split(/[\s,;]+/).filter(Boolean).map(Number);
    return vals.every(Number.isFinite) ? vals : input.value;
  }
  const t = input.value.trim();
  if (t === "") return f.nullable ? null : undefined;
  return Number.isFinite(Number(t)) ? toSI(f, t) : t; // let the API say what is wrong with it
}

/** The API's 409 quota_exceeded item: its message (usage, quota, how to free space) in its own box. */
function quotaError(item) {
  return h("div", { class: "form-error quota-error", id: "quota-error", role: "alert",
    dataset: { usage: String(item.usage_bytes ?? ""), quota: String(item.quota_bytes ?? "") } },
  h("strong", { text: "Not submitted: your stored results are at your quota." }),
  h("p", { id: "quota-error-msg", text: item.msg || item.message || "" }),
  h("p", { class: "small" }, "Delete results you no longer need (Delete result on a job's page; ",
    h("a", { href: "#/jobs", text: "your jobs and storage" }), "), then submit again."));
}

/**
 * The form of `store.draft.spec`. `onChange` runs after a field's value changed (the study builder
 * re-renders); `errorsBox` holds the API's messages that name no field.
 */
export function specForm(store, { onChange, errorsBox }) {
  const form = h("form", { id: "spec-form", novalidate: true, autocomplete: "off" });
  const inputs = {}; // path -> {row, input, error, f}

  function fieldRow(f) {
    const id = `f-${f.path.replace(/\./g, "-")}`;
    const v = getPath(store.draft.spec, f.path);
    const input = fieldInput(f, id, v);
    const error = h("small", { class: "error", id: `${id}-error`, role: "alert" });
    error.hidden = true;
    const row = h("div", { class: "field", dataset: { path: f.path } },
      h("label", { for: id, text: f.label }),
      h("div", { class: "input" }, input, f.unit ? h("span", { class: "unit", text: f.unit }) : null),
      h("small", { class: "range", text: `allowed ${rangeText(f)}${f.help ? " · " + f.help : ""}` }),
      error);
    const changed = () => {
      readForm();
      row.classList.remove("invalid");
      error.hidden = true;
      if (f.path === "geometry.type") renderForm();
      onChange();
    };
    input.addEventListener("change", changed);
    input.addEventListener("input", () => { row.classList.remove("invalid"); error.hidden = true; showDerived(); });
    inputs[f.path] = { row, input, error, f };
    return row;
  }

  function renderForm() {
    clear(form);
    for (const k of Object.keys(inputs)) delete inputs[k];
    const geo = getPath(store.draft.spec, "geometry.type") || "brick_and_mortar";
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
    const spec = store.draft.spec;
    for (const [path, { input, f }] of Object.entries(inputs)) setPath(spec, path, fieldValue(f, input));
  }

  /** The spec to send: only the fields of the chosen geometry, empty fields left to the defaults. */
  function specToSend() {
    readForm();
    return specForApi(store.draft.spec);
  }

  function markSwept() {
    const swept = new Set(store.draft.mode === "study" ? store.draft.sweep.map((r) => r.path) : []);
    if (store.draft.mode === "study") swept.add("discretization.seed");
    for (const [path, { row, input }] of Object.entries(inputs)) {
      const on = swept.has(path);
      row.classList.toggle("swept", on);
      if (input.tagName === "INPUT") input.readOnly = on;
      let note = row.querySelector(".swept-note");
      if (on && !note) row.append(h("small", { class: "swept-note", text: "swept by the study builder" }));
      if (!on && note) note.remove();
    }
  }

  function showErrors(err) {
    clear(errorsBox);
    const loose = [];
    const items = err.items || []; // (not an ApiError: the request did not reach the API)
    const quota = items.filter((item) => item.type === "quota_exceeded"); // 409: the spec is fine
    if (quota.length) errorsBox.append(quotaError(quota[0]));
    const rest = items.filter((item) => item.type !== "quota_exceeded");
    for (const item of items.length ? rest : [{ field: "", msg: err.message }]) {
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

  function clearErrors() {
    for (const { row, error } of Object.values(inputs)) { row.classList.remove("invalid"); error.hidden = true; error.textContent = ""; }
    clear(errorsBox);
  }

  return { form, render: renderForm, read: readForm, specToSend, markSwept, showErrors, clearErrors };
}
