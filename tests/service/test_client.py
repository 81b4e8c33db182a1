"""The Python client (`nacrelab.client`) against the real service: the API (uvicorn), one Celery
worker and a private redis-server, real processes only. Submit, wait, summary, curves, download,
cancel; a study of 2 strengths x 2 seeds as a table (the client's DataFrame and `table.csv`); a
refused spec; retries counted by an httpx transport that wraps the real one; `nacrelab submit` on
the client, with the output it had before.
"""

from __future__ import annotations

import io
import itertools
import json
import os
import re
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import h5py
import httpx
import numpy as np
import pandas as pd
import pytest
from harness import PY, ROOT, Service, bulk_spec, free_port, service_on_own_redis, wait_for

from contract.table import SEED, study_rows, to_csv
from nacrelab.client import (
    CURVE_UNITS,
    AuthenticationError,
    Client,
    ConnectionFailed,
    InputRejected,
    Job,
    NotFound,
    ServerError,
    SpecRejected,
    Study,
)

e2e = pytest.mark.e2e


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    with service_on_own_redis(tmp_path_factory.mktemp("client")) as svc:
        yield svc


@pytest.fixture
def client(service: Service) -> Iterator[Client]:
    with Client(service.base, service.tokens["alice"]) as c:
        yield c


class CountingTransport(httpx.HTTPTransport):
    """The real transport, counting (and timing) the requests it is handed."""

    def __init__(self) -> None:
        super().__init__()
        self.sent: list[tuple[float, str]] = []

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        self.sent.append((time.monotonic(), f"{request.method} {request.url.path}"))
        return super().handle_request(request)


def test_importing_the_client_imports_no_numba_no_engine_and_no_heavy_library() -> None:
    code = ("import sys, nacrelab.client, nacrelab.cmd_submit; "
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
            "('numba', 'engine', 'backend', 'worker', 'pandas', 'tqdm', 'h5py', 'scipy', 'numpy')); "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([PY, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr


def test_the_table_rows_flatten_every_level_and_keep_the_columns_of_unfinished_jobs() -> None:
    sweep = {"tablet.strength": [1e9, 2e9], "discretization.seed": [1, 2]}
    done = {"sigma_max": 2.5e8, "status": "clash", "regime": None, "broken_bonds": {"tablet": 3},
            "directions": {"axial": {"sigma_max": 2.5e8, "slope": [1.0, 2.0]}}, "resumed": False, "empty": {}}
    points = [{"point": 0, "job_id": "a", "params": {"tablet.strength": 1e9, SEED: 1}, "seed": 1,
               "status": "succeeded", "summary": done},
              {"point": 1, "job_id": "b", "params": {"tablet.strength": 1e9, SEED: 2}, "seed": 2,
               "status": "queued", "summary": None}]
    columns, rows = study_rows(sweep, points)
    assert columns == ["point", "job_id", "tablet.strength", "seed", "status", "sigma_max", "summary.status",
                       "regime", "broken_bonds.tablet", "directions.axial.sigma_max", "directions.axial.slope",
                       "resumed"]
    assert rows[0]["broken_bonds.tablet"] == 3 and rows[0]["summary.status"] == "clash"
    assert rows[1] == {**dict.fromkeys(columns), "point": 1, "job_id": "b", "tablet.strength": 1e9, "seed": 2,
                       "status": "queued"}
    text = to_csv(columns, rows).splitlines()
    assert text[1] == "0,a,1000000000.0,1,succeeded,250000000.0,clash,,3,250000000.0,\"[1.0, 2.0]\",false"
    assert text[2] == "1,b,1000000000.0,2,queued,,,,,,,"


def test_the_cli_submit_is_a_client_of_this_module() -> None:
    import nacrelab.client as client_module
    import nacrelab.cmd_submit as cmd

    assert cmd.Client is client_module.Client
    assert "httpx.Client(" not in Path(cmd.__file__).read_text()  # one client, not two


@e2e
def test_submit_wait_summary_curves_download(service: Service, client: Client, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str],
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    job = client.submit(bulk_spec(300, seed=51, name="client single"))
    assert isinstance(job, Job) and len(job.id) == 32 and job.status in ("queued", "running")
    assert job.wait(progress=True, poll_s=0.2, timeout_s=600) is job
    assert job.status == "succeeded", (job.record, service.logs())
    err = capsys.readouterr().err
    assert f"job {job.id[:8]}" in err and "100%" in err and "succeeded" in err  # the tqdm bar

    s = job.summary
    assert s is not None and s["particles"] > 0 and s["sigma_max"] > 0 and "tablet" in s["broken_bonds"]

    curves = job.curves()
    assert list(curves) == ["axial"]
    df = curves["axial"]
    assert isinstance(df, pd.DataFrame) and df.index.name == "record" and len(df) > 10
    stresses = [f"stress_{c}" for c in ("xx", "yy", "zz", "yz", "xz", "xy")]
    assert {"strain", *stresses, "broken_interface", "broken_tablet", "kinetic_energy"} <= set(df.columns)
    assert df.attrs["units"]["strain"] == "1" and df.attrs["units"]["kinetic_energy"] == "J"
    assert all(df.attrs["units"][c] == "Pa" for c in stresses)
    assert set(df.attrs["units"]) == {c for c in df.columns if c in CURVE_UNITS}
    assert df["strain"].is_monotonic_increasing and df["stress_xx"].max() == pytest.approx(s["sigma_max"], rel=0.05)

    path = job.download(tmp_path)  # a folder: <id>.h5 in it
    assert path == tmp_path / f"{job.id}.h5"
    named = job.download(tmp_path / "named.h5")
    assert named.read_bytes() == path.read_bytes() and sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [path.name, "named.h5"])  # no partial file left
    with h5py.File(path, "r") as f:  # the curves are the file's
        assert f.attrs["status"] == "succeeded"
        np.testing.assert_allclose(df["strain"].to_numpy(), f["curves/axial/strain"][()], rtol=1e-12)
        np.testing.assert_allclose(df[stresses].to_numpy(), f["curves/axial/stress"][()], rtol=1e-12)
        assert json.loads(f.attrs["summary"])["sigma_max"] == pytest.approx(s["sigma_max"])

    # listing with the API's filters; the defaults come from the environment
    monkeypatch.setenv("NACRELAB_URL", service.base)
    monkeypatch.setenv("NACRELAB_TOKEN", service.tokens["alice"])
    with Client() as from_env:
        assert from_env.base_url == f"{service.base}/api/v1/"
        listed = from_env.jobs(status="succeeded", name="CLIENT single")
        assert [j.id for j in listed] == [job.id] and listed[0].status == "succeeded"
        assert from_env.jobs(status="running", name="client single") == []
        assert from_env.job(job.id).summary == s
    with Client(service.base, service.tokens["bob"]) as bob:  # another user's job does not exist for bob
        with pytest.raises(NotFound):
            bob.job(job.id)
        assert bob.jobs(name="client single") == []


@e2e
def test_cancel_a_running_job_and_cancel_again(client: Client, tmp_path: Path) -> None:
    job = client.submit(bulk_spec(2000, seed=52, name="client cancel"))
    assert isinstance(job, Job)
    wait_for(lambda: job.refresh().status == "running" and (job.progress or {}).get("step"), 600, 0.1,
             "the job to run")
    job.cancel()
    assert job.record["cancel_requested"] or job.status == "cancelled"
    assert job.wait(progress=False, poll_s=0.2, timeout_s=120).status == "cancelled"
    assert job.summary is None
    assert job.cancel().status == "cancelled"  # an ended job: no error, nothing changes
    with pytest.raises(NotFound, match="Result not available"):
        job.download(tmp_path)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(NotFound):
        job.curves()


@e2e
def test_a_study_of_two_strengths_and_two_seeds_as_a_table(service: Service, client: Client,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    spec = bulk_spec(300, seed=1, name="client study")
    spec["sweep"] = {"tablet.strength": [1.0e9, 1.2e9], "discretization.seed": [1, 2]}
    study = client.submit(spec)
    assert isinstance(study, Study) and len(study.jobs) == 4
    assert study.wait(progress=True, poll_s=0.3, timeout_s=900) is study
    assert study.counts["succeeded"] == 4, (study.counts, service.logs())
    assert "4/4" in capsys.readouterr().err  # the tqdm bar: jobs done of all

    table = study.table()
    assert isinstance(table, pd.DataFrame) and len(table) == 4
    assert list(table.columns[:5]) == ["point", "job_id", "tablet.strength", "seed", "status"]
    assert sorted(zip(table["tablet.strength"], table["seed"], strict=True)) == sorted(
        itertools.product([1.0e9, 1.2e9], [1, 2]))
    assert list(table["point"]) == [0, 1, 2, 3] and set(table["status"]) == {"succeeded"}
    assert {"sigma_max", "E_x", "broken_bonds.tablet", "directions.axial.sigma_max"} <= set(table.columns)
    assert not any(isinstance(v, dict) for v in table.iloc[0])  # flattened all the way down
    for row in table.to_dict("records"):
        summary = client.job(row["job_id"]).summary
        assert summary is not None and row["sigma_max"] == summary["sigma_max"]
        assert row["broken_bonds.tablet"] == summary["broken_bonds"]["tablet"]
        assert row["directions.axial.sigma_max"] == summary["directions"]["axial"]["sigma_max"]

    with service.client("alice") as http:  # the same table for a spreadsheet
        r = http.get(f"/studies/{study.id}/table.csv")
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
        assert f'filename="{study.id}-table.csv"' in r.headers["content-disposition"]
        assert r.text.splitlines()[0].split(",") == list(table.columns)
        csv = pd.read_csv(io.StringIO(r.text))
        assert len(csv) == 4 and list(csv["job_id"]) == list(table["job_id"])
        for col in ("tablet.strength", "seed", "sigma_max", "E_x", "broken_bonds.tablet", "directions.axial.sigma_max"):
            assert list(csv[col]) == list(table[col]), col  # floats written in full
        body = http.get(f"/studies/{study.id}/table.json").json()
        assert body["id"] == study.id and body["count"] == 4 and body["columns"] == list(table.columns)
    with service.client("bob") as other:
        assert other.get(f"/studies/{study.id}/table.csv").status_code == 404

    # the seed column without a swept seed: the base spec's (and the same jobs, deduplicated)
    only = bulk_spec(300, seed=1, name="client study")
    only["sweep"] = {"tablet.strength": [1.0e9, 1.2e9]}
    second = client.submit(only).wait(progress=False, poll_s=0.3, timeout_s=600)
    t2 = second.table()
    assert list(t2.columns[:4]) == ["point", "job_id", "tablet.strength", "seed"] and list(t2["seed"]) == [1, 1]
    assert set(t2["job_id"]) <= set(table["job_id"])


@e2e
def test_a_refused_spec_names_field_value_and_range_and_is_not_retried(service: Service) -> None:
    transport = CountingTransport()
    bad = bulk_spec(300)
    bad["discretization"]["particles"] = -5
    bad["tablet"]["poisson_ratio"] = 0.7
    with Client(service.base, service.tokens["alice"], transport=transport) as c:
        with pytest.raises(SpecRejected) as info:
            c.submit(bad)
        assert len(transport.sent) == 1
        exc = info.value
        assert isinstance(exc, ValueError) and exc.status_code == 422
        text = str(exc)
        for needle in ("discretization.particles", "-5", "[100, 2000000]", "tablet.poisson_ratio", "0.7", "[0, 0.3]"):
            assert needle in text, text
        by_field = {e.field: e for e in exc.errors}
        assert by_field["discretization.particles"].value == -5
        assert by_field["discretization.particles"].allowed == "[100, 2000000]"
        assert by_field["tablet.poisson_ratio"].allowed.startswith("[0, 0.3]")

        study = bulk_spec(300)
        study["sweep"] = {"tablet.strength": [1.0e9, -2.0]}
        with pytest.raises(SpecRejected, match=r"tablet\.strength = -2(\.0)?: .*allowed range: \[1000, 1e\+12\] Pa"):
            c.submit(study)
        unnamed = bulk_spec(300)
        del unnamed["name"]
        with pytest.raises(SpecRejected, match=r"name \(missing\): name is required; allowed: 1 to 200 characters"):
            c.submit(unnamed)
        with pytest.raises(InputRejected, match="status = 'bogus'.*one of 'queued'") as other:
            c.jobs(status="bogus")
        assert not isinstance(other.value, SpecRejected)
        assert len(transport.sent) == 4


@e2e
def test_a_4xx_is_never_retried(service: Service) -> None:
    transport = CountingTransport()
    with Client(service.base, service.tokens["alice"], transport=transport, backoff_s=0.01) as c:
        with pytest.raises(NotFound):
            c.job("0" * 32)
        assert len(transport.sent) == 1
    transport = CountingTransport()
    with Client(service.base, "not-a-token", transport=transport, backoff_s=0.01) as c:
        with pytest.raises(AuthenticationError) as info:
            c.jobs()
        assert isinstance(info.value, PermissionError) and info.value.status_code == 401
        assert len(transport.sent) == 1


def test_connection_errors_are_retried_with_growing_capped_delays() -> None:
    port = free_port()  # nothing listens there
    transport = CountingTransport()
    with Client(f"http://127.0.0.1:{port}", "t", transport=transport, retries=3, backoff_s=0.05,
                backoff_max_s=1.0) as c:
        t0 = time.monotonic()
        with pytest.raises(ConnectionFailed) as info:
            c.jobs()
        elapsed = time.monotonic() - t0
    assert len(transport.sent) == 4 and info.value.attempts == 4  # the first try and 3 retries
    assert isinstance(info.value, ConnectionError) and isinstance(info.value.reason, httpx.ConnectError)
    assert f"cannot reach http://127.0.0.1:{port}/api/v1/" in str(info.value)
    gaps = np.diff([t for t, _ in transport.sent])
    for k, gap in enumerate(gaps):  # each delay in [d/2, d], d = 0.05 s * 2**k
        assert 0.05 * 2**k / 2 <= gap <= 0.05 * 2**k + 0.25, gaps  # (+ slack for a loaded machine)
    assert elapsed < 2.0

    transport = CountingTransport()  # the cap: no delay above backoff_max_s
    with Client(f"http://127.0.0.1:{port}", "t", transport=transport, retries=5, backoff_s=0.05,
                backoff_max_s=0.08) as c:
        with pytest.raises(ConnectionFailed):
            c.health()
    gaps = np.diff([t for t, _ in transport.sent])
    assert len(transport.sent) == 6 and max(gaps) <= 0.08 + 0.25 and min(gaps[2:]) >= 0.04, gaps  # uncapped: 1.6 s

    transport = CountingTransport()
    with Client(f"http://127.0.0.1:{port}", "t", transport=transport, retries=0) as c:
        with pytest.raises(ConnectionFailed):
            c.health()
    assert len(transport.sent) == 1


class _Flaky(BaseHTTPRequestHandler):
    """A real HTTP server (not NacreLab) that fails `fail` times with `code`, then answers 200."""

    fail = 2
    code = 503
    seen = 0

    def do_GET(self) -> None:  # noqa: N802
        type(self).seen += 1
        ok = type(self).seen > type(self).fail
        body = json.dumps({"status": "ok"} if ok else {"detail": "busy"}).encode()
        self.send_response(200 if ok else type(self).code)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *args: object) -> None:
        pass


@pytest.mark.parametrize("fail, code", [(2, 503), (10, 500)])
def test_5xx_is_retried_and_a_lasting_one_raises(fail: int, code: int) -> None:
    handler = type("Handler", (_Flaky,), {"fail": fail, "code": code, "seen": 0})
    server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        with Client(f"http://127.0.0.1:{server.server_port}", "t", retries=3, backoff_s=0.01) as c:
            if fail <= 3:
                assert c.health() == {"status": "ok"}
            else:
                with pytest.raises(ServerError, match="500: busy"):
                    c.health()
        assert handler.seen == min(fail + 1, 4)
    finally:
        server.shutdown()
        server.server_close()


# ---- `nacrelab submit` on this client, with the output it had before --------------------------------
def _submit(service: Service, *args: str, token: str | None = None) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, NACRELAB_URL=service.base, NACRELAB_TOKEN=token or service.tokens["alice"])
    return subprocess.run([PY, "-m", "nacrelab.cli", "submit", *args], env=env, capture_output=True, text=True,
                          timeout=600, cwd=ROOT)


@e2e
def test_cli_submit_prints_what_it_printed_before(service: Service, tmp_path: Path) -> None:
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps(bulk_spec(300, seed=53, name="client cli")))
    r = _submit(service, str(spec), "--wait")
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    job_id = lines[0].split()[1].rstrip(":")
    assert lines[0] == f"job {job_id}: queued" and lines[1] == f"job {job_id}: succeeded"
    assert [x.split()[0] for x in lines[2:5]] == ["E_x", "E_y", "E"] and "sigma_max" in r.stdout
    # the bar's last line: 100 % (the registry reads the last progress with the terminal state)
    assert re.match(r"\[#{30}\] 100%  succeeded  .*ETA ", r.stderr.splitlines()[-1]), r.stderr

    r = _submit(service, str(spec), "--json")  # the same spec again: the same job, already done
    assert r.returncode == 0 and r.stderr == f"job {job_id}: succeeded\n"
    assert json.loads(r.stdout)["deduplicated"] is True

    bad = bulk_spec(300)
    bad["discretization"]["particles"] = -5
    spec.write_text(json.dumps(bad))
    r = _submit(service, str(spec))
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr == ("nacrelab submit: the spec was refused:\ndiscretization.particles: discretization.particles = "
                        "-5: Input should be greater than or equal to 100; allowed range: [100, 2000000]\n")

    spec.write_text(json.dumps(bulk_spec(300, seed=53, name="client cli")))
    r = _submit(service, str(spec), token="wrong")
    assert (r.returncode, r.stderr) == (1, "nacrelab submit: 401: Invalid token (set NACRELAB_TOKEN)\n")
    port = free_port()
    r = _submit(service, str(spec), "--url", f"http://127.0.0.1:{port}")  # after the client's retries
    assert r.returncode == 1
    assert r.stderr == (f"nacrelab submit: cannot reach http://127.0.0.1:{port}/api/v1/: "
                        "[Errno 111] Connection refused\n")

    study = bulk_spec(300, seed=53, name="client cli")
    study["sweep"] = {"discretization.seed": [53, 54]}
    spec.write_text(json.dumps(study))
    r = _submit(service, str(spec), "--wait")
    assert r.returncode == 0, r.stdout + r.stderr
    sid = r.stdout.split()[1].rstrip(":")
    assert r.stdout.splitlines()[-1] == f"study {sid}: succeeded (succeeded 2)"
    assert r.stderr.splitlines()[-1] == "[##############################] 2/2 jobs  succeeded  succeeded 2"


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-v"]))
