"""`atomic_write` at the service boundary: the engine's (`engine.atomic`), one helper for every file
the API, the workers and the engine write."""

from __future__ import annotations

from engine.atomic import FILE_MODE, Writer, atomic_write, fsync_dir

__all__ = ["FILE_MODE", "Writer", "atomic_write", "fsync_dir"]
