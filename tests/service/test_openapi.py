"""The OpenAPI document is complete enough for a client generator: short, stable operation ids, a
schema (a `$ref`) for every JSON response, the error responses declared, the DESIGN.md paths present.

Built in-process from `backend.main.create_app` (no Redis, no server: building the document
connects to nothing)."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest
from jsonschema import Draft202012Validator
from test_api_support import make_settings

from backend.main import create_app

# The operations whose 2xx body is not JSON: a file, CSV or text. Everything else answers JSON and
# must name its schema. (method, path) -> the media type of the 200.
NON_JSON = {
    ("get", "/api/v1/jobs/{job_id}/result.h5"): "application/x-hdf5",
    ("get", "/api/v1/jobs/{job_id}/curves.csv"): "text/csv",
    ("get", "/api/v1/jobs/{job_id}/export.vtu"): "application/vnd.vtk.vtu+xml",
    ("get", "/api/v1/jobs/{job_id}/export.data"): "text/plain",
    ("get", "/api/v1/studies/{study_id}/table.csv"): "text/csv",
    ("get", "/metrics"): "text/plain",  # Prometheus text format
}
# Operations that need no token.
PUBLIC = {("get", "/api/v1/healthz"), ("get", "/metrics")}

# The REST paths of ../shared/DESIGN.md ({id} as the route names it); extend, never rename.
DESIGN_PATHS = {
    ("post", "/api/v1/jobs"), ("get", "/api/v1/jobs"), ("get", "/api/v1/jobs/{job_id}"),
    ("delete", "/api/v1/jobs/{job_id}"), ("get", "/api/v1/jobs/{job_id}/result.h5"),
    ("get", "/api/v1/jobs/{job_id}/curves.csv"), ("get", "/api/v1/jobs/{job_id}/plots/{name}"),
    ("post", "/api/v1/studies"), ("get", "/api/v1/studies/{study_id}"),
    ("get", "/api/v1/studies/{study_id}/plots/{name}"), ("get", "/api/v1/analytic"), ("get", "/api/v1/healthz"),
    ("get", "/api/v1/jobs/{job_id}/export.vtu"), ("get", "/api/v1/studies/{study_id}/table.csv"),
    ("get", "/api/v1/queue"), ("delete", "/api/v1/jobs/{job_id}/result"), ("get", "/metrics"),
}

OPERATION_IDS = {
    ("post", "/api/v1/jobs"): "submit_job", ("get", "/api/v1/jobs"): "list_jobs",
    ("get", "/api/v1/jobs/{job_id}"): "get_job", ("delete", "/api/v1/jobs/{job_id}"): "cancel_job",
    ("get", "/api/v1/jobs/{job_id}/result.h5"): "get_result", ("get", "/api/v1/jobs/{job_id}/curves.csv"): "get_curves",
    ("get", "/api/v1/jobs/{job_id}/export.vtu"): "export_vtu",
    ("get", "/api/v1/jobs/{job_id}/export.data"): "export_lammps",
    ("get", "/api/v1/jobs/{job_id}/summary.json"): "get_summary",
    ("get", "/api/v1/jobs/{job_id}/states/{direction}/{state}"): "get_particle_state",
    ("get", "/api/v1/jobs/{job_id}/plots/{name}"): "get_job_plot",
    ("get", "/api/v1/jobs/{job_id}/live"): "get_job_live", ("get", "/api/v1/jobs/{job_id}/verify"): "verify_result",
    ("delete", "/api/v1/jobs/{job_id}/result"): "purge_result",
    ("put", "/api/v1/jobs/{job_id}/pin"): "pin_job", ("delete", "/api/v1/jobs/{job_id}/pin"): "unpin_job",
    ("get", "/api/v1/compare"): "compare_jobs",
    ("post", "/api/v1/studies"): "create_study", ("get", "/api/v1/studies"): "list_studies",
    ("get", "/api/v1/studies/{study_id}"): "get_study", ("delete", "/api/v1/studies/{study_id}"): "cancel_study",
    ("get", "/api/v1/studies/{study_id}/table.json"): "get_study_table",
    ("get", "/api/v1/studies/{study_id}/table.csv"): "get_study_table_csv",
    ("get", "/api/v1/studies/{study_id}/plots/{name}"): "get_study_plot",
    ("get", "/api/v1/analytic"): "get_analytic", ("post", "/api/v1/analytic"): "compute_analytic",
    ("get", "/api/v1/me"): "get_me", ("get", "/api/v1/queue"): "get_queue",
    ("get", "/api/v1/healthz"): "health", ("get", "/metrics"): "get_metrics",
}
SNAKE = re.compile(r"^[a-z][a-z0-9]*(_[a-z0-9]+)*$")
DESIGN_MD = Path(__file__).resolve().parents[3] / "shared" / "DESIGN.md"


@pytest.fixture(scope="module")
def doc(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    app = create_app(make_settings(tmp_path_factory.mktemp("openapi")))
    return app.openapi()


def operations(doc: dict[str, Any]) -> dict[tuple[str, str], dict[str, Any]]:
    return {(m, p): op for p, ops in doc["paths"].items() for m, op in ops.items()}


def test_operation_ids_are_short_unique_snake_case_and_stable(doc: dict[str, Any]) -> None:
    ops = operations(doc)
    ids = [op.get("operationId") for op in ops.values()]
    assert all(ids), [k for k, op in ops.items() if not op.get("operationId")]
    assert len(ids) == len(set(ids))
    assert [i for i in ids if not SNAKE.match(i) or len(i) > 30] == []
    # stable: a generated client's method names; renaming one breaks its users
    assert {k: op["operationId"] for k, op in ops.items()} == OPERATION_IDS


def test_every_json_response_names_its_schema(doc: dict[str, Any]) -> None:
    for key, op in operations(doc).items():
        assert any(code.startswith("2") for code in op["responses"]), key
        for code, resp in op["responses"].items():
            content = resp.get("content", {})
            if code.startswith("2") and key in NON_JSON:
                assert list(content) == [NON_JSON[key]], (key, code)
                assert content[NON_JSON[key]]["schema"]["type"] == "string", (key, code)
                continue
            assert list(content) == ["application/json"], (key, code)
            assert set(content["application/json"]["schema"]) == {"$ref"}, (key, code)  # not {} or a bare object
            assert resp.get("description"), (key, code)
    assert set(NON_JSON) <= set(operations(doc))


def test_error_responses_are_declared(doc: dict[str, Any]) -> None:
    schemas = doc["components"]["schemas"]
    for key, op in operations(doc).items():
        codes = set(op["responses"])
        if key not in PUBLIC:
            assert "401" in codes, key
        params = op.get("parameters", [])
        if any(p["in"] == "path" for p in params):
            assert {"404", "422"} <= codes, key
        if params or "requestBody" in op:
            assert "422" in codes, key
        if "requestBody" in op:
            assert "413" in codes, key
        if "422" in codes:  # the API's own form: field, value, allowed range
            assert op["responses"]["422"]["content"]["application/json"]["schema"] == {
                "$ref": "#/components/schemas/InputErrors"}, key
    assert {"field", "value", "allowed", "msg"} <= set(schemas["InputErrorItem"]["properties"])
    assert "HTTPValidationError" not in schemas  # FastAPI's default 422 body is not what we send


def test_every_ref_resolves_and_every_schema_is_valid(doc: dict[str, Any]) -> None:
    schemas = doc["components"]["schemas"]
    refs = set(re.findall(r'"\$ref": "#/components/schemas/([^"]+)"', json.dumps(doc)))
    assert refs and refs <= set(schemas), refs - set(schemas)
    for schema in schemas.values():
        Draft202012Validator.check_schema(schema)  # raises, naming the fault


def test_units_are_in_the_schema(doc: dict[str, Any]) -> None:
    schemas = doc["components"]["schemas"]
    assert "[Pa]" in schemas["ResultSummary"]["properties"]["sigma_max"]["description"]
    assert "[Pa]" in schemas["AnalyticValues"]["properties"]["E_x_barthelat"]["description"]
    assert "stress [Pa]" in schemas["JobLive"]["properties"]["progress"]["description"]
    for name in ("JobPublic", "JobDetail", "JobSubmitted"):  # a job's record types its summary too
        assert {"$ref": "#/components/schemas/ResultSummary"} in schemas[name]["properties"]["summary"]["anyOf"], name


# The summary's nested parts: where the summary holds each, the schema that types it, and units that
# fields of it state (issue 19: the document types what it returns, with units).
NESTED = {
    "broken_bonds": ("BrokenBonds", {"interface": "[count]", "tablet": "[count]", "mixed": "[count]"}),
    "directions": ("Directions", {}),
    "timings": ("Timings", {"packing": "[s]", "compile": "[s]", "solve": "[s]", "io": "[s]"}),
    "analytic": ("AnalyticValues", {"E_x_barthelat": "[Pa]", "sigma_init_shear_lag": "[Pa]"}),
    "calibration": ("Calibration", {}),
    "code_version": ("CodeVersion", {}),
    "libraries": ("Libraries", {}),
    "elastic_route_error": ("ElasticRouteError", {"E_x": "[-]"}),
}


def _ref(prop: dict[str, Any]) -> str | None:
    refs = [s["$ref"] for s in prop.get("anyOf", [prop]) if "$ref" in s]
    return refs[0].rsplit("/", 1)[1] if refs else None


def test_the_summary_types_its_nested_parts_with_units(doc: dict[str, Any]) -> None:
    schemas = doc["components"]["schemas"]
    props = schemas["ResultSummary"]["properties"]
    for key, (name, units) in NESTED.items():
        assert _ref(props[key]) == name, key
        assert schemas[name]["type"] == "object" and schemas[name].get("additionalProperties", True) is not False
        for field, unit in units.items():
            assert unit in schemas[name]["properties"][field]["description"], (name, field)
    d = schemas["Directions"]["properties"]
    assert _ref(d["axial"]) == _ref(d["transverse"]) == "DirectionSummary"
    per = schemas["DirectionSummary"]["properties"]
    for field, unit in (("sigma_init", "[Pa]"), ("sigma_max", "[Pa]"), ("strain_at_max", "[-]"),
                        ("dissipated_energy", "[J/m³]"), ("friction_work", "[J/m³]"), ("residual_stress", "[Pa]"),
                        ("lateral_stress_at_max", "[Pa]"), ("lateral_stress_max", "[Pa]"), ("slope", "[Pa]")):
        assert unit in per[field]["description"], field
    assert _ref(per["broken_bonds"]) == "BrokenBonds"
    assert per["slope"]["anyOf"][0] == {"type": "array", "items": {"type": "number"}}
    cal = schemas["Calibration"]["properties"]
    assert _ref(cal["tablet"]) == _ref(cal["interface"]) == "BondCalibration"
    for field in ("sigma_n", "sigma_t", "strength"):
        assert "[Pa]" in schemas["BondCalibration"]["properties"][field]["description"], field
    assert set(schemas["CodeVersion"]["properties"]) == {"package", "numbers_hash", "key", "commit", "dirty"}
    assert set(schemas["Libraries"]["properties"]) == {"numpy", "numba", "scipy", "pyamg", "h5py", "python"}
    for key, unit in (("wall_time_s", "[s]"), ("E_x_static", "[Pa]"), ("bond_coordination", "[-]"),
                      ("threads", "[count]")):
        assert unit in props[key]["description"], key


def test_the_design_paths_are_present(doc: dict[str, Any]) -> None:
    present = set(operations(doc))
    assert DESIGN_PATHS <= present, DESIGN_PATHS - present
    if DESIGN_MD.is_file():  # the list above is the one in DESIGN.md (in a checkout with shared/)
        text = DESIGN_MD.read_text()
        named = set()
        for method, path in re.findall(r"`(GET|POST|DELETE) (/[^`?\s]*)", text):
            path = path.replace("{id}", "{study_id}" if path.startswith("/studies") else "{job_id}")
            root = path == "/metrics" or path.startswith("/api/v1/")
            named.add((method.lower(), path if root else "/api/v1" + path))
        assert named == DESIGN_PATHS


def test_typed_open_models_pass_every_key_through_unchanged() -> None:
    """summary.json and analytic are typed for the generator, yet answer exactly the dict they held
    (extra keys kept, no absent key added as null: response_model_exclude_unset)."""
    from test_api_support import summary_for

    from backend.summary_schema import AnalyticValues, DirectionSummary, ResultSummary

    summary = summary_for(regime=None, code_version={"package": "0.1.0"}, directions={"axial": {"sigma_max": 1.0}})
    assert ResultSummary.model_validate(summary).model_dump(mode="json", exclude_unset=True) == summary
    # the nested parts are typed, yet each is answered as written: an integer where a float is typed
    # stays an integer, a key the schema does not list stays, none is added
    summary = summary_for(directions={"axial": {"sigma_max": 2, "slope": [1, 2.5], "broken_bonds": {"tablet": 3},
                                                "new_key": [1]}}, timings={"solve": 2, "io": 0.5})
    model = ResultSummary.model_validate(summary)
    assert isinstance(model.directions.axial, DirectionSummary) and model.directions.axial.sigma_max == 2.0
    assert model.timings.solve == 2.0 and model.broken_bonds.interface == 41
    assert json.dumps(model.model_dump(mode="json")) == json.dumps(summary)
    assert json.dumps(json.loads(model.model_dump_json())) == json.dumps(summary)
    odd = summary_for(directions={"axial": {"steps": "n/a"}})  # an older writer's value: kept, no 500
    assert ResultSummary.model_validate(odd).model_dump(mode="json") == odd
    # nested in a job's record, dumped without exclude_unset (as FastAPI does there): the same dict
    from backend.schemas import JobPublic

    links = {"self": "/j", "result": "/r", "curves": "/c", "summary": "/s", "plots": {}}
    record = JobPublic.model_validate({"id": "a" * 32, "name": "n", "status": "succeeded", "owner": "alice",
                                       "attempts": 1, "created": "2026-12-18T12:00:00Z", "wall_time_limit_s": 60.0,
                                       "particles": 500, "spec_hash": "h", "engine_version": "0.1.0",
                                       "links": links, "summary": summary})
    assert isinstance(record.summary, ResultSummary)
    assert record.model_dump(mode="json")["summary"] == summary
    assert json.loads(record.model_dump_json())["summary"] == summary
    values = {"E_x_barthelat": 2.1e11, "E_y_bertoldi": None, "E_x_barthelat_printed": 2.0e11}
    assert AnalyticValues.model_validate(values).model_dump(mode="json", exclude_unset=True) == values


def test_a_jobs_progress_is_typed(doc: dict[str, Any]) -> None:
    """Issue 19: `progress` in a job's record (and its live view) is a schema with documented,
    typed fields and units, not a free object."""
    schemas = doc["components"]["schemas"]
    for name in ("JobPublic", "JobDetail", "JobSubmitted", "JobLive"):
        assert {"$ref": "#/components/schemas/JobProgress"} in schemas[name]["properties"]["progress"]["anyOf"], name
    props = schemas["JobProgress"]["properties"]
    expected = {"status": "string", "attempt": "integer", "updated": "number", "direction": "string",
                "direction_index": "integer", "directions": "integer", "step": "integer", "strain": "number",
                "stress": "number", "peak_stress": "number", "broken_bonds": "integer", "fraction": "number",
                "strain_fraction": "number", "strain_rate": "number", "eta_s": "number", "eta_basis": "string",
                "eta_unknown": "string", "error": "string"}
    assert {k: [t["type"] for t in props[k]["anyOf"] if t["type"] != "null"] for k in expected} \
        == {k: [t] for k, t in expected.items()}
    assert all(props[k].get("description") for k in props), [k for k in props if not props[k].get("description")]
    for key, unit in (("stress", "[Pa]"), ("peak_stress", "[Pa]"), ("eta_s", "[s]"), ("strain", "[1]"),
                      ("fraction", "[0-1]"), ("strain_rate", "[1/s]"), ("updated", "Unix")):
        assert unit in props[key]["description"], key


def test_the_typed_progress_answers_what_the_worker_wrote() -> None:
    """The record's `progress` is the worker's report unchanged: extra keys kept, absent ones not added,
    numbers as written (2.0 stays 2.0), and a value of an unexpected type passes through (no 500)."""
    from backend.schemas import JobLive, JobProgress, JobPublic

    links = {"self": "/j", "result": "/r", "curves": "/c", "summary": "/s", "plots": {}}
    base = {"id": "a" * 32, "name": "n", "status": "running", "owner": "alice", "attempts": 1,
            "created": "2026-12-18T12:00:00Z", "wall_time_limit_s": 60.0, "particles": 500, "spec_hash": "h",
            "engine_version": "0.1.0", "links": links}
    reports = [
        {"status": "running", "step": 120, "strain": 0.0012, "stress": 2.5e8, "broken_bonds": 3, "fraction": 0.4,
         "direction": "axial", "direction_index": 0, "directions": 2, "peak_stress": 2.6e8, "strain_rate": 1e-4,
         "eta_s": None, "eta_basis": None, "eta_unknown": "measuring the strain rate", "strain_fraction": None,
         "attempt": 1, "updated": 1.8e9, "route": "explicit"},
        {"status": "succeeded", "fraction": 1, "eta_s": 0, "step": 2.0},
        {"status": "running", "strain": "n/a"},  # e.g. a field the progress hash could not parse
        {},
    ]
    for report in reports:
        assert JobProgress.model_validate(report).model_dump(mode="json") == report
        record = JobPublic.model_validate({**base, "progress": report})
        assert isinstance(record.progress, JobProgress)
        assert json.loads(record.model_dump_json())["progress"] == report
        assert json.dumps(record.model_dump(mode="json")["progress"]) == json.dumps(report)
        live = JobLive(id="a" * 32, status="running", progress=report, points=0, directions=[], plots={})
        assert json.loads(live.model_dump_json())["progress"] == report
    assert JobProgress.model_validate(reports[0]).stress == 2.5e8
