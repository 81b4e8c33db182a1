"""A small job through `nacrelab.client` on the base install alone (no extra), run by
tests/service/test_light_install.py with that environment's interpreter, outside the checkout.

argv: base URL, token, spec JSON, output folder, timeout [s]. Prints one line, `RESULT {...}`, with
what the client gave and which modules the process had loaded by the end; the test asserts on it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import nacrelab.client
from nacrelab.client import Client, Job, SpecRejected

HEAVY = ("numba", "scipy", "pyamg", "h5py", "pydantic", "fastapi", "celery", "redis", "sqlalchemy", "engine",
         "backend", "worker")


def main(base: str, token: str, spec_json: str, out: str, timeout_s: float) -> dict[str, object]:
    spec = json.loads(spec_json)
    with Client(base, token) as client:
        job = client.submit(spec)
        assert isinstance(job, Job), job
        job.wait(progress=True, poll_s=0.2, timeout_s=timeout_s)
        curves = job.curves()["axial"] if job.status == "succeeded" else None
        path = job.download(Path(out)) if job.status == "succeeded" else None
        bad = dict(spec, discretization={**spec["discretization"], "particles": 3})
        try:
            client.submit(bad)
            refused = None
        except SpecRejected as exc:
            refused = [{"field": e.field, "value": e.value} for e in exc.errors]
    loaded = sorted({m.split(".")[0] for m in sys.modules} & set(HEAVY))
    return {"client_file": nacrelab.client.__file__, "job_id": job.id, "status": job.status, "error": job.error,
            "sigma_max": (job.summary or {}).get("sigma_max"), "particles": (job.summary or {}).get("particles"),
            "curves_type": type(curves).__name__, "curves_columns": list(curves.columns) if curves is not None else [],
            "curves_rows": len(curves) if curves is not None else 0,
            "download": str(path) if path else None, "download_bytes": path.stat().st_size if path else 0,
            "refused": refused, "loaded": loaded}


if __name__ == "__main__":
    result = main(sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], float(sys.argv[5]))
    print("RESULT " + json.dumps(result), flush=True)
