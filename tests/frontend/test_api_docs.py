"""The API docs and the dashboard under the Content-Security-Policy, in a real Chromium (issue 21).

Swagger UI (/docs) and ReDoc (/redoc) come from installed assets: each renders the operations of
our OpenAPI document with no request to another origin and no console error. The one exception is
expected and is the policy working: ReDoc's footer shows a logo from the vendor's CDN, the browser
refuses it (a console error naming the policy) and ReDoc hides the image.
"""

from __future__ import annotations

from playwright.sync_api import Page, expect

REDOC_REMOTE_LOGO = r"cdn\.redoc\.ly/redoc/logo-mini\.svg.*Content Security Policy"


def _outside_requests(page: Page, base: str) -> list[str]:
    seen: list[str] = []
    page.on("request", lambda req: seen.append(req.url) if not req.url.startswith((base, "data:", "blob:")) else None)
    return seen


def test_swagger_ui_renders_from_local_assets(page: Page, service, console) -> None:
    outside = _outside_requests(page, service.base)
    response = page.goto(f"{service.base}/docs")
    assert response is not None and response.status == 200
    assert "frame-ancestors 'none'" in response.headers["content-security-policy"]
    expect(page.locator(".opblock-summary-path", has_text="/api/v1/jobs").first).to_be_visible()
    assert outside == [] and console.unexpected() == [], (outside, console.unexpected())


def test_redoc_renders_from_local_assets(page: Page, service, console) -> None:
    outside = _outside_requests(page, service.base)
    response = page.goto(f"{service.base}/redoc")
    assert response is not None and response.status == 200
    expect(page.locator("h1", has_text="NacreLab")).to_be_visible()
    expect(page.locator("[data-section-id]").first).to_be_attached()
    console.allow(REDOC_REMOTE_LOGO)
    # the refused logo is the only request that would have left the origin
    assert [u for u in outside if "cdn.redoc.ly" not in u] == [] and console.unexpected() == [], \
        (outside, console.unexpected())


def test_dashboard_page_carries_the_policy(page: Page, service, console) -> None:
    response = page.goto(service.url)
    assert response is not None
    for name, value in (("x-content-type-options", "nosniff"), ("x-frame-options", "DENY"),
                        ("referrer-policy", "no-referrer")):
        assert response.headers[name] == value
    # the dashboard's scripts come from this origin only, inline scripts are refused; 'unsafe-eval' is
    # the one exception, on this page only, for plotly's WebGL plots (backend/security_headers.py)
    csp = response.headers["content-security-policy"]
    script_src = csp.split("script-src")[1].split(";")[0]
    assert script_src.split() == ["'self'", "'unsafe-eval'"], csp
    expect(page.locator("#nav")).to_be_visible()  # signed in from the fragment, under the policy
    assert "token=" not in page.url
    assert console.unexpected() == [], console.unexpected()
