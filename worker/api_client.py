"""The remote worker's HTTP client of the worker endpoints (`contract.worker_api`); no Celery, no engine.

Made in the pool child at its first job (never in the prefork parent): it holds sockets, and a
socket shared across a fork would interleave two processes' requests. Errors are `ApiError`, with
the status and the API's `detail`; the job code treats them as infrastructure errors (the task
retries with backoff), except where it says otherwise (a checkpoint upload is best-effort).
"""

from __future__ import annotations

import hashlib
import logging
import os
from pathlib import Path
from typing import Any

import httpx

from contract.atomic import atomic_write
from contract.integrity import BLOCK
from contract.worker_api import API_URL_ENV, SHA256_HEADER, WORKER_TOKEN_ENV, job_path

#: Seconds to connect / to wait for any one read or write of a request. An upload of a large result
#: takes longer in all, but never waits this long for one block on a live network.
CONNECT_TIMEOUT_S = 10.0
IO_TIMEOUT_S = 120.0


class ApiError(RuntimeError):
    """A worker endpoint that did not answer 2xx, or no answer at all (`status` 0)."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status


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


class WorkerApi:
    """The worker endpoints of one API, with one worker token."""

    def __init__(self, base_url: str, token: str) -> None:
        # httpx logs every request at INFO: a checkpoint upload per interval would fill the worker's log
        logging.getLogger("httpx").setLevel(logging.WARNING)
        self.http = httpx.Client(base_url=base_url, headers={"Authorization": f"Bearer {token}"},
                                 timeout=httpx.Timeout(IO_TIMEOUT_S, connect=CONNECT_TIMEOUT_S))

    def _call(self, method: str, job_id: str, what: str, **kwargs: Any) -> httpx.Response:
        path = job_path(job_id, what)
        try:
            resp = self.http.request(method, path, **kwargs)
        except httpx.HTTPError as exc:
            raise ApiError(0, f"{method} {path}: {type(exc).__name__}: {exc}") from exc
        if resp.status_code >= 400:
            try:
                detail = resp.json().get("detail")
            except ValueError:
                detail = resp.text[:300]
            raise ApiError(resp.status_code, f"{method} {path}: {resp.status_code} {detail}")
        return resp

    def get_json(self, job_id: str, what: str) -> Any:
        return self._call("GET", job_id, what).json()

    def post_json(self, job_id: str, what: str, body: Any = None) -> Any:
        return self._call("POST", job_id, what, json=body).json()

    def delete(self, job_id: str, what: str) -> None:
        self._call("DELETE", job_id, what)

    def upload(self, job_id: str, what: str, path: Path, sha256: str) -> None:
        """PUT the file's bytes, streamed, with their SHA-256 (the API refuses a mismatch)."""
        self._call("PUT", job_id, what, content=_file_chunks(path),
                   headers={SHA256_HEADER: sha256, "Content-Type": "application/x-hdf5",
                            "Content-Length": str(path.stat().st_size)})

    def download(self, job_id: str, what: str, dest: Path) -> bool:
        """GET a file into `dest` (atomically); False when the API has none (404). The bytes must hash
        to the API's SHA256_HEADER, else ApiError and `dest` is not written."""
        path = job_path(job_id, what)
        try:
            with self.http.stream("GET", path) as resp:
                if resp.status_code == 404:
                    return False
                if resp.status_code >= 400:
                    resp.read()
                    raise ApiError(resp.status_code, f"GET {path}: {resp.status_code} {resp.text[:300]}")
                claimed = resp.headers.get(SHA256_HEADER)
                h = hashlib.sha256()

                def write(tmp: Path) -> None:
                    with open(tmp, "wb") as f:
                        for chunk in resp.iter_bytes(BLOCK):
                            h.update(chunk)
                            f.write(chunk)
                    if claimed and h.hexdigest() != claimed:
                        raise ApiError(0, f"GET {path}: the bytes hash to {h.hexdigest()}, not {claimed}")

                atomic_write(dest, write)
        except httpx.HTTPError as exc:
            raise ApiError(0, f"GET {path}: {type(exc).__name__}: {exc}") from exc
        return True

    def close(self) -> None:
        self.http.close()
