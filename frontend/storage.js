// The storage line of the jobs page (GET /api/v1/me `storage`): the signed-in user's stored results
// against their quota, how many jobs hold a result and how many of them are pinned, and the
// retention rule (docs/operations.md, "Retention, quota and pins"). The same words as `nacrelab jobs`.

import { api } from "./api.js";
import { fill, fmtBytes, h } from "./dom.js";

/** The text for the `storage` object of GET /me. */
export function storageText(st) {
  const used = st.used_bytes ?? 0;
  const quota = typeof st.quota_bytes === "number" ? st.quota_bytes : null;
  const parts = [`${fmtBytes(used)} ${quota === null ? "(no quota)" : `of a ${fmtBytes(quota)} quota`}`];
  parts.push(`${st.stored_jobs ?? 0} job${st.stored_jobs === 1 ? "" : "s"} stored, ${st.pinned_jobs ?? 0} pinned`);
  if (st.unfinished_jobs) parts.push(`about ${fmtBytes(st.reserved_bytes ?? 0)} expected from ${st.unfinished_jobs} unfinished`);
  if (st.retention_days) parts.push(`unpinned results are purged ${st.retention_days} days after their job ended`);
  return parts.join(" · ");
}

/** {el, refresh}: the line; `refresh()` asks GET /me again (the jobs page calls it when its table
 *  changes: a job ended, was pinned or purged). Hidden where the API says nothing of storage. */
export function storageLine() {
  const el = h("p", { class: "small storage-line", id: "storage-line", role: "status" });
  el.hidden = true;
  let busy = false;
  async function refresh() {
    if (busy) return;
    busy = true;
    try {
      const st = (await api("me"))?.storage;
      if (!st || typeof st !== "object") return;
      // the API's rule (backend/quota.py): stored plus what unfinished jobs are expected to store
      const over = typeof st.quota_bytes === "number" && (st.used_bytes ?? 0) + (st.reserved_bytes ?? 0) >= st.quota_bytes;
      Object.assign(el.dataset, { used: String(st.used_bytes ?? 0), quota: String(st.quota_bytes ?? ""),
        stored: String(st.stored_jobs ?? 0), pinned: String(st.pinned_jobs ?? 0), over: String(over) });
      el.classList.toggle("over", over);
      fill(el, h("strong", { text: "Stored results: " }), storageText(st),
        over ? h("span", { class: "over-note", text: " · at the quota: new jobs are refused until you delete "
          + "results you no longer need (Delete result on a job's page)" }) : null);
      el.hidden = false;
    } catch (err) {
      if (err.status !== 401) console.warn("storage failed:", err.message || err);
    } finally {
      busy = false;
    }
  }
  return { el, refresh };
}
