"""Secrets never reach a log: tokens in query strings, Authorization headers, NacreLab tokens anywhere,
and passwords in URLs (Redis, database) are masked in every record before a handler writes it.

`install()` (called by `create_app`, so by every way the API is served) wraps the process's log
record factory: every record is masked when it is made, whichever logger makes it and whichever
handler (uvicorn's access log, a file, pytest's capture, one added later) writes it.

The record's arguments are masked one by one rather than the message formatted once, since
uvicorn's access formatter unpacks `record.args` (client, method, path, version, status) itself.
"""

from __future__ import annotations

import logging
import re
from typing import Any

MASK = "***"
#: Query parameters whose value is a secret, whatever the route (`?token=` was the dashboard's login link).
SECRET_PARAMS = ("token", "access_token", "api_key", "apikey", "password", "secret")
#: The name must not continue a word (so `?token=`, `&token=`, `b'token=` of a raw query string, a DSN's
#: ` password=`, but not `csrftokens=`).
_NAMES = "|".join(SECRET_PARAMS)
_PARAM = re.compile(rf"(?<![A-Za-z0-9_])((?:{_NAMES})=)[^&;#\s\"']*", re.IGNORECASE)
#: `Authorization: Bearer x`, `Basic x`, also as a repr'd header pair ('authorization', 'Bearer x').
_AUTH = re.compile(r"((?:Bearer|Basic)\s+)[^\s\"',;]+", re.IGNORECASE)
#: A NacreLab token (backend.crud.TOKEN_PREFIX + 43 url-safe characters) wherever it appears, and a
#: worker token (contract.worker_api.TOKEN_PREFIX, `nlw_`), masked the same way.
_NL_TOKEN = re.compile(r"\b(nlw?_)[A-Za-z0-9_-]{16,}")
#: `scheme://user:password@host`: the password part.
_URL_PASSWORD = re.compile(r"([a-zA-Z][a-zA-Z0-9+.-]*://[^:/@\s]*:)[^@\s/]+@")


def redact(text: str) -> str:
    """`text` with every secret the patterns above know replaced by MASK."""
    text = _PARAM.sub(rf"\1{MASK}", text)
    text = _AUTH.sub(rf"\1{MASK}", text)
    text = _NL_TOKEN.sub(rf"\1{MASK}", text)
    return _URL_PASSWORD.sub(rf"\1{MASK}@", text)


def _redact_value(value: Any) -> Any:
    if isinstance(value, str):
        return redact(value)
    if isinstance(value, bytes):
        return redact(value.decode("utf-8", "replace"))
    if value is None or isinstance(value, int | float):
        return value  # a number stays a number (for %d)
    # anything else is formatted as %s/%r: an ASGI scope with its headers at uvicorn's trace level,
    # a URL object. Replaced by its masked text only where that text held a secret.
    text = str(value)
    masked = redact(text)
    return value if masked == text else masked


class RedactSecrets(logging.Filter):
    """Masks the message, its arguments and a formatted traceback; never drops a record."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.msg, str):
            record.msg = redact(record.msg)
        if isinstance(record.args, tuple):
            record.args = tuple(_redact_value(a) for a in record.args)
        elif isinstance(record.args, dict):
            record.args = {k: _redact_value(v) for k, v in record.args.items()}
        if record.exc_info and not record.exc_text:
            record.exc_text = logging.Formatter().formatException(record.exc_info)
        if record.exc_text:
            record.exc_text = redact(record.exc_text)
        return True


_FILTER = RedactSecrets()
_installed = False


def install() -> None:
    """Mask every log record of this process from now on (idempotent)."""
    global _installed
    if _installed:
        return
    make = logging.getLogRecordFactory()

    def masked_record(*args: Any, **kwargs: Any) -> logging.LogRecord:
        record = make(*args, **kwargs)
        _FILTER.filter(record)
        return record

    logging.setLogRecordFactory(masked_record)
    _installed = True
