"""A small job through the client that openapi-python-client generated from the live /openapi.json.

Run by tests/service/test_openapi_client.py in the generator's own virtual environment (httpx<0.29,
apart from the project's), with the generated package `nacrelab_api` on PYTHONPATH: nothing of the
project is importable here. argv: base URL, token, spec JSON, timeout [s]. Prints one JSON line,
`RESULT {...}`, with what the typed objects held; the test asserts on it.
"""

from __future__ import annotations

import json
import sys
import time

from nacrelab_api import AuthenticatedClient
from nacrelab_api.api.jobs import get_job, get_summary, submit_job
from nacrelab_api.models import InputErrors, JobDetail, JobSubmitted, ResultSummary, Spec

TERMINAL = {"succeeded", "failed", "cancelled"}


def main(base: str, token: str, spec_json: str, timeout_s: float) -> dict[str, object]:
    client = AuthenticatedClient(base_url=base, token=token, raise_on_unexpected_status=True)
    spec = json.loads(spec_json)
    with client as c:
        submitted = submit_job.sync(client=c, body=Spec.from_dict(spec))
        assert isinstance(submitted, JobSubmitted), submitted
        deadline = time.monotonic() + timeout_s
        statuses = []
        while True:
            job = get_job.sync(job_id=submitted.id, client=c)
            assert isinstance(job, JobDetail), job
            if not statuses or statuses[-1] != job.status:
                statuses.append(job.status)
            if job.status in TERMINAL or time.monotonic() > deadline:
                break
            time.sleep(0.3)
        summary = get_summary.sync(job_id=submitted.id, client=c) if job.status == "succeeded" else None

        # a refused spec: the 422 parsed into the typed error, naming the field, the value and the range
        bad = dict(spec, discretization={**spec["discretization"], "particles": 3})
        refused = submit_job.sync(client=c, body=Spec.from_dict(bad))
    out: dict[str, object] = {"job_id": submitted.id, "statuses": statuses, "error": job.error,
                              "created_type": type(job.created).__name__,
                              "job_summary_type": type(job.summary).__name__,  # the record's summary, typed too
                              "job_summary_sigma_max": getattr(job.summary, "sigma_max", None),
                              # the record's progress, typed (issue 19): its fields are attributes
                              "job_progress_type": type(job.progress).__name__,
                              "job_progress_fraction": getattr(job.progress, "fraction", None),
                              "job_progress_status": getattr(job.progress, "status", None)}
    if isinstance(summary, ResultSummary):
        out["summary"] = {
            "type": type(summary).__name__,
            "sigma_max": summary.sigma_max, "sigma_max_type": type(summary.sigma_max).__name__,
            "particles": summary.particles, "particles_type": type(summary.particles).__name__,
            "bonds": summary.bonds, "wall_time_s": summary.wall_time_s,
            "extra_keys": sorted(summary.additional_properties),  # typed open model: the rest passes through
            "as_dict_sigma_max": summary.to_dict().get("sigma_max"),
            "as_dict": summary.to_dict(),
            # the nested parts are models of their own (issue 19), their fields attributes
            "nested_types": {k: type(getattr(summary, k)).__name__ for k in (
                "broken_bonds", "directions", "timings", "analytic", "calibration", "code_version", "libraries")},
            "axial_type": type(summary.directions.axial).__name__,
            "axial_sigma_max": summary.directions.axial.sigma_max,
            "axial_broken_type": type(summary.directions.axial.broken_bonds).__name__,
            "axial_broken": summary.directions.axial.broken_bonds.to_dict(),
            "tablet_sigma_n": summary.calibration.tablet.sigma_n,
            "solve_s": summary.timings.solve,
            "code_key": summary.code_version.key,
            "numba": summary.libraries.numba,
        }
    if isinstance(refused, InputErrors):
        out["refused"] = [{"field": e.field, "value": e.value, "allowed": e.allowed} for e in refused.detail]
    return out


if __name__ == "__main__":
    print("RESULT " + json.dumps(main(sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4]))), flush=True)
