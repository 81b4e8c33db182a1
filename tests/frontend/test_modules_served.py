"""The dashboard's ES modules load as the browser needs them, checked without a browser.

A module script is run only when served with a JavaScript MIME type (and `nosniff` forbids a
guess), and the CSP's `script-src 'self'` admits only this origin: so every module under frontend/
(pages/ included) is served by the backend's static mount with a JavaScript type, and every import
is a relative path to a file that exists (no bare name, which needs an import map, and no other
origin). The browser tests (test_dashboard.py) then load them for real and fail on a console error.
"""

from __future__ import annotations

import re
from pathlib import Path

from fastapi.testclient import TestClient
from starlette.applications import Starlette

from backend.main import _Frontend
from backend.security_headers import SecurityHeadersMiddleware

FRONTEND = Path(__file__).resolve().parents[2] / "frontend"
IMPORT = re.compile(r"""^\s*(?:import|export)\s[^;]*?\bfrom\s+["']([^"']+)["']|^\s*import\s+["']([^"']+)["']""", re.M)


def _modules() -> list[Path]:
    return sorted(FRONTEND.rglob("*.js"))


def test_every_import_is_a_relative_file_that_exists() -> None:
    assert (FRONTEND / "pages").is_dir()
    for path in _modules():
        for m in IMPORT.finditer(path.read_text(encoding="utf-8")):
            spec = m.group(1) or m.group(2)
            assert spec.startswith(("./", "../")), (path, spec)
            assert (path.parent / spec).resolve().is_file(), (path, spec)


def test_every_module_is_served_as_javascript() -> None:
    app = Starlette()
    app.mount("/", _Frontend(directory=FRONTEND, html=True))
    client = TestClient(SecurityHeadersMiddleware(app))
    assert 'type="module" src="app.js"' in client.get("/").text
    for path in _modules():
        url = "/" + path.relative_to(FRONTEND).as_posix()
        r = client.get(url)
        assert r.status_code == 200, url
        assert r.headers["content-type"].split(";")[0] in ("text/javascript", "application/javascript"), url
        assert r.headers["x-content-type-options"] == "nosniff", url
        assert "script-src 'self'" in r.headers["content-security-policy"], url
    assert client.get("/__init__.py").status_code == 404
