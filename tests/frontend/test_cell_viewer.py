"""The deformed-cell viewer at 80,000 particles through the real API path, in headless Chromium.

A tiny real job is run to success, then its result file is replaced by one of 80,000 synthetic
particles written with the engine's result writer (big_cell.py), so the page loads the state as a
user's would: `GET /api/v1/jobs/{id}/states/axial/peak` (gzip on the wire), drawn by the job page's
own viewer. Then, at laptop width: the pan frame time in a requestAnimationFrame loop (all three z-layers
projected, then one z-layer, the viewer's decimation by layer), the marker
size following a zoom, the bytes on the wire; at phone width: the same view drawn; no console error.
Screenshots go to the temporary folder of test_dashboard.shots_dir (never docs/screenshots).
"""

from __future__ import annotations

import json
import sqlite3
import statistics
import time
import warnings

import httpx
import pytest
from big_cell import write_big_result
from playwright.sync_api import Page, expect
from test_dashboard import JOB_TIMEOUT_MS, LAPTOP, PHONE, assert_clean, auth, login, shots_dir

from contract.integrity import file_sha256
from contract.jobfiles import JobFiles

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(400)]

N = 80_000
PAN_FRAMES = 40  # frames timed, after WARMUP untimed ones (the first pan compiles plotly's code paths)
WARMUP = 3
# The budget: a pan under 50 ms a frame (20 frames a second, where a drag still feels attached
# to the pointer). Not reachable in this test's browser: headless Chromium with --disable-gpu draws
# WebGL with SwiftShader, a CPU rasteriser, on 2 cores shared with the service and other test runs.
# There a frame costs about 3-4 µs per point drawn (measured with plotly alone, no page: 1,000 points
# 20 ms, 10,000 points 90 ms, 80,000 points 360 ms at the screen's pixel ratio; 750 ms at plotly's
# default ratio of 2, which cellFigure no longer takes), so 50 ms would mean drawing under about
# 10,000 of the 80,000 particles. The 50 ms is held on what the page itself does in a frame (the
# relayout's JavaScript: measured 8-25 ms median). The whole frame is held at HEADLESS_FRAME_MS, a net
# for gross regressions only: medians of 267 ms (p90 about 300) were measured with the 2 cores to this
# test and 537 ms (p90 663) with another session's engine run beside it, so a bound near those would
# flake. The test warns, with the numbers, while the whole frame is above 50 ms, and the pixel-ratio
# optimisation is asserted directly (the canvas size), deterministically.
PAN_FRAME_MS = 50.0
HEADLESS_FRAME_MS = 1500.0
TINY = {"name": "tiny job for the 80,000-particle viewer", "geometry": {"type": "bulk", "box_aspect": [3, 1, 1]},
        "loading": {"directions": ["axial"], "max_strain": 0.0005}, "discretization": {"particles": 300, "seed": 81}}

# One pan step per animation frame: Plotly.relayout of both axis ranges (the view moved by 2 % of its
# width and height, back and forth so it stays on the cell, the scale kept), the next step in the next
# requestAnimationFrame callback. A frame's time is the interval between two callbacks (performance.now()):
# the relayout's JavaScript plus the browser's paint of the WebGL canvas before the next frame starts.
PAN_JS = """async ([frames, warmup]) => {
    const div = document.querySelector('#plot-cell');
    const raf = () => new Promise((r) => requestAnimationFrame(() => r()));
    await raf(); await raf();
    const [x0, x1] = div._fullLayout.xaxis.range, [y0, y1] = div._fullLayout.yaxis.range;
    const sx = 0.02 * (x1 - x0), sy = 0.02 * (y1 - y0);
    const intervals = [], js = [];
    let prev = null;
    for (let k = 0; k < frames + warmup; k++) {
        await raf();
        const t = performance.now();
        if (prev !== null && k > warmup) intervals.push(t - prev);
        prev = t;
        const s = (k % 10) < 5 ? (k % 5) + 1 : 5 - (k % 5);  // 1..5 then 5..1 steps out and back
        await window.Plotly.relayout(div, {'xaxis.range': [x0 + s * sx, x1 + s * sx],
                                           'yaxis.range': [y0 + s * sy, y1 + s * sy]});
        if (k >= warmup) js.push(performance.now() - t);
    }
    await raf();
    intervals.push(performance.now() - prev);
    return {intervals, js, traces: div.data.length, points: Number(div.dataset.points),
            size: div._fullData[0].marker.size};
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

    ms = page.evaluate(PAN_JS, [PAN_FRAMES, WARMUP])
    frames = ms["intervals"]
    median, p90 = statistics.median(frames), pct(frames, 0.9)
    js_median, js_p90 = statistics.median(ms["js"]), pct(ms["js"], 0.9)
    print(f"\n{N:,} particles, {ms['traces']} traces, marker {ms['size']} px: pan frame median {median:.1f} ms, "
          f"p90 {p90:.1f} ms (relayout JS median {js_median:.1f} ms, p90 {js_p90:.1f} ms); state "
          f"{len(plain.content):,} bytes as JSON, {wire[0]['encoded']:,} on the wire")
    print("frames: " + ", ".join(f"{f:.0f}" for f in frames))
    if median >= PAN_FRAME_MS:
        warnings.warn(f"the 80,000-particle pan frame is {median:.0f} ms (median; p90 {p90:.0f} ms) in headless "
                      f"software WebGL, above the issue's {PAN_FRAME_MS:.0f} ms (see PAN_FRAME_MS)", stacklevel=1)
    assert js_median < PAN_FRAME_MS, ms
    assert median < HEADLESS_FRAME_MS, ms
    # the WebGL canvases at the screen's pixel ratio, not plotly's default of twice it (4x the pixels)
    canvas = page.evaluate("""() => { const d = document.querySelector('#plot-cell');
        const c = d.querySelector('.gl-container canvas');
        return {canvas: c.width, layout: d._fullLayout.width, dpr: window.devicePixelRatio}; }""")
    assert canvas["canvas"] == round(canvas["layout"] * canvas["dpr"]), canvas

    # one z-layer of the three (the viewer's decimation by layer): about a third of the points a frame
    page.select_option("#cell-layer", "0")
    expect(cell).to_have_attribute("data-layer", "0")
    one = page.evaluate(PAN_JS, [PAN_FRAMES // 2, WARMUP])
    print(f"one z-layer ({one['points']:,} particles): pan frame median {statistics.median(one['intervals']):.1f} ms, "
          f"p90 {pct(one['intervals'], 0.9):.1f} ms")
    assert 0 < one["points"] < N / 2 and statistics.median(one["intervals"]) < HEADLESS_FRAME_MS, one
    page.select_option("#cell-layer", "all")
    expect(cell).to_have_attribute("data-points", str(N))

    # the bytes on the wire: gzip (backend.compression), the same JSON once decoded
    assert wire[0]["decoded"] == len(plain.content), wire
    assert wire[0]["encoded"] < wire[0]["decoded"] / 3, wire  # measured 4.0x smaller at zlib level 5

    # zoom in 8x about the centre: the markers grow to the particles' diameter in data units
    zoom = page.evaluate("""async () => {
        const div = document.querySelector('#plot-cell');
        const [x0, x1] = div._fullLayout.xaxis.range, [y0, y1] = div._fullLayout.yaxis.range;
        const before = div._fullData[0].marker.size;
        const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2, hx = (x1 - x0) / 16, hy = (y1 - y0) / 16;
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
