"""Provenance of a result: which code, libraries, machine and spec made it (a light module: stdlib and
importlib.metadata only; `engine.spec` is imported lazily by `spec_hash`).

What decides the numbers is the engine's Python sources and its calibration table, so
`numbers_hash()` hashes exactly those (`engine/**/*.py`, `engine/data/*.json`) and nothing else:
a commit that changes only docs, tests, the backend or the worker leaves it alone. The package
version alone does not say which code ran (it stayed "0.1.0" through dozens of engine commits).

Public API::

    numbers_hash(root=None) -> str       # sha256 hex of the engine sources + calibration table (cached)
    code_key(root=None) -> str           # "<version>+<numbers_hash[:16]>": keys dedupe and checkpoints
    code_version(root=None) -> dict      # {"package", "numbers_hash", "key", "commit", "dirty"}
    libraries() -> dict                  # {"numpy", "numba", "scipy", "pyamg", "h5py", "python"}: versions or None
    thread_count(threads=None) -> int    # the Numba threads a run used (or would use)
    spec_hash(spec) -> str               # sha256 hex of the canonical spec, defaults filled, without `name`
    provenance(spec, threads=None) -> dict   # code_version, libraries, threads, host, spec_hash
    stamp(summary, spec, threads=None) -> dict   # `summary` with the provenance keys added (in place)
    hdf5_attrs(prov) -> dict             # the same as HDF5 root attributes (JSON text for the dicts)

`root` is the engine package directory (default: this package, `ENGINE_DIR`); tests pass a copy of
the tree to see the hash move. `spec_hash` here carries no version (DESIGN.md: "canonical spec,
defaults filled, without name"); the registry's own `engine.spec.spec_hash(spec, code_key())`
(name and code key included) is a different digest, used for deduplication.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import platform
import socket
import subprocess
import sys
from collections.abc import Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

#: The engine package directory whose sources `numbers_hash()` hashes by default.
ENGINE_DIR = Path(__file__).resolve().parent

#: Distributions whose versions `libraries()` reports (import names and distribution names agree).
LIBRARIES = ("numpy", "numba", "scipy", "pyamg", "h5py")

_GIT_TIMEOUT_S = 2.0


def _package_version() -> str:
    from engine import __version__

    return __version__


def _root(root: str | os.PathLike[str] | None) -> Path:
    return Path(root).resolve() if root is not None else ENGINE_DIR


def numbers_files(root: str | os.PathLike[str] | None = None) -> list[Path]:
    """The files that decide the numbers, sorted by their path relative to `root`: every `*.py`
    below it (not in hidden folders or `__pycache__`) and the calibration table(s) `data/*.json`."""
    base = _root(root)
    files = [p for p in base.rglob("*.py")
             if not any(part.startswith(".") or part == "__pycache__" for part in p.relative_to(base).parts)]
    files += [p for p in (base / "data").glob("*.json") if p.is_file()]
    return sorted(set(files), key=lambda p: p.relative_to(base).as_posix())


@functools.lru_cache(maxsize=16)
def _numbers_hash(base: Path) -> str:
    h = hashlib.sha256(b"nacrelab-numbers-1\0")
    for p in numbers_files(base):
        data = p.read_bytes()
        h.update(f"{p.relative_to(base).as_posix()}\0{len(data)}\0".encode())
        h.update(data)
    return h.hexdigest()


def numbers_hash(root: str | os.PathLike[str] | None = None) -> str:
    """sha256 hex over the sorted relative paths and bytes of `numbers_files(root)`.

    Cached per root for the life of the process: a worker keys its checkpoints on the code it
    imported, not on files edited under it later (`numbers_hash.cache_clear()` forgets)."""
    return _numbers_hash(_root(root))


numbers_hash.cache_clear = _numbers_hash.cache_clear  # type: ignore[attr-defined]


def code_key(root: str | os.PathLike[str] | None = None) -> str:
    """`<package version>+<first 16 hex of numbers_hash>` (22 characters): the key of deduplication
    and checkpoints. Equal keys, same numbers for the same spec."""
    return f"{_package_version()}+{numbers_hash(root)[:16]}"


def _git(args: list[str], cwd: Path) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=_GIT_TIMEOUT_S,
                             check=False, stdin=subprocess.DEVNULL)
    except (OSError, subprocess.SubprocessError, ValueError):
        return None
    return out.stdout if out.returncode == 0 else None


@functools.lru_cache(maxsize=16)
def _git_state(base: Path) -> tuple[str | None, bool | None]:
    parent = base.parent
    top = _git(["rev-parse", "--show-toplevel"], parent)
    # only a checkout whose top is the engine's parent: an installed engine inside some other
    # repository (a virtualenv in a project folder) must not report that repository's commit
    if top is None or Path(top.strip()).resolve() != parent.resolve():
        return None, None
    head = _git(["rev-parse", "HEAD"], parent)
    if head is None or not head.strip():
        return None, None
    status = _git(["status", "--porcelain", "--", base.name], parent)
    return head.strip(), (bool(status.strip()) if status is not None else None)


def git_commit(root: str | os.PathLike[str] | None = None) -> tuple[str | None, bool | None]:
    """(commit, dirty) of the git checkout the engine lives in: the HEAD sha and whether the
    engine's files differ from it (modified or untracked); (None, None) without git or a checkout.
    Never raises; cached per process."""
    try:
        return _git_state(_root(root))
    except Exception:  # noqa: BLE001 - provenance must never fail a run
        return None, None


def code_version(root: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """What made the numbers: `package` (version), `numbers_hash` (full sha256 hex), `key`
    (`code_key()`), `commit` (git sha or None) and `dirty` (engine files differ from the commit;
    None where the commit is unknown)."""
    commit, dirty = git_commit(root)
    return {"package": _package_version(), "numbers_hash": numbers_hash(root), "key": code_key(root),
            "commit": commit, "dirty": dirty}


def libraries() -> dict[str, str | None]:
    """Installed versions of the numerical libraries (None where one is not installed) and Python's."""
    out: dict[str, str | None] = {}
    for name in LIBRARIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    out["python"] = platform.python_version()
    return out


def thread_count(threads: int | None = None) -> int:
    """The Numba threads of a run: `threads` if given, else Numba's own count if Numba is already
    imported (never imported here), else `NUMBA_NUM_THREADS`, else the CPU count."""
    if threads is not None:
        return int(threads)
    numba = sys.modules.get("numba")
    if numba is not None:
        try:
            return int(numba.get_num_threads())
        except Exception:  # noqa: BLE001 - a half-initialised Numba: fall back to the environment
            pass
    env = os.environ.get("NUMBA_NUM_THREADS", "").strip()
    if env.isdigit() and int(env) > 0:
        return int(env)
    return os.cpu_count() or 1


def spec_hash(spec: Any) -> str:
    """sha256 hex of the canonical spec (validated, defaults filled, keys sorted) without `name`, and
    without any version: two specs that differ only by name hash alike. Raises `SpecError` for an
    invalid spec."""
    from engine.spec import canonical_json

    data = json.loads(canonical_json(spec))
    data.pop("name", None)
    payload = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(payload.encode("utf-8")).hexdigest()


def provenance(spec: Any, threads: int | None = None) -> dict[str, Any]:
    """The provenance keys of a result: `code_version`, `libraries`, `threads`, `host`, `spec_hash`."""
    return {"code_version": code_version(), "libraries": libraries(), "threads": thread_count(threads),
            "host": socket.gethostname(), "spec_hash": spec_hash(spec)}


def stamp(summary: dict[str, Any], spec: Any, threads: int | None = None) -> dict[str, Any]:
    """Add the provenance keys to `summary` (in place) and return it."""
    summary.update(provenance(spec, threads))
    return summary


#: The provenance keys, as summary keys and as HDF5 root attributes.
KEYS = ("code_version", "libraries", "threads", "host", "spec_hash")


def hdf5_attrs(prov: Mapping[str, Any]) -> dict[str, str | int]:
    """The provenance keys as HDF5 root attributes: `code_version` and `libraries` as JSON text,
    `threads` an integer, `host` and `spec_hash` text."""
    return {"code_version": json.dumps(prov["code_version"], sort_keys=True),
            "libraries": json.dumps(prov["libraries"], sort_keys=True),
            "threads": int(prov["threads"]), "host": str(prov["host"]), "spec_hash": str(prov["spec_hash"])}
