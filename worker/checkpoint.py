"""Checkpoints of a running job in HDF5: the `checkpoint` object that `engine.run` calls.

The engine calls `.load()` once at start (a saved state, or None to start afresh) and `.save(state)`
every `.interval_s` seconds of wall time. A state is a dict of numpy arrays, scalars and strings,
possibly nested; it must come back bit-identical, with the same Python types, so a resumed run
equals an uninterrupted one.

Layout: a dict is an HDF5 group, a numpy array a dataset (dtype and shape kept, 0-d included), a
scalar or string a 0-d dataset or attribute tagged with its kind (`int`, `float`, `bool`, `str`,
`none`, `complex`, `json` for lists of plain values, `str_array` for numpy unicode arrays). Keys are
escaped (`%` and `/`) so any string is a key. The root holds `format`, the SHA-256 of the spec the
state belongs to and the code key (`engine.provenance.code_key()`: package version and hash of the
engine sources and calibration table) of the code that wrote it: a checkpoint of another spec, or
one written by other engine code, or one without a code key (nothing shows which code wrote it), is
ignored, never resumed; the job starts afresh and its next save replaces the file.

Atomicity: `save` writes the file with `contract.atomic.atomic_write` (a uniquely named temp file in
the same folder, fsynced, then `os.replace`d over the previous checkpoint): a crash at any moment
leaves the old checkpoint or the new one, never half of one, and two copies of a job that save at
once never write into one temp file.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from contract.atomic import atomic_write

log = logging.getLogger(__name__)

FORMAT = "nacrelab-checkpoint-1"
KIND = "kind"


def _escape(key: str) -> str:
    if not isinstance(key, str):
        raise TypeError(f"checkpoint keys must be str, got {type(key).__name__}: {key!r}")
    out = key.replace("%", "%25").replace("/", "%2F")
    if out in ("", ".", ".."):
        out = out.replace(".", "%2E") or "%EMPTY%"
    return out


def _unescape(name: str) -> str:
    if name == "%EMPTY%":
        return ""
    # every literal "%" was escaped to "%25", so each "%" starts exactly one token
    return name.replace("%2F", "/").replace("%2E", ".").replace("%25", "%")


def _write(group: h5py.Group, key: str, value: Any) -> None:
    name = _escape(key)
    if isinstance(value, Mapping):
        sub = group.create_group(name)
        sub.attrs[KIND] = "dict"
        for k, v in value.items():
            _write(sub, k, v)
        return
    if isinstance(value, np.ndarray):
        if value.dtype.kind == "U":
            ds = group.create_dataset(name, data=json.dumps({"shape": value.shape, "data": value.tolist()}))
            ds.attrs[KIND] = "str_array"
            return
        if value.dtype.kind == "O":
            raise TypeError(f"checkpoint field {key!r}: object arrays cannot be saved")
        ds = group.create_dataset(name, data=value)
        ds.attrs[KIND] = "ndarray"
        return
    if value is None:
        ds = group.create_dataset(name, data=0)
        ds.attrs[KIND] = "none"
    elif isinstance(value, bool | np.bool_):
        ds = group.create_dataset(name, data=np.bool_(value))
        ds.attrs[KIND] = "bool"
    elif isinstance(value, np.generic):
        ds = group.create_dataset(name, data=value)
        ds.attrs[KIND] = "npscalar"
    elif isinstance(value, int):
        ds = group.create_dataset(name, data=np.int64(value))
        ds.attrs[KIND] = "int"
    elif isinstance(value, float):
        ds = group.create_dataset(name, data=np.float64(value))
        ds.attrs[KIND] = "float"
    elif isinstance(value, complex):
        ds = group.create_dataset(name, data=np.complex128(value))
        ds.attrs[KIND] = "complex"
    elif isinstance(value, str):
        ds = group.create_dataset(name, data=value, dtype=h5py.string_dtype("utf-8"))
        ds.attrs[KIND] = "str"
    elif isinstance(value, list | tuple):
        try:
            text = json.dumps(value, allow_nan=True)
        except TypeError as exc:
            raise TypeError(f"checkpoint field {key!r}: lists must hold plain JSON values ({exc})") from None
        ds = group.create_dataset(name, data=text, dtype=h5py.string_dtype("utf-8"))
        ds.attrs[KIND] = "json_tuple" if isinstance(value, tuple) else "json"
    else:
        raise TypeError(f"checkpoint field {key!r}: cannot save a {type(value).__name__}")


def _read(node: h5py.Group | h5py.Dataset) -> Any:
    kind = node.attrs.get(KIND, "dict" if isinstance(node, h5py.Group) else "ndarray")
    if isinstance(kind, bytes):
        kind = kind.decode()
    if isinstance(node, h5py.Group):
        return {_unescape(name): _read(node[name]) for name in node}
    if kind == "ndarray":
        return node[()] if node.shape != () else np.array(node[()], dtype=node.dtype)
    if kind == "none":
        return None
    if kind == "bool":
        return bool(node[()])
    if kind == "npscalar":
        return node.dtype.type(node[()])
    if kind == "int":
        return int(node[()])
    if kind == "float":
        return float(node[()])
    if kind == "complex":
        return complex(node[()])
    if kind == "str":
        return node.asstr()[()]
    if kind in ("json", "json_tuple"):
        value = json.loads(node.asstr()[()])
        return tuple(value) if kind == "json_tuple" else value
    if kind == "str_array":
        d = json.loads(node.asstr()[()])
        return np.array(d["data"], dtype=str).reshape(d["shape"])
    raise ValueError(f"unknown checkpoint kind {kind!r} at {node.name}")


class HDF5Checkpoint:
    """Checkpoint store of one job: `load() -> dict | None`, `save(state)`, `interval_s` [s].

    `spec_sha256` ties the checkpoint to its spec and `code_key` (default: this process's
    `engine.provenance.code_key()`) to the code that runs it; `load` ignores (and logs) a checkpoint
    of another spec, one written by other code or without a code key, a file of another format, or a
    file it cannot read, and returns None: the job then starts afresh, which is always correct, only
    slower (a state saved by other code may not even mean the same thing).
    """

    def __init__(self, path: str | os.PathLike[str], interval_s: float = 30.0, spec_sha256: str = "",
                 code_key: str | None = None) -> None:
        self.path = Path(path)
        self.interval_s = float(interval_s)
        self.spec_sha256 = spec_sha256
        if code_key is None:
            from engine.provenance import code_key as current_code_key  # light: no Numba

            code_key = current_code_key()
        self.code_key = code_key
        self.loaded = False  # True once load() returned a state (the run was resumed)
        self.saves = 0
        #: Set by the job when its worker shuts down: the engine saves at its next chunk boundary
        #: instead of waiting out `interval_s` (`save` clears it).
        self.save_now = False

    def load(self) -> dict[str, Any] | None:
        if not self.path.exists():
            return None
        try:
            with h5py.File(self.path, "r") as f:
                fmt = f.attrs.get("format")
                if isinstance(fmt, bytes):
                    fmt = fmt.decode()
                if fmt != FORMAT:
                    log.warning("checkpoint %s: unknown format %r, starting afresh", self.path, fmt)
                    return None
                sha = f.attrs.get("spec_sha256", "")
                if isinstance(sha, bytes):
                    sha = sha.decode()
                if self.spec_sha256 and sha != self.spec_sha256:
                    log.warning("checkpoint %s belongs to another spec, starting afresh", self.path)
                    return None
                key = f.attrs.get("code_key", "")
                if isinstance(key, bytes):
                    key = key.decode()
                if key != self.code_key:
                    log.warning("checkpoint %s was written by other code (code key %r, this worker runs %r): "
                                "refused, starting afresh", self.path, key or None, self.code_key)
                    return None
                state = _read(f["state"])
        except (OSError, KeyError, ValueError) as exc:
            log.warning("checkpoint %s unreadable (%s), starting afresh", self.path, exc)
            return None
        self.loaded = True
        log.info("resuming from checkpoint %s", self.path)
        return state

    def save(self, state: Mapping[str, Any]) -> None:
        self.save_now = False

        def write(tmp: Path) -> None:
            with h5py.File(tmp, "w") as f:
                f.attrs["format"] = FORMAT
                f.attrs["spec_sha256"] = self.spec_sha256
                f.attrs["code_key"] = self.code_key
                grp = f.create_group("state")
                grp.attrs[KIND] = "dict"
                for k, v in state.items():
                    _write(grp, k, v)

        atomic_write(self.path, write)
        self.saves += 1

    def discard(self) -> None:
        """Remove the checkpoint (after the job's outcome is final)."""
        self.path.unlink(missing_ok=True)
