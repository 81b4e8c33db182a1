// The job page's head (name, status, owner, Edit and resubmit, Cancel) and its download buttons.

import { api, download } from "../api.js";
import { badge, fmtTime, h } from "../dom.js";
import { downloadPng } from "../plots.js";
import { TERMINAL, ownerOf } from "../ui.js";

/** The children of the page's head for `job` (the page re-renders it only when they change). */
export function jobHead(job, id) {
  const enc = encodeURIComponent(id);
  return [h("h1", { class: "grow" }, job.name || id, " ", badge(job.status)),
    h("span", { class: "small muted", text: `owner ${ownerOf(job)} · created ${fmtTime(job.created)}` }),
    h("a", { class: "button secondary small", href: `#/submit?from=${enc}`, text: "Edit and resubmit" }),
    TERMINAL.has(job.status) ? null : h("button", { type: "button", class: "danger small", id: "cancel-job",
      text: job.cancel_requested ? "Cancelling…" : "Cancel", disabled: Boolean(job.cancel_requested),
      onclick: async (e) => {
        const btn = e.currentTarget;
        btn.disabled = true;
        try { await api(`jobs/${enc}`, { method: "DELETE" }); } catch (err) { btn.disabled = false; alert(err.message); }
      } })];
}

/** The download buttons: the result's files once the job has succeeded, the plot's PNG once drawn. */
export function downloadButtons(job, id, stressDiv) {
  const enc = encodeURIComponent(id);
  const done = job.status === "succeeded";
  const btn = (label, idd, fn, enabled = done) => h("button", { type: "button", class: "secondary small", id: idd,
    disabled: !enabled, onclick: async (e) => {
      e.target.disabled = true;
      try { await fn(); } catch (err) { alert(`Download failed: ${err.message}`); } finally { e.target.disabled = false; }
    }, text: label });
  return [
    btn("HDF5 result", "dl-h5", () => download(`jobs/${enc}/result.h5`, `${id}.h5`)),
    btn("Curves (CSV)", "dl-csv", () => download(`jobs/${enc}/curves.csv`, `${id}-curves.csv`)),
    btn("Summary (JSON)", "dl-json", () => download(`jobs/${enc}/summary.json`, `${id}-summary.json`)),
    // one particle state (docs/results.md): the peak for ParaView, the end for LAMMPS / OVITO
    btn("Particles at Σ_max (VTU)", "dl-vtu", () => download(`jobs/${enc}/export.vtu?state=peak`, `${id}-peak.vtu`)),
    btn("Final state (LAMMPS)", "dl-lammps",
      () => download(`jobs/${enc}/export.data?state=final`, `${id}-final.data`)),
    btn("Stress–strain (PNG)", "dl-png", async () => downloadPng(stressDiv, `${id}-stress-strain`),
      stressDiv.dataset.state === "ready"),
  ];
}
