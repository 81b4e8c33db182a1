"""Retry with backoff and error details, for the two HTTP clients of the API: the Python client
(`nacrelab.client`) and the remote worker's (`worker.api_client`). One policy, one definition, here
because both may import `contract` and neither the other.

What is retried (a *transient* failure, likely gone in a moment):

- a transport error: no connection, a reset, a timeout (`httpx.TransportError`); for a request that
  is not idempotent, only one that never reached the server (`NOT_SENT`: connect errors and
  timeouts, a full pool), since repeating one that did could do its work twice;
- a 5xx answer (502, 503, 504 from a proxy or a restarting API above all; `Client` has always
  retried 500 as well).

Nothing else is: a 4xx is the caller's to handle and is answered at once, 429 included. This API's
429 is a quota (too many unfinished jobs of yours) that a few seconds' wait does not lift, and
even a 429 with `Retry-After` is a request to slow down, which a client that repeats it on its own
would ignore; `retry_after_s(response)` reads the header (the Python client's errors carry it as
`retry_after_s`), so the caller decides whether and when to come back. The delay before retry k
(0-based) is drawn in [d/2, d], d = min(backoff_max_s, backoff_s * 2**k) (the jitter spreads clients
that failed together), or a 5xx's `Retry-After` (seconds or an HTTP date; a 503's "back in ..."),
capped at backoff_max_s. httpx and the standard library only.
"""

from __future__ import annotations

import json
import random
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from email.utils import parsedate_to_datetime
from typing import Any

import httpx

#: Transport errors raised before the request left this host: safe to repeat any request after them.
NOT_SENT = (httpx.ConnectError, httpx.ConnectTimeout, httpx.PoolTimeout)
#: Methods that may be repeated without changing the outcome (RFC 9110, 9.2.2).
IDEMPOTENT = frozenset({"GET", "HEAD", "OPTIONS", "PUT", "DELETE"})


class Unreachable(Exception):
    """No usable HTTP answer after `attempts` requests; `reason` is the last transport error."""

    def __init__(self, attempts: int, reason: Exception) -> None:
        super().__init__(f"{type(reason).__name__}: {reason} ({attempts} attempt{'s' if attempts != 1 else ''})")
        self.attempts, self.reason = attempts, reason


@dataclass(frozen=True)
class Backoff:
    """How often and how patiently to retry.

    retries: further tries after the first (0: none); backoff_s: the first delay [s], doubling on each
    further retry up to backoff_max_s [s] (also the cap on a server's Retry-After).
    """

    retries: int = 3
    backoff_s: float = 0.5
    backoff_max_s: float = 8.0

    def __post_init__(self) -> None:
        for name in ("retries", "backoff_s", "backoff_max_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or value < 0:
                raise ValueError(f"{name} = {value!r}: must be a number >= 0")

    def delay(self, retry: int, response: httpx.Response | None = None) -> float:
        """Seconds to wait before retry number `retry` (0-based) after `response` (None: no answer)."""
        server = retry_after_s(response) if response is not None else None
        if server is not None:
            return min(self.backoff_max_s, server)
        d = min(self.backoff_max_s, self.backoff_s * 2.0 ** retry)
        return random.uniform(d / 2, d)


def retry_after_s(response: httpx.Response) -> float | None:
    """The answer's `Retry-After` in seconds (>= 0), None when it has none or it does not parse."""
    value = response.headers.get("Retry-After")
    if value is None:
        return None
    try:
        return max(0.0, float(value))
    except ValueError:
        pass
    try:
        when = parsedate_to_datetime(value)
    except (TypeError, ValueError):
        return None
    if when.tzinfo is None:
        when = when.replace(tzinfo=UTC)
    return max(0.0, (when - datetime.now(UTC)).total_seconds())


def transient(response: httpx.Response) -> bool:
    """Whether an error answer is worth repeating (module docstring): a 5xx, never a 4xx."""
    return response.status_code >= 500


def send(http: httpx.Client, build: Callable[[], httpx.Request], policy: Backoff, *, stream: bool = False,
         idempotent: bool = True, sleep: Callable[[float], None] = time.sleep) -> tuple[httpx.Response, int]:
    """Send the request `build()` makes (called once per attempt, so a streamed body starts afresh)
    with retries; (the final answer, attempts made). The answer may be an error status: a 4xx at
    once (429 included), a 5xx once retries are spent. Raises `Unreachable` when no answer came, after
    the retries a transport error allows (none for an unsupported URL, a redirect loop or a bad
    encoding: those repeat identically)."""
    attempts = 0
    while True:
        attempts += 1
        try:
            response = http.send(build(), stream=stream)
        except httpx.TransportError as exc:
            final = (attempts > policy.retries or isinstance(exc, httpx.UnsupportedProtocol)
                     or (not idempotent and not isinstance(exc, NOT_SENT)))
            if final:
                raise Unreachable(attempts, exc) from exc
            sleep(policy.delay(attempts - 1))
            continue
        except httpx.HTTPError as exc:  # no usable HTTP answer (too many redirects, bad encoding)
            raise Unreachable(attempts, exc) from exc
        if response.status_code < 400 or attempts > policy.retries or not idempotent or not transient(response):
            return response, attempts
        response.close()
        sleep(policy.delay(attempts - 1, response))


def detail(response: httpx.Response) -> Any:
    """What an error answer says: the JSON body's `detail` (FastAPI's field), the body, or its text
    (or the reason phrase when it is empty). Reads a streamed body first."""
    if not response.is_stream_consumed:
        response.read()
    try:
        body = response.json()
    except ValueError:
        return response.text.strip()[:1000] or response.reason_phrase
    return body.get("detail", body) if isinstance(body, dict) else body


def detail_text(value: Any) -> str:
    """`detail(...)` as one line: a string as it is; an object with `message` (a damaged result's
    409) as its message and action; anything else as JSON."""
    if isinstance(value, str):
        return value
    if isinstance(value, Mapping) and isinstance(value.get("message"), str):
        return " ".join(str(value[k]) for k in ("message", "action") if value.get(k))
    return json.dumps(value, default=str)
