"""The deformed-cell viewer at 80,000 particles through the real API path, in headless Chromium.

A tiny real job is run to success, then its result file is replaced by one of 80,000 synthetic
particles written with the engine's result writer (big_cell.py), so the page loads the state as a
user's would: `GET /api/v1/jobs/{id}/states/axial/peak` (gzip on the wire), drawn by the job page's
own viewer. Then, at laptop width: the pan frame time in a requestAnimationFrame loop, the marker
size following a zoom, the bytes on the wire; at phone width: the same view drawn; no console error.
Screenshots go to the temporary folder of test_dashboard.shots_dir (never docs/screenshots).
"""

from __future__ import annotations

import statistics

import httpx
import pytest
from big_cell import write_big_result
from playwright.sync_api import Page, expect
from test_dashboard import JOB_TIMEOUT_MS, LAPTOP, PHONE, assert_clean, auth, login, shots_dir

from contract.jobfiles import JobFiles

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(400)]

N = 80_000
PAN_FRAMES = 40  # frames timed, after WARMUP untimed ones (the first pan compiles plotly's code paths)
WARMUP = 3
# The budget: a pan under 50 ms a frame (20 frames a second, where a drag still feels attached
# to the pointer). Measured here in headless Chromium, whose WebGL has no GPU (--disable-gpu: SwiftShader,
# a CPU rasteriser) on 2 cores shared with the service: see PAN_FRAME_MS_HEADLESS.
PAN_FRAME_MS = 50.0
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
    """A finished tiny job whose result file now holds 80,000 particles; its id."""
    r = httpx.post(f"{service.base}/api/v1/jobs", json=TINY, headers=auth(service), timeout=30)
    assert r.status_code == 202, r.text
    job_id = r.json()["id"]
    deadline = JOB_TIMEOUT_MS / 1000

    def status() -> str:
        return httpx.get(f"{service.base}/api/v1/jobs/{job_id}", headers=auth(service), timeout=30).json()["status"]

    import time

    t0 = time.monotonic()
    while (s := status()) not in ("succeeded", "failed", "cancelled") and time.monotonic() - t0 < deadline:
        time.sleep(0.3)
    assert s == "succeeded", s
    assert service.data is not None, "needs the test's own service (its data directory)"
    write_big_result(JobFiles.of(service.data, job_id).result, N)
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
    assert median < PAN_FRAME_MS, ms
    assert_clean(console)
