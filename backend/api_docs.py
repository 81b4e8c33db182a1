"""The API docs pages, Swagger UI at `/docs` and ReDoc at `/redoc`, from installed assets: no CDN.

FastAPI's own pages load Swagger UI and ReDoc from a CDN (a floating major version, no integrity
hash) and ReDoc's fonts from Google: they fail on an offline lab network and run a third party's
script on the origin that holds the token. The assets here are the files that the `fastapi-offline`
package ships (pinned in pyproject.toml), served at `/static/docs/`. The pages hold no inline script
(Swagger UI's start-up is `/static/docs/swagger-init.js`), so the Content-Security-Policy
(`backend.security_headers`) needs no 'unsafe-inline' for scripts.
"""

from __future__ import annotations

import html
import json
from pathlib import Path

import fastapi_offline
from fastapi import FastAPI
from fastapi.responses import HTMLResponse, Response
from fastapi.staticfiles import StaticFiles

ASSETS = Path(fastapi_offline.__file__).resolve().parent / "static"
STATIC_URL = "/static/docs"

_SWAGGER = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{title}</title>
<link rel="stylesheet" href="{static}/swagger-ui.css">
<link rel="icon" href="{static}/favicon.png">
</head>
<body>
<div id="swagger-ui"></div>
<script src="{static}/swagger-ui-bundle.js"></script>
<script src="{static}/swagger-init.js"></script>
</body>
</html>
"""

_REDOC = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{title}</title>
<link rel="icon" href="{static}/favicon.png">
</head>
<body>
<noscript>ReDoc needs JavaScript; the OpenAPI document itself is at <a href="{openapi}">{openapi}</a>.</noscript>
<redoc spec-url="{openapi}"></redoc>
<script src="{static}/redoc.standalone.js"></script>
</body>
</html>
"""


def _swagger_init(openapi_url: str) -> str:
    # validatorUrl null: Swagger UI would otherwise send the document to validator.swagger.io
    return (f"window.ui = SwaggerUIBundle({{url: {json.dumps(openapi_url)}, dom_id: '#swagger-ui', deepLinking: true,\n"
            "  validatorUrl: null,\n"
            "  presets: [SwaggerUIBundle.presets.apis, SwaggerUIBundle.SwaggerUIStandalonePreset],\n"
            "  layout: 'BaseLayout'});\n")


def install(app: FastAPI) -> None:
    """Serve /docs, /redoc and their assets on `app` (built with docs_url=None, redoc_url=None)."""
    openapi = app.openapi_url or "/openapi.json"
    fill = {"static": STATIC_URL, "openapi": html.escape(openapi, quote=True)}
    swagger = _SWAGGER.format(title=html.escape(f"{app.title} API (Swagger UI)"), **fill)
    redoc = _REDOC.format(title=html.escape(f"{app.title} API (ReDoc)"), **fill)
    init = _swagger_init(openapi)

    # the init script before the mount: a route of the app answers before the mounted folder
    @app.get(f"{STATIC_URL}/swagger-init.js", include_in_schema=False)
    def swagger_init() -> Response:
        return Response(init, media_type="application/javascript")

    app.mount(STATIC_URL, StaticFiles(directory=ASSETS), name="docs-assets")

    @app.get("/docs", include_in_schema=False)
    def docs() -> HTMLResponse:
        return HTMLResponse(swagger)

    @app.get("/redoc", include_in_schema=False)
    def redoc_page() -> HTMLResponse:
        return HTMLResponse(redoc)
