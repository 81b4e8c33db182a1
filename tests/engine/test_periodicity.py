"""Periodicity: shifting the periodic origin or wrapping particles leaves the stress unchanged to
round-off; the Love stress is symmetric at equilibrium.

Tolerances: the shift changes position values (not branch vectors), so results differ by round-off
of the minimum-image subtraction, ~1e-16 * box/|l| per step: 1e-9 relative over the short runs.
Symmetry: the antisymmetric part of Eq 9 is the sum of the torques on all particles, which
vanishes at equilibrium; relaxed until the residual is 1e-7 of the typical bond force, it is below
1e-5 of |Sigma|.
"""

from __future__ import annotations

import numpy as np
from dem_helpers import make_sim

from engine.cell import wrap
from engine.loading import LoadingRun


def loaded_run(steps=300):
    sim = make_sim((5, 5, 5), strength=np.inf)
    run = LoadingRun(sim, "x", "free", max_strain=1.0, strain_step_max=2e-5, strain_step_initial=2e-5)
    run.advance(max_steps=steps)
    return run


def test_shift_and_wrap_leave_stress_unchanged():
    run = loaded_run()
    st = run.get_state()
    box = st["sim.box"]
    shifted = dict(st)
    shifted["particles.position"] = wrap(st["particles.position"] + np.array([0.37, -0.81, 0.55]) * box, box)
    a = LoadingRun.from_state(st)
    b = LoadingRun.from_state(shifted)
    a.advance(max_steps=100)
    b.advance(max_steps=100)
    sa, sb = a.sim.stress(), b.sim.stress()
    scale = np.abs(sa).max()
    assert scale > 0
    assert np.abs(sa - sb).max() < 1e-9 * scale
    # wrapping alone (a particle moved by one whole box) changes nothing either
    c_state = dict(st)
    pos = st["particles.position"].copy()
    pos[::3, 1] = np.nextafter(pos[::3, 1] + box[1], 0) - box[1]  # same point, re-wrapped
    c_state["particles.position"] = wrap(pos, box)
    c = LoadingRun.from_state(c_state)
    c.advance(max_steps=100)
    assert np.abs(c.sim.stress() - sa).max() < 1e-9 * scale


def test_stress_symmetric_at_equilibrium():
    run = loaded_run()
    sim = run.sim
    fbond = np.abs(sim.bonds.force).max()
    for _ in range(200):
        sim.step(500)
        res = np.abs(sim.particles.force - sim.particles.damp_force).max()
        if res < 1e-7 * fbond:
            break
    s = sim.stress()
    assert np.abs(s - s.T).max() < 1e-5 * np.abs(s).max()
