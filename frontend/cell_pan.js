// The deformed cell's pan (issue 22): a mouse drag on the plot moves the view by the viewer's own code,
// at most once an animation frame (Plotly.relayout of the two axis ranges), and while the view moves it
// draws a level of detail: the particles inside the view and a margin around it and, where more than
// the drag's budget of points remain, a deterministic subsample that keeps every class (one trace each:
// a broken-bond count or a phase) visible. When the drag ends every particle is drawn again (one
// Plotly.react), so a view at rest always shows every particle in range. While a subsample is drawn the
// plot says so (a small note in its corner) and the div carries data-lod="pan" and data-drawn (the
// points drawn) and data-pan-budget (the drag's budget of points).
//
// Why: a frame's time is the drawing of the points, not the page's code. A Chrome trace of plotly's
// pan of 80,000 particles in headless Chromium with software WebGL (SwiftShader), 220 ms a frame:
// about 200 ms in the GPU process running the WebGL draw, which the page waits for, 11 ms of
// JavaScript. About 3 µs a point drawn (tests/frontend/test_cell_viewer.py, 2 busy cores): 80,000
// points 210-270 ms a frame, 8,000 41-44 ms, 6,000 34-35 ms, 4,000 24-33 ms, 2,000 19-23 ms. plotly's
// own pan draws every point on every mousemove. Left to plotly (every point drawn): a touch drag, a
// shift-drag (its zoom box) or ctrl-drag, the scroll zoom.
//
// The budget adapts to the machine (a software rasteriser's frame scales with the CPU: the same 4,000
// points took 45-56 ms a frame on a 2-core machine 4x slower per core): the drag measures its own
// frame intervals (the time from a frame that moved the view to the next frame, where the pointer moved
// on at once: a frame counter ticks every animation frame of the drag, so a pause of the pointer is no
// slow frame; nor is the frame that swapped in a new subsample) and, when the median of
// FRAMES_JUDGED frames is over FRAME_BUDGET_MS, draws fewer points from the next frame on
// (nextBudget: in proportion, at most a quarter as many, never below MIN_PAN_POINTS). Where frames stay
// slow at that floor, or are over twice the target at any budget (wantLowres: a busy machine, where the
// frame's fixed cost, the WebGL canvas rasterised in software and the relayout's JavaScript, is most
// of it; measured 60-90 ms at 500 points with both cores busy), the canvas is drawn at LOW_RES of its
// pixel ratio until the drag ends (a quarter of the pixels: 42-61 -> 32-39 ms a frame at 500 points in
// one drag; the switch, a new plot of the canvas, costs one frame of 300-350 ms). The budget only falls during a drag (no back and forth
// while the pointer moves); the next drag starts from it (and at the lower resolution if this one ended
// there), raised again by RAISE, at full resolution, when the last frames were well under the target
// (below RAISE_BELOW of it). When the drag ends every particle is drawn at the full resolution.

const PAN_POINTS = 4000; // the most particles drawn while a drag moves the view (about 30 ms, see above)
const MIN_PAN_POINTS = 500; // the fewest: the cell's shape still reads at this many
const FRAME_BUDGET_MS = 35; // the target frame interval while dragging (the 50 ms, with room)
const FRAMES_JUDGED = 3; // frames drawn at one budget before their median is judged
const RAISE = 1.5; // the next drag's budget after a drag whose last frames were fast
const RAISE_BELOW = 0.5; // ... below this share of FRAME_BUDGET_MS
const LOW_RES = 0.5; // of the canvas's pixel ratio, while frames are slow at MIN_PAN_POINTS
const MARGIN = 1; // drawn while dragging: the view and this many view widths (heights) on each side
const FLOOR_SHARE = 0.25; // of the budget, shared equally by the classes first (a rare class stays seen)
const MIN_MOVE_PX = 3; // a press that moves less is a click (and two of them plotly's double-click reset)
const GOLDEN = 0.6180339887498949; // the rank of point j of a trace: frac((j + 1) φ⁻¹), a Weyl sequence

export { FRAME_BUDGET_MS, MIN_PAN_POINTS, PAN_POINTS };

/** The budget [points] of the next frames of a drag drawn at `budget` whose last frame intervals were
 *  `frames` [ms]: lower in proportion to the median's excess over FRAME_BUDGET_MS (at most a quarter as
 *  many, at least 10 % less, never below MIN_PAN_POINTS) when that median is over it; else the same. */
function median(values) {
  const s = values.slice().sort((a, b) => a - b);
  return s.length % 2 ? s[(s.length - 1) / 2] : (s[s.length / 2 - 1] + s[s.length / 2]) / 2;
}

export function nextBudget(budget, frames) {
  const med = median(frames);
  if (!(med > FRAME_BUDGET_MS) || budget <= MIN_PAN_POINTS) return budget;
  return Math.max(MIN_PAN_POINTS, Math.floor(budget * Math.min(0.9, Math.max(0.25, FRAME_BUDGET_MS / med))));
}

/** Whether the drag's canvas goes to LOW_RES after `frames` [ms] drawn at `budget` [points]: their
 *  median over FRAME_BUDGET_MS at the floor of points, or over twice it at any budget. */
export function wantLowres(budget, frames) {
  const med = median(frames);
  return med > 2 * FRAME_BUDGET_MS || (med > FRAME_BUDGET_MS && budget <= MIN_PAN_POINTS);
}

/** The indices of the points of one trace (arrays `x`, `y`) inside `r` = [x0, x1, y0, y1]. */
function inRegion(x, y, r) {
  const out = new Int32Array(x.length);
  let k = 0;
  for (let i = 0; i < x.length; i++) {
    if (x[i] >= r[0] && x[i] <= r[1] && y[i] >= r[2] && y[i] <= r[3]) out[k++] = i;
  }
  return out.subarray(0, k);
}

/** How many points of each class to draw, for `counts` points of each class and a `budget` [points]:
 *  every point when they fit; else a class with fewer than its floor (FLOOR_SHARE of the budget shared
 *  equally) is drawn whole, the others get the floor and the rest of the budget in proportion to their
 *  counts above it. The quotas add up to the budget. */
export function quotas(counts, budget) {
  const total = counts.reduce((a, b) => a + b, 0);
  if (total <= budget) return counts.slice();
  const floor = (FLOOR_SHARE * budget) / Math.max(1, counts.filter((c) => c > 0).length);
  const rare = counts.map((c) => c <= floor);
  let left = budget;
  let above = 0;
  counts.forEach((c, k) => {
    left -= rare[k] ? c : floor;
    if (!rare[k]) above += c - floor;
  });
  return counts.map((c, k) => (rare[k] ? c : Math.min(c, floor + (above > 0 ? (Math.max(0, left) * (c - floor)) / above : 0))));
}

/** What to draw while dragging: the `full` traces (plotly trace objects, x and y typed arrays) culled
 *  to `region` and thinned to `budget` points by quotas(): point j of a class of n in the region with
 *  quota q is kept when frac((j + 1) φ⁻¹) < q / n, so the pick is deterministic, spread evenly along the
 *  trace (about q points; a point kept at one quota is kept at any larger one) and a particle stays
 *  drawn from one region to the next. `region` null: the whole trace. A class hidden from the legend
 *  takes none of the budget. */
export function panDetail(full, region, budget = PAN_POINTS) {
  const hidden = (t) => t.visible === false || t.visible === "legendonly";
  const inside = full.map((t) => (hidden(t) ? new Int32Array(0) : region ? inRegion(t.x, t.y, region) : null));
  const counts = full.map((t, k) => (inside[k] ? inside[k].length : t.x.length));
  const q = quotas(counts, budget);
  let drawn = 0;
  const traces = full.map((t, k) => {
    const keep = q[k] / Math.max(1, counts[k]);
    const idx = [];
    for (let m = 0; m < counts[k]; m++) {
      const j = inside[k] ? inside[k][m] : m;
      if (keep >= 1 || (((j + 1) * GOLDEN) % 1) < keep) idx.push(j);
    }
    drawn += idx.length;
    return { ...t, x: Float32Array.from(idx, (j) => t.x[j]), y: Float32Array.from(idx, (j) => t.y[j]) };
  });
  const total = full.reduce((n, t) => n + t.x.length, 0);
  const culled = full.some((t, k) => !hidden(t) && counts[k] < t.x.length);
  return { traces, drawn, total, region: culled ? region : null };
}

/** [x0, x1, y0, y1]: the view `want` ({xr, yr}) with MARGIN view sizes around it. */
function regionAround(want) {
  const [w, h] = [want.xr[1] - want.xr[0], want.yr[1] - want.yr[0]];
  return [want.xr[0] - MARGIN * w, want.xr[1] + MARGIN * w, want.yr[0] - MARGIN * h, want.yr[1] + MARGIN * h];
}

function contains(r, want) {
  return !r || (want.xr[0] >= r[0] && want.xr[1] <= r[1] && want.yr[0] >= r[2] && want.yr[1] <= r[3]);
}

function noteOf(detail) {
  return { text: `panning: ${detail.drawn.toLocaleString("en")} of ${detail.total.toLocaleString("en")} particles drawn${
    detail.lowres ? ", at half resolution" : ""}`,
    xref: "paper", yref: "paper", x: 1, y: 1, xanchor: "right", yanchor: "top", showarrow: false,
    font: { size: 11, color: "#5f6b73" }, bgcolor: "rgba(255,255,255,0.75)", name: "cell-pan-note" };
}

/** The layout with the axis ranges of `want` and, while a subsample is drawn, its note. */
function layoutWith(layout, want, detail) {
  const annotations = (layout.annotations || []).filter((a) => a.name !== "cell-pan-note");
  if (detail && (detail.drawn < detail.total || detail.lowres)) annotations.push(noteOf(detail));
  return { ...layout, annotations, xaxis: { ...layout.xaxis, range: want.xr, autorange: false },
    yaxis: { ...layout.yaxis, range: want.yr, autorange: false } };
}

function mark(div, drawn, lod) {
  div.dataset.drawn = String(drawn);
  div.dataset.lod = lod;
}

const warn = (what) => (err) => console.warn(`${what} failed:`, err?.message || err);

/** Notes the interval [ms] since the drag's last drawn frame where it measures a drawing (module
 *  comment): that frame was the last one (p.ticks, the frame counter, moved by one) and drew no new
 *  subsample. Judged every FRAMES_JUDGED such frames: p.budget falls by nextBudget() when they were slow. */
function judge(p, now) {
  const [prev, prevTick, swapped] = [p.frameAt, p.frameTick, p.swapped];
  [p.frameAt, p.frameTick, p.swapped] = [now, p.ticks, false];
  if (prev === null || swapped || p.ticks - prevTick !== 1) return;
  p.frames.push(now - prev);
  if (p.frames.length < FRAMES_JUDGED) return;
  p.judged = p.frames;
  p.frames = [];
  p.lowres = p.lowres || wantLowres(p.budget, p.judged);
  p.budget = nextBudget(p.budget, p.judged);
}

/** The plot's config with the WebGL canvas at `lowres` (LOW_RES of the drag's pixel ratio) or not. */
function configOf(p, lowres) {
  return { ...p.config, plotGlPixelRatio: (p.config.plotGlPixelRatio || 1) * (lowres ? LOW_RES : 1) };
}

/** One animation frame of a drag `p`: the view at p.want, by a relayout of the ranges, or by a react
 *  with the level of detail when the view has left the region drawn, the budget fell, or none is drawn
 *  yet. */
function step(div, p) {
  p.raf = 0;
  const want = p.want;
  if (!want || want === p.shown || div._cellPan !== p) return;
  if (p.busy) { // plotly is still on the last frame's view: try again next frame
    p.raf = requestAnimationFrame(() => step(div, p));
    return;
  }
  judge(p, performance.now());
  p.shown = want;
  const lod = (p.total > p.budget || p.lowres) && (!p.detail || p.detail.budget !== p.budget
    || p.detail.lowres !== p.lowres || !contains(p.detail.region, want));
  if (lod) {
    p.detail = { ...panDetail(p.full, regionAround(want), p.budget), budget: p.budget, lowres: p.lowres };
    p.swapped = true;
    mark(div, p.detail.drawn, "pan");
    div.dataset.panBudget = String(p.budget);
    div.dataset.lowres = p.lowres ? "1" : "0";
    p.busy = window.Plotly.react(div, p.detail.traces, layoutWith(div.layout, want, p.detail),
      p.lowres || p.resLowered ? configOf(p, p.lowres) : undefined);
    p.resLowered = p.resLowered || p.lowres;
  } else {
    p.busy = window.Plotly.relayout(div, { "xaxis.range": want.xr, "yaxis.range": want.yr });
  }
  p.busy.catch(warn("pan")).finally(() => { p.busy = null; });
}

/** The budget the next drag on `div` starts from: this drag's, raised by RAISE (up to PAN_POINTS) when
 *  its last frames judged were all well under FRAME_BUDGET_MS. */
function keepBudget(div, p) {
  const fast = p.judged.length > 0 && p.judged.every((f) => f < RAISE_BELOW * FRAME_BUDGET_MS);
  div._panBudget = fast ? Math.min(PAN_POINTS, Math.floor(p.budget * RAISE)) : p.budget;
  div._panLowres = p.lowres && !fast;
}

/** The drag ended: the last view, with every particle drawn again when a subsample was. */
async function finish(div, p) {
  if (p.raf) cancelAnimationFrame(p.raf);
  await p.busy;
  if (div._cellPan !== p) return; // a new drawing (drawCell) replaced the traces meanwhile
  div._cellPan = null;
  keepBudget(div, p);
  const want = p.want;
  if (p.detail) { // every particle, at the full resolution again
    await window.Plotly.react(div, p.full, layoutWith(div.layout, want || { xr: p.xr, yr: p.yr }, null),
      p.resLowered ? configOf(p, false) : undefined).catch(warn("redraw"));
    div.dataset.lowres = "0";
  } else if (want && want !== p.shown) {
    await window.Plotly.relayout(div, { "xaxis.range": want.xr, "yaxis.range": want.yr }).catch(warn("pan"));
  }
  if (div._cellPan === null) mark(div, p.total, "full");
}

/** A press on the plot area in pan mode starts a drag (state in div._cellPan); others stay plotly's. */
function press(div, e) {
  const fl = div._fullLayout;
  const s = fl?._size;
  if (e.button !== 0 || !e.isPrimary || e.pointerType === "touch" || e.shiftKey || e.ctrlKey || e.metaKey
    || fl?.dragmode !== "pan" || !e.target.closest?.(".nsewdrag") || !s || !div.data?.length || div._cellPan) return;
  e.preventDefault(); // no mousedown follows: plotly's own pan (every point on every move) stays out
  const [xr, yr] = [fl.xaxis.range.slice(), fl.yaxis.range.slice()];
  const p = { id: e.pointerId, cx: e.clientX, cy: e.clientY, xr, yr, ux: (xr[1] - xr[0]) / s.w, uy: (yr[1] - yr[0]) / s.h,
    full: div.data, total: div.data.reduce((n, t) => n + (t.x?.length || 0), 0), moved: false, raf: 0, busy: null,
    want: null, shown: null, detail: null, budget: div._panBudget || PAN_POINTS, frameAt: null, frameTick: 0,
    ticks: 0, swapped: false, frames: [], judged: [], lowres: Boolean(div._panLowres), resLowered: false,
    config: { ...div._context } };
  div._cellPan = p;
  const tick = () => { // the drag's frame counter (judge): one a frame until the drag ends
    if (div._cellPan !== p) return;
    p.ticks++;
    requestAnimationFrame(tick);
  };
  requestAnimationFrame(tick);
  const move = (ev) => {
    if (ev.pointerId !== p.id || div._cellPan !== p) return;
    const [dx, dy] = [ev.clientX - p.cx, ev.clientY - p.cy];
    if (!p.moved && Math.hypot(dx, dy) < MIN_MOVE_PX) return;
    p.moved = true;
    p.want = { xr: [xr[0] - dx * p.ux, xr[1] - dx * p.ux], yr: [yr[0] + dy * p.uy, yr[1] + dy * p.uy] };
    if (!p.raf) p.raf = requestAnimationFrame(() => step(div, p));
  };
  const end = (ev) => {
    if (ev.pointerId !== p.id) return;
    window.removeEventListener("pointermove", move);
    window.removeEventListener("pointerup", end);
    window.removeEventListener("pointercancel", end);
    if (p.moved) finish(div, p);
    else if (div._cellPan === p) div._cellPan = null;
  };
  window.addEventListener("pointermove", move);
  window.addEventListener("pointerup", end);
  window.addEventListener("pointercancel", end);
}

/** A double-click on the plot area in pan mode fits the cell again (plotly's reset, which it no longer
 *  sees: its own double-click counts the mousedowns that press() holds back). */
function reset(div, e) {
  if (div._fullLayout?.dragmode !== "pan" || !e.target.closest?.(".nsewdrag") || e.shiftKey || e.ctrlKey) return;
  window.Plotly.relayout(div, { "xaxis.autorange": true, "yaxis.autorange": true }).catch(warn("reset"));
}

/** The viewer's pan on `div` (once per div); cancelPan() drops a drag in progress (a new drawing). */
export function attachPan(div) {
  if (div._cellPanAttached) return;
  div._cellPanAttached = true;
  div.addEventListener("pointerdown", (e) => press(div, e), { capture: true });
  div.addEventListener("dblclick", (e) => reset(div, e));
}

export function cancelPan(div) {
  if (div._cellPan?.raf) cancelAnimationFrame(div._cellPan.raf);
  div._cellPan = null;
}
