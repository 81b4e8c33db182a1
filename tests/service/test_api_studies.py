"""Studies: fan-out, aggregation over seeds, the sweep plot with the analytic curve."""

from __future__ import annotations

import pytest
from test_api_support import (
    BRICK,
    Api,
    bulk,
    summary_for,
    write_outcome,
)

pytest_plugins = ["test_api_support"]  # the shared fixtures


def study_body() -> dict:
    return {**BRICK, "name": "strength sweep",
            "sweep": {"interface.strength": [4.0e8, 6.0e8], "discretization.seed": [1, 2]}}


def test_study_2_values_x_2_seeds_fans_out_and_aggregates(api: Api) -> None:
    r = api.req("POST", "/studies", json=study_body())
    assert r.status_code == 202, r.text
    st = r.json()
    assert st["counts"]["queued"] == 4 and st["status"] == "queued" and st["deduplicated_jobs"] == 0
    assert st["parameters"] == ["interface.strength"]
    assert [p["params"] for p in st["jobs"]] == [
        {"interface.strength": x, "discretization.seed": seed} for x in (4.0e8, 6.0e8) for seed in (1, 2)]
    jobs = {p["job_id"]: p["params"] for p in st["jobs"]}
    for job_id, params in jobs.items():
        spec = api.req("GET", f"/jobs/{job_id}").json()["spec"]
        assert spec["interface"]["strength"] == params["interface.strength"]
        assert spec["discretization"]["seed"] == params["discretization.seed"]
    listed = api.req("GET", "/jobs", params={"study": st["id"]}).json()
    assert listed["count"] == 4

    api.dispatch()
    sigma = {(4.0e8, 1): 2.0e8, (4.0e8, 2): 2.2e8, (6.0e8, 1): 3.0e8, (6.0e8, 2): 3.4e8}
    regime = {4.0e8: 2, 6.0e8: 1}
    for job_id, p in jobs.items():
        x, seed = p["interface.strength"], p["discretization.seed"]
        write_outcome(api.settings, job_id, summary=summary_for(seed, sigma_max=sigma[(x, seed)], regime=regime[x]))
    st = api.req("GET", f"/studies/{st['id']}").json()
    assert st["status"] == "succeeded" and st["counts"]["succeeded"] == 4
    agg = st["aggregate"]
    assert [a["params"] for a in agg] == [{"interface.strength": 4.0e8}, {"interface.strength": 6.0e8}]
    assert [a["seeds"] for a in agg] == [[1, 2], [1, 2]] and [a["n_succeeded"] for a in agg] == [2, 2]
    assert agg[0]["mean"]["sigma_max"] == pytest.approx(2.1e8)
    assert agg[0]["std"]["sigma_max"] == pytest.approx(1.4142135623730951e7)  # sample std of 2.0e8, 2.2e8
    assert agg[1]["mean"]["sigma_max"] == pytest.approx(3.2e8)
    assert agg[0]["mean"]["broken_bonds.interface"] == pytest.approx(41.5)  # 41 and 42
    assert [a["regime"] for a in agg] == [2, 1]

    fig = api.req("GET", f"/studies/{st['id']}/plots/sweep", params={"y": "sigma_max"}).json()
    points = [t for t in fig["data"] if t["mode"] == "markers"]
    assert [t["name"] for t in points] == ["regime 1", "regime 2"]  # points coloured by regime
    # in the units of the data (backend.units): interface strengths and Σ_max in MPa
    assert points[0]["x"] == [pytest.approx(600.0)] and points[0]["y"] == [pytest.approx(320.0)]
    assert points[1]["error_y"]["array"] == [pytest.approx(14.142135623730951)]
    assert fig["layout"]["yaxis"]["title"]["text"] == "strength Σ_max [MPa]"
    assert "MPa" in points[0]["hovertemplate"]
    fig = api.req("GET", f"/studies/{st['id']}/plots/sweep", params={"y": "sigma_init"}).json()
    lines = [t["name"] for t in fig["data"] if t["mode"] == "lines"]
    assert lines == ["sigma_init_uniform (analytic)", "sigma_init_shear_lag (analytic)"]
    analytic = [t for t in fig["data"] if t["mode"] == "lines"][0]
    assert analytic["x"] == [pytest.approx(400.0), pytest.approx(600.0)] and all(v > 0 for v in analytic["y"])
    assert fig["layout"]["xaxis"]["title"]["text"] == "interface strength Σ_i [MPa]"

    r = api.req("GET", f"/studies/{st['id']}/plots/sweep", params={"y": "no_such_key"})
    assert r.status_code == 422
    d = r.json()["detail"][0]
    assert d["field"] == "y" and d["value"] == "no_such_key" and "sigma_max" in d["allowed"]
    assert d["msg"] == "y = 'no_such_key' is not a numeric summary value of this study's jobs"
    r = api.req("GET", f"/studies/{st['id']}/plots/sweep", params={"y": "sigma_max", "x": "friction"})
    assert r.status_code == 422 and r.json()["detail"][0]["allowed"] == "one of ['interface.strength']"
    assert api.req("GET", f"/studies/{st['id']}/plots/other").status_code == 422
    assert api.req("GET", f"/studies/{st['id']}", "bob").json() == {"detail": "Study not found"}
    assert api.req("GET", "/studies").json()["count"] == 1
    assert api.req("GET", "/studies", "bob").json()["count"] == 0


def test_study_reuses_identical_jobs_and_cancel_cancels_all(api_sqlite: Api) -> None:
    api = api_sqlite
    single = api.submit(bulk(seed=2))
    st = api.req("POST", "/studies", json={**bulk(), "sweep": {"discretization.seed": [1, 2, 3]}}).json()
    assert st["deduplicated_jobs"] == 1 and single["id"] in [p["job_id"] for p in st["jobs"]]
    st = api.req("DELETE", f"/studies/{st['id']}").json()
    assert st["counts"]["cancelled"] == 3 and st["status"] == "cancelled"


def test_study_sweep_limits_and_errors(api_sqlite: Api) -> None:
    api = api_sqlite
    r = api.req("POST", "/studies", json={**bulk(), "sweep": {"discretization.seed": list(range(501))}})
    assert r.status_code == 422
    assert r.json()["detail"] == [{"field": "sweep", "loc": ["body", "sweep"], "value": 501,
                                   "allowed": "<= 500 jobs", "type": "limit_exceeded",
                                   "msg": "sweep expands to 501 jobs; this user's limit is 500"}]
    r = api.req("POST", "/studies", json={**bulk(), "sweep": {"no.such.field": [1]}})
    assert r.status_code == 422 and r.json()["detail"][0]["msg"] == (
        "sweep.no.such.field: sweep path 'no.such.field' is not a field of the spec")
    r = api.req("POST", "/studies", json={**bulk(), "sweep": {"friction": [0.1, 9.0]}})
    assert r.status_code == 422
    assert r.json()["detail"][0]["field"] == "friction" and r.json()["detail"][0]["value"] == 9.0
    assert r.json()["detail"][0]["allowed"] == "[0, 2]"
    r = api.req("POST", "/studies", json=bulk())
    assert r.status_code == 422 and r.json()["detail"][0]["msg"] == "a study needs a sweep"
    assert api.req("GET", "/jobs").json()["count"] == 0  # nothing accepted from a refused study


def test_regime_map_and_me(api_sqlite: Api) -> None:
    api = api_sqlite
    body = {**bulk(), "sweep": {"friction": [0.1, 0.2], "solver.damping": [0.05, 0.1], "discretization.seed": [1]}}
    st = api.req("POST", "/studies", json=body).json()
    for p in st["jobs"]:
        write_outcome(api.settings, p["job_id"], summary=summary_for(1, regime=1 if p["params"]["friction"] < 0.15
                                                                     else 3))
    fig = api.req("GET", f"/studies/{st['id']}/plots/regime_map").json()
    assert [t["name"] for t in fig["data"]] == ["regime 1", "regime 3"]
    assert fig["data"][0]["x"] == [0.1, 0.1] and fig["data"][0]["y"] == [0.05, 0.1]
    assert fig["layout"]["yaxis"]["title"]["text"] == "solver.damping"
    me = api.req("GET", "/me").json()
    assert me["name"] == "alice" and me["is_admin"] is False and me["limits"]["max_particles"] == 200_000
    assert api.req("GET", "/me", user=None).json() == {"detail": "Not authenticated"}
