// The job page (#/jobs/<id>): status and progress, the curves (live while it runs, the result's
// after), the summary, analytic and cost panels, downloads, the broken-bond map and the deformed cell;
// the result's stored size, Pin / Unpin and Delete result (job_storage.js): a purged result's page
// keeps the record and the summary and says when the files went, instead of plots that cannot load.

import { api } from "../api.js";
import { cellView } from "../cell.js";
import { fill, h } from "../dom.js";
import { draw, load } from "../plots.js";
import { liveText, progressBar } from "../progress.js";
import { queueLine } from "../queue.js";
import { hasPath } from "../schema.js";
import { TERMINAL, errorPanel, ownerOf, plotCard, poller } from "../ui.js";
import { downloadButtons, jobHead } from "./job_bar.js";
import { analyticPanel, costPanel, summaryPanel } from "./job_panels.js";
import { storageControls, storageKey } from "./job_storage.js";

// Plot names of the API's plot endpoints (backend/plots.py: JOB_PLOTS).
export const JOB_PLOTS = { stress: "stress_strain", broken: "broken_bonds", map: "broken_bonds_map" };
const LIVE_MS = 3000; // the curve so far is fetched at most every 3 s (a report comes about every second)

export function pageJob(app, id) {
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
  const storageBox = h("div", { class: "toolbar storage-bar", id: "job-storage" });
  const specBox = h("pre", { class: "spec mono", id: "spec-json" });
  const plotsRow = h("div", { class: "grid-2" }, stress.card, broken.card);
  const mapRow = h("div", {}, h("div", { class: "toolbar", style: "margin-bottom:.6rem" }, mapBtn, cellBtn),
    h("div", { class: "grid-maps" }, map.card, cell.card));
  root.append(head, h("div", { class: "panel" }, progressBox, live, downloads, storageBox), plotsRow,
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
    fill(head, ...jobHead(job, id));
  }

  const renderDownloads = () => fill(downloads, ...(job.purged ? [] : downloadButtons(job, id, stress.div)));

  // The API's answer to Pin, Unpin or Delete result (the job record) is what the page shows then.
  let storageShown = "";
  function renderStorage() {
    const key = storageKey(job);
    if (key === storageShown) return; // not on every poll: the confirm step stays open
    storageShown = key;
    root.dataset.pinned = String(Boolean(job.pinned));
    root.dataset.purged = job.purged ? "true" : "false";
    fill(storageBox, ...storageControls(job, id, (answer) => {
      job = { ...job, ...answer };
      renderStorage();
      if (job.purged) showPurged();
    }));
  }

  function showPurged() { // the result files are gone: nothing to draw or download from them
    plotsRow.hidden = true;
    mapRow.hidden = true;
    renderDownloads();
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
    if (job.status === "succeeded" && !finalDrawn && !job.purged) await drawPlots();
    else if (liveWanted()) await drawLive();
    renderDownloads();
    renderStorage();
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
      if (!livePoints && !job.purged && hasPath("/api/v1/jobs/{job_id}/live")) await drawLive(); // a cancelled run keeps its curve so far
      plotsRow.hidden = livePoints === 0;
    }
    if (!analyticBox.firstChild) analyticBox.append(h("h2", { text: "Simulation against the analytic models" }),
      h("p", { class: "muted small", text: "Appears with the summary." }));
    fill(costBox, costPanel(job));
    if (job.purged) showPurged();
    return !TERMINAL.has(job.status) || !finalDrawn && job.status === "succeeded" && !job.purged;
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
