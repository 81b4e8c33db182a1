"""The validation's cases (docs/validation.md, issue 5): the constants of the studies (moduli,
strength ratios, the acceptance tolerances of issue 5, the parameter grids) and the spec factories
of every part of `bench/validation_rve.py`, plus the readers of a spec's cell and contrasts."""

from __future__ import annotations

import argparse
from typing import Any

E_T = 1.0e11  # [Pa] tablet modulus of the generic cases (only ratios matter)
#: Damping of every validation run: 0.05, the spec default when this cache was measured (the default
#: is 0.7 since; docs/benchmarks.md shows Σ_max within 1.6 % between the two on the alumina RVE).
DAMPING = 0.05
DEFAULT_FRICTION = 0.5  # the spec default μ (engine.spec.Spec.friction) of the rows whose spec sets none
NU = 0.2

# Acceptance criteria of issue 5
TOL_EX, TOL_EY, TOL_ROUTES, TOL_CONV, TOL_INIT = 0.15, 0.10, 0.01, 0.03, 0.25
SOFT_BAND = (0.045, 0.065)
PLATEAU = 0.4  # Σ_max/Σ_t the paper reports for the high-overlap plateau

ELASTIC_PHI = (0.5, 0.75, 0.9)
ELASTIC_RHO0 = (1.0, 2.0, 5.0, 10.0)
FRACTURE_EI = (1e-3, 0.1, 1.0)
FRACTURE_RHO0 = (1.0, 2.5, 5.0)
ALUMINA = {"aspect_ratio": 14.0, "overlap_ratio": 0.25, "tablet_fraction": 0.9, "E_t": 4.0e11, "E_i": 4.0e10,
           "S_t": 5.3e9}
ALUMINA_SI = (2.0e8, 1.3e9, 4.0e9)
FIG15_SI = (5.0e7, 1.0e8, 2.0e8, 3.0e8, 4.0e8, 5.3e8, 7.0e8, 1.3e9, 2.3e9, 4.0e9)


def spec(rho: float, k: float, phi: float, n: int, seed: int = 1, e_t: float = E_T, e_i: float = 0.1 * E_T,
         s_t: float = 1e9, s_i: float = 1e8, mode: str = "moduli", layers: int = 4,
         directions: tuple[str, ...] = ("axial", "transverse"), max_strain: float | None = None,
         ke_tol: float = 1e-7, name: str = "validation") -> dict[str, Any]:
    """A brick-and-mortar spec (SI units) of the validation cases."""
    return {"name": name,
            "geometry": {"type": "brick_and_mortar", "aspect_ratio": rho, "overlap_ratio": k,
                         "tablet_fraction": phi, "thickness_layers": layers},
            "tablet": {"young_modulus": e_t, "poisson_ratio": NU, "strength": s_t},
            "interface": {"young_modulus": e_i, "poisson_ratio": NU, "strength": s_i},
            "loading": {"directions": list(directions), "max_strain": max_strain},
            "discretization": {"particles": int(n), "seed": int(seed)},
            "solver": {"mode": mode, "kinetic_energy_tolerance": ke_tol, "damping": DAMPING}}


def fracture_spec(rho: float, k: float, phi: float, n: int, seed: int, e_ratio: float, s_ratio: float,
                  strength_over_modulus: float, layers: int, ke_tol: float, e_t: float = E_T,
                  n_init: int | None = None, damping: float | None = None,
                  friction: float | None = None, lateral: str | None = None,
                  contact: dict[str, str] | None = None, predictor: str | None = None,
                  peak_ke_tol: float | None = None) -> dict[str, Any]:
    """A fracture run's spec. predictor 'static' (the default route's loading) takes the Eq 8 tolerance
    schedule, `solver.peak_kinetic_energy_tolerance` = peak_ke_tol (None: the route's default,
    min(config.PEAK_KE_TOLERANCE, ke_tol); ke_tol itself: one tolerance, as the rows made before it)."""
    from engine import config

    s_t = strength_over_modulus * e_t
    out = spec(rho, k, phi, n, seed, e_t=e_t, e_i=e_ratio * e_t, s_t=s_t, s_i=s_ratio * s_t, mode="full",
               layers=layers, directions=("axial",), ke_tol=ke_tol)
    if n_init is not None:
        out["solver"]["init_broken_bonds"] = int(n_init)
    if damping is not None:  # None: the pinned DAMPING of the cached rows
        out["solver"]["damping"] = float(damping)
    if friction is not None:  # None: the spec default μ (the cached rows' spec has no friction key)
        out["friction"] = float(friction)
    # None: ε = 0 across (Sec. 3.2), the boundary of the cached rows; 'auto' is plane-strain free on this cell
    out["loading"]["lateral"] = "fixed" if lateral is None else lateral
    if contact:  # None or {}: the spec's default contact law (the cached rows' spec has no contact key)
        out["contact"] = dict(contact)
    if predictor is not None:  # None: mode full's own, the paper's loading (the cached rows' spec has no key)
        out["solver"]["predictor"] = predictor
        if predictor == "static":  # given explicitly, so that the cache keys say which schedule ran
            out["solver"]["peak_kinetic_energy_tolerance"] = (min(config.PEAK_KE_TOLERANCE, ke_tol)
                                                              if peak_ke_tol is None else float(peak_ke_tol))
    return out


def scaled_n_init(n: int, per_20000: float) -> int:
    """N of Σ_init at the same fraction of the bonds as the paper's 50 at 20,000 particles."""
    return max(5, round(per_20000 * n / 20000))


def convergence_spec(a: argparse.Namespace, n: int, seed: int) -> dict[str, Any]:
    """The (c) E_x convergence RVE (static route); `--convergence-gap-t g` fixes the end gap at g t
    (`geometry.end_gap_width`) instead of one particle diameter, so every n models one geometry."""
    rho, k = getattr(a, "rho_convergence", 20.0), getattr(a, "k_convergence", 0.25)
    s = spec(rho, k, a.phi_convergence, n, seed, layers=getattr(a, "layers_convergence", 4))
    if getattr(a, "convergence_gap_t", None):
        s["geometry"]["end_gap_width"] = float(a.convergence_gap_t)
    return s


def fracture_convergence_spec(a: argparse.Namespace, n: int, seed: int) -> dict[str, Any]:
    """The (c) convergence RVE (ρ = 20, k = 0.25, φ, E_i/E_t = 0.1, Σ_i/Σ_t = 0.1) to failure, axial, 4
    layers, at the current spec default damping (0.7; the older fracture rows pin 0.05)."""
    s = fracture_spec(20.0, 0.25, a.phi_convergence, n, seed, 0.1, 0.1, a.strength_over_modulus, 4, a.ke_tol,
                      predictor=getattr(a, "predictor", None),
                      peak_ke_tol=getattr(a, "peak_ke_tol", None))
    s["solver"]["damping"] = 0.7
    return s


def initiation_spec(a: argparse.Namespace, rho0: float, seed: int, e_ratio: float) -> dict[str, Any]:
    """The (d) ρ = 10 RVE by the sequential-linear route (`solver.mode = "sequential_linear"`):
    elastic-brittle, no time stepping, `--initiation-breaks` events; the strengths' scale drops out
    of Σ_init/Σ_t (a linear network), so the pinned 2e-4 is as good as the paper's."""
    s = fracture_spec(10.0, rho0 / 10.0, 0.87, a.n_initiation, seed, e_ratio, 1.0 / 6.0, 2e-4, a.layers_fracture,
                      1e-6)
    s["solver"]["mode"] = "sequential_linear"
    s["solver"]["max_breaks"] = int(a.initiation_breaks)
    return s


def alumina_spec(a: argparse.Namespace, s_i: float, seed: int = 1) -> dict[str, Any]:
    al = ALUMINA
    som = a.strength_over_modulus  # alumina Σ_t/E_t = 0.013 in the paper; the ratios are kept
    return fracture_spec(al["aspect_ratio"], al["overlap_ratio"], al["tablet_fraction"], a.n_alumina, seed,
                         al["E_i"] / al["E_t"], s_i / al["S_t"], som, a.layers_alumina, a.ke_tol, e_t=al["E_t"],
                         n_init=scaled_n_init(a.n_alumina, a.init_per_20000) if a.init_per_20000 else None,
                         damping=a.damping, friction=a.friction, lateral=a.lateral, contact=a.contact,
                         predictor=a.predictor, peak_ke_tol=a.peak_ke_tol)


def cell_geometry(s: dict[str, Any]) -> tuple[float, float, float]:
    """(ρ, k, φ) of a spec's cell (0 for what its geometry does not have)."""
    g = s["geometry"]
    return g.get("aspect_ratio", 0.0), g.get("overlap_ratio", 0.0), g.get("tablet_fraction", 0.0)


def modulus_contrast(s: dict[str, Any]) -> float:
    """E_i/E_t of a spec (1 without an interface phase)."""
    return s["interface"]["young_modulus"] / s["tablet"]["young_modulus"] if "interface" in s else 1.0


def strength_contrast(s: dict[str, Any]) -> float:
    """Σ_i/Σ_t of a spec (1 without an interface phase)."""
    return s["interface"]["strength"] / s["tablet"]["strength"] if "interface" in s else 1.0
