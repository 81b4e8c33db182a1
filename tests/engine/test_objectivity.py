"""Objectivity: a rigid motion of a bonded pair produces no force (Sec. 2.1, PHYSICS.md).

Tolerance 1e-9 of k_n R: the contact-point increments use exact finite rotations, so a rigid
increment cancels to round-off (about 1e-16 |l| per step); 400 steps of large rotation accumulate
at most ~1e-13 |l| of spurious displacement, i.e. ~1e-13 k_n R in force.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from engine.bond_law import beam_bond, rotation_coefficients

R = 1e-6


def _params(r1, r2, L0):
    rs = r1 * r2 / (r1 + r2)
    row = [r1 / (r1 + r2), L0, rs, 4e12 * rs, 8e11 * rs, 16e11 * rs**3, 4e12 * rs**3, np.inf, 8e11 * rs]
    return np.array([row]), 4e12 * rs


def _rigid_motion(preload: bool):
    rng = np.random.default_rng(3)
    r1, r2 = R, 0.7 * R
    L0 = 1.06 * (r1 + r2)  # rest length above R1 + R2 (kappa > 1), the hard case
    l0 = L0 * np.array([1.0, 0.0, 0.0])
    params, kn = _params(r1, r2, L0)
    history = np.zeros((1, 11))
    history[0, :3] = l0 / np.linalg.norm(l0)
    history[0, 10] = np.linalg.norm(l0)
    load = np.zeros((1, 9))
    drot = np.zeros((2, 5))
    drot[:, 3:] = rotation_coefficients(0.0, 0.0, 0.0)
    if preload:  # a loaded bond: stretch, shear, bend, twist, then the rigid motion
        l_pre = l0 + np.array([1e-4, 2e-4, -1e-4]) * R
        drot[1, :3] = [1e-4, 2e-4, -3e-4]
        drot[1, 3:] = rotation_coefficients(*drot[1, :3])
        beam_bond(0, *l_pre, drot, 0, 1, params, history, load, 0, 0.5)
        l0 = l_pre
    f_before = np.linalg.norm(load[0, :3])
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    total = 2.5  # rad, a large rotation
    steps = 400
    phi = axis * total / steps
    Q = Rotation.from_rotvec(phi).as_matrix()
    drot[:, :3] = phi
    drot[:, 3:] = rotation_coefficients(*phi)
    l = l0.copy()
    for _ in range(steps):
        l = Q @ l  # translation drops out of the branch vector; the rotation turns it
        beam_bond(0, *l, drot, 0, 1, params, history, load, 0, 0.5)
    return load[0], kn, f_before


def test_rigid_rotation_gives_no_force():
    load, kn, _ = _rigid_motion(preload=False)
    assert np.max(np.abs(load[:3])) / (kn * R) < 1e-9
    assert np.max(np.abs(load[3:])) / (kn * R * R) < 1e-9


def test_rigid_rotation_keeps_the_bond_force_magnitude():
    """A loaded bond carried through a large rigid rotation keeps its force magnitude (the history
    rotates with the bond; tolerance as above)."""
    load, kn, f_before = _rigid_motion(preload=True)
    assert abs(np.linalg.norm(load[:3]) - f_before) / (kn * R) < 1e-9
