"""Export one particle state of a result file for ParaView (VTU) and LAMMPS / OVITO (data file).

Light: numpy and h5py, meshio for the VTU; no Numba, no other engine module (the API serves these
files: `GET /api/v1/jobs/{id}/export.vtu`, `.../export.data`).

A state (`read_state`) is one of the result file's (docs/spec.md, "HDF5 result file"):
`reference` (alias `initial`: `/particles/position` in `/cell/box`, no bond broken) or, per loaded
direction, `init` (Σ_init), `peak` (Σ_max) or `final` (the end of the run) from
`/states/<direction>/<state>`. Units SI: positions, radii and the box in m, density in kg/m³.

VTU (`write_vtu`): one point per particle first (in the file's order, `kind` 0), then, for every
bond that crosses the periodic boundary, a point at its far end's minimum image (`kind` 1, radius
0 so a sphere glyph scaled by `radius` hides it, `particle_id` the particle it images), then the
8 corners of the cell (`kind` 2). Point data: `radius` [m], `phase` (0 tablet, 1 interface),
`broken_bonds` (broken bonds of the particle at this state), `particle_id`, `kind`. Cells: the
bonds as lines (drawn to the minimum image), then the cell as one hexahedron; cell data `phase`
(0 tablet, 1 interface, 2 mixed; the cell -1), `broken` (1 where broken at this state),
`broken_at_strain` (the imposed strain of the break in this direction's run, NaN where intact:
a ParaView threshold on it replays the crack growth), `periodic` (1: drawn to an image).

LAMMPS (`write_lammps`): `atom_style hybrid sphere bond` (LAMMPS' format for spheres with a Bonds
section: atom-ID atom-type x y z diameter density molecule-ID), atom type = phase + 1, bond type 1
intact and 2 broken at this state, the orthorhombic periodic cell from 0, positions wrapped into it.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

#: the states a request may name (`initial` is `reference`)
STATES = ("reference", "init", "peak", "final")
ALIASES = {"initial": "reference"}
#: VTU point kinds
PARTICLE, IMAGE, CORNER = 0, 1, 2
#: LAMMPS bond types
BOND_INTACT, BOND_BROKEN = 1, 2


class ExportError(LookupError):
    """The file has no such direction or state (the message names what it has)."""


@dataclass
class ParticleState:
    """One state of the particles: centres (n, 3) [m], radii (n,) [m], phases (n,), the cell (3,) [m],
    bonded pairs (nb, 2), bond phases (nb,), broken at this state (nb,) bool, the direction's
    broken-at strains (nb,) [-] (NaN intact), the imposed strain [-] and Voigt stress (6,) [Pa]."""

    direction: str
    state: str
    position: np.ndarray
    radius: np.ndarray
    phase: np.ndarray
    box: np.ndarray
    pairs: np.ndarray
    bond_phase: np.ndarray
    broken: np.ndarray
    broken_at_strain: np.ndarray
    strain: float
    stress: np.ndarray
    density: float

    @property
    def particle_broken_bonds(self) -> np.ndarray:
        """(n,) broken bonds of each particle at this state."""
        n = len(self.radius)
        b = self.pairs[self.broken]
        return (np.bincount(b[:, 0], minlength=n) + np.bincount(b[:, 1], minlength=n)).astype(np.int32)


def loaded_directions(path: str | os.PathLike[str]) -> list[str]:
    """The directions whose states the file holds."""
    with h5py.File(path, "r") as f:
        return list(f["states"]) if "states" in f else []


def read_state(path: str | os.PathLike[str], direction: str | None = None, state: str = "final") -> ParticleState:
    """One state of a result file (see the module docstring). `direction` None: the first loaded
    one. `ExportError` names the directions and states the file has when it lacks the one asked for."""
    state = ALIASES.get(state, state)
    if state not in STATES:
        raise ExportError(f"state must be one of {', '.join(STATES)} (or initial), not {state!r}")
    with h5py.File(path, "r") as f:
        if "states" not in f or "cell" not in f:
            raise ExportError("this result file holds no particle states (written before the export was added)")
        directions = list(f["states"])
        if direction is None:
            direction = directions[0] if directions else None
        if direction not in directions:
            raise ExportError(f"direction {direction!r} was not loaded; loaded: {', '.join(directions) or 'none'}")
        g = f["states"][direction]
        pairs = np.asarray(f["bonds/pairs"][()], np.int64).reshape(-1, 2)
        nb = len(pairs)
        at = np.asarray(g["broken_at_strain"][()], float) if "broken_at_strain" in g else np.full(nb, np.nan)
        spec = json.loads(f.attrs["spec"])
        density = float(spec.get("solver", {}).get("particle_density") or 1.0)
        common = dict(direction=direction, state=state, radius=np.asarray(f["particles/radius"][()], float),
                      phase=np.asarray(f["particles/phase"][()], np.int64), pairs=pairs,
                      bond_phase=np.asarray(f["bonds/phase"][()], np.int64), broken_at_strain=at, density=density)
        if state == "reference":
            return ParticleState(position=np.asarray(f["particles/position"][()], float),
                                 box=np.asarray(f["cell/box"][()], float), broken=np.zeros(nb, bool), strain=0.0,
                                 stress=np.zeros(6), **common)
        if state not in g:
            kept = ["reference", *(k for k in STATES if k in g)]
            raise ExportError(f"state {state!r} does not exist in direction {direction!r} (kept: {', '.join(kept)}; "
                              "init needs solver.init_broken_bonds broken bonds)")
        s = g[state]
        return ParticleState(position=np.asarray(s["position"][()], float), box=np.asarray(s["box"][()], float),
                             broken=np.asarray(s["broken"][()], bool), strain=float(s.attrs["strain"]),
                             stress=np.asarray(s.attrs["stress"], float), **common)


def _wrapped(st: ParticleState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres wrapped into [0, box), each bond's minimum-image vector (nb, 3) [m], and whether the
    bond crosses the boundary (nb,) bool."""
    box = st.box
    x = np.mod(st.position, box)
    i, j = st.pairs[:, 0], st.pairs[:, 1]
    raw = x[j] - x[i]
    l = raw - box * np.round(raw / box)
    periodic = np.any(np.abs(l - raw) > 1e-9 * box, axis=1)
    return x, l, periodic


def vtu_mesh(st: ParticleState) -> Any:
    """The `meshio.Mesh` of a state (points, lines, the cell; see the module docstring)."""
    import meshio

    n, nb = len(st.radius), len(st.pairs)
    x, l, periodic = _wrapped(st)
    ends = st.pairs[:, 1].copy()
    k = np.flatnonzero(periodic)
    images = x[st.pairs[k, 0]] + l[k]
    ends[k] = n + np.arange(len(k))
    L = st.box
    corners = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]],
                       float) * L
    points = np.concatenate([x, images, corners])
    m = len(k)
    kind = np.concatenate([np.full(n, PARTICLE), np.full(m, IMAGE), np.full(8, CORNER)]).astype(np.int32)
    pid = np.concatenate([np.arange(n), st.pairs[k, 1], np.full(8, -1)]).astype(np.int64)
    radius = np.concatenate([st.radius, np.zeros(m + 8)])
    phase = np.concatenate([st.phase, st.phase[st.pairs[k, 1]], np.full(8, -1)]).astype(np.int32)
    counts = st.particle_broken_bonds
    broken_bonds = np.concatenate([counts, counts[st.pairs[k, 1]], np.zeros(8, np.int32)]).astype(np.int32)
    lines = np.stack([st.pairs[:, 0], ends], axis=1)
    hexa = (n + m + np.arange(8))[None, :]
    cell_data = {
        "phase": [st.bond_phase.astype(np.int32), np.array([-1], np.int32)],
        "broken": [st.broken.astype(np.int32), np.array([0], np.int32)],
        "broken_at_strain": [np.asarray(st.broken_at_strain, float), np.array([np.nan])],
        "periodic": [periodic.astype(np.int32), np.array([0], np.int32)],
    }
    if nb == 0:
        cell_data = {k2: v[1:] for k2, v in cell_data.items()}
        cells = [("hexahedron", hexa)]
    else:
        cells = [("line", lines), ("hexahedron", hexa)]
    return meshio.Mesh(points, cells, point_data={"radius": radius, "phase": phase, "broken_bonds": broken_bonds,
                                                  "particle_id": pid, "kind": kind}, cell_data=cell_data)


def write_vtu(st: ParticleState, out: str | os.PathLike[str]) -> Path:
    """Write the state as a VTU file (zlib-compressed binary, as meshio writes it); its path."""
    import meshio

    out = Path(out)
    meshio.write(out, vtu_mesh(st), file_format="vtu")
    return out


def lammps_data(st: ParticleState, title: str = "") -> str:
    """The LAMMPS data file of a state, as text (see the module docstring)."""
    n, nb = len(st.radius), len(st.pairs)
    x = np.mod(st.position, st.box)
    head = (f"LAMMPS data file: NacreLab {title} direction {st.direction}, state {st.state}, strain {st.strain:.6g}; "
            "SI units (m, kg/m^3); atom types 1 tablet, 2 interface; bond types 1 intact, 2 broken")
    lines = [head.replace("\n", " "), "", f"{n} atoms", f"{nb} bonds", "2 atom types", "2 bond types", ""]
    for a, name in enumerate("xyz"):
        lines.append(f"0 {st.box[a]:.12g} {name}lo {name}hi")
    lines += ["", "Atoms # hybrid sphere bond", ""]
    diameter = 2.0 * st.radius
    for i in range(n):
        lines.append(f"{i + 1} {int(st.phase[i]) + 1} {x[i, 0]:.12g} {x[i, 1]:.12g} {x[i, 2]:.12g} "
                     f"{diameter[i]:.12g} {st.density:.12g} 1")
    if nb:
        lines += ["", "Bonds", ""]
        types = np.where(st.broken, BOND_BROKEN, BOND_INTACT)
        for b in range(nb):
            lines.append(f"{b + 1} {types[b]} {st.pairs[b, 0] + 1} {st.pairs[b, 1] + 1}")
    return "\n".join(lines) + "\n"


def write_lammps(st: ParticleState, out: str | os.PathLike[str], title: str = "") -> Path:
    """Write the state as a LAMMPS data file; its path."""
    out = Path(out)
    out.write_text(lammps_data(st, title))
    return out
