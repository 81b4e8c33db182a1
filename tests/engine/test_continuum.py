"""engine.continuum: the plane-strain finite-element reference of the RVE cell.

Tolerances: a homogeneous cell and a laminate without gaps are exact for bilinear elements
(uniform strain per layer), so they must match the closed forms to round-off (1e-9); in the
shear-lag regime (stiff, thick tablets, soft thin interface) Eq 24 is an approximation of the
same elastic problem: measured +4.1 % here (the shear-lag model has no axial load in the interface
and no shear compliance of the tablet), bounded at 6 %; mesh refinement moves E_x by < 0.7 %
(measured 0.6 % from 16 to 32 elements through t at φ = 0.5), bounded at 1.5 %.
"""

from __future__ import annotations

import math

import pytest

from engine import analytic as an
from engine.continuum import cell_moduli, plane_strain_D


def test_homogeneous_cell_is_exact() -> None:
    m = cell_moduli(20.0, 0.25, 0.75, 2.0e11, 0.2, 2.0e11, 0.2, gap_width=None, elements_per_t=6)
    assert m.C11 == pytest.approx(plane_strain_D(2.0e11, 0.2)[0, 0], rel=1e-9)
    assert m.C21 == pytest.approx(plane_strain_D(2.0e11, 0.2)[0, 1], rel=1e-9)
    assert m.E_x == pytest.approx(2.0e11 / (1 - 0.2**2), rel=1e-9)  # plane-strain modulus


def test_laminate_transverse_modulus_is_exact() -> None:
    """No gaps: E_y is the exact laminate modulus (= corrected Eq 27 for equal ν), even for unequal ν."""
    m = cell_moduli(20.0, 0.25, 0.75, 1.0, 0.2, 0.1, 0.3, gap_width=None, elements_per_t=8)
    assert m.E_y == pytest.approx(an.laminate_transverse_modulus(0.75, 1.0, 0.2, 0.1, 0.3), rel=1e-9)


def test_shear_lag_regime_matches_eq_24() -> None:
    phi, ei, rho, k = 0.9, 0.01, 20.0, 0.25
    m = cell_moduli(rho, k, phi, 1.0, 0.2, ei, 0.2, gap_width=0.0, elements_per_t=12)
    beta = rho * math.sqrt(ei / (2 * 1.2) * phi / (1 - phi))  # consistent β (PHYSICS.md)
    assert m.E_x == pytest.approx(an.barthelat_ratio(beta, k, phi), rel=0.06)


def test_mesh_convergence_and_gap_softening() -> None:
    coarse = cell_moduli(20.0, 0.25, 0.5, 1.0, 0.2, 0.1, 0.2, gap_width=0.14, elements_per_t=8)
    fine = cell_moduli(20.0, 0.25, 0.5, 1.0, 0.2, 0.1, 0.2, gap_width=0.14, elements_per_t=16)
    assert fine.E_x == pytest.approx(coarse.E_x, rel=0.015)
    wide = cell_moduli(20.0, 0.25, 0.5, 1.0, 0.2, 0.1, 0.2, gap_width=1.0, elements_per_t=8)
    laminate = cell_moduli(20.0, 0.25, 0.5, 1.0, 0.2, 0.1, 0.2, gap_width=None, elements_per_t=8)
    assert wide.E_x < coarse.E_x < laminate.E_x  # a wider cut removes load paths
