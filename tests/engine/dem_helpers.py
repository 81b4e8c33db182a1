"""Test helpers: small bonded periodic packings built without the packing generator.

A jittered simple-cubic lattice with 5 % radius dispersion; bonds between all pairs with
|l_ij| <= kappa (R_i + R_j) (minimum image), as in Sec. 2.4. Z_b is about 6: enough for a stable
beam network (the bonds carry moments).
"""

from __future__ import annotations

import numpy as np

from engine.cell import min_image_np, wrap
from engine.neighbors import contact_candidates

R = 1e-6  # mean radius [m]
SIGMA_N = 1.2e12  # [Pa] (about 3.33 E for alumina-like E = 4e11)
SIGMA_T = 0.2 * SIGMA_N
STRENGTH = 1.0e10  # [Pa]


def lattice_packing(m: tuple[int, int, int] = (6, 6, 6), seed: int = 1, kappa: float = 1.075,
                    spacing: float = 2.0, jitter: float = 0.04, dispersion: float = 0.05):
    """(position (n, 3), radius (n,), box (3,), pairs (nb, 2)) of a jittered cubic packing."""
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(*[np.arange(k) for k in m], indexing="ij"), axis=-1).reshape(-1, 3)
    a = spacing * R
    box = np.array(m, dtype=float) * a
    x = (g + 0.5) * a + rng.normal(0.0, jitter * R, size=g.shape)
    x = wrap(x, box)
    r = R * (1.0 + dispersion * rng.uniform(-1.0, 1.0, size=len(x)))
    cand = contact_candidates(x, r, box, (kappa - 1.0) * 2.2 * R + 1e-12, np.zeros(0, np.int64))
    d = np.linalg.norm(min_image_np(x[cand[:, 1]] - x[cand[:, 0]], box), axis=1)
    pairs = cand[d <= kappa * (r[cand[:, 0]] + r[cand[:, 1]])]
    return x, r, box, pairs


def make_sim(m=(6, 6, 6), seed=1, strength=STRENGTH, **kw):
    """A Simulation of a lattice packing with homogeneous bonds."""
    from engine.simulation import Simulation

    x, r, box, pairs = lattice_packing(m, seed)
    nb = len(pairs)
    return Simulation(x, r, box, pairs, np.full(nb, SIGMA_N), np.full(nb, SIGMA_T), np.full(nb, float(strength)),
                      **kw)
