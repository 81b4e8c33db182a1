// The submit page's study builder: in Single job mode one line; in Study mode a row per swept
// parameter (values with a live preview and the allowed range), the seeds, and the job count on the
// Submit button (disabled while a row cannot be read).

import { clear, fill, h } from "../dom.js";
import { FIELD_BY_PATH, SWEEPABLE, fmtNum, getPath, rangeText } from "../fields.js";
import { jobCount, parseValues, sweepSI } from "../sweep.js";

/** The preview under a row's values: what was read, in display units, and the allowed range. */
function previewText(row, f, spec) {
  const v = parseValues(row.text);
  if (v === null) return "cannot read these values";
  if (v.length === 0) return "enter values";
  const rho = row.path === "geometry.overlap_ratio"
    ? `  · ρ0 = kρ: ${v.map((x) => fmtNum(x * (getPath(spec, "geometry.aspect_ratio") || 0), 3)).join(", ")}` : "";
  return `${v.length} value${v.length > 1 ? "s" : ""}: ${v.map((x) => fmtNum(x, 4)).join(", ")}${f?.unit ? " " + f.unit : ""}`
    + rho + `  · allowed ${rangeText(f)}`;
}

/**
 * The builder of `store.draft`'s sweep. `countEl` and `submitBtn` show the job count; `markSwept`
 * marks the form's swept fields read-only.
 */
export function studyBuilder(store, { countEl, submitBtn, markSwept }) {
  const el = h("div", { id: "study-builder" });

  function sweepRow(row, i, choices) {
    const f = FIELD_BY_PATH[row.path];
    const sel = h("select", { "aria-label": "swept parameter", class: "sweep-param", onchange: (e) => {
      row.path = e.target.value; row.text = ""; render();
    } }, choices.map((c) => h("option", { value: c.path, text: `${c.label}${c.unit ? " [" + c.unit + "]" : ""}` })));
    sel.value = row.path;
    const text = h("input", { type: "text", class: "sweep-values", value: row.text,
      placeholder: "e.g. 50, 200, 800  or  50:4000:8 log", "aria-label": `values of ${f?.label}` });
    const preview = h("div", { class: "preview" });
    const showPreview = () => {
      preview.className = parseValues(row.text) ? "preview" : "preview bad";
      preview.textContent = previewText(row, f, store.draft.spec);
    };
    text.addEventListener("input", () => { row.text = text.value; showPreview(); updateCount(); });
    showPreview();
    return h("div", { class: "sweep-row", dataset: { index: String(i) } },
      h("div", { class: "top" }, sel, h("button", { type: "button", class: "small secondary", title: "remove",
        "aria-label": "remove this parameter", onclick: () => { store.draft.sweep.splice(i, 1); render(); }, text: "✕" })),
      text, preview);
  }

  function render() {
    const draft = store.draft;
    clear(el);
    document.getElementById("mode-job").classList.toggle("on", draft.mode === "job");
    document.getElementById("mode-study").classList.toggle("on", draft.mode === "study");
    if (draft.mode === "job") {
      el.append(h("p", { class: "muted small", text: "One simulation with the values on the left. Switch to "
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
    el.append(h("h2", { text: "Parameters to sweep" }));
    draft.sweep.forEach((row, i) => el.append(sweepRow(row, i, choices)));
    const unused = choices.filter((c) => !draft.sweep.some((r) => r.path === c.path));
    el.append(h("button", { type: "button", class: "secondary small", id: "add-sweep", disabled: unused.length === 0,
      onclick: () => { draft.sweep.push({ path: unused[0].path, text: "" }); render(); },
      text: "+ Add a parameter" }));
    const seeds = h("input", { type: "text", id: "seeds", value: draft.seeds, "aria-label": "seeds",
      placeholder: "1, 2, 3  or  1:5:5" });
    seeds.addEventListener("input", () => { draft.seeds = seeds.value; updateCount(); });
    el.append(h("h3", { text: "Seeds (packings per point)" }), seeds,
      h("div", { class: "small muted", text: "Results are averaged over seeds (mean ± standard deviation)." }));
    markSwept();
    updateCount();
  }

  function updateCount() {
    if (store.draft.mode !== "study") return;
    const { n, parts } = jobCount(store.draft);
    fill(countEl, "Will submit ", h("strong", { id: "job-count-n", text: String(n) }),
      ` job${n === 1 ? "" : "s"}`, h("div", { class: "small muted", text: parts.join(" × ") }));
    const { bad } = sweepSI(store.draft);
    submitBtn.textContent = `Submit study (${n} job${n === 1 ? "" : "s"})`;
    submitBtn.disabled = bad || n === 0;
  }

  return { el, render, updateCount };
}
