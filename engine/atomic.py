"""`atomic_write`: a file (a result, a checkpoint, a job file, a cache) appears whole or not at all.

The data goes to a temp file with a unique name (`tempfile.mkstemp`) in the target's own folder: the
rename then stays on one file system, and two writers never share a temp file. A name built from the
pid would not be unique: containers on two hosts that share the data directory, or two threads of one
process, have the same pid, and one writer would truncate or move the other's half-written file. The
temp file is fsynced before it lands and the folder after, so after a power cut the path holds the
old content or the new one, never an empty or torn file.

Two ways to land, for the two kinds of file:

- `replace=True`: `os.replace`, the last writer wins (spec, checkpoint, counters: a newer copy is
  as good as or better than the one it replaces);
- `replace=False`: a hard link to the final name, which fails if the name exists: the first writer
  wins and an existing file is never replaced, with no window between a check and the rename (a job's
  outcome, decided once even when a worker and the API's reaper end the job at the same moment).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

#: Fills the temp file at the path it is given (h5py, for example, writes to a path, not a stream).
Writer = Callable[[Path], None]


def _umask() -> int:
    """This process's umask, read without changing it where Linux reports it."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


#: The mode `open()` would give a new file. mkstemp makes its files 0600, and an API and workers
#: that share the data directory may run as different users.
FILE_MODE = 0o666 & ~_umask()


def fsync_dir(folder: Path) -> None:
    """Make a rename in `folder` durable (best effort: not every file system can fsync a folder)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write(path: str | os.PathLike[str], data: str | bytes | Writer, *, fsync: bool = True,
                 replace: bool = True) -> bool:
    """Write `data` to `path` atomically (see the module docstring); create the folder if missing.

    `data`: text (written as UTF-8), bytes, or a `Writer` called with the temp file's path.
    `fsync`: flush the file and the folder to disk (off only for files that may be lost in a crash).
    `replace`: replace an existing file (True), or leave it and write nothing (False).

    Returns True when `path` now holds `data`; False when `replace` is False and `path` existed. The
    temp file never stays behind; an error of the writer or of the disk is raised.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    tmp = Path(name)
    moved = False  # os.replace took the temp file's name away: nothing left to remove
    try:
        with os.fdopen(fd, "wb") as fh:
            os.fchmod(fh.fileno(), FILE_MODE)
            if isinstance(data, str | bytes):
                fh.write(data.encode("utf-8") if isinstance(data, str) else data)
                fh.flush()
                if fsync:
                    os.fsync(fh.fileno())
        if not isinstance(data, str | bytes):
            data(tmp)
            if fsync:
                with open(tmp, "rb") as fh:
                    os.fsync(fh.fileno())
        if replace:
            os.replace(tmp, path)
            moved = True
        else:
            try:
                os.link(tmp, path)
            except FileExistsError:
                return False
    finally:
        if not moved:
            tmp.unlink(missing_ok=True)
    if fsync:
        fsync_dir(path.parent)
    return True
