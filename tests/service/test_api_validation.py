"""Bad input: every one gets 422 (or 413) naming the field, the value and the allowed range; never 5xx."""

from __future__ import annotations

import json

import pytest
from test_api_support import Api, bulk

pytest_plugins = ["test_api_support"]  # the shared fixtures

JSON = {"content-type": "application/json"}


def post_raw(api: Api, path: str, body: bytes, headers: dict | None = None):  # noqa: ANN201
    return api.req("POST", path, content=body, headers={**JSON, **(headers or {})})


# (body, field, value, allowed): one per kind of error; the messages come from engine.spec.
SPEC_CASES = [
    ({"name": "x", "friction": -1}, "friction", -1, "[0, 2]"),
    ({"name": "x", "friction": "abc"}, "friction", "abc", "[0, 2]"),
    ({"name": "x", "tablet": {"poisson_ratio": 0.45}}, "tablet.poisson_ratio", 0.45,
     "[0, 0.3] (reachable by the bond model, Eq 13)"),
    ({"name": "x", "geometry": {"type": "brick_and_mortar", "overlap_ratio": 0.7}}, "geometry.overlap_ratio",
     0.7, "(0, 0.5]"),
    ({"name": "x", "geometry": {"type": "brick_and_mortar", "aspect_ratio": 0}}, "geometry.aspect_ratio", 0,
     "[1, 100]"),
    ({"name": "x", "geometry": {"type": "bulk", "box_aspect": [1, 2]}}, "geometry.box_aspect", [1, 2],
     "3 numbers in [0.01, 100], max/min <= 1000"),
    ({"name": "x", "loading": {"directions": ["diag"]}}, "loading.directions.0", "diag",
     "non-empty list of distinct 'axial', 'transverse'"),
    ({"name": "x", "loading": {"max_strain": 0}}, "loading.max_strain", 0, "(0, 1]"),
    ({"name": "x", "discretization": {"particles": 50}}, "discretization.particles", 50, "[100, 2000000]"),
    ({"name": "x", "discretization": {"particles": 1.5}}, "discretization.particles", 1.5, "[100, 2000000]"),
    ({"name": "x", "discretization": {"seed": -1}}, "discretization.seed", -1, "[0, 2147483647]"),
    ({"name": "x", "solver": {"kinetic_energy_tolerance": 1}}, "solver.kinetic_energy_tolerance", 1,
     "[1e-12, 0.001]"),
    ({"name": ""}, "name", "", "1 to 200 characters"),
    ({"name": 5}, "name", 5, "1 to 200 characters"),
]


@pytest.mark.parametrize("body,field,value,allowed", SPEC_CASES, ids=[c[1] for c in SPEC_CASES])
def test_out_of_range_and_wrong_types_name_field_value_range(api_sqlite: Api, body, field, value, allowed) -> None:  # noqa: ANN001
    for path in ("/jobs", "/analytic"):
        r = api_sqlite.req("POST", path, json=body)
        assert r.status_code == 422, r.text
        (d,) = r.json()["detail"]
        assert (d["field"], d["value"], d["allowed"]) == (field, value, allowed)
        assert d["msg"].startswith(f"{field} = ") and allowed in d["msg"]
    assert api_sqlite.req("GET", "/jobs").json()["count"] == 0


def test_exact_texts(api_sqlite: Api) -> None:
    r = api_sqlite.req("POST", "/jobs", json={"name": "x", "friction": 7})
    assert r.json() == {"detail": [{
        "field": "friction", "loc": ["body", "friction"], "value": 7, "type": "spec", "allowed": "[0, 2]",
        "msg": "friction = 7: Input should be less than or equal to 2; allowed range: [0, 2]"}]}
    r = api_sqlite.req("POST", "/jobs", json={"name": "x", "geometry": {"type": "hex"}})
    assert r.json()["detail"][0]["msg"] == ("geometry.type = 'hex' is not a known geometry; allowed: "
                                            "'brick_and_mortar', 'bulk'")


def test_unknown_fields_are_refused(api_sqlite: Api) -> None:
    r = api_sqlite.req("POST", "/jobs", json={**bulk(), "bogus": 1, "geometry": {"type": "bulk", "extra": 2}})
    assert r.status_code == 422
    got = {(d["field"], d["value"], d["msg"]) for d in r.json()["detail"]}
    assert got == {("bogus", 1, "bogus = 1 is not a known field"),
                   ("geometry.extra", 2, "geometry.extra = 2 is not a known field")}


@pytest.mark.parametrize("text,field", [
    (b'{"name": "x", "friction": NaN}', "friction"),
    (b'{"name": "x", "friction": Infinity}', "friction"),
    (b'{"name": "x", "tablet": {"young_modulus": -Infinity}}', "tablet.young_modulus"),
    (b'{"name": "x", "friction": 1e400}', "friction"),
])
def test_nan_and_infinities(api_sqlite: Api, text: bytes, field: str) -> None:
    r = post_raw(api_sqlite, "/jobs", text)
    assert r.status_code == 422
    (d,) = r.json()["detail"]
    assert d["field"] == field and d["allowed"] == "a finite number" and d["type"] == "finite_number"
    assert d["msg"] == f"{field}: {d['value']} is not a finite number" and d["value"] in ("nan", "inf", "-inf")


@pytest.mark.parametrize("text,msg", [
    (b'{"name": ', "malformed JSON: Expecting value at position 9"),
    (b'{"name": "x",}', "malformed JSON: Expecting property name enclosed in double quotes at position 13"),
    (b"not json", "malformed JSON: Expecting value at position 0"),
    (b"[" * 50_000 + b"]" * 50_000, "malformed JSON body"),
])
def test_malformed_json(api_sqlite: Api, text: bytes, msg: str) -> None:
    for path in ("/jobs", "/studies", "/analytic"):
        r = post_raw(api_sqlite, path, text)
        assert r.status_code == 422, (path, r.text)
        assert r.json()["detail"][0]["field"] == "body" and r.json()["detail"][0]["msg"] == msg


@pytest.mark.parametrize("body", [b"[1, 2]", b'"spec"', b"3", b"null"])
def test_body_must_be_an_object(api_sqlite: Api, body: bytes) -> None:
    r = post_raw(api_sqlite, "/jobs", body)
    assert r.status_code == 422
    assert r.json()["detail"][0]["field"] == "body"


def test_huge_bodies_get_413(api_sqlite: Api) -> None:
    big = json.dumps({**bulk(), "name": "x" * 2_000_000}).encode()
    r = post_raw(api_sqlite, "/jobs", big)
    assert r.status_code == 413
    assert r.json() == {"detail": [{"field": "body", "loc": ["body"], "value": len(big),
                                    "allowed": "<= 1000000 bytes", "type": "too_large",
                                    "msg": "request body too large (limit 1000000 bytes)"}]}

    def chunks():  # no Content-Length: counted as it streams
        for _ in range(30):
            yield b"x" * 50_000

    r = api_sqlite.req("POST", "/jobs", content=chunks(), headers=JSON)
    assert r.status_code == 413 and r.json()["detail"][0]["msg"] == "request body too large (limit 1000000 bytes)"


def test_query_parameters(api_sqlite: Api) -> None:
    r = api_sqlite.req("GET", "/jobs", params={"limit": 0, "offset": -1, "status": "done"})
    assert r.status_code == 422
    got = {d["field"]: (d["value"], d.get("allowed")) for d in r.json()["detail"]}
    assert got == {"limit": ("0", ">= 1"), "offset": ("-1", ">= 0"),
                   "status": ("done", "one of 'queued', 'running', 'succeeded', 'failed' or 'cancelled'")}
    r = api_sqlite.req("GET", "/jobs", params={"limit": "ten"})
    assert r.status_code == 422 and r.json()["detail"][0]["field"] == "limit"
    r = api_sqlite.req("GET", "/analytic", params={"spec": "[1]"})
    assert r.json() == {"detail": [{"field": "spec", "loc": ["query", "spec"], "value": [1],
                                    "allowed": "a JSON object (the spec)", "msg": "spec must be a JSON object",
                                    "type": "dict_type"}]}
    r = api_sqlite.req("GET", "/analytic", params={"spec": '{"name": "x", "friction": NaN}'})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "friction"]
    r = api_sqlite.req("GET", "/analytic")
    assert r.status_code == 422 and r.json()["detail"][0]["field"] == "spec"
    assert r.json()["detail"][0]["allowed"] == "required"


def test_analytic_values(api_sqlite: Api) -> None:
    spec = {"name": "nacre", "discretization": {"particles": 20000}}
    got = api_sqlite.req("GET", "/analytic", params={"spec": json.dumps(spec)})
    assert got.status_code == 200
    posted = api_sqlite.req("POST", "/analytic", json=spec).json()
    assert got.json() == posted
    for key in ("E_x_barthelat", "E_x_begley", "E_y_bertoldi", "sigma_init_uniform", "sigma_init_shear_lag",
                "E_x_barthelat_printed", "sigma_init_shear_lag_printed"):
        assert isinstance(posted[key], float) and posted[key] > 0, key


@pytest.mark.parametrize("body,field", [
    ({"name": "x", "friction": True}, "friction"),
    ({"name": True}, "name"),
    ({"name": "x", "solver": {"damping": False}}, "solver.damping"),
    ({"name": "x", "geometry": {"type": "bulk", "box_aspect": [1, True, 1]}}, "geometry.box_aspect.1"),
])
def test_booleans_are_not_numbers(api_sqlite: Api, body: dict, field: str) -> None:
    r = api_sqlite.req("POST", "/jobs", json=body)
    assert r.status_code == 422
    (d,) = r.json()["detail"]
    assert d["field"] == field and d["allowed"] == "a number or text, not true/false"
    assert d["msg"] == f"{field} = {str(d['value']).lower()}: wrong type (a boolean)"
    r = api_sqlite.req("POST", "/studies", json={**bulk(), "sweep": {"friction": [0.1, True]}})
    assert r.status_code == 422 and r.json()["detail"][0]["field"] == "sweep.friction.1"
