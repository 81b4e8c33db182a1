"""Security headers on every response (an ASGI middleware, outside every route, static file and error).

- `X-Content-Type-Options: nosniff`: a result or CSV is never run as a script or page.
- `X-Frame-Options: DENY` and CSP `frame-ancestors 'none'`: no page of the service in another
  site's frame (clickjacking a signed-in dashboard).
- `Referrer-Policy: no-referrer`: no URL of the service leaves in a Referer header.
- `Content-Security-Policy`: scripts, styles, images, fonts and fetches from this origin only (the
  dashboard's page also allows 'unsafe-eval', which plotly's WebGL plots need: DASHBOARD_CSP). The
  dashboard (its own files and plotly.min.js, served from the installed plotly package) and Swagger
  UI at /docs (`backend.api_docs`, assets from an installed package, no inline script) run under it
  unchanged, plotly with the hashes of the two <style> elements it writes (PLOTLY_STYLE_HASHES) and
  style attributes (`style-src-attr 'unsafe-inline'`; an attribute runs nothing, loads nothing). The
  ReDoc page gets REDOC_CSP: inline styles and a blob: worker, still nothing from another origin (its
  footer's remote logo is blocked, as it should be).
"""

from __future__ import annotations

from starlette.types import ASGIApp, Message, Receive, Scope, Send

#: plotly.js (3.8.2, in the plotly 7.2.0 package) writes two <style> elements when it loads: an empty
#: one whose sheet it fills through the CSSOM, and MapLibre's CSS. Their SHA-256 (measured in Chromium,
#: which names them in its CSP report) admit exactly those two and no other inline style;
#: tests/service/test_security_headers.py fails when plotly.min.js is another version.
PLOTLY_JS_VERSION = "3.8.2"
PLOTLY_STYLE_HASHES = ("'sha256-47DEQpj8HBSa+/TImW+5JCeuQeRkm5NMpJWZG3hSuFU='",
                       "'sha256-ji27qzEtxXZW+7dun6UwjHXJ18e6WAin1VvNtkzIE/o='")

#: The policy of the dashboard, the API and everything else. `data:` and `blob:` images: the
#: dashboard's empty favicon (`href="data:,"`) and plotly's PNG export (it draws the plot's SVG through
#: an image of a blob: URL made by the page itself); such an image runs nothing and loads nothing from
#: another origin.
CSP = "; ".join([
    "default-src 'self'",
    "script-src 'self'",
    "style-src 'self' " + " ".join(PLOTLY_STYLE_HASHES),
    # style="..." attributes (plotly's d3 code and the dashboard set them): an attribute runs no script
    # and loads nothing (url() loads stay under img-src and font-src); <style> elements stay hashed
    "style-src-attr 'unsafe-inline'",
    "img-src 'self' data: blob:",
    "connect-src 'self'",
    "font-src 'self'",
    "object-src 'none'",
    "base-uri 'none'",
    "form-action 'self'",
    "frame-ancestors 'none'",
])
#: The policy of the dashboard's page itself ("/", its index.html): CSP's one more permission, and only
#: for that document (the one whose policy governs the dashboard's scripts), is 'unsafe-eval'. plotly.js
#: draws its WebGL traces (scattergl: the Fig. 14 map, the deformed cell) through regl, which compiles
#: its draw commands with `new Function`; without it every WebGL plot shows plotly's "WebGL is not
#: supported" in its place (measured in Chromium: a CSP 'eval' violation inside regl, caught by plotly,
#: no console error). plotly's CSP-safe "strict" bundle (precompiled regl code) is not in the plotly
#: package the backend serves. Still no inline script and nothing from another origin.
DASHBOARD_CSP = CSP.replace("script-src 'self'", "script-src 'self' 'unsafe-eval'", 1)
DASHBOARD_PATHS = ("/", "/index.html")
#: The policy of the ReDoc page (/redoc): still nothing from another origin, but its bundle writes its
#: styles as <style> text (styled-components) and builds its search index in a blob: worker.
REDOC_CSP = "; ".join([
    "default-src 'self'",
    "script-src 'self'",
    "style-src 'self' 'unsafe-inline'",
    "img-src 'self' data:",
    "connect-src 'self'",
    "font-src 'self'",
    "worker-src 'self' blob:",
    "object-src 'none'",
    "base-uri 'none'",
    "form-action 'self'",
    "frame-ancestors 'none'",
])
REDOC_PATHS = ("/redoc",)

COMMON = {
    "x-content-type-options": "nosniff",
    "x-frame-options": "DENY",
    "referrer-policy": "no-referrer",
}


def headers_for(path: str) -> dict[str, str]:
    """The security headers of a response to `path`."""
    docs = any(path == p or path.startswith(p + "/") for p in REDOC_PATHS)
    csp = REDOC_CSP if docs else DASHBOARD_CSP if path in DASHBOARD_PATHS else CSP
    return {**COMMON, "content-security-policy": csp}


class SecurityHeadersMiddleware:
    """Adds `headers_for(path)` to every HTTP response, keeping a header a route set itself."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        extra = [(k.encode(), v.encode()) for k, v in headers_for(scope.get("path", "")).items()]

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                present = {k.lower() for k, _ in message.get("headers", [])}
                message["headers"] = [*message.get("headers", []), *(h for h in extra if h[0] not in present)]
            await send(message)

        await self.app(scope, receive, send_with_headers)
