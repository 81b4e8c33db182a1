"""Love stress (Eq 9): Sigma_ij = (1/V) sum over force-carrying beams of F_i l_j.

F is the force of the beam on particle i and l = x_j - x_i the minimum-image branch vector in the
deformed cell, so tension is positive. Intact bonds, broken bonds in contact and new contacts all
count. The compiled step computes it every step (`engine.integrate`); this module holds the NumPy
reference and the Voigt conversion.
"""

from __future__ import annotations

import numpy as np

from engine.cell import branch_vectors

VOIGT = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))  # xx yy zz yz xz xy


def love_stress(position: np.ndarray, pairs: np.ndarray, force_on_i: np.ndarray, box: np.ndarray) -> np.ndarray:
    """(3, 3) [Pa] Love stress of beams `pairs` (m, 2) carrying `force_on_i` (m, 3) [N] (Eq 9)."""
    l = branch_vectors(position, pairs, box)
    return np.einsum("bi,bj->ij", force_on_i, l) / float(np.prod(box))


def to_voigt(sigma: np.ndarray) -> np.ndarray:
    """(6,) [Pa] xx, yy, zz, yz, xz, xy of the symmetric part of a (3, 3) tensor."""
    s = 0.5 * (sigma + sigma.T)
    return np.array([s[a, b] for a, b in VOIGT])
