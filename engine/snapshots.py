"""Particle states of a loading run kept for export: at Σ_init, at Σ_max and at the end.

A route feeds `StateCapture.observe` every state it records on its curve (the same strain and
stress the curve holds); the capture keeps three states of the particles:

- `init`: the first recorded state with at least `solver.init_broken_bonds` broken bonds (Σ_init
  of the summary is interpolated between that record and the one before it);
- `peak`: the recorded state of the largest loaded stress (Σ_max, `strain_at_max`: the first
  record of the maximum, as `engine.metrics.fracture_metrics` takes it);
- `final`: the last state of the run.

Each state: `position` (n, 3) [m] (the current centres; periodic, any image), `box` (3,) [m] (the
deformed orthorhombic cell), `broken` (nb,) bool (bonds broken at that state), `strain` [-] (the
imposed strain), `stress` (6,) [Pa] (Voigt xx yy zz yz xz xy), `record` (index of that state in
the direction's curves; -1 where the state is not a curve point).

Cost: the positions are read only when a state is kept: the peak's on each new stress maximum
(into one buffer, reused: one copy of n × 3 floats per record while the stress rises, none after
the peak), the init's once. Positions are passed as a callable so that a route that derives them
(the implicit and linear routes) pays for it only then.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

#: the states a capture keeps, in the order of a run
STATES = ("init", "peak", "final")


class StateCapture:
    """The init, peak and final particle states of one direction's run (see the module docstring).

    Args:
        col: the loaded Voigt column (0 axial, 1 transverse).
        n_init: broken bonds that define Σ_init (`solver.init_broken_bonds`).
    """

    def __init__(self, col: int, n_init: int) -> None:
        self.col = int(col)
        self.n_init = int(n_init)
        self.records = 0
        self.peak_stress = -np.inf
        #: (nb,) bool: the bonds broken at the last observed state
        self.last_broken: np.ndarray | None = None
        self.states: dict[str, dict[str, Any]] = {}

    def observe(self, strain: float, stress: np.ndarray, broken: Callable[[], np.ndarray],
                position: Callable[[], np.ndarray], box: Callable[[], np.ndarray]) -> None:
        """One recorded curve point: strain [-], Voigt stress (6,) [Pa]; `broken()` (nb,) bool,
        `position()` (n, 3) [m] and `box()` (3,) [m] are called only if the state is kept."""
        stress = np.asarray(stress, float)
        record = self.records
        self.records += 1
        mask = self.last_broken = broken()  # O(nb) per record; the final state's, if the run ends here
        if float(stress[self.col]) > self.peak_stress:
            self.peak_stress = float(stress[self.col])
            self._keep("peak", record, strain, stress, mask, position, box)
        if "init" not in self.states and int(np.count_nonzero(mask)) >= self.n_init:
            self._keep("init", record, strain, stress, mask, position, box)

    def finish(self, strain: float, stress: np.ndarray, broken: np.ndarray, position: np.ndarray,
               box: np.ndarray, record: int | None = None) -> None:
        """The run's last state (`record`: its curve index; default the last observed one)."""
        rec = self.records - 1 if record is None else int(record)
        self._keep("final", rec, strain, np.asarray(stress, float), broken, lambda: position, lambda: box)

    def _keep(self, name: str, record: int, strain: float, stress: np.ndarray, broken: np.ndarray,
              position: Callable[[], np.ndarray], box: Callable[[], np.ndarray]) -> None:
        old = self.states.get(name)
        pos = np.asarray(position(), float)
        if old is not None and old["position"].shape == pos.shape:
            np.copyto(old["position"], pos)  # the peak's buffer, reused at each new maximum
            buf = old["position"]
        else:
            buf = pos.copy()
        self.states[name] = {"position": buf, "box": np.array(box(), float), "broken": np.array(broken, bool),
                             "strain": float(strain), "stress": stress.copy(), "record": int(record)}

    # -- checkpoints (a flat dict of arrays and scalars, as the explicit route saves) ----------------
    def get_state(self) -> dict[str, Any]:
        out: dict[str, Any] = {"records": self.records, "peak_stress": self.peak_stress, "col": self.col,
                               "n_init": self.n_init, "kept": ",".join(self.states)}
        for name, st in self.states.items():
            for k, v in st.items():
                out[f"{name}.{k}"] = v
        return out

    @classmethod
    def from_state(cls, state: Mapping[str, Any]) -> StateCapture:
        def sc(k: str) -> Any:
            v = state[k]
            v = v.item() if isinstance(v, np.ndarray | np.generic) and np.ndim(v) == 0 else v
            return v.decode() if isinstance(v, bytes) else v

        self = cls(int(sc("col")), int(sc("n_init")))
        self.records, self.peak_stress = int(sc("records")), float(sc("peak_stress"))
        for name in (x for x in str(sc("kept")).split(",") if x):
            self.states[name] = {
                "position": np.array(state[f"{name}.position"], float), "box": np.array(state[f"{name}.box"], float),
                "broken": np.array(state[f"{name}.broken"], bool), "strain": float(sc(f"{name}.strain")),
                "stress": np.array(state[f"{name}.stress"], float), "record": int(sc(f"{name}.record"))}
        return self


def affine_positions(position: np.ndarray, e: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """x = (I + ε) X + w [m]: reference centres X (n, 3) [m] under the macroscopic strain `e` (6,)
    (Voigt xx yy zz yz xz xy, engineering shears: ε_yz = e[3] / 2, ...) plus fluctuations w (n, 3) [m]."""
    eps = np.array([[e[0], e[5] / 2, e[4] / 2], [e[5] / 2, e[1], e[3] / 2], [e[4] / 2, e[3] / 2, e[2]]], float)
    x = np.asarray(position, float) @ (np.eye(3) + eps).T
    return x if w is None else x + w


def deformed_box(box: np.ndarray, e: np.ndarray) -> np.ndarray:
    """The orthorhombic cell (3,) [m] under the normal strains e[0:3] [-]."""
    return np.asarray(box, float) * (1.0 + np.asarray(e, float)[:3])
