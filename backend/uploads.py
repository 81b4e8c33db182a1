"""A remote worker's upload (a checkpoint, a result) received into the data directory, verified first.

The body is streamed to a temp file in the target's own folder (never held in memory) while it is
hashed; only when its SHA-256 equals the one the worker sent (`contract.worker_api.SHA256_HEADER`)
and it begins with the HDF5 signature is it fsynced and renamed over the target, then the folder
fsynced (as `contract.atomic.atomic_write` does). Any refusal removes the temp file: the file stored
before, if any, is untouched.
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
from pathlib import Path

import anyio
from starlette.requests import Request

from contract.atomic import FILE_MODE, fsync_dir
from contract.worker_api import HDF5_SIGNATURE, SHA256_HEADER

_HEX64 = re.compile(r"[0-9a-f]{64}")


class UploadRefused(Exception):
    """An upload that is not stored: `status` is the HTTP status to answer, the text says why."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status


def claimed_sha256(request: Request) -> str:
    value = request.headers.get(SHA256_HEADER)
    if value is None:
        raise UploadRefused(400, f"header {SHA256_HEADER} is missing (the hex SHA-256 of the body)")
    if not _HEX64.fullmatch(value.strip().lower()):
        raise UploadRefused(400, f"header {SHA256_HEADER} is {value[:80]!r}: not 64 hex digits")
    return value.strip().lower()


async def receive_verified(request: Request, target: Path, what: str, max_bytes: int) -> str:
    """Store the request's body at `target` if it is what it claims to be; its SHA-256. `what` names
    the file in the refusals ("checkpoint", "result")."""
    claimed = claimed_sha256(request)
    target.parent.mkdir(parents=True, exist_ok=True)
    # the same temp-file pattern as atomic_write (`.<name>.*.tmp`), so the start-up sweep knows it
    fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    tmp = Path(name)
    try:
        h = hashlib.sha256()
        size = 0
        head = b""
        with os.fdopen(fd, "wb") as fh:
            os.fchmod(fh.fileno(), FILE_MODE)
            async for chunk in request.stream():
                size += len(chunk)
                if size > max_bytes:
                    raise UploadRefused(413, f"{what} upload too large (limit {max_bytes} bytes)")
                if len(head) < len(HDF5_SIGNATURE):
                    head += chunk[: len(HDF5_SIGNATURE) - len(head)]
                h.update(chunk)
                await anyio.to_thread.run_sync(fh.write, chunk)
            actual = h.hexdigest()
            if actual != claimed:
                raise UploadRefused(400, f"{what} upload refused: {SHA256_HEADER} is {claimed} but the {size} bytes "
                                         f"received hash to {actual} (corrupted in transit?); the stored {what} "
                                         "is unchanged")
            if head != HDF5_SIGNATURE:
                raise UploadRefused(422, f"{what} upload refused: the body ({size} bytes) is not an HDF5 file; "
                                         f"the stored {what} is unchanged")
            fh.flush()
            await anyio.to_thread.run_sync(os.fsync, fh.fileno())
        os.replace(tmp, target)
        fsync_dir(target.parent)
        return actual
    finally:
        tmp.unlink(missing_ok=True)
