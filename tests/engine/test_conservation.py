"""Undamped bonded packing: total energy conserved without secular drift, the error falls ~4x when
dt halves (velocity Verlet is second order), linear momentum conserved to round-off.

Sample: 216-particle jittered periodic packing, unbreakable bonds, random velocities (rotations
included), free cell. Tolerances: the error ratio for dt -> dt/2 must lie in [3.2, 4.8] (second
order gives 4; the incremental tangential/bending history adds small higher-order terms); drift:
the mean energy of the last quarter differs from the first quarter's by less than the error
amplitude itself (a secular drift would grow beyond it); momentum: 1e-13 of sum m |v| (a few ulps
per step of the fixed-order gather, bond forces are exactly antisymmetric).
"""

from __future__ import annotations

import numpy as np
from dem_helpers import make_sim


def run(dt_fraction, t_steps_at_base, base=0.1):
    sim = make_sim((6, 6, 6), strength=np.inf, damping=0.0, dt=None, dt_safety=dt_fraction, contacts=False)
    rng = np.random.default_rng(7)
    p = sim.particles
    v = rng.normal(size=(sim.n, 3)) * 0.05
    w = rng.normal(size=(sim.n, 3)) * 0.05 / p.radius.mean()
    sim.set_velocities(v, w)
    p0 = (p.mass[:, None] * p.velocity).sum(0)
    scale = (p.mass[:, None] * np.abs(p.velocity)).sum()
    steps = int(round(t_steps_at_base * base / dt_fraction))
    every = steps // 200
    e = []
    for _ in range(200):
        sim.step(every)
        en = sim.energy()
        e.append(en["stored"] + en["kinetic"])
    e0 = sim.energy()["initial"]
    e = np.array(e)
    dp = np.abs((p.mass[:, None] * p.velocity).sum(0) - p0).max() / scale
    return (e - e0) / e0, dp


def test_energy_conservation_and_order():
    err1, dp1 = run(0.2, 4000, base=0.2)
    err2, dp2 = run(0.1, 4000, base=0.2)
    a1, a2 = np.abs(err1).max(), np.abs(err2).max()
    assert a1 < 0.05
    ratio = a1 / a2
    assert 3.2 < ratio < 4.8, ratio
    for err, amp in ((err1, a1), (err2, a2)):
        q = len(err) // 4
        assert abs(err[-q:].mean() - err[:q].mean()) < amp
    assert dp1 < 1e-13 and dp2 < 1e-13
