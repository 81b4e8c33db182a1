"""Reading the DESIGN.md result file: curves as CSV, the summary, arrays for the plots."""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping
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


#: the particle states a request may name (GET /jobs/{id}/states/{direction}/{state}; docs/results.md)
PARTICLE_STATES = ("reference", "init", "peak", "final")
POSITION_DIGITS = 6  # significant digits of a position relative to the cell's longest side


def _z_layers(spec: Mapping[str, Any], box_z: float, radius: np.ndarray) -> int:
    """Particle layers through z: the brick-and-mortar cell's `geometry.thickness_layers` (L_z is that
    many mean diameters, engine/rve.py), else L_z over the mean diameter."""
    geometry = spec.get("geometry") or {}
    bm = geometry.get("type", "brick_and_mortar") == "brick_and_mortar"
    layers = geometry.get("thickness_layers") if bm else None
    if isinstance(layers, int) and not isinstance(layers, bool) and layers >= 1:
        return layers
    d = 2.0 * float(np.mean(radius)) if len(radius) else 0.0
    return max(1, round(box_z / d)) if d > 0 and math.isfinite(box_z) else 1


def particle_state(path: Path, direction: str, state: str) -> dict[str, Any]:
    """One particle state of a result file, for the job page's deformed-cell view: centres wrapped into
    the state's periodic cell [m] as three columns rounded to POSITION_DIGITS significant digits of the
    cell (float32 precision, about 1e-6 of the cell), radius [m], phase (0 tablet, 1 interface) and
    broken bonds per particle at that state. `engine.export.ExportError` (a LookupError) when the file
    lacks that direction or state; its message names what the file has."""
    from engine.export import read_state  # light: numpy, h5py

    st = read_state(path, direction, state)
    with h5py.File(path, "r") as f:
        spec = json.loads(f.attrs.get("spec", "{}"))
        ref_box = np.asarray(f["cell/box"][()], float)
        g = f["states"][st.direction]
        states = ["reference", *(s for s in PARTICLE_STATES[1:] if s in g)]
        directions = list(f["states"])
    box = np.asarray(st.box, float)
    x = np.mod(st.position, box)  # periodic images wrapped into [0, box)
    x[x >= box] = 0.0  # np.mod of a tiny negative value can round up to box itself
    longest = float(np.max(box)) if len(box) and np.all(np.isfinite(box)) and np.max(box) > 0 else 1.0
    decimals = POSITION_DIGITS - 1 - math.floor(math.log10(longest))

    def col(a: np.ndarray, period: float | None = None) -> list[float]:
        out = np.round(np.asarray(a, float), decimals)
        if period is not None:  # a centre rounded up onto the far face is the image at 0
            out[out >= period] = 0.0
        return out.tolist()

    return {
        "direction": st.direction, "state": st.state, "directions": directions, "states": states,
        "strain": float(st.strain), "stress": [float(v) for v in st.stress],
        "box": [float(v) for v in box], "reference_box": [float(v) for v in ref_box],
        "layers": _z_layers(spec, float(box[2]), st.radius), "n": len(st.radius),
        "broken_bonds_total": int(np.count_nonzero(st.broken)),
        "x": col(x[:, 0], box[0]), "y": col(x[:, 1], box[1]), "z": col(x[:, 2], box[2]), "radius": col(st.radius),
        "phase": np.asarray(st.phase, np.int64).tolist(),
        "broken_bonds": st.particle_broken_bonds.tolist(),
    }
