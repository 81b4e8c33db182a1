"""Energy bookkeeping of a run (every step, in the compiled loop; this module names the terms).

W_cell: work of the imposed cell strain (trapezoid of the virial before and after each affine move);
W_force: work of external forces and torques; W_predictor: work of the internal forces along the
quasi-static predictor's moves (`Simulation.set_predictor`; 0 at equilibrium and without it);
stored: elastic energy of bonds and contacts now; kinetic (translation + rotation) now; friction:
Coulomb dissipation of broken bonds and contacts; damping: energy removed by the local damping
(exact for the Verlet kicks); released: stored energy lost when bonds broke. Balance: E0 + W_cell +
W_force + W_predictor = stored + kinetic + friction + damping + released + residual; the residual
is the integrator's error (O(dt^2) undamped).
"""

from __future__ import annotations

import numpy as np

from engine.integrate import A_BREAK, A_DAMP, A_FRIC, A_KR, A_KT, A_STORED, A_WCELL, A_WFORCE, A_WPRED


def energy_terms(acc: np.ndarray, e0: float) -> dict[str, float]:
    """Named energy terms [J] and the balance residual from the ledger `acc`."""
    d = {
        "initial": float(e0),
        "work_cell": float(acc[A_WCELL]),
        "work_forces": float(acc[A_WFORCE]),
        "work_predictor": float(acc[A_WPRED]) if len(acc) > A_WPRED else 0.0,
        "stored": float(acc[A_STORED]),
        "kinetic_translation": float(acc[A_KT]),
        "kinetic_rotation": float(acc[A_KR]),
        "friction": float(acc[A_FRIC]),
        "damping": float(acc[A_DAMP]),
        "released": float(acc[A_BREAK]),
    }
    d["kinetic"] = d["kinetic_translation"] + d["kinetic_rotation"]
    inp = d["initial"] + d["work_cell"] + d["work_forces"] + d["work_predictor"]
    out = d["stored"] + d["kinetic"] + d["friction"] + d["damping"] + d["released"]
    d["residual"] = inp - out
    d["relative_residual"] = d["residual"] / max(abs(inp), abs(out), np.finfo(float).tiny)
    return d
