"""Homogenization (Eqs 22-23) and fracture metrics (Secs 4.2, 5) from stress-strain curves.

NumPy (and SciPy's graph search for the tablet-cut test), no Numba: the backend may read these
definitions too. Stresses in Pa, strains dimensionless, energies per unit volume in J/m³. Stress
columns are Voigt: xx, yy, zz, yz, xz, xy.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

XX, YY = 0, 1


def elastic_slopes(strain: np.ndarray, stress: np.ndarray, broken: np.ndarray, load_col: int,
                   fraction_of_peak: float = 0.3) -> np.ndarray | None:
    """dΣ/dε (6,) [Pa] of the linear part of one loading curve; None if the curve has no point
    at a nonzero strain (a run stopped by a tiny max_strain or max_steps before its first record).

    The linear part is every point before the first broken bond and below `fraction_of_peak`
    of the peak loading stress; the slope is a least-squares line through the origin (the cell
    starts stress-free), so one noisy point does not dominate, and a single point still gives it.
    """
    strain = np.asarray(strain, float)
    stress = np.asarray(stress, float)
    if not np.any(strain != 0):
        return None
    peak = np.max(np.abs(stress[:, load_col]))
    intact = np.asarray(broken) == 0
    small = np.abs(stress[:, load_col]) <= fraction_of_peak * peak
    use = intact & small & (strain != 0)
    if use.sum() < 2:
        use = (strain != 0) & intact
    if use.sum() < 1:
        use = strain != 0
    e = strain[use]
    return (e @ stress[use]) / (e @ e)


def plane_strain_moduli(axial_slope: np.ndarray, transverse_slope: np.ndarray) -> tuple[float, float]:
    """E_x and E_y [Pa] of Eqs 22-23 from the axial and transverse slopes dΣ/dε.

    Axial test (ε_xx, ε_yy = ε_zz = 0): Σ_xx = C11 ε, Σ_yy = C21 ε; transverse test: Σ_xx = C12 ε,
    Σ_yy = C22 ε. Eq 22: E_x = C11 − (C12/C22)·C21; Eq 23: E_y = C22 − (C21/C11)·C12.
    """
    c11, c21 = axial_slope[XX], axial_slope[YY]
    c12, c22 = transverse_slope[XX], transverse_slope[YY]
    e_x = c11 - (c12 / c22) * c21  # Eq 22
    e_y = c22 - (c21 / c11) * c12  # Eq 23
    return float(e_x), float(e_y)


@dataclass
class FractureMetrics:
    """Fracture metrics of one loading curve (the loaded direction's normal stress)."""

    sigma_init: float | None  # stress at `n_init` broken bonds [Pa]
    strain_at_init: float | None
    sigma_max: float  # peak stress [Pa]
    strain_at_max: float
    dissipated_energy: float  # ∫ Σ dε over crack propagation [J/m³]
    residual_stress: float  # mean stress after propagation ended [Pa]
    propagation_end_strain: float


def fracture_metrics(strain: np.ndarray, stress_loaded: np.ndarray, broken_total: np.ndarray,
                     n_init: int = 50, propagation_done: float = 0.99) -> FractureMetrics:
    """Σ_init, Σ_max, dissipated energy and residual stress of one curve (Secs 4.2 and 5).

    - Σ_init: the stress when `n_init` bonds have broken (linear interpolation between the two
      recorded points around it); None if fewer broke.
    - Dissipated energy: the area under the curve during crack propagation, from the strain at
      Σ_init (or at the first break) to the strain at which `propagation_done` of all the breaks
      of the run have happened. Frictional sliding after propagation is excluded, as in Sec. 5,
      so for regime 1 it is a lower bound.
    - Residual stress: the mean stress after propagation ended (friction and interlocking).
    """
    strain = np.asarray(strain, float)
    s = np.asarray(stress_loaded, float)
    nb = np.asarray(broken_total, float)
    i_max = int(np.argmax(s))
    sigma_max, strain_at_max = float(s[i_max]), float(strain[i_max])
    sigma_init = strain_init = None
    if nb[-1] >= n_init:
        k = int(np.argmax(nb >= n_init))
        if k == 0:
            sigma_init, strain_init = float(s[0]), float(strain[0])
        else:
            w = (n_init - nb[k - 1]) / max(nb[k] - nb[k - 1], 1e-300)
            sigma_init = float(s[k - 1] + w * (s[k] - s[k - 1]))
            strain_init = float(strain[k - 1] + w * (strain[k] - strain[k - 1]))
    if nb[-1] > 0:
        start = strain_init if strain_init is not None else float(strain[int(np.argmax(nb > 0))])
        k_end = int(np.argmax(nb >= propagation_done * nb[-1]))
        end = float(strain[k_end])
        sel = (strain >= start) & (strain <= end)
        dissipated = float(np.trapezoid(s[sel], strain[sel])) if sel.sum() > 1 else 0.0
        after = strain >= end
        residual = float(np.mean(s[after])) if after.any() else float(s[-1])
    else:
        end, dissipated, residual = float(strain[-1]), 0.0, float(s[-1])
    return FractureMetrics(sigma_init, strain_init, sigma_max, strain_at_max, dissipated, residual, end)


#: the in-plane lateral stress column of each loaded column: Σ_yy under axial (xx), Σ_xx under
#: transverse (yy) loading
IN_PLANE_LATERAL = {XX: YY, YY: XX}


def lateral_metrics(stress: np.ndarray, col: int, lateral_col: int | None = None) -> dict[str, float | None]:
    """The confining stress of one loading curve: the in-plane lateral normal stress [Pa], tension positive.

    stress (m, 6) Voigt [Pa]; col: the loaded column (0 axial, 1 transverse); lateral_col: the
    lateral column read (default `IN_PLANE_LATERAL[col]`: Σ_yy for axial, Σ_xx for transverse).

    - lateral_stress_at_max: the lateral stress at the peak of the loaded stress (the first point of
      the largest Σ_col, the point of `fracture_metrics`' Σ_max);
    - lateral_stress_max: the signed lateral stress of largest magnitude along the whole curve
      (ties: the first). Under ε_yy = 0 (lateral 'fixed') a crack that cannot dilate pushes against
      the cell and this is the most compressive (negative) value, the confinement that makes the
      crack interlock; under a free lateral boundary it is the servo's residual, near 0.

    Both None for a curve without points.
    """
    s = np.asarray(stress, float).reshape(-1, 6)
    lc = IN_PLANE_LATERAL[col] if lateral_col is None else int(lateral_col)
    if len(s) == 0:
        return {"lateral_stress_at_max": None, "lateral_stress_max": None}
    lat = s[:, lc]
    i_max = int(np.argmax(s[:, col]))
    return {"lateral_stress_at_max": float(lat[i_max]), "lateral_stress_max": float(lat[int(np.argmax(np.abs(lat)))])}


def friction_work(curve: Mapping[str, np.ndarray], volume: float) -> float | None:
    """Total friction dissipation of one loading run [J/m³]: Coulomb sliding of broken bonds and
    contacts, apart from the fracture energy `dissipated_energy`.

    curve["friction_energy"] is the run's cumulative friction ledger in J (engine.energy, the whole
    cell, from the start of the run), so its last value divided by the reference cell volume
    `volume` [m³] (the unstrained box, as the engineering strain of ∫ Σ dε) is the work per volume.
    None when the curve has no friction column or no point (static and sequential-linear curves:
    no friction is computed there).
    """
    fr = curve.get("friction_energy") if hasattr(curve, "get") else None
    if fr is None or len(fr) == 0:
        return None
    if not (volume > 0):
        raise ValueError(f"volume: must be > 0, got {volume}")
    return float(np.asarray(fr, float)[-1] / volume)


def tablet_span_share(tablet_row: np.ndarray, gap_offset: np.ndarray, pairs: np.ndarray, intact_tablet: np.ndarray,
                      face_depth: float, rows: int = 2) -> list[float]:
    """How much of each tablet still holds together end to end, from the intact tablet bonds (Sec. 5).

    A tablet of the RVE (Fig. 5) is one row of tablet particles cut by its end gap; through the
    periodic cell it runs from the gap's right face around to its left face. A crack that
    "propagates in the tablet" (regimes 2 and 3) cuts it through: no chain of intact tablet-tablet
    bonds joins the two faces any more. For each row this returns the share of its face particles
    (those within `face_depth` of the gap, on either side) that lie in a connected cluster of intact
    tablet bonds touching both faces: 1 for an intact tablet, 0 for one cut through, in between when
    a few particles of a face have been plucked off.

    tablet_row (n,) int: 0, 1, ... per tablet particle, -1 for interface particles. gap_offset (n,)
    [m]: the particle's x offset from its row's gap centre (minimum image), positive on the gap's
    right face. pairs (nb, 2) int; intact_tablet (nb,) bool: intact tablet-tablet bonds. face_depth
    [m]: half the gap width plus the depth counted as the face.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    row = np.asarray(tablet_row)
    dx = np.asarray(gap_offset, float)
    i, j = np.asarray(pairs)[:, 0], np.asarray(pairs)[:, 1]
    n = len(row)
    shares = []
    for r in range(rows):
        member = row == r
        edge = np.asarray(intact_tablet, bool) & member[i] & member[j]
        graph = coo_matrix((np.ones(int(edge.sum())), (i[edge], j[edge])), shape=(n, n))
        _, label = connected_components(graph, directed=False)
        right = member & (dx > 0.0) & (dx < face_depth)
        left = member & (dx <= 0.0) & (dx > -face_depth)
        if not right.any() or not left.any():
            shares.append(float("nan"))
            continue
        spanning = np.intersect1d(label[right], label[left])
        joined = np.isin(label[right], spanning).sum() + np.isin(label[left], spanning).sum()
        shares.append(float(joined / (right.sum() + left.sum())))
    return shares


def failure_regime(first_broken_phases: np.ndarray, tablets_cut: int, tablet_share_for_regime_3: float = 0.5) -> int:
    """The failure regime of Sec. 5 from where the first bonds broke and whether a tablet was cut.

    Rule (documented in docs/validation.md):
    - regime 3 (tablet initiation): at least `tablet_share_for_regime_3` of the first broken bonds
      (the `n_init` that define Σ_init) are tablet-tablet bonds;
    - otherwise initiation is in the interface (interface and mixed bonds), and
      - regime 2 (interface initiation, propagation through a tablet) if at least one tablet has
        been cut through (`tablet_span_share` below 1/2: `TABLET_CUT_SHARE`);
      - regime 1 (interface initiation and propagation, tablets whole) otherwise.
    Phases: 0 tablet, 1 interface, 2 mixed.
    """
    phases = np.asarray(first_broken_phases)
    if phases.size and np.mean(phases == 0) >= tablet_share_for_regime_3:
        return 3
    return 2 if tablets_cut > 0 else 1


#: a tablet counts as cut through when fewer than half of its gap-face particles stay joined across it
TABLET_CUT_SHARE = 0.5
#: the depth of a gap face, in mean particle diameters beyond the gap's half width
TABLET_FACE_DEPTH_DIAMETERS = 1.5
