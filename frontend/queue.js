// The queue line (GET /api/v1/queue): where your jobs stand and how many workers are live, on the
// jobs page (your first queued job) and on a queued job's page (that job).

import { api } from "./api.js";
import { fill, h } from "./dom.js";

const QUEUE_MS = 4000; // the queue moves when a job starts or ends: a few seconds are fresh enough

function workersText(n) {
  if (n === null || n === undefined) return "live workers unknown (Redis does not answer)";
  if (n === 0) return "no live worker: queued jobs wait until one starts";
  return `${n} live worker${n === 1 ? "" : "s"}`;
}

/** The text for the queue answer `q`; `jobId`: a queued job's page (else the jobs page). */
export function queueText(q, jobId = null) {
  const parts = [];
  if (jobId) {
    const mine = (q.data || []).find((e) => e.id === jobId);
    if (mine && mine.status === "queued") {
      const ahead = mine.position - 1;
      parts.push(ahead === 0 ? "next to start" : `${ahead} job${ahead === 1 ? "" : "s"} ahead of this one (${q.running} running)`);
      if (mine.in_broker) parts.push("sent to the workers");
    } else if (!mine) parts.push(`position beyond the first ${(q.data || []).length} listed`);
  } else {
    parts.push(`${q.running} running, ${q.queued} queued`);
    parts.push(q.ahead === null || q.ahead === undefined ? "none of your jobs is waiting"
      : q.ahead === 0 ? "your next job starts next" : `${q.ahead} job${q.ahead === 1 ? "" : "s"} ahead of your next one`);
  }
  parts.push(workersText(q.workers));
  return parts.join(" · ");
}

/** {el, stop}: a line that keeps itself up to date while its page is open. */
export function queueLine(jobId = null) {
  const el = h("p", { class: "small queue-line", id: "queue-line", role: "status" });
  el.hidden = true;
  let timer = null;
  let stopped = false;
  const tick = async () => {
    try {
      const q = await api("queue?limit=1000");
      if (stopped) return;
      el.hidden = false;
      el.dataset.workers = String(q.workers ?? "");
      el.dataset.ahead = String(q.ahead ?? "");
      fill(el, h("strong", { text: "Queue: " }), queueText(q, jobId));
    } catch (err) {
      if (err.status === 401) return; // the page shows the login
      console.warn("queue failed:", err.message || err);
    }
    if (!stopped) timer = setTimeout(tick, document.hidden ? QUEUE_MS * 4 : QUEUE_MS);
  };
  tick();
  return { el, stop: () => { stopped = true; clearTimeout(timer); } };
}
