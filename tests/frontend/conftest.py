"""The real service for the browser tests, and a real headless Chromium driven by Playwright.

- `service`: `nacrelab serve` as a subprocess on a free loopback port, with a temporary data
  directory and its own Redis (a free port, so `serve` starts a redis-server just for this run);
  the fixture waits for the printed dashboard URL (never a fixed sleep) and stops the whole tree at
  the end. The Numba cache and the packing cache are the shared ones of the test data directory
  (`.pytest-data/`), so the compile and the packings are paid once per machine; the registry, the
  results and Redis are this run's own. Set `NACRELAB_DASHBOARD_URL=http://127.0.0.1:P/#token=...`
  to test a service that is already running instead.
- `browser`: Debian's Chromium (`apt-get install -y chromium`), never a downloaded browser.
- `console`: every console error and uncaught page error of a page, for the closing assertion.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import parse_qs, urlparse

import pytest

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--no-first-run"]
URL_RE = re.compile(r"(http://127\.0\.0\.1:\d+/#token=\S+)")
START_TIMEOUT_S = 120.0
LAPTOP = {"width": 1366, "height": 900}
PHONE = {"width": 390, "height": 844}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class Service:
    url: str  # the dashboard URL with #token= (the fragment: never sent to the server)
    base: str
    token: str
    data: Path | None
    log: list[str] = field(default_factory=list)


def _shared_cache(name: str) -> Path:
    """A cache folder of the shared test data directory (compiled kernels, packings)."""
    base = Path(os.environ.get("NACRELAB_DATA_DIR") or ROOT / ".pytest-data")
    cache = base / name
    cache.mkdir(parents=True, exist_ok=True)
    return cache


@pytest.fixture(scope="session")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    given = os.environ.get("NACRELAB_DASHBOARD_URL")
    if given:
        u = urlparse(given)
        yield Service(given, f"{u.scheme}://{u.netloc}", parse_qs(u.fragment)["token"][0], None)
        return
    data = tmp_path_factory.mktemp("nacrelab-data")
    (data / "packings").symlink_to(_shared_cache("packings"), target_is_directory=True)  # a cache, not state
    port, redis_port = free_port(), free_port()
    env = dict(os.environ, NACRELAB_DATA_DIR=str(data), REDIS_URL=f"redis://127.0.0.1:{redis_port}/0",
               NUMBA_CACHE_DIR=os.environ.get("NUMBA_CACHE_DIR") or str(_shared_cache("numba_cache")),
               PYTHONUNBUFFERED="1")
    env.pop("DATABASE_URL", None)
    proc = subprocess.Popen([sys.executable, "-m", "nacrelab.cli", "serve", "--port", str(port), "--data", str(data)],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    log: list[str] = []
    found = threading.Event()
    url: list[str] = []

    def reader() -> None:  # keeps draining the pipe so that the service never blocks on its output
        assert proc.stdout is not None
        for line in proc.stdout:
            log.append(line.rstrip())
            m = URL_RE.search(line)
            if m and not url:
                url.append(m.group(1))
                found.set()
        found.set()

    threading.Thread(target=reader, daemon=True).start()
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not found.wait(0.2):
            if time.monotonic() > deadline:
                break
        if not url:
            pytest.fail("nacrelab serve printed no dashboard URL:\n" + "\n".join(log[-40:]))
        yield Service(url[0], f"http://127.0.0.1:{port}", parse_qs(urlparse(url[0]).fragment)["token"][0], data, log)
    finally:
        # serve stops its API, worker and Redis on SIGTERM; if it does not, SIGKILL it (its children
        # get SIGTERM from the kernel through PR_SET_PDEATHSIG).
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
        (data / "serve.log").write_text("\n".join(log) + "\n")  # kept with pytest's temporary folders


@pytest.fixture(scope="session")
def browser() -> Iterator[object]:
    if not Path(CHROMIUM).exists():
        pytest.fail(f"{CHROMIUM} is missing: apt-get install -y chromium (no browser is downloaded)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


class Console:
    """Console errors and page errors of one page; `allow` lists patterns a test expects (a 422)."""

    def __init__(self) -> None:
        self.errors: list[str] = []
        self.allowed: list[re.Pattern[str]] = []

    def on_console(self, msg: object) -> None:
        if msg.type == "error":  # type: ignore[attr-defined]
            self.errors.append(msg.text)  # type: ignore[attr-defined]

    def on_page_error(self, err: object) -> None:
        self.errors.append(f"uncaught: {err}")

    def allow(self, pattern: str) -> None:
        self.allowed.append(re.compile(pattern))

    def unexpected(self) -> list[str]:
        return [e for e in self.errors if not any(p.search(e) for p in self.allowed)]


@pytest.fixture
def console() -> Console:
    return Console()


@pytest.fixture
def page(browser: object, console: Console) -> Iterator[object]:
    context = browser.new_context(viewport=LAPTOP, accept_downloads=True)  # type: ignore[attr-defined]
    pg = context.new_page()
    pg.on("console", console.on_console)
    pg.on("pageerror", console.on_page_error)
    pg.set_default_timeout(20_000)
    try:
        yield pg
    finally:
        context.close()
