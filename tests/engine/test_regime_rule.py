"""The failure-regime rule of Sec. 5 (engine.metrics.failure_regime, tablet_span_share) on a lattice tablet.

A square lattice of particles stands for one tablet row of the RVE: `NX` columns in a periodic cell
one column longer, so that the missing column is the end gap (no bond across it) and the tablet
runs from the gap's right face (column 0) around to its left face (column NX - 1). Exact cases,
no tolerance: the share counts particles.
"""

from __future__ import annotations

import numpy as np
import pytest

from engine.metrics import TABLET_CUT_SHARE, failure_regime, tablet_span_share

A = 1e-6  # lattice spacing = particle diameter [m]
NX, NY = 40, 6


def lattice_tablet():
    k, j = np.meshgrid(np.arange(NX), np.arange(NY), indexing="ij")
    k, j = k.ravel(), j.ravel()
    index = {(kk, jj): n for n, (kk, jj) in enumerate(zip(k, j, strict=True))}
    pairs = [(index[kk, jj], index[kk + 1, jj]) for kk in range(NX - 1) for jj in range(NY)]
    pairs += [(index[kk, jj], index[kk, jj + 1]) for kk in range(NX) for jj in range(NY - 1)]
    period = (NX + 1) * A
    x = (k + 0.5) * A
    gap_centre = period - 0.5 * A
    dx = x - gap_centre
    dx -= period * np.round(dx / period)  # minimum image: column 0 at +A, column NX - 1 at -A
    return np.zeros(len(k), np.int64), dx, np.asarray(pairs), k, j, index


FACE = 0.5 * A + 1.5 * A  # half the gap plus 1.5 diameters: the runner's face depth


def share(intact: np.ndarray) -> float:
    row, dx, pairs, *_ = lattice_tablet()
    return tablet_span_share(row, dx, pairs, intact, FACE, rows=1)[0]


def bond_mask(pairs, k, j, pred) -> np.ndarray:
    return np.array([pred(k[a], j[a], k[b], j[b]) for a, b in pairs])


def test_intact_tablet_spans_end_to_end():
    _, _, pairs, *_ = lattice_tablet()
    assert share(np.ones(len(pairs), bool)) == 1.0


def test_a_crack_through_the_tablet_cuts_it():
    _, _, pairs, k, j, _ = lattice_tablet()
    cut = bond_mask(pairs, k, j, lambda k1, j1, k2, j2: {k1, k2} == {19, 20})  # every bond across x = 20 A
    assert cut.sum() == NY
    assert share(~cut) == 0.0
    assert failure_regime(np.ones(50, np.int8), tablets_cut=1) == 2  # interface initiation, tablet cut


def test_a_crack_through_most_of_the_tablet_does_not_cut_it():
    _, _, pairs, k, j, _ = lattice_tablet()
    cut = bond_mask(pairs, k, j, lambda k1, j1, k2, j2: {k1, k2} == {19, 20} and j1 < NY - 2)
    assert share(~cut) == 1.0  # two rows of bonds still carry the tablet


def test_surface_damage_is_not_a_cut():
    """The top row plucked off (79 broken tablet bonds, 13 cross-sections' worth): the tablet is whole.

    The previous rule (broken tablet bonds ≥ half a cross-section) called this regime 2."""
    _, _, pairs, k, j, _ = lattice_tablet()
    top = bond_mask(pairs, k, j, lambda k1, j1, k2, j2: j1 == NY - 1 or j2 == NY - 1)
    assert top.sum() == (NX - 1) + NX
    s = share(~top)
    assert s == pytest.approx(10 / 12)  # 2 of the 12 face particles (the plucked row's) are off
    assert s >= TABLET_CUT_SHARE
    assert failure_regime(np.ones(50, np.int8), tablets_cut=0) == 1


def test_tablet_initiation_is_regime_3_and_bad_faces_give_nan():
    assert failure_regime(np.r_[np.zeros(30, np.int8), np.ones(20, np.int8)], tablets_cut=0) == 3
    assert failure_regime(np.r_[np.zeros(20, np.int8), np.full(30, 2, np.int8)], tablets_cut=1) == 2
    row, dx, pairs, *_ = lattice_tablet()
    assert np.isnan(tablet_span_share(row, dx, pairs, np.ones(len(pairs), bool), FACE, rows=2)[1])  # no row 1
