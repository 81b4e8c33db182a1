// The job page's storage bar: the result's stored size, Pin / Unpin (PUT / DELETE /jobs/{id}/pin: the
// retention sweep keeps a pinned result) and Delete result (DELETE /jobs/{id}/result, after a confirm
// step), or, once purged, when the result went. Each button passes the API's answer (the job record)
// to `onAnswer`, so the page shows what the API says, not what was asked.

import { api } from "../api.js";
import { fmtBytes, fmtTime, h } from "../dom.js";
import { hasPath } from "../schema.js";
import { TERMINAL } from "../ui.js";

/** The key of what the bar shows: the page re-renders it only when this changes. */
export function storageKey(job) {
  return JSON.stringify([job.status, Boolean(job.pinned), job.purged ?? null, job.stored_bytes ?? null]);
}

/** A button that calls the API and hands its answer on; on an error it says so and comes back. */
function apiButton(attrs, call, onAnswer) {
  return h("button", { type: "button", ...attrs, onclick: async (e) => {
    const btn = e.currentTarget;
    btn.disabled = true;
    try { onAnswer(await call()); } catch (err) { btn.disabled = false; alert(err.message); }
  } });
}

function purgedNote(job) {
  return h("p", { class: "notice", id: "purged-note", dataset: { purged: job.purged } },
    h("strong", { text: `Result purged ${fmtTime(job.purged)}. ` }),
    "Its files (HDF5, curves, particle states) were deleted to free space: the plots, downloads and the "
    + "cell view are gone, the record and the summary stay. Edit and resubmit the spec to compute it again.");
}

function pinButton(job, enc, onAnswer) {
  const on = Boolean(job.pinned);
  return [apiButton({ class: "secondary small", id: "pin-job", "aria-pressed": String(on), text: on ? "Unpin" : "Pin",
    title: on ? "let the retention rule purge this result again" : "keep this result through the retention sweep" },
  () => api(`jobs/${enc}/pin`, { method: on ? "DELETE" : "PUT" }), onAnswer),
  h("span", { class: "small", id: "pin-state", dataset: { pinned: String(on) },
    text: on ? "Pinned: the retention sweep keeps this result." : "Not pinned." })];
}

function purgeButton(enc, onAnswer) {
  const ask = h("span", { class: "confirm", id: "purge-ask", role: "alert" },
    h("span", { class: "small", text: "Delete the result files? The summary stays; this cannot be undone. " }),
    apiButton({ class: "danger small", id: "purge-confirm", text: "Delete" },
      () => api(`jobs/${enc}/result`, { method: "DELETE" }), onAnswer),
    h("button", { type: "button", class: "secondary small", id: "purge-cancel", text: "Keep",
      onclick: () => { ask.hidden = true; open.hidden = false; open.focus(); } }));
  ask.hidden = true;
  const open = h("button", { type: "button", class: "danger small", id: "purge-result", text: "Delete result…",
    title: "free the space this result takes (your quota)", onclick: () => { open.hidden = true; ask.hidden = false; } });
  return [open, ask];
}

/** The children of the bar for `job` (none while it is queued or running). */
export function storageControls(job, id, onAnswer) {
  if (!TERMINAL.has(job.status)) return [];
  if (job.purged) return [purgedNote(job)];
  const enc = encodeURIComponent(id);
  const bytes = job.stored_bytes;
  const size = h("span", { class: "small muted", id: "stored-size", dataset: { bytes: String(bytes ?? "") },
    text: typeof bytes === "number" ? `Stored: ${fmtBytes(bytes)}` : "Stored size not measured yet" });
  return [size,
    hasPath("/api/v1/jobs/{job_id}/pin") ? pinButton(job, enc, onAnswer) : null,
    hasPath("/api/v1/jobs/{job_id}/result") && bytes !== 0 ? purgeButton(enc, onAnswer) : null];
}
