"""The HDF5 result file of DESIGN.md, written atomically (temp file in the same folder, then os.replace).

Layout (keys that must exist; more are added):
- root attributes: `spec`, `summary` (JSON), `status`, `engine_version`, `created`, `finished`, and
  extra ones (`attrs`: the provenance keys of `engine.provenance.hdf5_attrs`);
- `/curves/<direction>/{strain, stress (n×6: xx yy zz yz xz xy) [Pa], broken_interface, broken_tablet,
  broken_mixed, kinetic_energy [J], ...}`, one group per loaded direction;
- `/particles/{position [m], radius [m], phase, broken_bonds}`, `/bonds/{pairs, phase,
  broken_at_strain}` (NaN where intact);
- `/cell/box` (3,) [m]: the reference cell (orthorhombic, periodic);
- `/states/<direction>/broken_at_strain` (nb,) [-] (NaN where intact) and, per kept state
  (`init`, `peak`, `final`; `engine.snapshots`), `/states/<direction>/<state>/{position (n, 3) [m],
  box (3,) [m], broken (nb,) uint8}` with attributes `strain` [-], `stress` (6,) [Pa], `record`
  (index into the direction's curves), `broken_bonds` (count). The reference state is
  `/particles/position` in `/cell/box`, no bond broken.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from engine.atomic import atomic_write

#: The root attributes every result file has (DESIGN.md); extra attributes never replace them.
REQUIRED_ATTRS = ("spec", "summary", "status", "engine_version", "created", "finished")


def _check_extra_attrs(attrs: Mapping[str, Any] | None) -> None:
    clash = sorted(set(attrs or {}) & set(REQUIRED_ATTRS))
    if clash:
        raise ValueError(f"extra root attributes may not replace the required ones: {clash}")


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def write_result(path: str | os.PathLike[str], *, spec: Mapping[str, Any], summary: Mapping[str, Any],
                 curves: Mapping[str, Mapping[str, np.ndarray]], particles: Mapping[str, np.ndarray],
                 bonds: Mapping[str, np.ndarray], status: str, engine_version: str, created: str | None = None,
                 extra_groups: Mapping[str, Mapping[str, np.ndarray]] | None = None,
                 attrs: Mapping[str, Any] | None = None,
                 states: Mapping[str, Mapping[str, Mapping[str, Any]]] | None = None,
                 box: np.ndarray | None = None) -> Path:
    """Write one result file atomically and return its path.

    A summary holding `timings` gets `timings.io` (the seconds spent writing, up to the summary
    attribute, written last) in the file as well as in the caller's dict. `attrs`: extra root
    attributes (text or numbers); they may not replace the required ones (`REQUIRED_ATTRS`).
    `states`: per direction, the particle states of `engine.snapshots` (/states); `box`: the
    reference cell [m] (/cell/box)."""
    _check_extra_attrs(attrs)
    t0 = time.perf_counter()
    path = Path(path)

    def fill(tmp: Path) -> None:
        with h5py.File(tmp, "w") as f:
            f.attrs["spec"] = json.dumps(spec, sort_keys=True)
            f.attrs["status"] = status
            f.attrs["engine_version"] = engine_version
            f.attrs["created"] = created or _now()
            f.attrs["finished"] = _now()
            for key, value in (attrs or {}).items():
                f.attrs[key] = value
            for direction, arrays in curves.items():
                g = f.create_group(f"curves/{direction}")
                for key, arr in arrays.items():
                    g.create_dataset(key, data=np.asarray(arr))
            for group, arrays in (("particles", particles), ("bonds", bonds), *(extra_groups or {}).items()):
                g = f.require_group(group)
                for key, arr in arrays.items():
                    g.create_dataset(key, data=np.asarray(arr), compression="gzip", compression_opts=1)
            if box is not None:
                f.create_dataset("cell/box", data=np.asarray(box, float))
            _write_states(f, states or {}, bonds)
            if isinstance(summary, dict) and isinstance(summary.get("timings"), dict):
                summary["timings"]["io"] = round(time.perf_counter() - t0, 4)
            f.attrs["summary"] = json.dumps(summary, sort_keys=True)

    atomic_write(path, fill)  # fsynced file and folder: a finished job's result survives a host crash
    return path


def _write_states(f: h5py.File, states: Mapping[str, Mapping[str, Mapping[str, Any]]],
                  bonds: Mapping[str, np.ndarray]) -> None:
    for direction, kept in states.items():
        g = f.require_group(f"states/{direction}")
        at = bonds.get("broken_at_strain" if direction == "axial" else f"broken_at_strain_{direction}")
        if at is None and direction != "axial" and "axial" not in states:
            at = bonds.get("broken_at_strain")  # the main direction's, when axial was not loaded
        if at is not None:
            g.create_dataset("broken_at_strain", data=np.asarray(at, float), compression="gzip", compression_opts=1)
        for name, st in kept.items():
            sg = g.create_group(name)
            sg.create_dataset("position", data=np.asarray(st["position"], float), compression="gzip",
                              compression_opts=1)
            sg.create_dataset("box", data=np.asarray(st["box"], float))
            broken = np.asarray(st["broken"], bool)
            sg.create_dataset("broken", data=broken.astype(np.uint8), compression="gzip", compression_opts=1)
            sg.attrs["strain"] = float(st["strain"])
            sg.attrs["stress"] = np.asarray(st["stress"], float)
            sg.attrs["record"] = int(st["record"])
            sg.attrs["broken_bonds"] = int(broken.sum())


def read_summary(path: str | os.PathLike[str]) -> dict[str, Any]:
    with h5py.File(path, "r") as f:
        return json.loads(f.attrs["summary"])


def set_root_attrs(path: str | os.PathLike[str], attrs: Mapping[str, Any]) -> None:
    """Add root attributes to a result file in place. The required ones stay as written."""
    _check_extra_attrs(attrs)
    with h5py.File(path, "r+") as f:
        for key, value in attrs.items():
            f.attrs[key] = value


def write_with_attrs(result: Any, path: str | os.PathLike[str], attrs: Mapping[str, Any]) -> Path:
    """`result.write_hdf5` (an `engine.runner.RunResult`) with extra root attributes, atomically."""
    return result.write_hdf5(path, attrs=attrs)
