"""A client generated from the live OpenAPI document (openapi-python-client) runs a small job.

The generator needs httpx<0.29 and the project pins httpx 0.29, so the generator and the generated
client's runtime live in a virtual environment of their own, installed from
requirements-openapi-client.lock (pinned, hashed: `pip install --require-hashes`; `make
lock-openapi-client` regenerates it) under the test data directory, one per lock content, reused
when present. The test serves the real service (API, one Celery worker, a private redis-server),
generates the client from its `/openapi.json`, checks the method names (short operation ids, not
FastAPI's `submit_api_v1_jobs_post`), then runs tests/service/openapi_client/run_job.py in that
environment: submit a 300-particle bulk job, poll until it succeeds, read the summary, all through
the generated, typed client.

Installing needs the package index: when it cannot be reached the test fails and says so (no skip).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from harness import ROOT, Service, bulk_spec, index_only_env, kept_data_dir, service_on_own_redis

LOCK = ROOT / "requirements-openapi-client.lock"
SCRIPT = Path(__file__).resolve().parent / "openapi_client" / "run_job.py"
JOB_TIMEOUT_S = 300.0  # a 300-particle job: seconds once the Numba kernels are cached, more on a cold cache
PACKAGE = "nacrelab_api"
# FastAPI's default operation ids: <function>_<path with _>_<method>
DEFAULT_ID = re.compile(r"_api_v1_|_(get|post|put|patch|delete)$")


@pytest.fixture(scope="session")
def generator_venv() -> Path:
    """The isolated environment (created on first use, one per lock content)."""
    digest = hashlib.sha256(LOCK.read_bytes()).hexdigest()[:16]
    venv = kept_data_dir() / "openapi-client" / f"venv-{digest}"
    done = venv / ".installed"
    if done.is_file():
        return venv
    shutil.rmtree(venv, ignore_errors=True)  # a half-made one from an interrupted run
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    pip = subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "-q", "--require-hashes",
                          "--no-deps", "-r", str(LOCK)], capture_output=True, text=True, timeout=600,
                         env=index_only_env())
    if pip.returncode != 0:
        pytest.fail(f"could not install {LOCK.name} into {venv} (is the package index reachable?):\n"
                    f"{pip.stdout[-2000:]}\n{pip.stderr[-4000:]}")
    done.write_text(digest + "\n")
    return venv


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    with service_on_own_redis(tmp_path_factory.mktemp("openapi-client"), users=("alice",)) as svc:
        yield svc


def generate(venv: Path, base: str, out: Path) -> Path:
    """The client package generated from the server's live document; its folder."""
    doc = httpx.get(f"{base}/openapi.json", timeout=30)
    assert doc.status_code == 200, doc.text
    spec = out / "openapi.json"
    spec.write_text(doc.text)
    env = index_only_env()
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"  # its post-hooks run the venv's ruff
    r = subprocess.run([str(venv / "bin" / "openapi-python-client"), "generate", "--path", str(spec),
                        "--meta", "none", "--output-path", str(out / PACKAGE)],
                       capture_output=True, text=True, timeout=120, env=env, cwd=out)
    assert r.returncode == 0 and (out / PACKAGE / "client.py").is_file(), r.stdout[-4000:] + r.stderr[-4000:]
    return out / PACKAGE


@pytest.mark.e2e
@pytest.mark.timeout(600)
def test_a_generated_client_has_short_method_names_and_runs_a_small_job(
        generator_venv: Path, service: Service, tmp_path: Path) -> None:
    package = generate(generator_venv, service.base, tmp_path)
    modules = {p.parent.name + "." + p.stem for p in (package / "api").glob("*/*.py") if p.stem != "__init__"}
    assert {"jobs.submit_job", "jobs.get_job", "jobs.get_summary", "jobs.list_jobs", "jobs.cancel_job",
            "studies.create_study", "analytic.get_analytic"} <= modules, sorted(modules)
    assert [m for m in modules if DEFAULT_ID.search(m)] == [], sorted(modules)
    assert all(len(m.split(".")[1]) <= 30 for m in modules), sorted(modules)
    # the summary's model carries the units of the schema into the generated docstrings
    assert "[Pa]" in (package / "models" / "result_summary.py").read_text()
    assert "[Pa]" in (package / "models" / "job_progress.py").read_text()  # and the progress's (issue 19)

    spec = bulk_spec(300, seed=71, name="generated client")
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONHOME")}
    env["PYTHONPATH"] = str(tmp_path)  # the generated package only: nothing of the project
    r = subprocess.run([str(generator_venv / "bin" / "python"), str(SCRIPT), service.base,
                        service.tokens["alice"], json.dumps(spec), str(JOB_TIMEOUT_S)],
                       capture_output=True, text=True, timeout=JOB_TIMEOUT_S + 120, env=env, cwd=tmp_path)
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("RESULT ")]
    assert r.returncode == 0 and lines, r.stdout[-3000:] + r.stderr[-4000:] + service.logs()
    out = json.loads(lines[-1][len("RESULT "):])

    assert out["statuses"][-1] == "succeeded", (out, service.logs())
    assert set(out["statuses"]) <= {"queued", "running", "succeeded"}, out
    assert out["created_type"] == "datetime"  # date-times parsed, not strings
    s = out["summary"]
    assert s["type"] == "ResultSummary" and s["sigma_max_type"] == "float" and s["particles_type"] == "int", s
    assert s["sigma_max"] > 0 and s["particles"] > 250 and s["bonds"] > s["particles"] and s["wall_time_s"] > 0, s
    # every part the summary holds is typed: nothing it holds is left to additional properties but
    # the engine's keys the schema does not list
    assert not {"broken_bonds", "directions", "timings", "code_version", "spec_hash", "analytic"} & set(
        s["extra_keys"]), s["extra_keys"]
    assert s["nested_types"] == {"broken_bonds": "BrokenBonds", "directions": "Directions", "timings": "Timings",
                                 "analytic": "AnalyticValues", "calibration": "Calibration",
                                 "code_version": "CodeVersion", "libraries": "Libraries"}, s["nested_types"]
    assert (s["axial_type"], s["axial_broken_type"]) == ("DirectionSummary", "BrokenBonds")
    assert s["axial_sigma_max"] == s["sigma_max"] and s["tablet_sigma_n"] > 0 and s["solve_s"] > 0
    assert s["numba"] and len(s["code_key"]) == 22
    assert s["as_dict_sigma_max"] == s["sigma_max"]
    assert out["job_summary_type"] == "ResultSummary" and out["job_summary_sigma_max"] == s["sigma_max"], out
    assert (out["job_progress_type"], out["job_progress_status"], out["job_progress_fraction"]) \
        == ("JobProgress", "succeeded", 1.0), out
    # the same numbers as the API's own JSON
    with service.client("alice") as http:
        plain = http.get(f"/jobs/{out['job_id']}/summary.json").json()
    assert plain["sigma_max"] == s["sigma_max"] and plain["particles"] == s["particles"]
    assert s["as_dict"] == plain  # the typed objects hold the whole summary, and give it back as it came
    assert s["axial_broken"] == plain["directions"]["axial"]["broken_bonds"]
    # the engine's summary fits its schema: no value fell back to "kept as written" (backend.open_model)
    logs = "".join(p.read_text(errors="replace") for p in service.data.glob("*.log"))
    assert "kept as written" not in logs, logs[-4000:]
    refused = out["refused"]
    assert [e["field"] for e in refused] == ["discretization.particles"] and refused[0]["value"] == 3, refused
    assert refused[0]["allowed"], refused
