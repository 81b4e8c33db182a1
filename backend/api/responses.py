"""The API's error responses, declared once: a route lists the codes that apply
(`responses=errors(401, 404, 422)`), so that its OpenAPI operation names every error a client can
get and the schema of its body."""

from __future__ import annotations

from typing import Any

from backend.schemas import InputErrors, Message

_ERRORS: dict[int, tuple[type, str]] = {
    400: (Message, "bad request"),
    401: (Message, "no token or a wrong one (Not authenticated, Invalid token, Token expired, User disabled)"),
    404: (Message, "no such job or study visible to you, or no result (yet)"),
    409: (Message, "conflict: the job had already ended, a concurrent identical submission (retry), or its "
               "stored result is damaged (detail: job_id, status, hash prefixes, action)"),
    413: (InputErrors, "request body above the size limit"),
    422: (InputErrors, "invalid input: each item names the field, the value and the allowed range"),
    429: (Message, "too many unfinished jobs for this user"),
}


def errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    """The `responses=` entries of these error codes (one description and body schema each)."""
    return {code: {"model": _ERRORS[code][0], "description": _ERRORS[code][1]} for code in codes}


def content(media_type: str, description: str, binary: bool = False) -> dict[int | str, dict[str, Any]]:
    """A 200 that is a file or text, not JSON (the allow-list of tests/service/test_openapi.py)."""
    schema = {"type": "string", "format": "binary"} if binary else {"type": "string"}
    return {200: {"description": description, "content": {media_type: {"schema": schema}}}}
