// The hash router: #/<section>/<id>?<query> to a page function. A page function takes the main
// element (and its id or query), appends its page, and returns its teardown (stops its polling),
// which runs before the next page. A new page: a module in pages/ and one line in PAGES.

import { clear } from "./dom.js";
import { pageCompare } from "./pages/compare.js";
import { pageJob } from "./pages/job.js";
import { pageJobs } from "./pages/jobs.js";
import { pageStudies } from "./pages/studies.js";
import { pageStudy } from "./pages/study.js";
import { pageSubmit } from "./pages/submit.js";
import { errorPanel } from "./ui.js";

/** section -> (app, id, params) => teardown; `id` is the decoded second part of the path, if any. */
const PAGES = {
  submit: (app, id, params) => pageSubmit(app, params),
  compare: (app, id, params) => pageCompare(app, (params.get("ids") || "").split(",").filter(Boolean), { errorPanel }),
  jobs: (app, id, params) => (id ? pageJob(app, id) : pageJobs(app, params)),
  studies: (app, id, params) => (id ? pageStudy(app, id, params) : pageStudies(app)),
};

let cleanup = null; // the current page's teardown

export function stopPage() {
  if (cleanup) cleanup();
  cleanup = null;
}

/** Show the page of the current address in `app` (an unknown section shows the jobs). */
export function route(app) {
  stopPage();
  const hash = location.hash.replace(/^#\/?/, "");
  const [path, query] = hash.split("?");
  const params = new URLSearchParams(query || "");
  const parts = path.split("/").filter(Boolean);
  const section = parts[0] || "jobs";
  for (const a of document.querySelectorAll("#nav a")) a.classList.toggle("active", a.dataset.nav === section);
  window.scrollTo(0, 0);
  clear(app);
  const page = PAGES[section] || ((el) => pageJobs(el, params));
  try {
    cleanup = page(app, parts[1] ? decodeURIComponent(parts[1]) : null, params);
  } catch (err) {
    console.error(err);
    app.append(errorPanel(err));
  }
}
