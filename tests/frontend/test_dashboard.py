"""The dashboard in a real headless Chromium against the real service (API, Celery worker, Redis).

One session-scoped `nacrelab serve` on a free port with a temporary data directory. The tests wait
on page content, never on fixed sleeps, and each ends by asserting that the console holds no error
(the only ones allowed are the HTTP statuses a test provokes on purpose: a 422 for a bad value, a 401
for a wrong token). Screenshots of every page at laptop and phone widths go to a temporary folder
(a test run leaves the tracked files alone), or to NACRELAB_SCREENSHOTS: `make screenshots` re-takes
docs/screenshots/.

The job is the nacre-like alumina preset (Sec. 5) at small n. The API refuses φ = 0.9 below about
9,400 particles (the interface must be at least one particle diameter thick; the bad-value test
checks that message), and a loading run at that size takes many minutes on 2 cores, so the job keeps
the preset's materials, ρ and k but takes φ = 0.75 with 2,000 particles, 3 layers through z, axial
loading, a strain cap of 0.08 % (the elastic part of the curve) and a kinetic-energy tolerance of
1e-8, tighter than the paper's Eq 8 value 1e-7, so that the loading lasts long enough to watch and to
check the ETA on (about 15 s of loading on 2 idle cores, 15 reports; 1e-7 takes 4 s, the default
1e-6 less; σ_max agrees to 1e-4 between 1e-7 and 1e-8).
The study sweeps the interface modulus × 2 seeds, both directions loaded to 0.01 % strain.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import Page, expect

from backend.quota import human
from contract.progress import (
    UNKNOWN_AHEAD,
    UNKNOWN_CHANGING,
    UNKNOWN_FINISHING,
    UNKNOWN_MEASURING,
    UNKNOWN_PAST_PEAK,
    read_trace,
)

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(300)]  # a hung page fails its test, fixtures still stop

_SHOTS: list[Path] = []  # made on the first screenshot: NACRELAB_SCREENSHOTS, else a temporary folder


def shots_dir() -> Path:
    """Where the screenshots go: `make screenshots` sets NACRELAB_SCREENSHOTS=docs/screenshots; a plain
    test run writes them to a temporary folder, never to the tracked files."""
    if not _SHOTS:
        given = os.environ.get("NACRELAB_SCREENSHOTS")
        _SHOTS.append(Path(given) if given else Path(tempfile.mkdtemp(prefix="nacrelab-screenshots-")))
    return _SHOTS[0]
JOB_TIMEOUT_MS = 150_000  # the first job of a machine may also pay the Numba compile
LAPTOP = {"width": 1366, "height": 900}
PHONE = {"width": 390, "height": 844}
WIDTHS = (1280, 390)  # the desktop and phone widths every page touched here is checked at (assert_fits)
# the reasons a capped one-direction run's live line may give for having no ETA (contract.progress)
ETA_REASONS = (UNKNOWN_MEASURING, UNKNOWN_CHANGING, UNKNOWN_AHEAD, UNKNOWN_PAST_PEAK, UNKNOWN_FINISHING)
SMALL = {"geometry.tablet_fraction": "0.75", "geometry.thickness_layers": "3", "discretization.particles": "2000",
         "loading.max_strain": "0.08"}  # see the module docstring


def shot(page: Page, name: str) -> None:
    """Screenshots at laptop then phone width (the layout reflows, plots resize), back to laptop."""
    shots = shots_dir()
    shots.mkdir(parents=True, exist_ok=True)
    page.evaluate("window.scrollTo(0, 0)")
    page.mouse.move(0, 0)  # no hover effects (plot toolbars) in the pictures
    page.screenshot(path=str(shots / f"{name}-laptop.png"), full_page=True)
    page.set_viewport_size(PHONE)
    page.wait_for_function("() => document.documentElement.scrollWidth <= window.innerWidth + 1")
    page.wait_for_function("""() => [...document.querySelectorAll('.plot-ready .main-svg')]
        .every(s => Number(s.getAttribute('width')) <= window.innerWidth)""")
    page.screenshot(path=str(shots / f"{name}-phone.png"), full_page=True)
    page.set_viewport_size(LAPTOP)


def assert_fits(page: Page) -> None:
    """At 1280 and 390 px: the page is no wider than the window (a table may scroll inside its own
    .table-wrap, the page never sideways). Plotly resizes its plots on the window's resize event, a
    frame later: the wait is for that redraw (plots no wider than the window), then the width is read."""
    for width in WIDTHS:
        page.set_viewport_size({"width": width, "height": 900})
        page.wait_for_function("""(w) => window.innerWidth === w
            && [...document.querySelectorAll('.plot-ready .main-svg')]
                .every(s => Number(s.getAttribute('width')) <= window.innerWidth)""", arg=width)
        over = page.evaluate("() => document.documentElement.scrollWidth - document.documentElement.clientWidth")
        assert over <= 0, f"the page is {over} px wider than the {width} px window"
    page.set_viewport_size(LAPTOP)


def auth(service) -> dict[str, str]:
    return {"Authorization": f"Bearer {service.token}"}


def login(page: Page, service) -> None:
    page.goto(service.url)
    expect(page.locator("#nav")).to_be_visible()


def fill(page: Page, values: dict[str, str]) -> None:
    for path, value in values.items():
        page.fill(f"#f-{path.replace('.', '-')}", value)


def assert_clean(console) -> None:  # the `console` fixture of conftest.py
    assert console.unexpected() == [], console.unexpected()


def wait_progress_above(page: Page, floor: float, done_counts: bool = False) -> float:
    """On a job page: wait until the bar shows more than `floor` percent and less than 100 (the job
    is running and the bar moved; with `done_counts`, 100 of a finished job counts too); fail at once,
    with the job's error, if the job fails."""
    handle = page.wait_for_function(
        f"""() => {{ const s = document.querySelector('#page-job')?.dataset.status;
            if (s === 'failed' || s === 'cancelled') return s;
            if (s === 'succeeded' && {'true' if done_counts else 'false'}) return 100;
            const b = document.querySelector('#job-progress [role=progressbar]');
            const v = b ? Number(b.getAttribute('aria-valuenow')) : 0; return v > {floor} && v < 100 ? v : null; }}""",
        timeout=JOB_TIMEOUT_MS)
    value = handle.json_value()
    assert not isinstance(value, str), f"the job {value}: {page.locator('#job-live').text_content()}"
    return float(value)


def test_login_token_kept_and_sign_out(page: Page, service, console) -> None:
    login(page, service)
    assert "token=" not in page.url  # taken out of the address bar ...
    assert page.evaluate("localStorage.getItem('nacrelab.token')") == service.token  # ... into the browser
    page.reload()
    expect(page.locator("#page-jobs")).to_be_visible()  # still signed in after a reload
    page.click("#sign-out")
    expect(page.locator("#login")).to_be_visible()
    assert page.evaluate("localStorage.getItem('nacrelab.token')") is None
    shot(page, "login")
    console.allow(r"status of 401")
    page.fill("#token-input", "nl_wrong")
    page.click("#token-submit")
    expect(page.locator("#login-error")).to_contain_text("not accepted")
    page.fill("#token-input", service.token)
    page.click("#token-submit")
    expect(page.locator("#page-jobs")).to_be_visible()
    assert_clean(console)


def test_bad_values_show_the_api_message_on_the_field(page: Page, service, console) -> None:
    login(page, service)
    page.click("#nav a[data-nav=submit]")
    page.click("#preset-alumina")
    expect(page.locator("#f-tablet-young_modulus")).to_have_value("400")  # GPa in the form
    expect(page.locator("#f-interface-strength")).to_have_value("530")  # MPa
    console.allow(r"status of 422")
    fill(page, {"tablet.poisson_ratio": "0.45"})
    page.click("#submit-button")
    err = page.locator("#f-tablet-poisson_ratio-error")
    expect(err).to_be_visible()
    expect(err).to_contain_text("tablet.poisson_ratio")
    expect(err).to_contain_text("0.3")  # the allowed range, as the API words it
    expect(page.locator(".field.invalid")).to_have_count(1)
    fill(page, {"tablet.poisson_ratio": "0.2", "discretization.particles": "2000"})
    page.click("#submit-button")
    err = page.locator("#f-discretization-particles-error")
    expect(err).to_contain_text("discretization.particles")
    expect(err).to_contain_text(re.compile(r"particles >= \d+"))  # the API says how many are needed
    assert not page.locator("#f-tablet-poisson_ratio-error").is_visible()
    shot(page, "submit-error")
    assert_clean(console)


def test_alumina_job_live_then_result(page: Page, service, console) -> None:
    login(page, service)
    page.click("#nav a[data-nav=submit]")
    page.click("#preset-alumina")
    page.uncheck("input[name='loading.directions.transverse']")
    fill(page, {"name": "alumina small (browser test)", **SMALL})
    # a tight tolerance (module docstring: the default finishes this small run in a second or two, too
    # fast to watch the curve grow); the field sits in the solver group's advanced controls
    page.click("summary:has-text('More solver controls')")
    fill(page, {"solver.kinetic_energy_tolerance": "1e-8"})
    # the explicit route, to watch it run: under "auto" this strain cap (below the first break) is
    # answered by one static solve, with no progress to show
    page.select_option("#f-solver-mode", "full")
    shot(page, "submit")
    with page.expect_response(re.compile(r"/api/v1/jobs$")) as resp:
        page.click("#submit-button")
    body = resp.value.json()
    assert resp.value.status in (200, 202), body
    sent = json.loads(resp.value.request.post_data or "{}")
    assert sent["tablet"]["young_modulus"] == 4.0e11 and sent["interface"]["strength"] == 5.3e8  # SI
    assert sent["geometry"]["aspect_ratio"] == 14 and sent["loading"]["max_strain"] == 0.0008
    assert sent["solver"]["kinetic_energy_tolerance"] == 1e-8 and sent["solver"]["mode"] == "full"
    job_id = body["id"]
    expect(page.locator("#page-job")).to_have_attribute("data-id", job_id)

    # live: the bar moves and the stress-strain curve grows while the job runs
    first = wait_progress_above(page, 0)
    seen = page.wait_for_function(  # the curve so far (the worker's trace, served by /live), >= 3 reports
        """() => { const s = document.querySelector('#page-job')?.dataset.status;
            if (s !== 'running') return s;
            const n = Number(document.querySelector('#page-job').dataset.livePoints || 0);
            return n >= 3 && (document.querySelector('#plot-stress').data?.[0]?.x?.length || 0) >= 3 ? n : null; }""",
        timeout=JOB_TIMEOUT_MS).json_value()
    assert isinstance(seen, int), f"the job was {seen} before 3 progress reports were drawn"
    stress_live = page.locator("#plot-stress")
    assert page.evaluate("() => document.querySelector('#plot-stress').layout.xaxis.title.text") == "strain [%]"
    assert page.evaluate("() => document.querySelector('#plot-stress').layout.yaxis.title.text") == "stress [MPa]"
    # opened again mid-run, the page draws the whole curve so far at once, not only what comes next
    page.reload()
    expect(stress_live).to_have_attribute("data-state", "ready", timeout=JOB_TIMEOUT_MS)
    again = page.evaluate("""() => ({status: document.querySelector('#page-job').dataset.status,
        n: document.querySelector('#plot-stress').data.filter(t => t.name.endsWith('live)'))
            .reduce((a, t) => a + t.x.length, 0)})""")
    if again["status"] == "running":  # (a finish in between shows the result's curve instead)
        assert again["n"] >= seen, again
    # what is known, and the ETA or why there is none (contract.progress: a capped run gets one once
    # its strain rate has held over the last 30 % of its reports and for as long as the ETA reaches;
    # the numbers are checked on the recorded trace below)
    live = page.wait_for_function("""() => { const s = document.querySelector('#page-job')?.dataset.status;
        const t = document.querySelector('#job-live')?.textContent || '';
        return s !== 'running' ? 'ended: ' + s : t.includes('strain/s') ? t : null; }""",
        timeout=JOB_TIMEOUT_MS).json_value()
    assert not live.startswith("ended"), f"the job {live} before its strain rate was shown"
    assert "direction 1 of 1" in live and "peak so far" in live, live
    reasons = "|".join(re.escape(why) for why in ETA_REASONS)
    assert re.search(rf"ETA (\d|unknown: ({reasons}))", live), live
    wait_progress_above(page, first, done_counts=True)
    shot(page, "job-running")
    if page.locator("#page-job").get_attribute("data-status") == "running":
        assert_fits(page)

    # the jobs table shows it too, with owner and a progress bar, and updates without a reload
    page.click("#nav a[data-nav=jobs]")
    row = page.locator(f"#jobs-body tr[data-id='{job_id}']")
    expect(row).to_be_visible()
    expect(row.locator("[role=progressbar]")).to_have_count(1)
    expect(row).to_have_attribute("data-status", re.compile("succeeded|failed|cancelled"), timeout=JOB_TIMEOUT_MS)
    assert row.get_attribute("data-status") == "succeeded", httpx.get(
        f"{service.base}/api/v1/jobs/{job_id}", headers={"Authorization": f"Bearer {service.token}"}, timeout=30).text

    row.locator("a").click()
    expect(page.locator("#page-job")).to_have_attribute("data-status", "succeeded")
    stress = page.locator("#plot-stress")
    expect(stress).to_have_attribute("data-state", "ready")
    assert int(stress.get_attribute("data-points") or 0) > 10  # the full curve from the result file
    expect(page.locator("#plot-stress .scatterlayer .trace")).not_to_have_count(0)
    expect(page.locator("#plot-broken")).to_have_attribute("data-state", "ready")
    titles = page.evaluate("""() => ['plot-stress', 'plot-broken'].map(id => {
        const l = document.getElementById(id).layout; return [l.xaxis.title.text, l.yaxis.title.text]; })""")
    assert titles == [["strain [%]", "stress [MPa]"], ["strain [%]", "broken bonds [count]"]]
    expect(page.locator("#summary dd[data-key=E_x], #summary dd[data-key=sigma_max]").first).to_be_visible()
    expect(page.locator("#cost")).to_contain_text("Particles")
    # axial only: E_y has no loading curve, so the Eq 27 row compares the static check's E_y
    ey_row = page.locator("#analytic tr[data-model=E_y_bertoldi]")
    expect(ey_row).to_contain_text("(static solve)")
    assert re.fullmatch(r"\d+(\.\d+)?", ey_row.locator("td").nth(1).inner_text().strip())

    page.click("#open-map")
    expect(page.locator("#plot-map")).to_have_attribute("data-state", "ready")
    assert int(page.locator("#plot-map").get_attribute("data-points") or 0) > 1000  # one point per particle
    expect(page.locator("#plot-map .no-webgl")).to_have_count(0)  # drawn in WebGL, not plotly's "not supported"

    with page.expect_download() as dl:
        page.click("#dl-h5")
    path = dl.value.path()
    assert dl.value.suggested_filename == f"{job_id}.h5"
    assert Path(path).read_bytes()[:8] == b"\x89HDF\r\n\x1a\n"
    with page.expect_download() as vtu:  # the particles at the peak, for ParaView
        page.click("#dl-vtu")
    assert vtu.value.suggested_filename == f"{job_id}-peak.vtu"
    assert b"<VTKFile" in Path(vtu.value.path()).read_bytes()[:200]
    with page.expect_download() as data:
        page.click("#dl-lammps")
    assert Path(data.value.path()).read_text().startswith("LAMMPS data file")
    with page.expect_download() as png:
        page.click("#dl-png")
    assert png.value.suggested_filename.endswith(".png")
    shot(page, "job")
    assert_fits(page)
    assert_clean(console)
    if service.data is not None:
        check_eta_on_the_trace(service, job_id)


def check_eta_on_the_trace(service, job_id: str) -> None:
    """The ETA of each report, replayed from the job's trace (the estimator the worker ran), against
    the loading's true remaining time: every ETA given within a factor of two (the issue's
    criterion); a report without one names why. On this 15 s run an ETA may not be given at all
    (contract.progress: none further ahead than the loading measured, none under 5 s), so the check
    is that none is wrong; that one is given on runs capped long enough is checked on the recorded
    traces (tests/service/test_live_progress.py). The loading's end is the last report (the route
    reports after every chunk, the last one at the cap); what follows it (the summary, the result
    file) is not loading."""
    from contract.progress import replay

    spec = httpx.get(f"{service.base}/api/v1/jobs/{job_id}", headers=auth(service), timeout=30).json()["spec"]
    rows = replay(read_trace(service.data / "jobs" / job_id / "trace.jsonl"), spec)
    assert len(rows) >= 5, rows
    t_end = rows[-1]["t"]
    with_eta = [r for r in rows if r["eta_s"] is not None and r["t"] < t_end]
    assert all(r["eta_unknown"] for r in rows if r["eta_s"] is None)
    ratios = [r["eta_s"] / (t_end - r["t"]) for r in with_eta]
    assert all(0.5 <= q <= 2.0 for q in ratios), [round(q, 2) for q in ratios]


# Both directions of the small alumina job (SMALL's cell) to a 0.1 % cap on the explicit route at a
# tolerance of 1e-8, the paper's loading slowed so that a direction lasts long enough to open the page
# in: measured on 2 busy cores, axial 4-29 s of the run (25 reports), transverse 30-46 s (17) at a 0.08 %
# cap, 47 s and 35 s at 0.12 %; 0.1 % leaves the transverse loading about 25 s.
TWO_DIRECTIONS = {"name": "two directions live (browser test)",
                  "geometry": {"type": "brick_and_mortar", "aspect_ratio": 14, "overlap_ratio": 0.25,
                               "tablet_fraction": 0.75, "thickness_layers": 3},
                  "tablet": {"young_modulus": 4.0e11, "poisson_ratio": 0.2, "strength": 5.3e9},
                  "interface": {"young_modulus": 4.0e10, "poisson_ratio": 0.2, "strength": 5.3e8},
                  "loading": {"directions": ["axial", "transverse"], "max_strain": 0.001},
                  "discretization": {"particles": 2000, "seed": 5},
                  "solver": {"mode": "full", "kinetic_energy_tolerance": 1e-8}}


def wait_job(service, job_id: str, until, timeout_s: float, poll_s: float = 0.2) -> dict:
    """Poll GET /jobs/{id} until `until(job)` holds; fail with the job if it ends first or time runs out."""
    deadline = time.monotonic() + timeout_s
    while True:
        job = api_job(service, job_id)
        if until(job):
            return job
        assert job["status"] in ("queued", "running") and time.monotonic() < deadline, job
        time.sleep(poll_s)


def live_points(page: Page) -> dict[str, list[list[float]]]:
    """The live stress-strain traces the job page draws: direction -> [x (strain %), y (stress MPa)]."""
    return page.evaluate("""() => Object.fromEntries((document.querySelector('#plot-stress').data || [])
        .filter((t) => t.name.endsWith(', live)')).map((t) => [t.name.split(' ')[0], [[...t.x], [...t.y]]]))""")


def test_two_directions_opened_during_the_second(page: Page, service, console) -> None:
    """The issue's case: a job loading both directions, its page opened while the second runs (the
    first finished). The page draws the whole curve so far of each direction at once, from
    GET /jobs/{id}/live (the axial curve as the worker's trace holds it, every report from the first to
    the cap), then the transverse curve grows while the page stays open; at laptop and phone width,
    no console error. The job is cancelled once seen growing (its result is the other tests' part)."""
    r = httpx.post(f"{service.base}/api/v1/jobs", json=TWO_DIRECTIONS, headers=auth(service), timeout=30)
    assert r.status_code == 202, r.text
    job_id = r.json()["id"]
    try:
        # the API's progress says the transverse loading runs (so the axial one has ended)
        wait_job(service, job_id, lambda j: (j.get("progress") or {}).get("direction") == "transverse",
                 JOB_TIMEOUT_MS / 1000 + 120)
        login(page, service)
        page.goto(f"{service.base}/#/jobs/{job_id}")
        stress = page.locator("#plot-stress")
        expect(stress).to_have_attribute("data-state", "ready", timeout=30_000)
        page.wait_for_function("""() => (document.querySelector('#plot-stress').data || [])
            .filter((t) => t.name.endsWith(', live)')).length === 2""")
        drawn = live_points(page)
        served = httpx.get(f"{service.base}/api/v1/jobs/{job_id}/live", headers=auth(service), timeout=30).json()
        assert served["status"] == "running" and served["directions"] == ["axial", "transverse"], served["status"]
        axial = next(t for t in served["plots"]["stress_strain"]["data"] if t["name"] == "axial (σ_xx, live)")
        # the axial direction ended before the page opened: its whole curve is drawn, point for point
        assert drawn["axial"][0] == pytest.approx(axial["x"], rel=1e-12), (drawn["axial"][0], axial["x"])
        assert drawn["axial"][1] == pytest.approx(axial["y"], rel=1e-12)
        assert drawn["axial"][0][-1] == pytest.approx(100 * TWO_DIRECTIONS["loading"]["max_strain"], rel=1e-9)
        if service.data is not None:  # and it is every report of the worker's trace (none thinned out)
            trace = read_trace(service.data / "jobs" / job_id / "trace.jsonl")
            assert len(drawn["axial"][0]) == len(trace["axial"]) >= 10, (len(drawn["axial"][0]), len(trace["axial"]))
            assert drawn["axial"][0][0] == pytest.approx(100 * trace["axial"][0]["e"], rel=1e-12)
        n0 = len(drawn["transverse"][0])
        assert n0 >= 1, drawn
        # then the running direction grows on the open page (the page asks /live every 3 s)
        grown = page.wait_for_function("""(n) => { const s = document.querySelector('#page-job').dataset.status;
            if (s !== 'running') return 'ended: ' + s;
            const t = (document.querySelector('#plot-stress').data || []).find((d) => d.name.startsWith('transverse'));
            return t && t.x.length > n ? t.x.length : null; }""", arg=n0, timeout=60_000).json_value()
        assert isinstance(grown, int), f"the job {grown} before the transverse curve grew past {n0} points"
        after = live_points(page)
        print(f"\nopened during the transverse loading: axial {len(drawn['axial'][0])} points drawn at once, "
              f"transverse {n0} then {len(after['transverse'][0])}")
        assert after["axial"] == drawn["axial"], "the finished direction's curve changed"
        assert after["transverse"][0][:n0] == pytest.approx(drawn["transverse"][0])  # grown, not redrawn anew
        assert after["transverse"][0][-1] > drawn["transverse"][0][-1]
        assert_fits(page)
        assert_clean(console)
    finally:
        httpx.delete(f"{service.base}/api/v1/jobs/{job_id}", headers=auth(service), timeout=30)
    wait_job(service, job_id, lambda j: j["status"] in ("cancelled", "failed", "succeeded"), JOB_TIMEOUT_MS / 1000)


def test_study_builder_two_by_two(page: Page, service, console) -> None:
    """A 2 × 2 study built in the form: interface modulus × seeds, both directions loaded to 0.01 %
    (the elastic part, enough for E_x and E_y of Eqs 22-23)."""
    login(page, service)
    page.click("#nav a[data-nav=submit]")
    page.click("#preset-alumina")
    fill(page, {"name": "2x2 study (browser test)", **SMALL, "loading.max_strain": "0.01"})
    page.click("#mode-study")
    page.click("#add-sweep")
    row = page.locator(".sweep-row").nth(0)
    row.locator("select").select_option("interface.young_modulus")
    row.locator("input").fill("20, 40")
    expect(row.locator(".preview")).to_contain_text("2 values")
    page.fill("#seeds", "1, 2")
    expect(page.locator("#job-count-n")).to_have_text("4")  # shown before submitting
    expect(page.locator("#submit-button")).to_have_text(re.compile("4 jobs"))
    expect(page.locator("#f-interface-young_modulus")).to_have_attribute("readonly", "")  # swept, not typed
    shot(page, "study-builder")
    with page.expect_response(re.compile(r"/api/v1/studies$")) as resp:
        page.click("#submit-button")
    assert resp.value.status in (200, 202), resp.value.text()
    sent = json.loads(resp.value.request.post_data or "{}")
    assert sent["sweep"] == {"interface.young_modulus": [2.0e10, 4.0e10], "discretization.seed": [1, 2]}
    assert sent["loading"] == {"directions": ["axial", "transverse"], "max_strain": 0.0001}
    expect(page.locator("#page-study")).to_be_visible()
    expect(page.locator("#study-jobs tr")).to_have_count(4)
    done = page.wait_for_function("""() => { const s = document.querySelector('#page-study')?.dataset.status;
        return ['succeeded', 'failed', 'cancelled'].includes(s) ? s : null; }""", timeout=4 * JOB_TIMEOUT_MS)
    if done.json_value() != "succeeded":
        failed = httpx.get(f"{service.base}/api/v1/jobs?status=failed&limit=1", timeout=30,
                           headers={"Authorization": f"Bearer {service.token}"}).json()["data"]
        pytest.fail(f"the study ended {done.json_value()}: {failed[0]['error'] if failed else ''}")
    expect(page.locator("#study-count")).to_contain_text("4 of 4")
    plot = page.locator("#plot-study")
    expect(plot).to_have_attribute("data-state", "ready")
    for y in ("E_y", "E_x"):  # any summary value; both have analytic models to draw beside them
        page.select_option("#study-y", y)
        page.wait_for_function(f"() => document.querySelector('#plot-study').layout.title.text.startsWith('{y}')")
        expect(page.locator("#plot-study .scatterlayer .trace")).not_to_have_count(0)
        traces = page.evaluate("() => document.querySelector('#plot-study').data.map(t => [t.name, t.y.length])")
        assert any("analytic" in name for name, _ in traces), traces  # the model curve beside the points
        assert sum(n for name, n in traces if "analytic" not in name) == 2, traces  # 2 points, seeds averaged
        # units on both axes and the hover: the swept interface moduli 20 and 40 GPa read as such
        axes = page.evaluate("""() => { const d = document.querySelector('#plot-study');
            return [d.layout.xaxis.title.text, d.layout.yaxis.title.text,
                    d.data.filter(t => t.mode === 'markers').flatMap(t => t.x), d.data[0].hovertemplate]; }""")
        assert axes[0] == "interface modulus E_i [GPa]", axes
        assert axes[1] == f"{'axial' if y == 'E_x' else 'transverse'} modulus {y} [GPa]", axes
        assert sorted(axes[2]) == [pytest.approx(20.0), pytest.approx(40.0)], axes
        assert "GPa" in axes[3], axes
    page.click("#nav a[data-nav=studies]")
    expect(page.locator("#studies-body tr")).not_to_have_count(0)
    shot(page, "studies")
    assert_fits(page)
    page.go_back()
    expect(plot).to_have_attribute("data-state", "ready")
    shot(page, "study")
    assert_fits(page)
    assert_clean(console)


# Two small jobs of their own for the compare test, differing in the interface modulus only: the nacre
# cell of bench/time_to_solution.py at 600 particles, axially to 0.1 % (below its first break at about
# 0.19 %) on the explicit route with the static predictor, about a second of loading each.
COMPARE_SPEC = {"geometry": {"type": "brick_and_mortar", "aspect_ratio": 6, "overlap_ratio": 0.5,
                             "tablet_fraction": 0.75, "thickness_layers": 3},
                "tablet": {"young_modulus": 1.0e11, "poisson_ratio": 0.2, "strength": 3.0e8},
                "loading": {"directions": ["axial"], "max_strain": 0.001},
                "discretization": {"particles": 600, "seed": 1},
                "solver": {"mode": "full", "predictor": "static"}}


def test_compare_finished_jobs(page: Page, service, console) -> None:
    """Jobs ticked in the jobs table (two of its own, submitted here) open side by side: their
    stress-strain curves overlaid, the key numbers in one table with a unit a column, the spec
    fields that differ (the interface modulus); the address reopens the same comparison."""
    ids = []
    for ei in (1.0e10, 2.0e10):
        spec = {**COMPARE_SPEC, "name": f"compare (browser test) E_i {ei / 1e9:g} GPa",
                "interface": {"young_modulus": ei, "poisson_ratio": 0.2, "strength": 5.0e7}}
        r = httpx.post(f"{service.base}/api/v1/jobs", json=spec, headers=auth(service), timeout=30)
        assert r.status_code == 202, r.text
        ids.append(r.json()["id"])
    for job_id in ids:
        assert wait_job(service, job_id, lambda j: j["status"] not in ("queued", "running"),
                        JOB_TIMEOUT_MS / 1000)["status"] == "succeeded"
    done = httpx.get(f"{service.base}/api/v1/jobs?status=succeeded&limit=100", headers=auth(service),
                     timeout=30).json()["data"]
    login(page, service)
    page.select_option("#filter-status", "succeeded")
    boxes = page.locator("#jobs-body input[data-action=compare]")
    expect(boxes).to_have_count(min(len(done), 20))
    expect(page.locator("#compare-selected")).to_be_disabled()  # two at least
    first, other = ids
    for job_id in (first, other):
        page.check(f"#jobs-body tr[data-id='{job_id}'] input[data-action=compare]")
    expect(page.locator("#compare-selected")).to_have_text("Compare 2")
    page.click("#compare-selected")
    root = page.locator("#page-compare")
    expect(root).to_have_attribute("data-jobs", "2")
    expect(page.locator("#plot-compare")).to_have_attribute("data-state", "ready")
    names = page.evaluate("() => document.querySelector('#plot-compare').data.map(t => t.name)")
    assert any(first[:6] in n for n in names) and any(other[:6] in n for n in names), names  # both overlaid
    axes = page.evaluate("() => { const l = document.querySelector('#plot-compare').layout;"
                         " return [l.xaxis.title.text, l.yaxis.title.text]; }")
    assert axes[0] == "strain [%]" and re.fullmatch(r"stress \[[kMG]?Pa\]", axes[1]), axes
    heads = page.locator("#compare-table thead th").all_inner_texts()
    for want in ("E_X [GPA]", "E_Y [GPA]", "Σ_INIT", "Σ_MAX", "DISSIPATED ENERGY", "REGIME", "ROUTE"):
        assert any(h.upper().startswith(want) for h in heads), (want, heads)  # (th text is upper-cased by CSS)
    expect(page.locator("#compare-body tr")).to_have_count(2)
    ex = page.locator(f"#compare-body tr[data-id='{first}'] td[data-key=E_x]").inner_text()
    assert re.fullmatch(r"\d+(\.\d+)?", ex.strip()), ex  # E_x in GPa, a plain number under its unit
    expect(page.locator(f"#compare-body tr[data-id='{first}'] td[data-key=route]")).to_have_text("explicit")
    # the one field set apart (the name is no difference; the defaults filled in are the same)
    expect(page.locator("#compare-differs-table tbody tr")).to_have_count(1)
    expect(page.locator("#compare-differs-table tr[data-path='interface.young_modulus']")).to_have_count(1)
    assert "/#/compare?ids=" in page.url
    assert_fits(page)
    shot(page, "compare")
    page.reload()  # the address alone reopens it
    expect(root).to_have_attribute("data-jobs", "2")
    expect(page.locator("#plot-compare")).to_have_attribute("data-state", "ready")
    page.goto(f"{service.base}/#/compare?ids={first}")
    expect(page.locator("#page-compare")).to_contain_text("Pick at least two jobs")
    r = httpx.get(f"{service.base}/api/v1/compare", params={"ids": first}, headers=auth(service), timeout=30)
    assert r.status_code == 422 and "2 to 12 job ids" in r.text, r.text
    assert_clean(console)


# Both directions, a little past the first break (0.29 % axial), on the implicit route: about 13 s on 2
# busy cores, 1 bond broken axially and 5 transversely, where the peak comes before the end.
CELL_SPEC = {"name": "deformed cell (browser test)",
             "loading": {"directions": ["axial", "transverse"], "max_strain": 0.0035},
             "geometry": {"type": "brick_and_mortar", "tablet_fraction": 0.75, "thickness_layers": 3},
             "discretization": {"particles": 2000, "seed": 23}, "solver": {"mode": "implicit"}}
# (80,000 particles panned, zoomed and sent gzipped through the real API path: test_cell_viewer.py)


def test_deformed_cell_view(page: Page, service, console) -> None:
    """The deformed cell beside the Fig. 14 map, for a real finished job loaded in both directions:
    the REST path first (columns, wrapped into the cell; 404 for a state the result lacks, 422 naming
    the field and the allowed values), then the page: Σ_max by broken bonds, projected, one point per
    particle; by phase; one z-layer at a time (the layers add up to the whole cell); the end of the run;
    the other direction; side by side with the map at 1280 px, stacked at 390 px; no console error."""
    r = httpx.post(f"{service.base}/api/v1/jobs", json=CELL_SPEC, headers=auth(service), timeout=30)
    assert r.status_code == 202, r.text
    job_id = r.json()["id"]
    login(page, service)
    page.goto(f"{service.base}/#/jobs/{job_id}")
    status = page.wait_for_function("""() => { const s = document.querySelector('#page-job')?.dataset.status;
        return ['succeeded', 'failed', 'cancelled'].includes(s) ? s : null; }""", timeout=JOB_TIMEOUT_MS).json_value()
    assert status == "succeeded", httpx.get(f"{service.base}/api/v1/jobs/{job_id}", headers=auth(service),
                                            timeout=30).text

    states = f"{service.base}/api/v1/jobs/{job_id}/states"
    peak = httpx.get(f"{states}/axial/peak", headers=auth(service), timeout=30)
    assert peak.status_code == 200, peak.text
    d = peak.json()
    n = d["n"]
    assert n > 1000 and all(len(d[k]) == n for k in ("x", "y", "z", "radius", "phase", "broken_bonds")), d.keys()
    assert d["directions"] == ["axial", "transverse"] and d["states"] == ["reference", "peak", "final"], d
    assert d["layers"] == 3 and 0 < d["strain"] <= 0.0035 and set(d["phase"]) == {0, 1}
    for k, axis in (("x", 0), ("y", 1), ("z", 2)):  # periodic images wrapped into the deformed cell
        assert 0.0 <= min(d[k]) and max(d[k]) < d["box"][axis], (k, min(d[k]), max(d[k]), d["box"])
    assert d["box"][0] == pytest.approx(d["reference_box"][0] * (1 + d["strain"]), rel=1e-6)  # stretched along x
    final = httpx.get(f"{states}/transverse/final", headers=auth(service), timeout=30).json()
    assert final["broken_bonds_total"] > 0 and final["strain"] > 0.003, final["broken_bonds_total"]
    assert sum(final["broken_bonds"]) == 2 * final["broken_bonds_total"]  # each broken bond at both its ends
    missing = httpx.get(f"{states}/axial/init", headers=auth(service), timeout=30)  # too few broke: no init
    assert missing.status_code == 404 and "kept: reference, peak, final" in missing.json()["detail"], missing.text
    for path, field in (("diagonal/peak", "direction"), ("axial/middle", "state")):
        bad = httpx.get(f"{states}/{path}", headers=auth(service), timeout=30)
        item = bad.json()["detail"][0]
        assert bad.status_code == 422 and item["field"] == field, bad.text
        assert item["value"] == path.split("/")[field == "state"], item
        assert ("'axial'" if field == "direction" else "'peak'") in item["allowed"], item  # the allowed values

    cell = page.locator("#plot-cell")
    page.click("#open-map")
    page.click("#open-cell")
    expect(cell).to_have_attribute("data-state", "ready")
    expect(cell).to_have_attribute("data-points", str(n))  # projected: every particle once
    expect(page.locator("#plot-cell .gl-container canvas").first).to_be_attached()  # WebGL (scattergl) ...
    # ... that draws: under a policy that blocks the eval regl needs, plotly shows "WebGL is not
    # supported" in a .no-webgl box instead, with no console error (backend.security_headers)
    expect(page.locator("#plot-cell .no-webgl, #plot-map .no-webgl")).to_have_count(0)
    fig = page.evaluate("""() => { const d = document.querySelector('#plot-cell');
        return {types: d.data.map(t => t.type), x: d.layout.xaxis.title.text, y: d.layout.yaxis.title.text,
                xmax: Math.max(...d.data[0].x), title: d.layout.title.text}; }""")
    assert set(fig["types"]) == {"scattergl"} and fig["x"] == "x [µm]" and fig["y"] == "y [µm]", fig
    assert fig["xmax"] < d["box"][0] * 1e6 and "Σ_max" in fig["title"], fig
    expect(page.locator("#cell-info")).to_contain_text(f"strain {100 * d['strain']:.4g} %")
    page.select_option("#cell-color", "phase")
    expect(cell).to_have_attribute("data-color", "phase")
    names = page.evaluate("() => document.querySelector('#plot-cell').data.map(t => [t.name, t.x.length])")
    assert [name for name, _ in names] == ["tablet", "interface"] and sum(k for _, k in names) == n, names
    per_layer = []
    for k in range(3):
        page.select_option("#cell-layer", str(k))
        expect(cell).to_have_attribute("data-layer", str(k))
        per_layer.append(int(cell.get_attribute("data-points") or 0))
    assert sum(per_layer) == n and all(0 < m < n for m in per_layer), per_layer
    page.select_option("#cell-layer", "all")
    page.select_option("#cell-color", "broken")
    page.select_option("#cell-state", "final")
    expect(cell).to_have_attribute("data-cell-state", "final")
    page.select_option("#cell-direction", "transverse")
    expect(cell).to_have_attribute("data-direction", "transverse")
    expect(page.locator("#cell-info")).to_contain_text("σ_yy")
    # one trace per broken-bond count: the damaged particles apart from the intact ones, on top
    traces = page.evaluate("() => document.querySelector('#plot-cell').data.map(t => [t.name, t.x.length])")
    damaged = sum(1 for b in final["broken_bonds"] if b > 0)
    assert traces[0][0] == "0" and sum(k for name, k in traces[1:]) == damaged > 0, traces
    page.select_option("#cell-state", "peak")
    expect(cell).to_have_attribute("data-cell-state", "peak")
    expect(page.locator("#plot-map")).to_have_attribute("data-state", "ready")
    boxes = [page.locator(f"#{i}").bounding_box() for i in ("plot-map", "plot-cell")]
    assert boxes[0] and boxes[1] and boxes[1]["x"] > boxes[0]["x"] + boxes[0]["width"] - 1, boxes  # side by side
    assert_fits(page)
    page.set_viewport_size({"width": 390, "height": 900})
    page.wait_for_function("() => window.innerWidth === 390")
    boxes = [page.locator(f"#{i}").bounding_box() for i in ("plot-map", "plot-cell")]
    assert boxes[0] and boxes[1] and boxes[1]["y"] > boxes[0]["y"] + boxes[0]["height"] - 1, boxes  # stacked
    page.set_viewport_size(LAPTOP)
    page.locator("#open-map").scroll_into_view_if_needed()
    shot(page, "job-cell")
    assert_clean(console)
    # a job without a result (here: purged) has no state to show
    purged = httpx.delete(f"{service.base}/api/v1/jobs/{job_id}/result", headers=auth(service), timeout=30)
    assert purged.status_code == 200, purged.text
    gone = httpx.get(f"{states}/axial/peak", headers=auth(service), timeout=30)
    assert gone.status_code == 404 and "Result not available (purged" in gone.json()["detail"], gone.text


def test_queue_line_and_an_honest_eta_to_failure(page: Page, service, console) -> None:
    """Two jobs loaded to failure (no strain cap) on the one worker of `nacrelab serve`: the first
    runs, the second waits. The jobs page says how many jobs are ahead of yours and how many
    workers are live; the queued job's page says how many are ahead of it; the running one's says
    its ETA is unknown, and why. Both are cancelled at the end (they would run for minutes)."""
    spec = {"name": "to failure (queue test)", "loading": {"directions": ["axial"]},
            "geometry": {"type": "brick_and_mortar", "tablet_fraction": 0.75, "thickness_layers": 3},
            "discretization": {"particles": 2000, "seed": 17}, "solver": {"mode": "full"}}
    ids = []
    for seed in (17, 18):
        spec["discretization"]["seed"] = seed
        r = httpx.post(f"{service.base}/api/v1/jobs", json=spec, headers=auth(service), timeout=30)
        assert r.status_code == 202, r.text
        ids.append(r.json()["id"])
    try:
        login(page, service)
        line = page.locator("#queue-line")
        # the worker writes its presence key every 10 s (contract.redis_schema): live from its start
        expect(line).to_have_attribute("data-workers", "1", timeout=JOB_TIMEOUT_MS)
        expect(line).to_contain_text("1 live worker")
        # the second job waits behind the first (running, or the next to start): one job ahead of it
        expect(line).to_have_attribute("data-ahead", "1", timeout=JOB_TIMEOUT_MS)
        expect(line).to_contain_text("1 job ahead of your next one")
        assert_fits(page)
        page.goto(f"{service.base}/#/jobs/{ids[1]}")
        expect(page.locator("#page-job")).to_have_attribute("data-status", "queued")
        expect(page.locator("#queue-line")).to_contain_text(re.compile(r"1 job ahead of this one \(\d running\)"))
        expect(page.locator("#queue-line")).to_contain_text("1 live worker")
        assert_fits(page)
        page.goto(f"{service.base}/#/jobs/{ids[0]}")
        live = page.locator("#job-live")
        expect(live).to_contain_text("ETA unknown: loading to failure: the end is not known in advance",
                                     timeout=JOB_TIMEOUT_MS)
        expect(page.locator("#job-progress .bar.open")).to_have_count(1)  # no fraction of the unknown
        expect(page.locator("#job-progress .eta")).to_contain_text("ETA unknown")
        expect(page.locator("#queue-line")).to_have_count(0)  # running: no queue line
        assert_fits(page)
    finally:
        for job_id in ids:
            httpx.delete(f"{service.base}/api/v1/jobs/{job_id}", headers=auth(service), timeout=30)
    for job_id in ids:  # the next test needs the worker free
        expect(page.locator("#page-job")).to_be_attached()
        page.wait_for_function("""async (id) => { const r = await fetch('/api/v1/jobs/' + id, {headers:
            {Authorization: 'Bearer ' + localStorage.getItem('nacrelab.token')}}); const j = await r.json();
            return ['cancelled', 'failed', 'succeeded'].includes(j.status); }""", arg=job_id, timeout=JOB_TIMEOUT_MS)
    assert_clean(console)


def test_jobs_table_filter_paging_cancel(page: Page, service, console) -> None:
    spec = {"name": "to cancel", "loading": {"directions": ["axial"]},
            "geometry": {"type": "brick_and_mortar", "tablet_fraction": 0.75, "thickness_layers": 3},
            "discretization": {"particles": 2000, "seed": 7}}
    headers = {"Authorization": f"Bearer {service.token}"}
    ids = []
    for seed in (7, 8):
        spec["discretization"]["seed"] = seed
        r = httpx.post(f"{service.base}/api/v1/jobs", json=spec, headers=headers, timeout=30)
        assert r.status_code == 202, r.text
        ids.append(r.json()["id"])
    login(page, service)
    page.fill("#filter-name", "to cancel")
    expect(page.locator("#jobs-body tr[data-id]")).to_have_count(2)
    # The first job is cancelled by a press held while its row updates (its progress moves): the
    # table refreshes every poll, and a button replaced between mouse-down and mouse-up gets no
    # click, so the cancel was silently lost (a CI failure: the job ran on and succeeded). The
    # Cancel button must stay the same element while its job runs.
    first = page.locator(f"#jobs-body tr[data-id='{ids[0]}']")
    expect(first).to_have_attribute("data-status", "running", timeout=JOB_TIMEOUT_MS)
    shown = first.locator("td[data-label=Progress]").inner_html()
    box = first.locator("[data-action=cancel]").bounding_box()
    assert box is not None
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.down()
    page.wait_for_function(  # the worker reports progress every second
        "([id, shown]) => document.querySelector("
        "`#jobs-body tr[data-id='${id}'] td[data-label=Progress]`)?.innerHTML !== shown",
        arg=[ids[0], shown], timeout=30_000)
    page.mouse.up()
    page.locator(f"#jobs-body tr[data-id='{ids[1]}'] [data-action=cancel]").click()
    for job_id in ids:
        expect(page.locator(f"#jobs-body tr[data-id='{job_id}']")).to_have_attribute(
            "data-status", "cancelled", timeout=JOB_TIMEOUT_MS)
    page.select_option("#filter-status", "cancelled")
    expect(page.locator("#jobs-body tr[data-id]")).to_have_count(2)
    page.fill("#filter-name", "no such name")
    expect(page.locator("#jobs-body")).to_contain_text("No job matches")
    page.goto(f"{service.base}/#/jobs?limit=1")  # paging, one job a page
    expect(page.locator("#pager-text")).to_have_text(re.compile(r"^1–1 of \d+$"))
    page.click("#next-page")
    expect(page.locator("#pager-text")).to_have_text(re.compile(r"^2–2 of \d+$"))
    page.click("#prev-page")
    expect(page.locator("#pager-text")).to_have_text(re.compile(r"^1–1 of"))
    page.goto(f"{service.base}/#/jobs")
    expect(page.locator("#jobs-body tr[data-status=cancelled]")).not_to_have_count(0)
    shot(page, "jobs")
    assert_clean(console)


def test_a_bad_figure_shows_an_error_in_its_place(page: Page, service, console) -> None:
    """One figure that cannot be drawn leaves the rest of the page alone."""
    login(page, service)
    ok = page.evaluate("""() => {
        const d = document.createElement('div'); d.id = 'bad-plot'; document.getElementById('app').append(d);
        return window.nacrelab.draw(d, {data: 'not a list'}); }""")
    assert ok is False
    expect(page.locator("#bad-plot .plot-error")).to_contain_text("could not be drawn")
    expect(page.locator("#page-jobs")).to_be_visible()
    assert_clean(console)


# The storage tests (issue 21): a job loaded axially to 0.01 % strain, the elastic start only (seconds).
STORAGE_SPEC = {"name": "storage (browser test)", "loading": {"directions": ["axial"], "max_strain": 0.0001},
                "geometry": {"type": "brick_and_mortar", "tablet_fraction": 0.75, "thickness_layers": 3},
                "discretization": {"particles": 2000, "seed": 31}}


def api_job(service, job_id: str) -> dict:
    r = httpx.get(f"{service.base}/api/v1/jobs/{job_id}", headers=auth(service), timeout=30)
    assert r.status_code == 200, r.text
    return r.json()


def storage_matches_me(page: Page, service, timeout_s: float = 20.0) -> dict:
    """Wait until the jobs page's storage line shows what GET /me `storage` answers now (asked again
    each try: a job of another test may end meanwhile, and the line follows the table); the storage."""
    line = page.locator("#storage-line")
    expect(line).to_be_visible()
    deadline = time.monotonic() + timeout_s
    while True:
        st = httpx.get(f"{service.base}/api/v1/me", headers=auth(service), timeout=30).json()["storage"]
        shown = page.evaluate("() => ({...document.querySelector('#storage-line').dataset})")
        want = {"used": str(st["used_bytes"]), "quota": "" if st["quota_bytes"] is None else str(st["quota_bytes"]),
                "stored": str(st["stored_jobs"]), "pinned": str(st["pinned_jobs"])}
        if all(shown.get(k) == v for k, v in want.items()) or time.monotonic() > deadline:
            assert {k: shown.get(k) for k in want} == want, (shown, st)
            return st
        page.wait_for_timeout(500)


def test_pin_purge_and_the_storage_line(page: Page, service, console) -> None:
    """A finished job's page shows its stored size; Pin / Unpin go to the API and the page shows its
    answer; the jobs page's storage line says what GET /me does, the row is marked pinned; Delete
    result asks first (Keep leaves it), then purges: the page says when, draws and offers nothing of
    the gone files (a reload asks for none of them), and the API answers 404 for result.h5."""
    r = httpx.post(f"{service.base}/api/v1/jobs", json=STORAGE_SPEC, headers=auth(service), timeout=30)
    assert r.status_code == 202, r.text
    job_id = r.json()["id"]
    login(page, service)
    page.goto(f"{service.base}/#/jobs/{job_id}")
    root = page.locator("#page-job")
    expect(root).to_have_attribute("data-status", "succeeded", timeout=JOB_TIMEOUT_MS)
    expect(page.locator("#plot-stress")).to_have_attribute("data-state", "ready")
    job = api_job(service, job_id)
    assert job["stored_bytes"] and job["stored_bytes"] > 0 and job["pinned"] is False, job
    expect(page.locator("#stored-size")).to_have_text(f"Stored: {human(job['stored_bytes'])}")
    expect(page.locator("#pin-state")).to_have_attribute("data-pinned", "false")
    page.click("#pin-job")
    expect(page.locator("#pin-job")).to_have_text("Unpin")
    expect(page.locator("#pin-state")).to_contain_text("Pinned")
    assert api_job(service, job_id)["pinned"] is True
    page.click("#pin-job")
    expect(page.locator("#pin-job")).to_have_text("Pin")
    expect(page.locator("#pin-state")).to_have_attribute("data-pinned", "false")
    assert api_job(service, job_id)["pinned"] is False
    page.click("#pin-job")
    expect(root).to_have_attribute("data-pinned", "true")
    assert api_job(service, job_id)["pinned"] is True
    assert_fits(page)

    page.goto(f"{service.base}/#/jobs")
    page.fill("#filter-name", "storage (browser test)")
    row = page.locator(f"#jobs-body tr[data-id='{job_id}']")
    expect(row.locator("[data-mark=pinned]")).to_have_text("pinned")
    st = storage_matches_me(page, service)
    assert st["pinned_jobs"] >= 1 and st["stored_jobs"] >= 1, st
    line = page.locator("#storage-line")
    expect(line).to_contain_text(human(st["used_bytes"]))
    quota = st["quota_bytes"]
    expect(line).to_contain_text("(no quota)" if quota is None else f"of a {human(quota)} quota")
    expect(line).to_contain_text(f"{st['stored_jobs']} job{'' if st['stored_jobs'] == 1 else 's'} stored, "
                                 f"{st['pinned_jobs']} pinned")
    assert_fits(page)

    page.goto(f"{service.base}/#/jobs/{job_id}")
    expect(root).to_have_attribute("data-pinned", "true")
    page.click("#purge-result")
    expect(page.locator("#purge-ask")).to_be_visible()
    page.click("#purge-cancel")  # the confirm step: Keep leaves the result alone
    expect(page.locator("#purge-ask")).to_be_hidden()
    expect(page.locator("#purge-result")).to_be_visible()
    assert api_job(service, job_id)["purged"] is None
    page.click("#purge-result")
    page.click("#purge-confirm")
    note = page.locator("#purged-note")
    expect(note).to_contain_text("Result purged")
    expect(root).to_have_attribute("data-purged", "true")
    job = api_job(service, job_id)
    assert job["purged"], job
    expect(note).to_have_attribute("data-purged", job["purged"])
    expect(page.locator("#downloads button")).to_have_count(0)
    expect(page.locator("#plot-stress")).to_be_hidden()
    expect(page.locator("#open-map")).to_be_hidden()
    expect(page.locator("#pin-job")).to_have_count(0)
    expect(page.locator("#summary")).to_be_visible()  # the record and its summary stay
    gone = httpx.get(f"{service.base}/api/v1/jobs/{job_id}/result.h5", headers=auth(service), timeout=30)
    assert gone.status_code == 404 and "Result not available (purged" in gone.json()["detail"], gone.text
    page.reload()  # a purged job's page asks for no plot or file (a 404 would be a console error)
    expect(note).to_contain_text("Result purged")
    expect(page.locator("#summary")).to_be_visible()
    expect(page.locator("#plot-stress")).to_be_hidden()
    assert page.locator("#plot-stress").get_attribute("data-state") == "waiting"
    page.goto(f"{service.base}/#/jobs")
    page.fill("#filter-name", "storage (browser test)")
    expect(row.locator("[data-mark=purged]")).to_have_text("purged")
    assert storage_matches_me(page, service)["pinned_jobs"] == st["pinned_jobs"] - 1  # a purged job counts no more
    assert_clean(console)


def test_quota_exceeded_shows_the_api_message(page: Page, service, console) -> None:
    """A user at their quota (`nacrelab user quota NAME 0`: 0 bytes stored is at it) submits from the
    form: the API's 409 quota_exceeded message (usage, quota, how to free space) is shown whole in its
    own box, no field is marked; the jobs page's storage line says the user is at the quota."""
    if service.data is None:
        pytest.skip("needs the test's own service (its registry): NACRELAB_DASHBOARD_URL is set")
    env = dict(os.environ, NACRELAB_DATA_DIR=str(service.data))
    env.pop("DATABASE_URL", None)
    name = "quota-browser-test"

    def cli(*args: str) -> str:
        return subprocess.run([sys.executable, "-m", "nacrelab.cli", "user", *args], env=env, capture_output=True,
                              text=True, check=True, cwd=Path(__file__).resolve().parents[2]).stdout

    token = cli("add", name).split()[-1]
    assert "quota 0 bytes" in cli("quota", name, "0")
    headers = {"Authorization": f"Bearer {token}"}
    spec = {**STORAGE_SPEC, "name": "over the quota"}
    r = httpx.post(f"{service.base}/api/v1/jobs", json=spec, headers=headers, timeout=30)
    assert r.status_code == 409 and r.json()["detail"][0]["type"] == "quota_exceeded", r.text
    msg = r.json()["detail"][0]["msg"]

    page.goto(f"{service.base}/#token={token}")
    expect(page.locator("#user-name")).to_have_text(name)
    line = page.locator("#storage-line")
    expect(line).to_have_attribute("data-over", "true")
    expect(line).to_contain_text("0 B of a 0 B quota")
    expect(line).to_contain_text("at the quota")
    page.click("#nav a[data-nav=submit]")
    page.click("#preset-alumina")
    fill(page, SMALL)
    console.allow(r"status of 409")
    page.click("#submit-button")
    box = page.locator("#quota-error")
    expect(box).to_be_visible()
    expect(page.locator("#quota-error-msg")).to_have_text(msg)  # the API's words, whole
    for part in (f"stored results of {name}", "at or over the quota of 0 bytes", "DELETE /api/v1/jobs/{id}/result"):
        assert part in msg, msg
    expect(page.locator("#submit-status")).to_contain_text("at your storage quota")
    expect(page.locator(".field.invalid")).to_have_count(0)
    expect(page.locator("#form-errors")).not_to_contain_text("The API refused this")
    assert "#/submit" in page.url  # not submitted: the form stays
    assert_fits(page)
    assert_clean(console)
