// The study page (#/studies/<id>?y=&x=): progress, a summary value against a swept parameter
// (mean ± std over seeds), the regime map over two swept parameters, and the study's jobs.

import { api } from "../api.js";
import { badge, clear, fill, fmtTime, h } from "../dom.js";
import { FIELD_BY_PATH, fmtNum } from "../fields.js";
import { draw, load } from "../plots.js";
import { progressBar } from "../progress.js";
import { plotNames } from "../schema.js";
import { errorPanel, ownerOf, plotCard, poller, studyCounts } from "../ui.js";
import { Y_CHOICES, Y_SKIP, numericKeys, paramLabel, paramValue, regimeMapFigure } from "./study_plots.js";

// Plot names of the API's study plot endpoint (backend/plots.py: STUDY_PLOTS).
export const STUDY_PLOT = "sweep";
export const REGIME_MAP = "regime_map"; // used when the API lists it; else drawn here from the aggregate

export function pageStudy(app, id, params = new URLSearchParams()) {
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
