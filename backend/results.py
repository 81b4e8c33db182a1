"""Reading the DESIGN.md result file: curves as CSV, the summary, arrays for the plots."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

import h5py
import numpy as np

STRESS_COLUMNS = ("xx", "yy", "zz", "yz", "xz", "xy")
DIRECTION_COLUMN = {"axial": 0, "transverse": 1}  # the loaded stress component of each direction
CURVE_KEYS = ("broken_interface", "broken_tablet", "broken_mixed", "kinetic_energy")


def read_curves(path: Path) -> dict[str, dict[str, np.ndarray]]:
    out: dict[str, dict[str, np.ndarray]] = {}
    with h5py.File(path, "r") as f:
        curves = f.get("curves")
        if curves is None:
            return out
        for direction in curves:
            g = curves[direction]
            out[direction] = {k: np.asarray(g[k][()]) for k in g if isinstance(g[k], h5py.Dataset)}
    return out


def read_summary_attr(path: Path) -> dict[str, Any] | None:
    with h5py.File(path, "r") as f:
        raw = f.attrs.get("summary")
    if raw is None:
        return None
    try:
        value = json.loads(raw)
    except (TypeError, ValueError):
        return None
    return value if isinstance(value, dict) else None


def read_particles(path: Path) -> dict[str, np.ndarray]:
    with h5py.File(path, "r") as f:
        g = f.get("particles")
        if g is None:
            return {}
        return {k: np.asarray(g[k][()]) for k in ("position", "broken_bonds", "phase", "radius") if k in g}


def _cell(x: Any) -> str:
    if isinstance(x, float | np.floating):
        return "" if not math.isfinite(float(x)) else repr(float(x))
    return str(x)


def curves_csv(path: Path) -> str:
    """One row per recorded step and direction: direction, index, strain, the six stresses [Pa], the
    broken-bond counts by phase and the kinetic energy."""
    curves = read_curves(path)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    extra = [k for k in CURVE_KEYS if any(k in c for c in curves.values())]
    w.writerow(["direction", "index", "strain", *[f"stress_{c}" for c in STRESS_COLUMNS], *extra])
    for direction, c in curves.items():
        strain = c.get("strain", np.zeros(0))
        stress = c.get("stress", np.zeros((len(strain), 6)))
        for i in range(len(strain)):
            s = stress[i] if stress.ndim == 2 and i < len(stress) else [math.nan] * 6
            row = [direction, i, _cell(strain[i]), *[_cell(v) for v in s]]
            row += [_cell(c[k][i]) if k in c and i < len(c[k]) else "" for k in extra]
            w.writerow(row)
    return buf.getvalue()
