"""Analytic models of Radi et al. (JMPS 2019), Secs. 2.5 and 4 (a light module: stdlib only).

Each model is implemented in the dimensionally and physically consistent form of
`shared/PHYSICS.md`; where the paper's printed formula differs, the printed one is kept under a
`*_printed` name so that users can compare. Notation: ρ = L/t, k = L0/L, ρ0 = kρ, φ = t/(t + t_i)
(tablet fraction), E_t, E_i [Pa] tablet and interface Young's moduli, ν [-], Σ_t, Σ_i [Pa] strengths.

Calibration fits of Kumar et al. (2016), Sec. 2.5 (approximate; the engine measures its own):

- Eq 13  α = σ_T/σ_N = (1 - b2 ν)/(b1 + b3 ν)
- Eq 11  σ_N = E/(Z_b D) · 2π/κ^m · (4 + a3 α)/(a1 + a2 α)      (Eq 14 is its inverse Ẽ = E/σ_N)
- Eq 15  Σ/σ_Rc = c1 Z_b D - c2

Brick-and-mortar models, Sec. 4 (normalised by E_t or Σ_t as in the paper):

- Eq 24 Barthelat: E_x/E_t = φ / (1 + (coth(kβ) + coth((1 - k)β))/β),
  consistent β = ρ √(G_i/E_t · φ/(1 - φ)), G_i = E_i/(2(1 + ν)); printed β = ρ √(E_i/E_t · φ/(2(1 + ν))).
- Eq 25 Begley/Ni: closed form; identical to Eq 24 divided by φ for the same β.
- Eq 26 Ji-Gao: printed only, and unverified (it contains no E_i).
- Eqs 27-28 Bertoldi: corrected numerator [1 - φ(1 - E_t/E_i)] (= exact plane-strain transverse
  modulus of the two-phase laminate); printed numerator [1 - φ(1 - E_i/E_t)].
- Eq 29 uniform shear initiation: Σ_init/Σ_t = min(ρ0 φ Σ_i/Σ_t, φ/2), (ρ0)_c = Σ_t/(2Σ_i);
  printed cap 1/2 and (ρ0)_c = Σ_t/(2φΣ_i).
- Eq 30 non-uniform shear (Begley/Ni) initiation: consistent Σ_init/Σ_t = min(φ ρ Σ_i tanh(kβ)/(β Σ_t), φ/2)
  with the consistent β; printed min(ρ Σ_i tanh(kβ)/(β Σ_t), 1/2) with the printed β. The factor φ
  is ours: the same force balance as Eq 29 (the tablet's load over the cell height 2(t + t_i)); with
  it, Eq 30 tends to Eq 29 as β → 0, as the paper says the two models do for E_i/E_t ≪ 1.
"""

from __future__ import annotations

import math
from typing import Any

# Kumar et al. (2016) fitted constants for the weakly jammed route (Sec. 2.5, below Eq 13).
KUMAR_M = 2.0
KUMAR_A = (0.42, 7.45, 8.68)  # a1, a2, a3
KUMAR_B = (0.55, 3.02, 5.75)  # b1, b2, b3
KUMAR_C = (0.124, 0.067)  # c1, c2 (Eq 15)
PAPER_ZB_D = 4.34  # Z_b·D of the paper's packings (Table 1)
PAPER_KAPPA = 1.075
# Open interval of ν where Eq 13 gives a finite, positive α: -b1/b3 < ν < 1/b2.
EQ13_NU_RANGE = (-KUMAR_B[0] / KUMAR_B[2], 1.0 / KUMAR_B[1])


# ---- Sec. 2.5: Kumar calibration (Eqs 11-15) ---------------------------------------------------
def alpha_from_nu(nu: float) -> float:
    """Eq 13: α = σ_T/σ_N = (1 - b2 ν)/(b1 + b3 ν) [-]. Raises ValueError where α ≤ 0 or diverges."""
    b1, b2, b3 = KUMAR_B
    lo, hi = EQ13_NU_RANGE
    if not lo < nu < hi:
        raise ValueError(f"poisson_ratio = {nu:g} is outside the range the bond model can reach by Eq 13 "
                         f"(α > 0 needs {lo:.3f} < ν < {hi:.3f})")
    return (1.0 - b2 * nu) / (b1 + b3 * nu)


def nu_from_alpha(alpha: float) -> float:
    """Inverse of Eq 13: ν = (1 - b1 α)/(b2 + b3 α) [-] for α > 0."""
    b1, b2, b3 = KUMAR_B
    return (1.0 - b1 * alpha) / (b2 + b3 * alpha)


def e_over_sigma_n(zb_d: float, alpha: float, kappa: float = PAPER_KAPPA) -> float:
    """Eq 14: Ẽ = E/σ_N = Z_b D κ^m/(2π) · (a1 + a2 α)/(4 + a3 α) [-]."""
    a1, a2, a3 = KUMAR_A
    return zb_d * kappa**KUMAR_M / (2.0 * math.pi) * (a1 + a2 * alpha) / (4.0 + a3 * alpha)


def sigma_n_over_e(zb_d: float, alpha: float, kappa: float = PAPER_KAPPA) -> float:
    """Eq 11: σ_N/E = 1/(Z_b D) · 2π/κ^m · (4 + a3 α)/(a1 + a2 α) [-]."""
    return 1.0 / e_over_sigma_n(zb_d, alpha, kappa)


def strength_over_sigma_rc(zb_d: float) -> float:
    """Eq 15: Σ̃ = Σ/σ_Rc = c1 Z_b D - c2 [-]."""
    c1, c2 = KUMAR_C
    return c1 * zb_d - c2


def kumar_bond_parameters(young_modulus: float, poisson_ratio: float, strength: float,
                          zb_d: float = PAPER_ZB_D, kappa: float = PAPER_KAPPA) -> dict[str, float]:
    """Bond parameters from macroscopic (E [Pa], ν, Σ [Pa]) by Eqs 11-13 and 15.

    Returns sigma_n, sigma_t, sigma_rc [Pa] and alpha [-]. An approximate guide only: the engine uses
    its measured calibration (PHYSICS.md).
    """
    alpha = alpha_from_nu(poisson_ratio)
    sigma_n = young_modulus * sigma_n_over_e(zb_d, alpha, kappa)
    return {"alpha": alpha, "sigma_n": sigma_n, "sigma_t": alpha * sigma_n,
            "sigma_rc": strength / strength_over_sigma_rc(zb_d)}


# ---- Sec. 4.1: elastic moduli ------------------------------------------------------------------
def shear_modulus(young_modulus: float, poisson_ratio: float) -> float:
    """G = E/(2(1 + ν)) [Pa]."""
    return young_modulus / (2.0 * (1.0 + poisson_ratio))


def beta_shear_lag(aspect_ratio: float, tablet_fraction: float, e_tablet: float, e_interface: float,
                   nu_interface: float) -> float:
    """Consistent shear-lag parameter (PHYSICS.md): β = ρ √((G_i/E_t) · φ/(1 - φ)) [-].

    From tablet equilibrium E_t t u'' = 2τ and interface shear τ = G_i Δu/t_i (Eq 24's setting):
    the decay length gives β = L √(G_i/(E_t t t_i)) and t/t_i = φ/(1 - φ).
    """
    phi = tablet_fraction
    return aspect_ratio * math.sqrt(shear_modulus(e_interface, nu_interface) / e_tablet * phi / (1.0 - phi))


def beta_shear_lag_printed(aspect_ratio: float, tablet_fraction: float, e_tablet: float, e_interface: float,
                           nu_interface: float) -> float:
    """β as printed under Eq 24: ρ √(E_i/E_t · φ/(2(1 + ν))) [-] (lacks 1/(1 - φ))."""
    return aspect_ratio * math.sqrt(e_interface / e_tablet * tablet_fraction / (2.0 * (1.0 + nu_interface)))


def _coth(x: float) -> float:
    return 1.0 / math.tanh(x)


def barthelat_ratio(beta: float, overlap_ratio: float, tablet_fraction: float) -> float:
    """Eq 24 for a given β: E_x/E_t = φ / (1 + (coth(kβ) + coth((1 - k)β))/β) [-]."""
    k = overlap_ratio
    return tablet_fraction / (1.0 + (_coth(k * beta) + _coth((1.0 - k) * beta)) / beta)


def begley_ratio(beta: float, overlap_ratio: float) -> float:
    """Eq 25 (Begley et al. 2012; Ni et al. 2015) for a given β, as printed:

        E_x/E_t = 2β sinh((1 - k)β) sinh(kβ) / (2 sinh β + β [cosh β - cosh((2k - 1)β)]).

    Since cosh β - cosh((2k - 1)β) = 2 sinh(kβ) sinh((1 - k)β) and coth(kβ) + coth((1 - k)β) =
    sinh β/(sinh(kβ) sinh((1 - k)β)), this is Eq 24 divided by φ; the identity form is used for
    β > 300, where the hyperbolic functions overflow.
    """
    k = overlap_ratio
    if beta > 300.0:
        return 1.0 / (1.0 + (_coth(k * beta) + _coth((1.0 - k) * beta)) / beta)
    num = 2.0 * beta * math.sinh((1.0 - k) * beta) * math.sinh(k * beta)
    den = 2.0 * math.sinh(beta) + beta * (math.cosh(beta) - math.cosh((2.0 * k - 1.0) * beta))
    return num / den


def ji_gao_ratio_printed(aspect_ratio: float, tablet_fraction: float, poisson_ratio: float) -> float:
    """Eq 26 as printed (Ji and Gao 2004), UNVERIFIED: it has no E_i, so it cannot describe an
    interface (PHYSICS.md). E_x/E_t = 1 / ((1 + (1 - φ)/φ)(1 + 8/ρ² · (1 - φ)/φ · (1 + ν))) [-]."""
    r = (1.0 - tablet_fraction) / tablet_fraction
    return 1.0 / ((1.0 + r) * (1.0 + 8.0 / aspect_ratio**2 * r * (1.0 + poisson_ratio)))


def _bertoldi_gamma(phi: float, et: float, ei: float, nu: float) -> float:
    """Eq 28: Γ = φ(1-φ)(1+ν)² [(1-2ν)(1 + E_t²/E_i²) + 2 (E_t/E_i) ν²] + (E_t/E_i)((1-φ)² + φ²)(1-ν²)²."""
    r = et / ei
    return (phi * (1.0 - phi) * (1.0 + nu) ** 2 * ((1.0 - 2.0 * nu) * (1.0 + r * r) + 2.0 * r * nu * nu)
            + r * ((1.0 - phi) ** 2 + phi**2) * (1.0 - nu * nu) ** 2)


def bertoldi_ratio(tablet_fraction: float, e_tablet: float, e_interface: float, poisson_ratio: float) -> float:
    """Eq 27, corrected (PHYSICS.md): E_y/E_t = [1 - φ(1 - E_t/E_i)](1 - ν²)/Γ, Γ of Eq 28 [-].

    Equals the exact plane-strain transverse modulus of the two-phase laminate
    (`laminate_transverse_modulus`) when both phases have the same ν.
    """
    phi = tablet_fraction
    return ((1.0 - phi * (1.0 - e_tablet / e_interface)) * (1.0 - poisson_ratio**2)
            / _bertoldi_gamma(phi, e_tablet, e_interface, poisson_ratio))


def bertoldi_ratio_printed(tablet_fraction: float, e_tablet: float, e_interface: float,
                           poisson_ratio: float) -> float:
    """Eq 27 as printed: numerator [1 - φ(1 - E_i/E_t)] (stiffness ratio inverted; below Reuss)."""
    phi = tablet_fraction
    return ((1.0 - phi * (1.0 - e_interface / e_tablet)) * (1.0 - poisson_ratio**2)
            / _bertoldi_gamma(phi, e_tablet, e_interface, poisson_ratio))


def laminate_transverse_modulus(tablet_fraction: float, e_tablet: float, nu_tablet: float,
                                e_interface: float, nu_interface: float) -> float:
    """Exact plane-strain transverse modulus E_y [Pa] of a laminate of isotropic layers normal to y.

    Continuity of ε_xx (ε_zz = 0) and σ_yy across layers; with M = λ + 2μ per phase and ⟨·⟩ the
    volume average, σ_xx = 0 in the x-y plane gives
    1/E_y = ⟨1/M⟩ + ⟨λ/M⟩² / ⟨M - λ²/M⟩ (Eq 23's definition: 1/S_yy of the in-plane compliance).
    """
    def lame(e: float, nu: float) -> tuple[float, float]:
        lam = e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
        return lam, lam + 2.0 * e / (2.0 * (1.0 + nu))

    phi = tablet_fraction
    (lt, mt), (li, mi) = lame(e_tablet, nu_tablet), lame(e_interface, nu_interface)
    inv_m = phi / mt + (1.0 - phi) / mi
    l_m = phi * lt / mt + (1.0 - phi) * li / mi
    red = phi * (mt - lt * lt / mt) + (1.0 - phi) * (mi - li * li / mi)
    return 1.0 / (inv_m + l_m * l_m / red)


# ---- Sec. 4.2: initiation stress (Eqs 29-30) -------------------------------------------------------
def init_uniform_ratio(overlap_aspect_ratio: float, tablet_fraction: float, strength_ratio: float) -> float:
    """Eq 29, consistent: Σ_init/Σ_t = min(ρ0 φ Σ_i/Σ_t, φ/2) [-] (cell force balance caps at φ/2)."""
    phi = tablet_fraction
    return min(overlap_aspect_ratio * phi * strength_ratio, 0.5 * phi)


def init_uniform_ratio_printed(overlap_aspect_ratio: float, tablet_fraction: float,
                               strength_ratio: float) -> float:
    """Eq 29 as printed: Σ_init/Σ_t = min(ρ0 φ Σ_i/Σ_t, 1/2) [-]."""
    return min(overlap_aspect_ratio * tablet_fraction * strength_ratio, 0.5)


def critical_overlap(strength_ratio: float) -> float:
    """Consistent (ρ0)_c = Σ_t/(2Σ_i) [-]: where Eq 29's two branches meet (strength_ratio = Σ_i/Σ_t)."""
    return 1.0 / (2.0 * strength_ratio)


def critical_overlap_printed(strength_ratio: float, tablet_fraction: float) -> float:
    """(ρ0)_c = Σ_t/(2φΣ_i) as printed after Eq 29 [-]."""
    return 1.0 / (2.0 * tablet_fraction * strength_ratio)


def init_shear_lag_ratio(beta: float, aspect_ratio: float, overlap_ratio: float, tablet_fraction: float,
                         strength_ratio: float) -> float:
    """Eq 30, consistent: Σ_init/Σ_t = min(φ ρ (Σ_i/Σ_t) tanh(kβ)/β, φ/2) [-], consistent β.

    The shear-lag peak at the overlap end is kβ/tanh(kβ) times the mean shear, so the cell stress
    at first interface failure is ρ0 φ Σ_i tanh(kβ)/(kβ); β → 0 recovers Eq 29.
    """
    phi = tablet_fraction
    return min(phi * aspect_ratio * strength_ratio * math.tanh(overlap_ratio * beta) / beta, 0.5 * phi)


def init_shear_lag_ratio_printed(beta: float, aspect_ratio: float, overlap_ratio: float,
                                 strength_ratio: float) -> float:
    """Eq 30 as printed: Σ_init/Σ_t = min(ρ (Σ_i/Σ_t) tanh(kβ)/β, 1/2) [-] (use with the printed β)."""
    return min(aspect_ratio * strength_ratio * math.tanh(overlap_ratio * beta) / beta, 0.5)


# ---- per spec ----------------------------------------------------------------------------------
NOTES = {
    "E_x_barthelat": "Eq 24 with the consistent β = ρ√(G_i/E_t·φ/(1-φ)) (PHYSICS.md)",
    "E_x_barthelat_printed": "Eq 24 with the printed β = ρ√(E_i/E_t·φ/(2(1+ν)))",
    "E_x_begley": "Eq 25 (= Eq 24/φ) with the consistent β",
    "E_x_begley_printed": "Eq 25 with the printed β",
    "E_x_ji_gao_printed": "Eq 26 as printed; unverified (contains no E_i)",
    "E_y_bertoldi": "Eq 27 corrected: numerator 1-φ(1-E_t/E_i); equals the exact laminate",
    "E_y_bertoldi_printed": "Eq 27 as printed: numerator 1-φ(1-E_i/E_t)",
    "E_y_laminate": "exact plane-strain transverse modulus of the two-phase laminate",
    "sigma_init_uniform": "Eq 29 consistent: Σ_t·min(ρ0φΣ_i/Σ_t, φ/2)",
    "sigma_init_uniform_printed": "Eq 29 as printed: Σ_t·min(ρ0φΣ_i/Σ_t, 1/2)",
    "sigma_init_shear_lag": "Eq 30 consistent: Σ_t·min(φρΣ_i tanh(kβ)/(βΣ_t), φ/2), consistent β",
    "sigma_init_shear_lag_printed": "Eq 30 as printed: Σ_t·min(ρΣ_i tanh(kβ)/(βΣ_t), 1/2), printed β",
    "rho0_critical": "(ρ0)_c = Σ_t/(2Σ_i) (consistent)",
    "rho0_critical_printed": "(ρ0)_c = Σ_t/(2φΣ_i) (printed)",
}
BM_KEYS = ("E_x_barthelat", "E_x_barthelat_printed", "E_x_begley", "E_x_begley_printed",
           "E_x_ji_gao_printed", "E_y_bertoldi", "E_y_bertoldi_printed", "E_y_laminate",
           "sigma_init_uniform", "sigma_init_uniform_printed", "sigma_init_shear_lag",
           "sigma_init_shear_lag_printed")


def _kumar(material: Any, prefix: str) -> dict[str, float | None]:
    try:
        p = kumar_bond_parameters(material.young_modulus, material.poisson_ratio, material.strength)
    except ValueError:
        return {f"{prefix}_{k}_kumar": None for k in ("alpha", "sigma_n", "sigma_t", "sigma_rc")}
    return {f"{prefix}_{k}_kumar": v for k, v in p.items()}


def analytic_for_spec(spec: Any) -> dict[str, Any]:
    """Model values for a spec (a `engine.spec.Spec` or a spec dict), absolute SI values [Pa, -].

    Keys (brick_and_mortar): E_x_barthelat, E_x_begley, E_y_bertoldi, E_y_laminate,
    sigma_init_uniform, sigma_init_shear_lag and each `<name>_printed` (E_x_ji_gao only as
    E_x_ji_gao_printed, unverified); each also `<name>_normalized` (by E_t for moduli, Σ_t for
    stresses, as in the paper); beta, beta_printed, rho0, rho0_critical(_printed); and the Kumar
    bond parameters of Eqs 11-15 at Z_b·D = 4.34 per phase (`tablet_sigma_n_kumar`, ...).
    For `bulk` the brick-and-mortar keys are None and E, nu, strength, E_plane_strain are given.
    The meaning of each key is in `NOTES`. Eqs 26-27 take one ν: the tablet's; β takes the
    interface's (G_i = E_i/(2(1 + ν_i))); E_y_laminate uses both.
    """
    if isinstance(spec, dict):
        from engine.spec import validate_spec

        spec = validate_spec(spec)
    t, i, g = spec.tablet, spec.interface, spec.geometry
    out: dict[str, Any] = {}
    out.update(_kumar(t, "tablet"))
    if g.type != "brick_and_mortar":
        for name in BM_KEYS:
            out[name] = None
            out[f"{name}_normalized"] = None
        out.update({"E": t.young_modulus, "nu": t.poisson_ratio, "strength": t.strength,
                    "E_plane_strain": t.young_modulus / (1.0 - t.poisson_ratio**2)})
        return out
    out.update(_kumar(i, "interface"))
    rho, k, phi = g.aspect_ratio, g.overlap_ratio, g.tablet_fraction
    et, ei, nu_t, nu_i = t.young_modulus, i.young_modulus, t.poisson_ratio, i.poisson_ratio
    st, si = t.strength, i.strength
    beta = beta_shear_lag(rho, phi, et, ei, nu_i)
    beta_p = beta_shear_lag_printed(rho, phi, et, ei, nu_i)
    ratios = {
        "E_x_barthelat": (barthelat_ratio(beta, k, phi), et),
        "E_x_barthelat_printed": (barthelat_ratio(beta_p, k, phi), et),
        "E_x_begley": (begley_ratio(beta, k), et),
        "E_x_begley_printed": (begley_ratio(beta_p, k), et),
        "E_x_ji_gao_printed": (ji_gao_ratio_printed(rho, phi, nu_t), et),
        "E_y_bertoldi": (bertoldi_ratio(phi, et, ei, nu_t), et),
        "E_y_bertoldi_printed": (bertoldi_ratio_printed(phi, et, ei, nu_t), et),
        "E_y_laminate": (laminate_transverse_modulus(phi, et, nu_t, ei, nu_i) / et, et),
        "sigma_init_uniform": (init_uniform_ratio(k * rho, phi, si / st), st),
        "sigma_init_uniform_printed": (init_uniform_ratio_printed(k * rho, phi, si / st), st),
        "sigma_init_shear_lag": (init_shear_lag_ratio(beta, rho, k, phi, si / st), st),
        "sigma_init_shear_lag_printed": (init_shear_lag_ratio_printed(beta_p, rho, k, si / st), st),
    }
    for name, (ratio, scale) in ratios.items():
        out[name] = ratio * scale
        out[f"{name}_normalized"] = ratio
    out.update({"beta": beta, "beta_printed": beta_p, "rho0": k * rho,
                "rho0_critical": critical_overlap(si / st),
                "rho0_critical_printed": critical_overlap_printed(si / st, phi)})
    return out
