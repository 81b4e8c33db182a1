"""Security headers on every response and the API docs from installed assets (issue 21), on the real app.

The browser side (the dashboard, Swagger UI and ReDoc render under the policy with no console
error) is tests/frontend/test_api_docs.py and the dashboard tests' closing console assertions.
"""

from __future__ import annotations

import re
from html.parser import HTMLParser
from pathlib import Path

import plotly
import pytest
from test_api_support import Api, bulk

from backend.security_headers import PLOTLY_JS_VERSION, PLOTLY_STYLE_HASHES

pytest_plugins = ["test_api_support"]  # the shared fixtures


def directives(csp: str) -> dict[str, list[str]]:
    out = {}
    for part in csp.split(";"):
        name, *values = part.split()
        out[name] = values
    return out


def assert_secure(headers, path: str) -> dict[str, list[str]]:  # noqa: ANN001
    assert headers["x-content-type-options"] == "nosniff", path
    assert headers["x-frame-options"] == "DENY", path
    assert headers["referrer-policy"] == "no-referrer", path
    d = directives(headers["content-security-policy"])
    assert d["frame-ancestors"] == ["'none'"] and d["object-src"] == ["'none'"], path
    for name in ("default-src", "script-src", "connect-src", "font-src"):
        # this origin only, no inline script, no eval; the dashboard's page: eval, for plotly's WebGL
        # plots (regl compiles its draw commands; backend.security_headers.DASHBOARD_CSP)
        want = ["'self'", "'unsafe-eval'"] if name == "script-src" and path in ("/", "/index.html") else ["'self'"]
        assert d[name] == want, (path, name, d[name])
    # images: this origin, or made by the page itself (data:, blob:), never another origin
    assert d["img-src"][0] == "'self'" and set(d["img-src"]) <= {"'self'", "data:", "blob:"}, path
    return d


def test_every_response_carries_the_security_headers(api_sqlite: Api) -> None:
    a = api_sqlite
    job = a.submit(bulk())["id"]
    cases = [
        ("GET", "/", None, 200), ("GET", "/app.js", None, 200), ("GET", "/style.css", None, 200),
        ("GET", "/static/plotly.min.js", None, 200), ("GET", "/healthz", None, 200),
        ("GET", "/api/v1/healthz", None, 200), ("GET", "/openapi.json", None, 200),
        ("GET", "/api/v1/jobs", None, 401), ("GET", "/api/v1/jobs", "alice", 200),
        ("GET", f"/api/v1/jobs/{job}", "bob", 404), ("GET", "/no/such/file.png", None, 404),
        ("POST", "/api/v1/jobs", "alice", 422), ("GET", "/docs", None, 200),
        ("GET", "/static/docs/swagger-ui.css", None, 200),
    ]
    for method, path, user, status in cases:
        kw = {"json": {"geometry": {"type": "cube"}}} if method == "POST" else {}
        headers = a.h(user) if user else {}
        r = a.client.request(method, path, headers=headers, **kw)
        assert r.status_code == status, (method, path, r.status_code, r.text[:200])
        d = assert_secure(r.headers, path)
        assert d["style-src"] == ["'self'", *PLOTLY_STYLE_HASHES], path  # no 'unsafe-inline'
    # a body too large is answered by the body-limit middleware, inside the headers' one
    r = a.client.post("/api/v1/jobs", content=b"x" * (a.settings.max_body_bytes + 1), headers=a.h())
    assert r.status_code == 413
    assert_secure(r.headers, "413")
    # ReDoc's page: its own styles inline and a blob: worker; still nothing of another origin
    r = a.client.get("/redoc")
    d = assert_secure(r.headers, "/redoc")
    assert d["style-src"] == ["'self'", "'unsafe-inline'"] and d["worker-src"] == ["'self'", "blob:"]


class _Refs(HTMLParser):
    """Every URL an HTML page loads or links (src, href) and the text of its inline scripts."""

    def __init__(self) -> None:
        super().__init__()
        self.urls: list[str] = []
        self.inline_scripts: list[str] = []
        self._in_script = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        self.urls += [v for k, v in attrs if k in ("src", "href", "spec-url") and v]
        self._in_script = tag == "script" and "src" not in a

    def handle_data(self, data: str) -> None:
        if self._in_script and data.strip():
            self.inline_scripts.append(data)

    def handle_endtag(self, tag: str) -> None:
        self._in_script = False


@pytest.mark.parametrize(("page", "assets"), [
    ("/docs", {"/static/docs/swagger-ui.css": "text/css", "/static/docs/swagger-ui-bundle.js": "javascript",
               "/static/docs/swagger-init.js": "javascript", "/static/docs/favicon.png": "image/png"}),
    ("/redoc", {"/static/docs/redoc.standalone.js": "javascript", "/static/docs/favicon.png": "image/png",
                "/openapi.json": "application/json"}),
])
def test_api_docs_reference_no_external_url_and_their_assets_load(
        api_sqlite: Api, page: str, assets: dict[str, str]) -> None:
    r = api_sqlite.client.get(page)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    refs = _Refs()
    refs.feed(r.text)
    assert not re.search(r"https?://|//[a-z]", r.text), "the page names another origin"
    assert refs.inline_scripts == []  # so the CSP needs no 'unsafe-inline' for scripts
    assert {u for u in refs.urls if u != "/openapi.json" or page == "/redoc"} == set(assets)
    for url, kind in assets.items():
        got = api_sqlite.client.get(url)
        assert got.status_code == 200 and kind in got.headers["content-type"], (url, got.headers)
        assert len(got.content) > 50, url
    if page == "/docs":  # Swagger UI starts on our OpenAPI document and sends it to no validator
        init = api_sqlite.client.get("/static/docs/swagger-init.js").text
        assert 'url: "/openapi.json"' in init and "validatorUrl: null" in init


def test_the_plotly_style_hashes_are_those_of_the_installed_plotly() -> None:
    """The hashes were measured for one plotly.js build: another one must be re-measured (load the
    dashboard in Chromium; its console names the hash of any inline style it refused)."""
    js = (Path(plotly.__file__).parent / "package_data" / "plotly.min.js").read_text()
    assert f'version:"{PLOTLY_JS_VERSION}"' in js
