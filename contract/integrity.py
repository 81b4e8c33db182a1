"""The SHA-256 of a stored file, computed the same way by the worker that writes a result and by the
API and `nacrelab verify` that re-check it (a shared definition, like the rest of `contract/`)."""

from __future__ import annotations

import hashlib
from pathlib import Path

#: Read in blocks of this size [bytes]: a result of a million particles is hashed in bounded memory.
BLOCK = 1 << 20


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of the file's bytes; FileNotFoundError if it is missing."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(BLOCK):
            h.update(block)
    return h.hexdigest()
