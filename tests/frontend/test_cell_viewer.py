"""The deformed-cell viewer at 80,000 particles through the real API path, in headless Chromium.

A tiny real job is run to success, then its result file is replaced by one of 80,000 synthetic
particles written with the engine's result writer (big_cell.py), so the page loads the state as a
user's would: `GET /api/v1/jobs/{id}/states/axial/peak` (gzip on the wire), drawn by the job page's
own viewer. Then, at laptop width: a drag pan timed frame by frame (all three z-layers projected, then
one z-layer), what is drawn while it moves (the level of detail of cell_pan.js, and its note) and after
it ends (every particle in the axis range), a drag with the real mouse, the marker size following a
zoom, the bytes on the wire; at phone width: the same view drawn; no console error. Screenshots go to
the temporary folder of test_dashboard.shots_dir (never docs/screenshots).
"""

from __future__ import annotations

import json
import re
import sqlite3
import statistics
import time
from pathlib import Path

import httpx
import numpy as np
import pytest
from big_cell import write_big_result
from playwright.sync_api import Page, expect
from test_dashboard import JOB_TIMEOUT_MS, LAPTOP, PHONE, assert_clean, auth, login, shots_dir

from contract.integrity import file_sha256
from contract.jobfiles import JobFiles

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(400)]

ROOT = Path(__file__).resolve().parents[2]

N = 80_000
PAN_FRAMES = 40  # frames timed, after WARMUP untimed ones (the first frames swap in the level of detail)
WARMUP = 3
# The budget: a pan under 50 ms a frame (20 frames a second, where a drag still feels attached
# to the pointer), asserted on the median frame of the drag. Where a frame's time goes (a Chrome trace
# of the old pan, a Plotly.relayout a frame with every point drawn, 220 ms a frame): about 200 ms in the
# GPU process running the WebGL draw in SwiftShader (headless --disable-gpu: a CPU rasteriser), which
# the renderer waits for (GLES2::ReadPixels in its commit), 11 ms in the relayout's JavaScript; a frame
# costs about 3 µs a point drawn. So the viewer pans by its own code (cell_pan.js: one relayout of the
# ranges an animation frame) and draws at most PAN_POINTS (4,000) particles while the view moves.
# Measured with this test (2 cores shared with other sessions' engine runs, load average 1.0-3.4): drag
# pan frame medians 24-33 ms (p90 33-48 ms) in seven runs, page JavaScript 6-8 ms a frame, one z-layer
# 26-33 ms; budgets of 2,000 / 6,000 / 8,000 points gave 19-23 / 34-35 / 41-44 ms. The old full-detail
# pan (a relayout a frame, every point), run alternately with it: medians 230-246 ms (p90 268-277 ms);
# 129 ms on a clean machine and 382 ms on a busy one (issue 22). 50 ms is 1.5 times the highest median
# measured, room for a busier machine, and the budget; the p90 is not held to it (it reached
# 48 ms), only to HEADLESS_FRAME_MS, a net for a gross regression. The zoomed-in drag below (markers
# 8x larger, the region picked again every third frame) measured medians 34-47 ms, p90 53-68 ms: held
# to the net only.
# The frame interval is mostly SwiftShader's CPU rasterising, so it scales with the machine: on a 2-core
# machine ~4x slower per core (twelfth session) the same 4,000-point drag gave medians 45 ms (all layers)
# and 56 ms (one z-layer). So the viewer's budget adapts (cell_pan.js, nextBudget): the drag measures its
# own frames and draws fewer points while their median is over FRAME_BUDGET_MS (35 ms), down to
# MIN_PAN_POINTS, and then (or at once, over twice the target) draws the canvas at half resolution; the
# median frame is held to the 50 ms, the page's JavaScript a frame to 50 ms too. Measured on a
# 2-core machine with both cores busy (another session's engine run and test suite, load average 2.3-4):
# fewer points alone gave medians 38.8-92 ms (at 500 points 42-61 ms a frame: the fixed cost, the page's
# JavaScript alone 12-35 ms); with the resolution step 40.7 and 48.0 ms (one z-layer 28.2 ms).
PAN_FRAME_MS = 50.0
HEADLESS_FRAME_MS = 1500.0
# the viewer's budget of points while a drag moves the view (its quotas add up to it; the pick keeps about
# that many), read from the module so that the two never differ
_PAN_JS_SRC = (ROOT / "frontend" / "cell_pan.js").read_text()
PAN_POINTS, MIN_PAN_POINTS, FRAME_BUDGET_MS = (
    int(re.search(rf"^const {name} = (\d+);", _PAN_JS_SRC, re.M)[1])
    for name in ("PAN_POINTS", "MIN_PAN_POINTS", "FRAME_BUDGET_MS"))
# The full-detail redraw after the drag ends (one Plotly.react of 80,000 points): 217-377 ms measured;
# bounded at ten times that, a net for a redraw that never comes or comes per frame.
FULL_REDRAW_MS = 3000.0
TINY = {"name": "tiny job for the 80,000-particle viewer", "geometry": {"type": "bulk", "box_aspect": [3, 1, 1]},
        "loading": {"directions": ["axial"], "max_strain": 0.0005}, "discretization": {"particles": 300, "seed": 81}}

# A drag as the mouse makes it, one pointer move an animation frame: pointerdown on plotly's drag area
# (the middle of the plot), then each frame a pointermove `step` (2 %) of the plot's width and height further,
# five frames out and five back, so the view stays on the cell; pointerup after the last frame. The
# viewer moves the view in its own animation-frame callback, which runs before this loop's in the same
# frame: a frame's time is the interval between two of this loop's callbacks (performance.now()), the
# page's JavaScript is the time from a callback registered just before the viewer's to this loop's.
# During the drag: what is drawn (data-lod, data-drawn, the note); after it: the time until every
# particle is drawn again, and how many drawn points lie inside the axis ranges.
PAN_JS = """async ([frames, warmup, step]) => {
    const div = document.querySelector('#plot-cell');
    const raf = () => new Promise((r) => requestAnimationFrame(() => r(performance.now())));
    await raf(); await raf();
    const box = div.querySelector('.nsewdrag').getBoundingClientRect();
    // each event at plotly's drag area as it is then (a change of the canvas's resolution redraws the plot)
    const ev = (type, x, y) => div.querySelector('.nsewdrag').dispatchEvent(new PointerEvent(type, {bubbles: true,
        cancelable: true, composed: true, pointerId: 7, isPrimary: true, pointerType: 'mouse', clientX: x, clientY: y,
        button: type === 'pointermove' ? -1 : 0, buttons: type === 'pointerup' ? 0 : 1}));
    let x = box.left + box.width / 2, y = box.top + box.height / 2;
    ev('pointerdown', x, y);
    const intervals = [], js = [], drawn = [], lod = [], warm = [], budget = [], lowres = [];
    let prev = null, pre = null;
    for (let k = 0; k < frames + warmup; k++) {
        const t = await raf();
        if (prev !== null && k > warmup) {
            intervals.push(t - prev);
            js.push(t - pre);
            drawn.push(Number(div.dataset.drawn));
            budget.push(Number(div.dataset.panBudget));
            lowres.push(div.dataset.lowres === '1');
            lod.push(div.dataset.lod);
        } else if (prev !== null) {
            warm.push(t - prev);  // the first frames: the level of detail swapped in (one Plotly.react)
        }
        prev = t;
        const s = (k % 10) < 5 ? 1 : -1;
        x += s * step * box.width; y += s * step * box.height;
        requestAnimationFrame(() => { pre = performance.now(); });  // registered before the viewer's
        ev('pointermove', x, y);
    }
    await raf(); await raf();
    const note = [...div.querySelectorAll('.annotation-text')].map((a) => a.textContent);
    const t0 = performance.now();
    ev('pointerup', x, y);
    while (div.dataset.lod !== 'full' && performance.now() - t0 < 20000) await raf();
    const full = (await raf()) - t0;
    const [x0, x1] = div._fullLayout.xaxis.range, [y0, y1] = div._fullLayout.yaxis.range;
    let inside = 0, points = 0;
    for (const tr of div.data) {
        points += tr.x.length;
        for (let i = 0; i < tr.x.length; i++) {
            if (tr.x[i] >= x0 && tr.x[i] <= x1 && tr.y[i] >= y0 && tr.y[i] <= y1) inside++;
        }
    }
    const canvas = div.querySelector('.gl-container canvas');
    return {intervals, js, drawn, budget, lowres, lod, note, warm, full, inside, points, range: [x0, x1, y0, y1],
            after: {lod: div.dataset.lod, drawn: Number(div.dataset.drawn), lowres: div.dataset.lowres,
                    canvas: canvas.width === Math.round(div._fullLayout.width * window.devicePixelRatio),
                    note: [...div.querySelectorAll('.annotation-text')].map((a) => a.textContent)},
            traces: div.data.length, size: div._fullData[0].marker.size};
}"""


def pct(values: list[float], q: float) -> float:
    """The q-quantile (nearest rank) of `values`."""
    s = sorted(values)
    return s[min(len(s) - 1, max(0, round(q * len(s) + 0.5) - 1))]


@pytest.fixture(scope="module")
def big_job(service) -> str:
    """A finished tiny job whose result file now holds 80,000 particles; its id. The swapped file's
    SHA-256 is recorded where the worker records it (outcome.json and the registry row), as an
    operator restoring a result would: the API verifies a result against it before serving."""
    r = httpx.post(f"{service.base}/api/v1/jobs", json=TINY, headers=auth(service), timeout=30)
    assert r.status_code == 202, r.text
    job_id = r.json()["id"]
    deadline = JOB_TIMEOUT_MS / 1000

    def status() -> str:
        return httpx.get(f"{service.base}/api/v1/jobs/{job_id}", headers=auth(service), timeout=30).json()["status"]

    t0 = time.monotonic()
    while (s := status()) not in ("succeeded", "failed", "cancelled") and time.monotonic() - t0 < deadline:
        time.sleep(0.3)
    assert s == "succeeded", s
    assert service.data is not None, "needs the test's own service (its data directory)"
    files = JobFiles.of(service.data, job_id)
    write_big_result(files.result, N)
    digest = file_sha256(files.result)
    outcome = json.loads(files.outcome.read_text())
    files.outcome.write_text(json.dumps({**outcome, "result_sha256": digest}))
    # the service runs without DATABASE_URL: its registry is the data directory's SQLite file
    # (contract.config.database_url)
    with sqlite3.connect(service.data / "registry.sqlite") as db:
        assert db.execute("UPDATE jobs SET result_sha256 = ? WHERE id = ?", (digest, job_id)).rowcount == 1
    return job_id


def test_80000_particles_pan_zoom_and_bytes(page: Page, service, console, big_job: str) -> None:
    states = f"{service.base}/api/v1/jobs/{big_job}/states/axial/peak"
    plain = httpx.get(states, headers={**auth(service), "Accept-Encoding": "identity"}, timeout=60)
    assert plain.status_code == 200 and plain.json()["n"] == N, plain.text[:300]
    login(page, service)
    page.goto(f"{service.base}/#/jobs/{big_job}")
    expect(page.locator("#page-job")).to_have_attribute("data-status", "succeeded", timeout=JOB_TIMEOUT_MS)
    page.click("#open-cell")
    cell = page.locator("#plot-cell")
    expect(cell).to_have_attribute("data-state", "ready", timeout=60_000)
    expect(cell).to_have_attribute("data-points", str(N))
    wire = page.evaluate("""() => performance.getEntriesByType('resource')
        .filter((e) => e.name.includes('/states/axial/peak'))
        .map((e) => ({transfer: e.transferSize, encoded: e.encodedBodySize, decoded: e.decodedBodySize}))""")
    assert wire, "the page fetched no state"

    state = plain.json()
    ms = page.evaluate(PAN_JS, [PAN_FRAMES, WARMUP, 0.02])
    frames = ms["intervals"]
    median, p90 = statistics.median(frames), pct(frames, 0.9)
    js_median, js_p90 = statistics.median(ms["js"]), pct(ms["js"], 0.9)
    print(f"\n{N:,} particles, {ms['traces']} traces, marker {ms['size']} px: drag pan frame median {median:.1f} ms, "
          f"p90 {p90:.1f} ms (page JS median {js_median:.1f} ms, p90 {js_p90:.1f} ms), {ms['drawn'][0]:,} to "
          f"{ms['drawn'][-1]:,} points drawn while moving; every point again {ms['full']:.0f} ms after the drag; "
          f"state {len(plain.content):,} bytes as JSON, {wire[0]['encoded']:,} on the wire")
    print("frames: " + ", ".join(f"{f:.0f}" for f in frames) + "; the first (untimed): "
          + ", ".join(f"{f:.0f}" for f in ms["warm"]))
    assert median < PAN_FRAME_MS and js_median < PAN_FRAME_MS and p90 < HEADLESS_FRAME_MS, ms
    assert_pan_detail(ms, N)
    assert_all_in_range(ms, state, N)

    # the WebGL canvases at the screen's pixel ratio, not plotly's default of twice it (4x the pixels)
    canvas = page.evaluate("""() => { const d = document.querySelector('#plot-cell');
        const c = d.querySelector('.gl-container canvas');
        return {canvas: c.width, layout: d._fullLayout.width, dpr: window.devicePixelRatio}; }""")
    assert canvas["canvas"] == round(canvas["layout"] * canvas["dpr"]), canvas

    # one z-layer of the three (the viewer's decimation by layer): about a third of the points, thinned
    # to the same budget while the view moves
    page.select_option("#cell-layer", "0")
    expect(cell).to_have_attribute("data-layer", "0")
    layer = int(cell.get_attribute("data-points") or 0)
    one = page.evaluate(PAN_JS, [PAN_FRAMES // 2, WARMUP, 0.02])
    print(f"one z-layer ({layer:,} particles): drag pan frame median {statistics.median(one['intervals']):.1f} ms, "
          f"p90 {pct(one['intervals'], 0.9):.1f} ms, {one['drawn'][0]:,} to {one['drawn'][-1]:,} drawn while moving")
    assert 0 < layer < N / 2 and statistics.median(one["intervals"]) < PAN_FRAME_MS, one
    assert_pan_detail(one, layer)
    page.select_option("#cell-layer", "all")
    expect(cell).to_have_attribute("data-points", str(N))

    real_mouse_drag(page, state)

    # the bytes on the wire: gzip (backend.compression), the same JSON once decoded
    assert wire[0]["decoded"] == len(plain.content), wire
    assert wire[0]["encoded"] < wire[0]["decoded"] / 3, wire  # measured 4.0x smaller at zlib level 5

    # zoom in 8x about the cell's centre: the markers grow to the particles' diameter in data units
    zoom = page.evaluate("""async () => {
        const div = document.querySelector('#plot-cell');
        const [x0, x1] = div._fullLayout.xaxis.range, [y0, y1] = div._fullLayout.yaxis.range;
        const before = div._fullData[0].marker.size;
        const cx = div._cellBox[0] * 5e5, cy = div._cellBox[1] * 5e5, hx = (x1 - x0) / 16, hy = (y1 - y0) / 16;
        await window.Plotly.relayout(div, {'xaxis.range': [cx - hx, cx + hx], 'yaxis.range': [cy - hy, cy + hy]});
        const t0 = performance.now();
        while (div._fullData[0].marker.size === before && performance.now() - t0 < 10000) {
            await new Promise((r) => setTimeout(r, 50));
        }
        const xr = div._fullLayout.xaxis.range;
        return {before, after: div._fullData[0].marker.size, pxPerUm: div._fullLayout._size.w / (xr[1] - xr[0]),
                rMean: div.layout.meta.rMean};
    }""")
    expected = 2 * zoom["rMean"] * 1e6 * zoom["pxPerUm"]  # the mean diameter [µm] at the view's px per µm
    assert zoom["after"] == pytest.approx(expected, rel=0.05), zoom  # 0.1 px rounding, at > 10 px
    assert zoom["after"] == pytest.approx(8 * zoom["before"], rel=0.1), zoom  # 8x the zoom, 8x the marker
    # zoomed in, a drag two views away and back: the particles of the view and its margin are drawn,
    # thinned to the budget, picked again each time the view leaves that region; all in range after
    far = page.evaluate(PAN_JS, [20, WARMUP, 0.4])
    print(f"zoomed in 8x, a drag of 2 views: frame median {statistics.median(far['intervals']):.1f} ms, p90 "
          f"{pct(far['intervals'], 0.9):.1f} ms, drawn while moving {sorted(set(far['drawn']))}, budgets "
          f"{sorted(set(far['budget']))}")
    assert set(far["lod"]) == {"pan"} and len(set(far["drawn"])) > 1, far
    assert all(0 < d <= 1.05 * PAN_POINTS for d in far["drawn"]) and far["after"]["drawn"] == N, far
    assert far["full"] < FULL_REDRAW_MS and statistics.median(far["intervals"]) < HEADLESS_FRAME_MS, far
    assert_all_in_range(far, state, N)
    page.dblclick("#plot-cell .nsewdrag")  # plotly's reset: keepScale fits the cell again, markers back
    page.wait_for_function("""(b) => Math.abs(document.querySelector('#plot-cell')._fullData[0].marker.size - b)
        <= 0.05 * b""", arg=zoom["before"])

    # phone width: the same 80,000 particles drawn in the narrower plot, no console error
    page.set_viewport_size(PHONE)
    page.wait_for_function("""() => { const d = document.querySelector('#plot-cell');
        return window.innerWidth === 390 && d._fullLayout.width <= 390 && d.dataset.points === '80000'; }""")
    expect(page.locator("#plot-cell .gl-container canvas").first).to_be_attached()
    shots = shots_dir()
    shots.mkdir(parents=True, exist_ok=True)
    page.locator("#plot-cell").screenshot(path=str(shots / "cell-80000-phone.png"))
    page.set_viewport_size(LAPTOP)
    page.locator("#plot-cell").screenshot(path=str(shots / "cell-80000-laptop.png"))
    assert_clean(console)


def assert_pan_detail(ms: dict, total: int) -> None:
    """While the drag moved the view: a subsample drawn (data-lod "pan") of about the drag's budget of
    points on every frame (quotas add up to it; the pick keeps about that many), the budget at most
    PAN_POINTS and never rising during the drag (cell_pan.js lowers it while frames are slow, then the
    canvas's resolution, never back during a drag; one region: the fitted cell lies inside the view
    and its margin), and said on the plot; after it: every particle again at the full resolution
    (the canvas at the screen's pixel ratio), the note gone."""
    assert set(ms["lod"]) == {"pan"}, ms["lod"]
    budget, drawn = ms["budget"], ms["drawn"]
    assert all(a >= b for a, b in zip(budget, budget[1:], strict=False)), budget
    assert MIN_PAN_POINTS <= budget[-1] and budget[0] <= PAN_POINTS, budget
    assert all(0.9 * b < d <= 1.05 * b for b, d in zip(budget, drawn, strict=True)), (budget, drawn)
    lowres = ms["lowres"]
    assert all(a <= b for a, b in zip(lowres, lowres[1:], strict=False)), lowres
    half = ", at half resolution" if lowres[-1] else ""
    assert ms["note"] == [f"panning: {drawn[-1]:,} of {total:,} particles drawn{half}"], ms["note"]
    assert ms["full"] < FULL_REDRAW_MS, ms["full"]
    assert ms["after"] == {"lod": "full", "drawn": total, "lowres": "0", "canvas": True, "note": []}, ms["after"]
    assert ms["points"] == total, ms["points"]


def inside(state: dict, rng: list[float]) -> int:
    """The particles of `state` (all layers) inside `rng` = [x0, x1, y0, y1] [µm], at the float32 the
    page draws them at (cellFigure: Float32Array of the µm values)."""
    x = np.asarray(state["x"]) * 1e6
    y = np.asarray(state["y"]) * 1e6
    x, y = x.astype(np.float32).astype(float), y.astype(np.float32).astype(float)
    return int(np.count_nonzero((x >= rng[0]) & (x <= rng[1]) & (y >= rng[2]) & (y <= rng[3])))


def assert_all_in_range(ms: dict, state: dict, total: int) -> None:
    """After the drag: the points drawn inside the axis ranges are the state's particles inside them
    (counted here from the JSON the API sent), and the view is on the cell."""
    want = inside(state, ms["range"])
    assert ms["inside"] == want, (ms["inside"], want, ms["range"])
    assert 0 < want <= total, want


def real_mouse_drag(page: Page, state: dict) -> None:
    """A drag with Playwright's mouse (trusted events): the viewer pans, not plotly (whose own pan
    would set `_dragging` and draw every point on every move), the view follows the pointer exactly
    (its scale kept), and when the button is released every particle in range is drawn."""
    div = "document.querySelector('#plot-cell')"
    page.locator("#plot-cell").scroll_into_view_if_needed()  # the mouse acts in the viewport
    box = page.locator("#plot-cell .nsewdrag").bounding_box()
    assert box
    before = page.evaluate(f"""() => {{ const d = {div}; return {{xr: d._fullLayout.xaxis.range.slice(),
        yr: d._fullLayout.yaxis.range.slice(), w: d._fullLayout._size.w, h: d._fullLayout._size.h}}; }}""")
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    for k in range(1, 6):
        page.mouse.move(x - 24 * k, y + 8 * k)
    page.wait_for_function(f"() => {div}.dataset.lod === 'pan'")
    during = page.evaluate(f"() => ({{plotly: Boolean({div}._dragging), drawn: Number({div}.dataset.drawn)}})")
    page.mouse.up()
    page.wait_for_function(f"() => {div}.dataset.lod === 'full'")
    after = page.evaluate(f"""() => {{ const d = {div}; const [x0, x1] = d._fullLayout.xaxis.range;
        const [y0, y1] = d._fullLayout.yaxis.range; let n = 0;
        for (const t of d.data) for (let i = 0; i < t.x.length; i++) {{
            if (t.x[i] >= x0 && t.x[i] <= x1 && t.y[i] >= y0 && t.y[i] <= y1) n++; }}
        return {{range: [x0, x1, y0, y1], inside: n, drawn: Number(d.dataset.drawn)}}; }}""")
    assert during["plotly"] is False and 0 < during["drawn"] <= 1.05 * PAN_POINTS, during
    ux = (before["xr"][1] - before["xr"][0]) / before["w"]
    uy = (before["yr"][1] - before["yr"][0]) / before["h"]
    rng = after["range"]
    assert rng[0] == pytest.approx(before["xr"][0] + 120 * ux, abs=0.5 * ux), (before, after)  # 120 px left
    assert rng[3] == pytest.approx(before["yr"][1] + 40 * uy, abs=0.5 * uy), (before, after)  # 40 px down
    assert rng[1] - rng[0] == pytest.approx(before["xr"][1] - before["xr"][0], rel=1e-9), (before, after)
    assert after["drawn"] == N and after["inside"] == inside(state, rng), after


def test_the_pan_budget_falls_with_slow_frames(page: Page, service, console) -> None:
    """cell_pan.js's nextBudget and wantLowres, the adaptive level of detail's steps, in the page's own
    module: frames whose median is over FRAME_BUDGET_MS lower the budget in proportion (at least 10 %
    less, at most to a quarter, never under MIN_PAN_POINTS), frames under it keep it; the canvas goes
    to half resolution at the floor of points still over the target, or at once over twice it. (On a
    machine whose drag stays under the target the 80,000-particle test takes neither step: here they
    are taken on given frame times.)"""
    login(page, service)
    got = page.evaluate("""async () => { const m = await import('/cell_pan.js');
        const f = (ms) => [ms, ms, ms];
        return {budget: [m.nextBudget(4000, f(30)), m.nextBudget(4000, f(50)), m.nextBudget(4000, f(36)),
                         m.nextBudget(4000, f(200)), m.nextBudget(700, f(200)), m.nextBudget(500, f(200)),
                         m.nextBudget(4000, [20, 60, 60]), m.nextBudget(4000, [20, 30, 90])],
                lowres: [m.wantLowres(4000, f(50)), m.wantLowres(4000, f(80)), m.wantLowres(500, f(40)),
                         m.wantLowres(500, f(30)), m.wantLowres(1000, [20, 30, 200])]}; }""")
    b = FRAME_BUDGET_MS
    assert got["budget"] == [4000, int(4000 * b / 50), int(4000 * 0.9), 1000, MIN_PAN_POINTS, MIN_PAN_POINTS,
                             int(4000 * b / 60), 4000], got  # the median of three: 60, then 30
    assert got["lowres"] == [False, True, True, False, False], got
    assert_clean(console)
