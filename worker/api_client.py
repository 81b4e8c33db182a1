"""The remote worker's HTTP client of the worker endpoints (`contract.worker_api`); no Celery, no engine.

Made in the pool child at its first job (never in the prefork parent): it holds sockets, and a
socket shared across a fork would interleave two processes' requests.

Every request is retried on a transient failure (`contract.http_retry`, the policy the Python client
shares: connection errors and 5xx, never a 4xx; bounded exponential backoff, `WORKER_BACKOFF`),
so an API restart or a proxy's 502 does not cost a checkpoint or a result upload. GET, PUT and DELETE
are idempotent and retried fully; a POST (deliveries, trace, outcome) only when it never reached the
API, since repeating one that did would count, append or decide twice. A 4xx is never retried. What
still fails is `ApiError`, with the status (0: no answer), the API's `detail` and the attempts made;
the job code treats it as an infrastructure error (the task retries with backoff), except where it
says otherwise (a checkpoint upload is best-effort).
"""

from __future__ import annotations

import hashlib
import logging
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx

from contract import http_retry
from contract.atomic import atomic_write
from contract.integrity import BLOCK
from contract.worker_api import API_URL_ENV, SHA256_HEADER, WORKER_TOKEN_ENV, job_path

#: Seconds to connect / to wait for any one read or write of a request. An upload of a large result
#: takes longer in all, but never waits this long for one block on a live network.
CONNECT_TIMEOUT_S = 10.0
IO_TIMEOUT_S = 120.0
#: Retries of one request: 6 more tries, 1, 2, 4, 8, 16, 30 s apart at most (about a minute in all,
#: about half that on average): long enough to ride out an API restart, short enough that a job
#: does not sit silent (its heartbeat goes on meanwhile; the reaper counts only a stopped heartbeat).
WORKER_BACKOFF = http_retry.Backoff(retries=6, backoff_s=1.0, backoff_max_s=30.0)


class ApiError(RuntimeError):
    """A worker endpoint that did not answer 2xx after `attempts` requests, or no answer at all
    (`status` 0)."""

    def __init__(self, status: int, message: str, attempts: int = 1) -> None:
        super().__init__(message)
        self.status, self.attempts = status, attempts


def remote_settings(env: dict[str, str] | os._Environ[str] = os.environ) -> tuple[str, str] | None:
    """(API URL, worker token) when this worker is remote (both variables set), None when it shares
    the data directory (neither set). One without the other is a configuration error, named."""
    url, token = (env.get(API_URL_ENV) or "").strip(), (env.get(WORKER_TOKEN_ENV) or "").strip()
    if url and token:
        if not url.startswith(("http://", "https://")):
            raise ValueError(f"{API_URL_ENV}={url!r}: not an http:// or https:// URL")
        return url.rstrip("/"), token
    if url or token:
        missing = WORKER_TOKEN_ENV if url else API_URL_ENV
        raise ValueError(f"{missing} is not set: a remote worker needs both {API_URL_ENV} and {WORKER_TOKEN_ENV}")
    return None


def _file_chunks(path: Path) -> Any:
    with open(path, "rb") as f:
        while block := f.read(BLOCK):
            yield block


def _tries(attempts: int) -> str:
    return f" (after {attempts} attempts)" if attempts > 1 else ""


class WorkerApi:
    """The worker endpoints of one API, with one worker token; `backoff`: the retry policy."""

    def __init__(self, base_url: str, token: str, backoff: http_retry.Backoff = WORKER_BACKOFF,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        # httpx logs every request at INFO: a checkpoint upload per interval would fill the worker's log
        logging.getLogger("httpx").setLevel(logging.WARNING)
        self.http = httpx.Client(base_url=base_url, headers={"Authorization": f"Bearer {token}"},
                                 timeout=httpx.Timeout(IO_TIMEOUT_S, connect=CONNECT_TIMEOUT_S))
        self.backoff, self._sleep = backoff, sleep

    def _send(self, method: str, path: str, build: Callable[[], httpx.Request], stream: bool = False
              ) -> tuple[httpx.Response, int]:
        try:
            return http_retry.send(self.http, build, self.backoff, stream=stream,
                                   idempotent=method in http_retry.IDEMPOTENT, sleep=self._sleep)
        except http_retry.Unreachable as exc:
            raise ApiError(0, f"{method} {path}: {exc}", exc.attempts) from exc.reason

    @staticmethod
    def _refused(method: str, path: str, resp: httpx.Response, attempts: int) -> ApiError:
        detail = http_retry.detail_text(http_retry.detail(resp))
        return ApiError(resp.status_code, f"{method} {path}: {resp.status_code} {detail}{_tries(attempts)}", attempts)

    def _call(self, method: str, job_id: str, what: str, body: Callable[[], dict[str, Any]] | None = None
              ) -> httpx.Response:
        """One request; `body()` gives the keyword arguments of its body, made afresh for each attempt
        (a streamed file is read again from its start)."""
        path = job_path(job_id, what)
        resp, attempts = self._send(method, path, lambda: self.http.build_request(method, path,
                                                                                  **(body() if body else {})))
        if resp.status_code >= 400:
            raise self._refused(method, path, resp, attempts)
        return resp

    def get_json(self, job_id: str, what: str) -> Any:
        return self._call("GET", job_id, what).json()

    def post_json(self, job_id: str, what: str, body: Any = None) -> Any:
        return self._call("POST", job_id, what, lambda: {"json": body}).json()

    def delete(self, job_id: str, what: str) -> None:
        self._call("DELETE", job_id, what)

    def upload(self, job_id: str, what: str, path: Path, sha256: str) -> dict[str, Any]:
        """PUT the file's bytes, streamed, with their SHA-256 (the API refuses a mismatch); the API's
        answer (`{"stored": what, "sha256": ...}`), whose hash must be the one sent."""
        size = str(path.stat().st_size)
        resp = self._call("PUT", job_id, what, lambda: {
            "content": _file_chunks(path),
            "headers": {SHA256_HEADER: sha256, "Content-Type": "application/x-hdf5", "Content-Length": size}})
        answer = resp.json()
        if answer.get("sha256") != sha256:
            raise ApiError(0, f"PUT {job_path(job_id, what)}: the API stored {answer.get('sha256')!r}, not {sha256}")
        return answer

    def download(self, job_id: str, what: str, dest: Path) -> bool:
        """GET a file into `dest` (atomically); False when the API has none (404). The bytes must hash
        to the API's SHA256_HEADER, else ApiError and `dest` is not written. A connection lost
        mid-file, or bytes that do not hash as claimed, start the download again (the backoff's retries)."""
        path = job_path(job_id, what)
        made = failures = 0  # requests made; downloads that broke off or did not hash as claimed
        while True:
            resp, attempts = self._send("GET", path, lambda: self.http.build_request("GET", path), stream=True)
            made += attempts
            try:
                if resp.status_code == 404:
                    return False
                if resp.status_code >= 400:
                    raise self._refused("GET", path, resp, made)
                atomic_write(dest, lambda tmp, resp=resp: _receive(resp, tmp))
                return True
            except (httpx.TransportError, _Mismatch) as exc:
                failures += 1
                if failures > self.backoff.retries:
                    raise ApiError(0, f"GET {path}: {type(exc).__name__}: {exc}{_tries(made)}", made) from exc
                self._sleep(self.backoff.delay(failures - 1))
            except httpx.HTTPError as exc:
                raise ApiError(0, f"GET {path}: {type(exc).__name__}: {exc}", made) from exc
            finally:
                resp.close()

    def close(self) -> None:
        self.http.close()


class _Mismatch(ValueError):
    """The bytes received do not hash to the SHA256_HEADER sent with them."""


def _receive(resp: httpx.Response, tmp: Path) -> None:
    claimed = resp.headers.get(SHA256_HEADER)
    h = hashlib.sha256()
    with open(tmp, "wb") as f:
        for chunk in resp.iter_bytes(BLOCK):
            h.update(chunk)
            f.write(chunk)
    if claimed and h.hexdigest() != claimed:
        raise _Mismatch(f"the bytes hash to {h.hexdigest()}, not {claimed}")
