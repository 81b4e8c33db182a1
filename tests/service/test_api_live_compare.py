"""GET /jobs/{id}/live (the curve so far from the worker's trace) and GET /compare (finished jobs side
by side), on the real app with SQLite and Redis."""

from __future__ import annotations

from test_api_support import Api, bulk, start_running, summary_for, write_outcome

from contract.progress import append_trace

pytest_plugins = ["test_api_support"]  # the shared fixtures


def test_live_serves_the_curve_so_far_of_every_direction(api_sqlite: Api) -> None:
    api = api_sqlite
    job_id = api.submit(bulk(seed=3, name="live"))["id"]
    assert api.dispatch() == [job_id]
    empty = api.req("GET", f"/jobs/{job_id}/live").json()
    assert empty["points"] == 0 and empty["plots"]["stress_strain"]["data"] == []  # no report yet
    trace = api.settings.files(job_id).trace
    for i in range(4):
        append_trace(trace, {"direction": "axial", "strain": 1e-4 * i, "stress": 2e7 * i, "broken_bonds": 0},
                     100.0 + i, attempt=1)
    append_trace(trace, {"direction": "transverse", "strain": 1e-4, "stress": 1e7}, 110.0, attempt=1)
    start_running(api.state.redis, job_id, strain=1e-4)
    live = api.req("GET", f"/jobs/{job_id}/live").json()
    assert live["status"] == "running" and live["points"] == 5 and live["directions"] == ["axial", "transverse"]
    assert live["progress"]["strain"] == 1e-4  # the worker's last report, live from Redis
    names = [t["name"] for t in live["plots"]["stress_strain"]["data"]]
    assert "axial (σ_xx, live)" in names and "transverse (σ_yy, live)" in names
    assert live["plots"]["stress_strain"]["layout"]["yaxis"]["title"]["text"] == "stress [MPa]"
    assert api.req("GET", f"/jobs/{job_id}/live", "bob").json() == {"detail": "Job not found"}
    assert api.req("GET", f"/jobs/{job_id}/live", None).status_code == 401


def test_compare_overlays_curves_numbers_and_differences(api_sqlite: Api) -> None:
    api = api_sqlite
    a = api.submit(bulk(seed=4, name="a"))["id"]
    b = api.submit(bulk(seed=5, name="b"))["id"]
    c = api.submit(bulk(seed=6, name="c"))["id"]
    api.dispatch()
    write_outcome(api.settings, a, summary=summary_for(4, route="explicit"))
    write_outcome(api.settings, b, summary=summary_for(5, sigma_max=4.5e8, route="implicit"))
    r = api.req("GET", "/compare", params={"ids": f"{a},{b},{c}"})
    assert r.status_code == 200, r.text
    got = r.json()
    assert [j["id"] for j in got["jobs"]] == [a, b, c]
    assert [j["status"] for j in got["jobs"]] == ["succeeded", "succeeded", "queued"]
    assert got["jobs"][1]["numbers"]["sigma_max"] == 4.5e8 and got["jobs"][1]["numbers"]["route"] == "implicit"
    assert got["units"]["sigma_max"] == {"scale": 1e6, "unit": "MPa"} and got["units"]["E_x"]["unit"] == "GPa"
    assert got["differs"] == {"discretization.seed": [4, 5, 6]}
    names = [t["name"] for t in got["plot"]["data"]]
    assert len(names) == 4 and all(n.startswith(("a · ", "b · ")) for n in names)  # 2 results x 2 directions
    assert got["plot"]["layout"]["xaxis"]["title"]["text"] == "strain [%]"
    r = api.req("GET", "/compare", params={"ids": a})
    assert r.status_code == 422 and "2 to 12 job ids" in r.text
    assert api.req("GET", "/compare", "bob", params={"ids": f"{a},{b}"}).json() == {"detail": "Job not found"}
