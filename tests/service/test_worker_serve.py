"""`nacrelab serve` with no configuration: it starts its own redis-server (nothing answers at
REDIS_URL, a free port here), the API and a worker, prints the dashboard URL with a working login
token, runs a job, and Ctrl-C (SIGINT) stops every child. A second start finds the same registry
and the same Redis data (append-only file in the data directory) and prints a fresh token.
"""

from __future__ import annotations

import re
import signal
import subprocess
import time
from pathlib import Path

import httpx
import pytest
from harness import PY, ROOT, bulk_spec, free_port, service_env, wait_for

pytestmark = [pytest.mark.e2e]


def _processes_mentioning(text: str) -> list[int]:
    found = []
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            if text.encode() in (p / "cmdline").read_bytes() or text.encode() in (p / "environ").read_bytes():
                found.append(int(p.name))
        except OSError:
            continue
    return found


class Serve:
    def __init__(self, data: Path, redis_port: int) -> None:
        self.port = free_port()
        self.env = service_env(data, f"redis://127.0.0.1:{redis_port}/0")
        self.log = data.parent / f"serve-{self.port}.log"
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self) -> str:
        with open(self.log, "wb") as out:
            self.proc = subprocess.Popen([PY, "-m", "nacrelab.cli", "serve", "--port", str(self.port)],
                                         env=self.env, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT)

        def url() -> str | None:
            assert self.proc is not None
            if self.proc.poll() is not None:
                raise RuntimeError(f"serve exited:\n{self.log.read_text()}")
            m = re.search(r"(http://127\.0\.0\.1:\d+/#token=(\S+))", self.log.read_text())
            return m.group(2) if m else None

        return wait_for(url, 120, 0.2, "the dashboard URL")

    def interrupt(self) -> int:
        assert self.proc is not None
        self.proc.send_signal(signal.SIGINT)
        return self.proc.wait(timeout=90)

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def test_serve_starts_everything_prints_a_token_and_stops_cleanly(tmp_path: Path) -> None:
    data = tmp_path / "data"
    data.mkdir()
    redis_port = free_port()
    s = Serve(data, redis_port)
    try:
        token = s.start()
        api = f"http://127.0.0.1:{s.port}/api/v1"
        auth = {"Authorization": f"Bearer {token}"}
        assert httpx.get(f"{api}/jobs", headers=auth).status_code == 200
        assert httpx.get(f"{api}/jobs").status_code == 401
        assert "started redis-server" in s.log.read_text()
        job_id = httpx.post(f"{api}/jobs", headers=auth, json=bulk_spec(300, seed=61, name="serve")).json()["id"]

        def ended() -> dict | None:
            j = httpx.get(f"{api}/jobs/{job_id}", headers=auth).json()
            return j if j["status"] in ("succeeded", "failed", "cancelled") else None

        job = wait_for(ended, 300, 0.3, "the job run by serve's worker")
        assert job["status"] == "succeeded", (job, s.log.read_text()[-3000:])
        assert s.interrupt() == 0, s.log.read_text()
    finally:
        s.kill()
    time.sleep(0.5)
    assert _processes_mentioning(str(data)) == [], "children of serve left running"
    assert (data / "redis").is_dir() and any((data / "redis").iterdir())  # append-only persistence

    again = Serve(data, redis_port)
    try:
        token2 = again.start()
        assert token2 != token
        r = httpx.get(f"http://127.0.0.1:{again.port}/api/v1/jobs/{job_id}",
                      headers={"Authorization": f"Bearer {token2}"})
        assert r.status_code == 200  # the registry (and admin) survived the restart
        r = httpx.get(f"http://127.0.0.1:{again.port}/api/v1/me", headers={"Authorization": f"Bearer {token}"})
        assert r.status_code == 401  # the restart replaced the previous start's login token
        assert again.interrupt() == 0
    finally:
        again.kill()
    assert _processes_mentioning(str(data)) == []
