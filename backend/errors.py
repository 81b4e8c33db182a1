"""Every bad input gets a JSON 422 (413 for a body over the limit) naming the field, the value and the
allowed range; nothing reaches the client as a 500 or a stack trace.

Body of a 422: ``{"detail": [{"field": "discretization.particles", "loc": [...], "value": 5,
"allowed": ">= 100", "msg": "...", "type": "..."}]}`` (a list, as FastAPI clients expect).
"""

from __future__ import annotations

import json
import logging
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from backend.security_headers import headers_for

log = logging.getLogger("nacrelab.api")

_LOC_ROOTS = ("body", "query", "path", "header", "cookie")
_MAX_VALUE_CHARS = 200
_ALLOWED_IN_MESSAGE = re.compile(r"allowed(?: range)?:? (.+)$")  # engine.spec messages end with it


class InputError(Exception):
    """A 422 raised by our own checks (limits, sweep size, non-finite numbers, the analytic query)."""

    def __init__(self, errors: Sequence[Mapping[str, Any]], status_code: int = 422) -> None:
        super().__init__("; ".join(str(e.get("msg", "")) for e in errors))
        self.errors = [dict(e) for e in errors]
        self.status_code = status_code


def input_error(field: str, value: Any, allowed: str, msg: str, type_: str = "value_error",
                loc_root: str = "body") -> InputError:
    loc = [loc_root, *[p for p in field.split(".") if p]] if field else [loc_root]
    return InputError([{"field": field or loc_root, "loc": loc, "value": safe_value(value),
                        "allowed": allowed, "msg": msg, "type": type_}])


def safe_value(value: Any) -> Any:
    """The offending value as JSON can carry it: non-finite floats as text, long values cut."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, bytes | bytearray):
        value = bytes(value[:_MAX_VALUE_CHARS]).decode("utf-8", "replace")
    if value is None or isinstance(value, bool | int | float):
        if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 2**63:
            return str(value)[:_MAX_VALUE_CHARS]
        return value
    if isinstance(value, str):
        return value if len(value) <= _MAX_VALUE_CHARS else value[:_MAX_VALUE_CHARS] + "..."
    try:
        text = json.dumps(value, allow_nan=False, default=str)
    except (TypeError, ValueError, RecursionError):
        text = repr(value)
    if len(text) <= _MAX_VALUE_CHARS:
        try:
            return json.loads(text)
        except ValueError:
            return text
    return text[:_MAX_VALUE_CHARS] + "..."


def _allowed(err_type: str, ctx: Mapping[str, Any]) -> str | None:
    parts = []
    for key, sym in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        if key in ctx:
            parts.append(f"{sym} {ctx[key]}")
    if parts:
        return " and ".join(parts)
    if "min_length" in ctx or "max_length" in ctx:
        lo, hi = ctx.get("min_length"), ctx.get("max_length")
        return f"length {lo if lo is not None else 0} to {hi if hi is not None else 'any'}"
    if "expected" in ctx:
        return f"one of {ctx['expected']}" if err_type in ("literal_error", "enum") else str(ctx["expected"])
    if "pattern" in ctx:
        return f"matching {ctx['pattern']}"
    if err_type == "extra_forbidden":
        return "no such field"
    if err_type == "missing":
        return "required"
    if err_type == "finite_number":
        return "a finite number"
    if err_type.endswith("_type") or err_type.endswith("_parsing"):
        return err_type.split("_")[0]
    return None


def format_pydantic_errors(errors: Iterable[Mapping[str, Any]], root: str | None = None
                           ) -> list[dict[str, Any]]:
    out = []
    for e in errors:
        loc = [x if isinstance(x, int | str) else str(x) for x in e.get("loc", ())]
        if root is not None:
            loc = [root, *loc]
        path = loc[1:] if loc and loc[0] in _LOC_ROOTS else loc
        field = ".".join(str(p) for p in path) or (str(loc[0]) if loc else "body")
        ctx = e.get("ctx") or {}
        err_type = str(e.get("type", "value_error"))
        msg = str(e.get("msg", "invalid value"))
        value = e.get("input")
        if err_type == "json_invalid":
            field = "body"
            msg = f"malformed JSON: {ctx.get('error', 'decode error')} at position {path[0] if path else 0}"
            value = None
        item = {"field": field, "loc": loc, "value": safe_value(value), "msg": msg, "type": err_type}
        allowed = _allowed(err_type, ctx)
        if allowed is not None:
            item["allowed"] = allowed
        out.append(item)
    return out


def spec_error_items(exc: Exception, root: str = "body") -> list[dict[str, Any]]:
    """Items of an `engine.spec.SpecError`: its own list of errors when it has one, else its fields."""
    errors = getattr(exc, "errors", None)
    if callable(errors):
        errors = errors()
    if isinstance(errors, list | tuple) and errors and all(isinstance(x, Mapping) for x in errors):
        items = []
        for e in errors:
            field = str(e.get("field") or ".".join(str(p) for p in e.get("loc", ())) or root)
            item = {"field": field, "loc": [root, *[p for p in field.split(".") if p]],
                    "value": safe_value(e.get("value", e.get("input"))),
                    "msg": str(e.get("msg") or e.get("message") or exc), "type": str(e.get("type", "spec"))}
            allowed = e.get("allowed")
            if allowed is None:
                m = _ALLOWED_IN_MESSAGE.search(item["msg"])
                allowed = m.group(1) if m else None
            if allowed is not None:
                item["allowed"] = str(allowed)
            items.append(item)
        return items
    field = str(getattr(exc, "field", "") or root)
    item = {"field": field, "loc": [root, *[p for p in field.split(".") if p]],
            "value": safe_value(getattr(exc, "value", None)), "msg": str(exc), "type": "spec"}
    allowed = getattr(exc, "allowed", None)
    if allowed is not None:
        item["allowed"] = str(allowed)
    return [item]


def reject_non_finite(value: Any, path: str = "", root: str = "body") -> None:
    """NaN and infinities parse from JSON in Python; no field of ours allows them."""
    stack: list[tuple[str, Any]] = [(path, value)]
    while stack:
        p, v = stack.pop()
        if isinstance(v, float) and not math.isfinite(v):
            raise input_error(p, v, "a finite number", f"{p or root}: {v} is not a finite number",
                              "finite_number", root)
        if isinstance(v, Mapping):
            stack.extend((f"{p}.{k}" if p else str(k), x) for k, x in v.items())
        elif isinstance(v, list | tuple):
            stack.extend((f"{p}.{i}" if p else str(i), x) for i, x in enumerate(v))


def install_exception_handlers(app: FastAPI, spec_error_type: type[Exception] | None) -> None:
    @app.exception_handler(RequestValidationError)
    async def _validation(_: Request, exc: RequestValidationError) -> JSONResponse:
        return JSONResponse(status_code=422, content={"detail": format_pydantic_errors(exc.errors())})

    @app.exception_handler(InputError)
    async def _input(_: Request, exc: InputError) -> JSONResponse:
        return JSONResponse(status_code=exc.status_code, content={"detail": exc.errors})

    if spec_error_type is not None:
        @app.exception_handler(spec_error_type)
        async def _spec(_: Request, exc: Exception) -> JSONResponse:
            return JSONResponse(status_code=422, content={"detail": spec_error_items(exc)})

    @app.exception_handler(StarletteHTTPException)
    async def _http(_: Request, exc: StarletteHTTPException) -> JSONResponse:
        if exc.status_code == 400 and exc.detail == "There was an error parsing the body":
            # e.g. JSON nested too deeply for the parser: still an input error, not a server one
            item = {"field": "body", "loc": ["body"], "value": None, "msg": "malformed JSON body",
                    "type": "json_invalid"}
            return JSONResponse(status_code=422, content={"detail": [item]})
        return JSONResponse(status_code=exc.status_code, content={"detail": exc.detail},
                            headers=getattr(exc, "headers", None))

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
        log.exception("unexpected error on %s %s", request.method, request.url.path)
        # Starlette answers this one outside the app's middleware: its security headers are set here
        return JSONResponse(status_code=500, content={"detail": "internal server error"},
                            headers=headers_for(request.url.path))


class BodyLimitMiddleware:
    """413 for a request body above `max_bytes`, by Content-Length or by counting a streamed body.

    The body (at most `max_bytes`) is read here and replayed to the app, so the limit holds for
    chunked uploads too and the app never sees a partial body.
    """

    def __init__(self, app: ASGIApp, max_bytes: int, exempt_puts_under: str | None = None) -> None:
        self.app = app
        self.max_bytes = max_bytes
        # PUTs under this path stream their bodies themselves, under their own limit (a remote
        # worker's uploads: backend.uploads), and must not be held in memory here
        self.exempt_puts_under = exempt_puts_under

    async def _too_large(self, send: Send, size: int | None) -> None:
        item = {"field": "body", "loc": ["body"], "value": size, "allowed": f"<= {self.max_bytes} bytes",
                "msg": f"request body too large (limit {self.max_bytes} bytes)", "type": "too_large"}
        body = json.dumps({"detail": [item]}).encode()
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", b"application/json"),
                                (b"content-length", str(len(body)).encode()), (b"connection", b"close")]})
        await send({"type": "http.response.body", "body": body})

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or (self.exempt_puts_under and scope.get("method") == "PUT"
                                       and scope.get("path", "").startswith(self.exempt_puts_under)):
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers") or [])
        length = headers.get(b"content-length")
        if length is not None:
            try:
                declared = int(length)
            except ValueError:
                declared = None
            if declared is not None and declared > self.max_bytes:
                await self._too_large(send, declared)
                return
        chunks: list[bytes] = []
        size = 0
        more = True
        while more:
            message = await receive()
            if message["type"] != "http.request":  # disconnect
                break
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                await self._too_large(send, None)
                return
            chunks.append(chunk)
            more = message.get("more_body", False)
        body = b"".join(chunks)
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)
