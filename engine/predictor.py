"""The quasi-static predictor of the explicit route: the linear static solve's fluctuation per unit
strain, moved with the loading (`engine.simulation.Simulation.set_predictor`).

The explicit route's loading rate is capped by the Eq 8 tolerance, and on a brick-and-mortar cell
most of the kinetic energy of a slow loading is the non-affine motion of the equilibrium path
itself (tablets shearing the interface). Moving each particle along the static solve's fluctuation
field with every strain increment takes that motion out of the dynamics: an intact linear network
then follows its equilibrium at any rate, and the time stepping only relaxes what the predictor does
not know (breaks, contacts, friction, large rotations). The quasi-static limit is unchanged.
"""

from __future__ import annotations

import numpy as np


def predictor_field(network, n: int, axes: tuple[int, ...] = (0, 1, 2)) -> np.ndarray:
    """chi (3, n, 6): per unit normal strain ε_aa (a = 0, 1, 2), each particle's fluctuation [m] and
    rotation [rad] from `network` (`engine.static_solve.BondNetwork`); zero for an axis the network
    did not solve (NaN column of C) and for particles outside its largest cluster."""
    chi = np.zeros((3, n, 6))
    solved = [a for a in axes if np.isfinite(network.C[a, a])]
    for a in solved:
        e = np.zeros(6)
        e[a] = 1.0
        w, th = network.fluctuation(e)
        chi[a, :, :3] = w
        chi[a, :, 3:] = th
    return chi
