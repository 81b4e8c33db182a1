"""Validation of the brick-and-mortar RVE against the analytic models and the paper (issue 5).

Runs the comparisons through `engine.run` (the same route as `nacrelab simulate`) and writes
docs/validation.md with its tables and SVG plots (docs/validation_*.svg, hand-written SVG through
`engine.svg_panel.panel`). Every run is cached (JSON, keyed by its full spec) so that the parts
can be run one at a time and the document re-rendered without recomputing:

    .venv/bin/python bench/validation_rve.py --parts routes,soft,elastic      # cheap (static solve)
    .venv/bin/python bench/validation_rve.py --parts fracture,alumina,fig15   # explicit, to failure
    .venv/bin/python bench/validation_rve.py --parts convergence
    .venv/bin/python bench/validation_rve.py --render                         # docs only

Parts:
- `elastic`: E_x vs consistent Eq 24 and E_y vs corrected Eq 27 (ρ = 20, E_i/E_t = 0.1,
  φ ∈ {0.5, 0.75, 0.9}, ρ0 ∈ {1, 2, 5, 10}), `solver.mode = "moduli"` (static solve);
- `soft`: E_i/E_t = 1e-3, ρ = 10, k = 0.5, φ = 0.87 (E_x/E_t ∈ [0.045, 0.065]);
- `bulk`: the calibration check (plane-strain modulus of a bulk sample vs E_t/(1 − ν²));
- `routes`: static solve vs explicit quasi-static run (`mode = "full"`, small max_strain), 1 %;
- `convergence`: static E_x at two resolutions (issue: 10,000 and 40,000 particles, 3 %);
- `fracture`: ρ = 10, φ = 0.87, Σ_i/Σ_t = 1/6, E_i/E_t ∈ {1e-3, 0.1, 1}, several ρ0:
  Σ_init vs consistent Eq 30 (25 %) and Σ_max vs the ≈ 0.4 Σ_t plateau;
- `alumina`: Sec. 5 (ρ = 14, k = 0.25, φ = 0.9, E_t = 400 GPa, E_i = 40 GPa, Σ_t = 5.3 GPa), regime at
  Σ_i = 200 MPa, 1.3 GPa, 4 GPa; `fig15`: the Σ_i study of Fig. 15 (8 values, 50 MPa to 4 GPa).

Strength scaling of the explicit runs (`--strength-over-modulus`, default 2e-4): the bond law is
linear up to the Rankine criterion (Eq 7), which is homogeneous of degree one in the forces, and
friction is Coulomb (μN), so at small strain multiplying every strength by one factor s multiplies
every stress of the curve by s and every strain by s, *as long as the displacements stay small
against a particle*. Σ_init/Σ_t (and the elastic part) do not change; the number of time steps to
failure falls. The runs set Σ_t = (strength_over_modulus) E_t and keep every strength ratio of the
case; results are reported normalised by Σ_t (and dissipated energy by Σ_t²/E_t), as in the paper.
**What the scaling does change: what happens after an interface has cracked.** The cracked
interface then slides. At the paper's strengths (alumina Σ_t/E_t = 0.013) the imposed displacement
over one cell length at the peak, ε_max L, is 1.6 (9,500 particles) to 2.1 (20,000) particle
diameters, enough for particles to ride over one another; at Σ_t/E_t = 2e-4 it is 0.03 diameters,
and the rough crack stays interlocked until a tablet is cut. The regime (and so Fig. 15) is
therefore measured at the paper's own strengths (`--strength-over-modulus 0.01325`); the scaled
rows are kept as a separate group.
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for _p in (ROOT, ROOT / "bench"):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

DOC = ROOT / "docs" / "validation.md"
#: Every run's numbers, committed with the repo so that the document can be re-rendered (and extended
#: part by part) in a later session without recomputing.
CACHE = ROOT / "bench" / "results" / "validation_cache.json"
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


# ---------------------------------------------------------------------------------------------
# runs (cached)


class Cache:
    def __init__(self, path: Path, refresh_regime: bool = False, progress_every_s: float = 0.0) -> None:
        self.path = Path(path)
        self.refresh_regime = refresh_regime  # --refresh-regime: see run_one
        self.progress_every_s = progress_every_s  # --progress-every: see run_one
        self.data: dict[str, Any] = json.loads(self.path.read_text()) if self.path.exists() else {}

    @staticmethod
    def key(s: dict[str, Any]) -> str:
        """The row's key: the hash of its spec in `results_cache.legacy_key_form`."""
        from results_cache import legacy_key_form

        return hashlib.sha256(json.dumps(legacy_key_form(s), sort_keys=True).encode()).hexdigest()[:20]

    def get(self, s: dict[str, Any]) -> dict[str, Any] | None:
        return self.data.get(self.key(s))

    def put(self, s: dict[str, Any], row: dict[str, Any]) -> None:
        self.data[self.key(s)] = row
        self.put_raw()

    def put_raw(self) -> None:
        """Merge into the file (several validation processes may run at once)."""
        from results_cache import merge_into

        self.data = merge_into(self.path, self.data)


SUMMARY_KEYS = ("E_x", "E_y", "E_x_static", "E_y_static", "sigma_init", "sigma_max", "strain_at_max",
                "dissipated_energy", "residual_stress", "regime", "broken_bonds", "particles", "bonds",
                "interface_thickness_diameters", "steps", "wall_time_s", "timings", "bond_coordination",
                "tablets_cut", "sequential_linear")
ANALYTIC_KEYS = ("E_x_barthelat_normalized", "E_x_barthelat_printed_normalized", "E_x_begley_normalized",
                 "E_y_bertoldi_normalized", "E_y_bertoldi_printed_normalized", "E_y_laminate_normalized",
                 "sigma_init_shear_lag_normalized", "sigma_init_shear_lag_printed_normalized",
                 "sigma_init_uniform_normalized", "rho0", "rho0_critical", "beta")


class _ProgressLog:
    """`--progress-every S`: log the engine's progress (step, strain, stress, broken bonds) every S
    seconds of a run. Long runs (soft interfaces, 80,000 particles) need it."""

    def __init__(self, log: Callable[[str], None], every_s: float) -> None:
        self.log, self.every_s, self.last = log, every_s, time.perf_counter()

    def __call__(self, p: dict[str, Any]) -> None:
        now = time.perf_counter()
        if now - self.last >= self.every_s:
            self.last = now
            self.log(f"    {p.get('direction', '')}: step {p.get('step')}, strain {p.get('strain', 0.0):.4g}, "
                     f"stress {p.get('stress', 0.0):.4g} Pa, broken {p.get('broken_bonds')}")


def run_one(s: dict[str, Any], cache: Cache | None = None, log: Callable[[str], None] = print) -> dict[str, Any]:
    """engine.run(s) reduced to the numbers the validation needs (cached by spec)."""
    if cache is not None and (hit := cache.get(s)) is not None:
        # --refresh-regime: rerun the fracture rows cached before the tablet-cut regime rule
        if not (cache.refresh_regime and hit.get("regime") is not None and "tablets_cut" not in hit):
            return hit
    import engine

    t0 = time.perf_counter()
    every = cache.progress_every_s if cache is not None else 0.0
    res = engine.run(copy.deepcopy(s), progress=_ProgressLog(log, every) if every > 0 else None)
    sm = res.summary
    row = {k: sm.get(k) for k in SUMMARY_KEYS}
    row["analytic"] = {k: sm["analytic"].get(k) for k in ANALYTIC_KEYS}
    row["tablet_calibration"] = {k: sm["calibration"]["tablet"].get(k) for k in ("alpha", "E_over_sigma_n",
                                                                                 "table_n")}
    row["spec"] = s
    row["reason"] = {d: v.get("end_reason") for d, v in sm.get("directions", {}).items()}
    row["tablet_span_share"] = {d: v.get("tablet_span_share") for d, v in sm.get("directions", {}).items()}
    for key in ("friction_work", "lateral_stress_at_max", "lateral_stress_max"):  # issue 20's per-direction numbers
        row[key] = {d: v.get(key) for d, v in sm.get("directions", {}).items()}
    row["wall_s"] = time.perf_counter() - t0
    if cache is not None:
        cache.put(s, row)
    g = s["geometry"]
    log(f"  ran {g['type']} rho={g.get('aspect_ratio', 0):g} k={g.get('overlap_ratio', 0):g} "
        f"phi={g.get('tablet_fraction', 1):g} Ei/Et={_ei(s):g} Si/St={_si(s):.4g} "
        f"n={s['discretization']['particles']} seed={s['discretization']['seed']} "
        f"mode={s['solver']['mode']}: {row['wall_s']:.1f} s")
    return row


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


# ---------------------------------------------------------------------------------------------
# parts


def part_elastic(a: argparse.Namespace, cache: Cache, log: Callable[[str], None]) -> None:
    for phi in ELASTIC_PHI:
        n = a.n_elastic_phi09 if phi >= 0.9 else a.n_elastic
        seeds = a.seeds_phi09 if phi >= 0.9 else a.seeds
        for rho0 in ELASTIC_RHO0:
            for seed in range(1, seeds + 1):
                run_one(spec(20.0, rho0 / 20.0, phi, n, seed), cache, log)


def part_soft(a: argparse.Namespace, cache: Cache, log: Callable[[str], None]) -> None:
    """The soft-interface cell (E_i/E_t = 1e-3, ρ = 10, k = 0.5, φ = 0.87), static route; `--soft-gap-t g`
    fixes the end gap at g t (`geometry.end_gap_width`), so that refining n keeps one geometry."""
    for seed in range(a.first_seed, a.seeds + 1):
        s = spec(10.0, 0.5, 0.87, a.n_soft, seed, e_i=1e-3 * E_T, s_i=1e7)
        if a.soft_gap_t:
            s["geometry"]["end_gap_width"] = float(a.soft_gap_t)
        run_one(s, cache, log)


def bulk_check(a: argparse.Namespace, cache: Cache | None, log: Callable[[str], None]) -> dict[str, Any]:
    s = {"name": "bulk check", "geometry": {"type": "bulk", "box_aspect": [10.0, 1.0, 1.0]},
         "tablet": {"young_modulus": E_T, "poisson_ratio": NU, "strength": 1e9},
         "loading": {"directions": ["axial", "transverse"]},
         "discretization": {"particles": a.n_bulk, "seed": 101}, "solver": {"mode": "moduli"}}
    return run_one(s, cache, log)


def part_routes(a: argparse.Namespace, cache: Cache, log: Callable[[str], None]) -> None:
    run_one(spec(20.0, 0.25, 0.5, a.n_routes, 1, mode="moduli", max_strain=a.routes_strain), cache, log)
    for tol in a.routes_ke_tol:
        run_one(spec(20.0, 0.25, 0.5, a.n_routes, 1, mode="full", max_strain=a.routes_strain, ke_tol=tol), cache,
                log)


def convergence_spec(a: argparse.Namespace, n: int, seed: int) -> dict[str, Any]:
    """The (c) E_x convergence RVE (static route); `--convergence-gap-t g` fixes the end gap at g t
    (`geometry.end_gap_width`) instead of one particle diameter, so every n models one geometry."""
    rho, k = getattr(a, "rho_convergence", 20.0), getattr(a, "k_convergence", 0.25)
    s = spec(rho, k, a.phi_convergence, n, seed, layers=getattr(a, "layers_convergence", 4))
    if getattr(a, "convergence_gap_t", None):
        s["geometry"]["end_gap_width"] = float(a.convergence_gap_t)
    return s


def part_convergence(a: argparse.Namespace, cache: Cache, log: Callable[[str], None]) -> None:
    for n in a.n_convergence:
        for seed in range(a.first_seed, a.seeds_convergence + 1):
            run_one(convergence_spec(a, n, seed), cache, log)


def fracture_convergence_spec(a: argparse.Namespace, n: int, seed: int) -> dict[str, Any]:
    """The (c) convergence RVE (ρ = 20, k = 0.25, φ, E_i/E_t = 0.1, Σ_i/Σ_t = 0.1) to failure, axial, 4
    layers, at the current spec default damping (0.7; the older fracture rows pin 0.05)."""
    s = fracture_spec(20.0, 0.25, a.phi_convergence, n, seed, 0.1, 0.1, a.strength_over_modulus, 4, a.ke_tol,
                      predictor=getattr(a, "predictor", None),
                      peak_ke_tol=getattr(a, "peak_ke_tol", None))
    s["solver"]["damping"] = 0.7
    return s


def part_fracture_convergence(a: argparse.Namespace, cache: Cache, log: Callable[[str], None]) -> None:
    for seed in range(a.first_seed, a.seeds_convergence + 1):
        for n in a.n_convergence:
            run_one(fracture_convergence_spec(a, n, seed), cache, log)


def part_fracture(a: argparse.Namespace, cache: Cache, log: Callable[[str], None]) -> None:
    for e_ratio in a.fracture_ei:
        for rho0, seed in [(r0, sd) for sd in range(a.first_seed, a.seeds_fracture + 1) for r0 in a.fracture_rho0]:
            s = fracture_spec(10.0, rho0 / 10.0, 0.87, a.n_fracture, seed, e_ratio, 1.0 / 6.0,
                              a.strength_over_modulus, a.layers_fracture, a.ke_tol,
                              n_init=scaled_n_init(a.n_fracture, a.init_per_20000) if a.init_per_20000 else None,
                              damping=a.damping, predictor=a.predictor,
                              peak_ke_tol=a.peak_ke_tol)
            if a.max_steps:
                s["solver"]["max_steps"] = a.max_steps
            run_one(s, cache, log)


def initiation_spec(a: argparse.Namespace, rho0: float, seed: int, e_ratio: float) -> dict[str, Any]:
    """The (d) ρ = 10 RVE by the sequential-linear route (`solver.mode = "sequential_linear"`):
    elastic-brittle, no time stepping, `--initiation-breaks` events; the strengths' scale drops out
    of Σ_init/Σ_t (a linear network), so the pinned 2e-4 is as good as the paper's."""
    s = fracture_spec(10.0, rho0 / 10.0, 0.87, a.n_initiation, seed, e_ratio, 1.0 / 6.0, 2e-4, a.layers_fracture,
                      1e-6)
    s["solver"]["mode"] = "sequential_linear"
    s["solver"]["max_breaks"] = int(a.initiation_breaks)
    return s


def part_initiation(a: argparse.Namespace, cache: Cache, log: Callable[[str], None]) -> None:
    for seed in range(a.first_seed, a.seeds_fracture + 1):
        for e_ratio in a.initiation_ei:
            for rho0 in a.initiation_rho0:
                run_one(initiation_spec(a, rho0, seed, e_ratio), cache, log)


def alumina_spec(a: argparse.Namespace, s_i: float, seed: int = 1) -> dict[str, Any]:
    al = ALUMINA
    som = a.strength_over_modulus  # alumina Σ_t/E_t = 0.013 in the paper; the ratios are kept
    return fracture_spec(al["aspect_ratio"], al["overlap_ratio"], al["tablet_fraction"], a.n_alumina, seed,
                         al["E_i"] / al["E_t"], s_i / al["S_t"], som, a.layers_alumina, a.ke_tol, e_t=al["E_t"],
                         n_init=scaled_n_init(a.n_alumina, a.init_per_20000) if a.init_per_20000 else None,
                         damping=a.damping, friction=a.friction, lateral=a.lateral, contact=a.contact,
                         predictor=a.predictor, peak_ke_tol=a.peak_ke_tol)


def part_alumina(a: argparse.Namespace, cache: Cache, log: Callable[[str], None]) -> None:
    for seed in range(a.first_seed, a.seeds_fracture + 1):
        for s_i in a.alumina_si:
            run_one(alumina_spec(a, s_i, seed), cache, log)


def part_fig15(a: argparse.Namespace, cache: Cache, log: Callable[[str], None]) -> None:
    for s_i, seed in [(v, sd) for sd in range(a.first_seed, a.seeds_fracture + 1) for v in FIG15_SI]:
        s = alumina_spec(a, s_i, seed)
        if cache.get(s) is None and a.fig15_max_strain:
            # regime 1 keeps a residual (friction) stress, so "failure complete" may never come: cap the
            # strain (the runs already cached ended by failure, below the cap)
            s["loading"]["max_strain"] = a.fig15_max_strain
        run_one(s, cache, log)


PARTS = {"initiation": part_initiation, "routes": part_routes, "soft": part_soft, "elastic": part_elastic,
         "fracture": part_fracture,
         "alumina": part_alumina, "convergence": part_convergence, "fig15": part_fig15,
         "fracture_convergence": part_fracture_convergence,
         "bulk": lambda a, c, log: bulk_check(a, c, log)}


# ---------------------------------------------------------------------------------------------
# the document


def _rel(a: float | None, b: float | None) -> float | None:
    if a is None or b is None or not b:
        return None
    return a / b - 1.0


def _pct(v: float | None) -> str:
    return "n/a" if v is None else f"{100 * v:+.1f} %"


def _ok(v: bool | None) -> str:
    return "n/a" if v is None else ("yes" if v else "**no**")


def _rows_for(cache: Cache, pred: Callable[[dict[str, Any]], bool]) -> list[dict[str, Any]]:
    return [r for r in cache.data.values() if r["spec"]["geometry"]["type"] != "fe" and pred(r["spec"])]


def _geo(s: dict[str, Any]) -> tuple[float, float, float]:
    g = s["geometry"]
    return g.get("aspect_ratio", 0.0), g.get("overlap_ratio", 0.0), g.get("tablet_fraction", 0.0)


def _ei(s: dict[str, Any]) -> float:
    return s["interface"]["young_modulus"] / s["tablet"]["young_modulus"] if "interface" in s else 1.0


def _si(s: dict[str, Any]) -> float:
    return s["interface"]["strength"] / s["tablet"]["strength"] if "interface" in s else 1.0


def _sd(v: np.ndarray) -> str:
    return f" ± {v.std(ddof=1):.4f}" if len(v) > 1 else ""


def fe_reference(cache: Cache, rho: float, k: float, phi: float, e_ratio: float, n: int, layers: int,
                 elements_per_t: int = 24, gap_t: float | None = None) -> float:
    """E_x/E_t of the continuum cell (`engine.continuum`, plane strain, ν = NU) with the DEM's end gap
    (one mean particle diameter, in tablet thicknesses from `engine.rve.rve_sizing` at this n, or
    `gap_t` t when the geometry fixes it): the elastic solution the DEM converges to, independent of
    the shear-lag assumptions. Cached."""
    from engine.continuum import cell_moduli
    from engine.rve import rve_sizing

    key = f"fe:{rho:g}:{k:g}:{phi:g}:{e_ratio:g}:{n}:{layers}:{elements_per_t}"
    if gap_t is not None:
        key = f"fe:{rho:g}:{k:g}:{phi:g}:{e_ratio:g}:gap_t={gap_t:g}:{elements_per_t}"
    if key not in cache.data:
        gap = 1.0 / rve_sizing(rho, phi, layers, n, overlap_ratio=k).tablet_thickness_d if gap_t is None else gap_t
        m = cell_moduli(rho, k, phi, 1.0, NU, e_ratio, NU, gap_width=gap, elements_per_t=elements_per_t)
        cache.data[key] = {"spec": {"geometry": {"type": "fe"}}, "E_x": m.E_x, "E_y": m.E_y, "gap_t": gap,
                           "elements": m.elements}
        cache.put_raw()
    return float(cache.data[key]["E_x"])


def _default_cell(s: dict[str, Any]) -> bool:
    """4 particle layers in z and the default one-diameter end gap: the cells of the elastic table
    (the convergence study's other layer counts and fixed gaps are its own tables)."""
    return s["geometry"].get("thickness_layers", 4) == 4 and s["geometry"].get("end_gap_width") is None


def elastic_table(cache: Cache) -> tuple[str, list[dict[str, Any]]]:
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in _rows_for(cache, lambda s: s["geometry"]["type"] == "brick_and_mortar" and s["solver"]["mode"] ==
                       "moduli" and s["geometry"]["aspect_ratio"] == 20.0 and abs(_ei(s) - 0.1) < 1e-12
                       and s["loading"]["max_strain"] is None and _default_cell(s)):
        rho, k, phi = _geo(r["spec"])
        if phi not in ELASTIC_PHI or not any(abs(k * rho - x) < 1e-9 for x in ELASTIC_RHO0):
            continue
        groups.setdefault((phi, k * rho, r["spec"]["discretization"]["particles"]), []).append(r)
    lines = ["| φ | ρ0 | n | seeds | t_i [d] | E_x/E_t DEM | Eq 24 cons. | Eq 24 printed | err | ≤ 15 % | "
             "E_x/E_t FE | DEM vs FE | Eq 24 vs FE | "
             "E_y/E_t DEM | Eq 27 corr. | Eq 27 printed | err | ≤ 10 % |", "|" + "---|" * 18]
    out = []
    for (phi, rho0, n), rs in sorted(groups.items()):
        et = rs[0]["spec"]["tablet"]["young_modulus"]
        ex = np.array([r["E_x"] for r in rs]) / et
        ey = np.array([r["E_y"] for r in rs]) / et
        an = rs[0]["analytic"]
        ex_a, ey_a = an["E_x_barthelat_normalized"], an["E_y_bertoldi_normalized"]
        ex_e, ey_e = _rel(ex.mean(), ex_a), _rel(ey.mean(), ey_a)
        fe = fe_reference(cache, 20.0, rho0 / 20.0, phi, 0.1, n, rs[0]["spec"]["geometry"]["thickness_layers"])
        lines.append(f"| {phi:g} | {rho0:g} | {n} | {len(rs)} | {rs[0]['interface_thickness_diameters']:.2f} | "
                     f"{ex.mean():.4f}{_sd(ex)} | {ex_a:.4f} | {an['E_x_barthelat_printed_normalized']:.4f} | "
                     f"{_pct(ex_e)} | {_ok(abs(ex_e) <= TOL_EX)} | {fe:.4f} | {_pct(_rel(ex.mean(), fe))} | "
                     f"{_pct(_rel(ex_a, fe))} | {ey.mean():.4f}{_sd(ey)} | {ey_a:.4f} | "
                     f"{an['E_y_bertoldi_printed_normalized']:.4f} | {_pct(ey_e)} | {_ok(abs(ey_e) <= TOL_EY)} |")
        out.append({"phi": phi, "rho0": rho0, "n": n, "seeds": len(rs), "Ex": float(ex.mean()),
                    "Ex_sd": float(ex.std(ddof=1)) if len(ex) > 1 else 0.0, "Ey": float(ey.mean()),
                    "Ey_sd": float(ey.std(ddof=1)) if len(ey) > 1 else 0.0, "Ex_a": ex_a, "Ey_a": ey_a,
                    "Ex_err": ex_e, "Ey_err": ey_e, "Ex_fe": fe})
    return "\n".join(lines) + "\n", out


def elastic_svg(rows: list[dict[str, Any]]) -> str:
    from engine import analytic as an
    from engine.svg_panel import panel

    cols = {0.5: "#1f77b4", 0.75: "#2ca02c", 0.9: "#d62728"}
    best: dict[tuple[float, float], dict[str, Any]] = {}
    for r in rows:  # the largest resolution of each (φ, ρ0)
        key = (r["phi"], r["rho0"])
        if key not in best or r["n"] > best[key]["n"]:
            best[key] = r
    rows = list(best.values())
    sx: list[dict[str, Any]] = []
    sy: list[dict[str, Any]] = []
    r0 = list(np.linspace(0.3, 10.0, 60))
    for phi, col in cols.items():
        beta = an.beta_shear_lag(20.0, phi, 1.0, 0.1, NU)
        sx.append({"kind": "line", "x": r0, "y": [an.barthelat_ratio(beta, x / 20.0, phi) for x in r0],
                   "color": col, "label": f"Eq 24 consistent, φ = {phi:g}"})
        pts = [r for r in rows if r["phi"] == phi]
        if pts:
            sx.append({"x": [r["rho0"] for r in pts], "y": [r["Ex"] for r in pts],
                       "err": [r["Ex_sd"] for r in pts], "color": col,
                       "label": f"DEM, φ = {phi:g} (n = {max(r['n'] for r in pts)})"})
    ph = list(np.linspace(0.3, 0.97, 60))
    sy.append({"kind": "line", "x": ph, "y": [an.bertoldi_ratio(p, 1.0, 0.1, NU) for p in ph], "color": "#1f77b4",
               "label": "Eq 27 corrected (= laminate)"})
    sy.append({"kind": "line", "x": ph, "y": [an.bertoldi_ratio_printed(p, 1.0, 0.1, NU) for p in ph],
               "color": "#888", "dash": True, "label": "Eq 27 as printed"})
    sy.append({"x": [r["phi"] for r in rows], "y": [r["Ey"] for r in rows], "err": [r["Ey_sd"] for r in rows],
               "color": "#d62728", "label": "DEM (all ρ0; largest n)"})
    ymax = max([1.0] + [r["Ex"] * 1.1 for r in rows])
    pa = panel(70, 40, 420, 300, (0.0, 10.0), (0.0, ymax), "(a) E_x/E_t, ρ = 20, E_i/E_t = 0.1", "ρ0 = kρ",
                "E_x/E_t", sx)
    pb = panel(590, 40, 420, 300, (0.3, 0.97), (0.0, 0.6), "(b) E_y/E_t, ρ = 20, E_i/E_t = 0.1", "φ",
                "E_y/E_t", sy)
    return ('<svg xmlns="http://www.w3.org/2000/svg" width="1060" height="390" font-family="sans-serif">\n'
            '<rect width="1060" height="390" fill="white"/>\n' + pa + "\n" + pb + "\n</svg>\n")


def soft_table(cache: Cache) -> str:
    rs = _rows_for(cache, lambda s: s["geometry"]["type"] == "brick_and_mortar" and abs(_ei(s) - 1e-3) < 1e-15
                   and s["solver"]["mode"] == "moduli")
    if not rs:
        return "_not run_\n"
    lines = ["| end gap | n | seeds | t_i [d] | E_x/E_t DEM (per seed) | mean | Eq 24 cons. | FE continuum | "
             "DEM vs FE | in [0.045, 0.065] |", "|---|---|---|---|---|---|---|---|---|---|"]

    def gap_of(r: dict[str, Any]) -> float | None:
        return r["spec"]["geometry"].get("end_gap_width")

    for gap, n in sorted({(gap_of(r), r["spec"]["discretization"]["particles"]) for r in rs},
                         key=lambda gn: (gn[0] is not None, gn[0] or 0.0, gn[1])):
        g = sorted([r for r in rs if r["spec"]["discretization"]["particles"] == n and gap_of(r) == gap],
                   key=lambda r: r["spec"]["discretization"]["seed"])
        ex = np.array([r["E_x"] / r["spec"]["tablet"]["young_modulus"] for r in g])
        inside = SOFT_BAND[0] <= ex.mean() <= SOFT_BAND[1]
        fe = fe_reference(cache, 10.0, 0.5, 0.87, 1e-3, n, g[0]["spec"]["geometry"]["thickness_layers"], gap_t=gap)
        label = "1 d" if gap is None else f"{gap:g} t"
        lines.append(f"| {label} | {g[0]['particles']} | {len(g)} | {g[0]['interface_thickness_diameters']:.2f} | "
                     f"{', '.join(f'{v:.4f}' for v in ex)} | {ex.mean():.4f} | "
                     f"{g[0]['analytic']['E_x_barthelat_normalized']:.4f} | {fe:.4f} | {_pct(_rel(ex.mean(), fe))} | "
                     f"{_ok(inside)} |")
    return "\n".join(lines) + "\n"


def routes_table(cache: Cache) -> str:
    rs = _rows_for(cache, lambda s: s["geometry"]["type"] == "brick_and_mortar" and
                   s["loading"]["max_strain"] is not None and s["solver"]["mode"] in ("moduli", "full")
                   and len(s["loading"]["directions"]) == 2)
    st = [r for r in rs if r["spec"]["solver"]["mode"] == "moduli"]
    ex = sorted([r for r in rs if r["spec"]["solver"]["mode"] == "full"],
                key=lambda r: -r["spec"]["solver"]["kinetic_energy_tolerance"])
    if not st or not ex:
        return "_not run_\n"
    a = st[0]
    et = a["spec"]["tablet"]["young_modulus"]
    lines = ["| route | n | E_x/E_t | E_y/E_t | E_x vs static | E_y vs static | within 1 % | steps | wall [s] |",
             "|---|---|---|---|---|---|---|---|---|",
             f"| static solve (`mode = \"moduli\"`) | {a['particles']} | {a['E_x'] / et:.5f} | "
             f"{a['E_y'] / et:.5f} | | | | 0 | {a['wall_s']:.1f} |"]
    for b in ex:
        ox, oy = _rel(b["E_x"], a["E_x"]), _rel(b["E_y"], a["E_y"])
        lines.append(f"| explicit (`mode = \"full\"`, max_strain {b['spec']['loading']['max_strain']:g}, KE tolerance "
                     f"{b['spec']['solver']['kinetic_energy_tolerance']:g}) | {b['particles']} | {b['E_x'] / et:.5f} | "
                     f"{b['E_y'] / et:.5f} | {_pct(ox)} | {_pct(oy)} | "
                     f"{_ok(abs(ox) <= TOL_ROUTES and abs(oy) <= TOL_ROUTES)} | {b['steps']} | {b['wall_s']:.1f} |")
    return "\n".join(lines) + "\n"


def convergence_table(cache: Cache, phi: float, rho: float = 20.0, k: float = 0.25) -> str:
    """One table per (particle layers in z, end-gap rule): one particle diameter (the default; the
    geometry changes with n) and each fixed `geometry.end_gap_width` run (one geometry at every n).
    Fewer layers through the pseudo-2D cell put the same particle count into the plane, so the
    interface is resolved by more diameters at each n."""
    rs = _rows_for(cache, lambda s: s["geometry"]["type"] == "brick_and_mortar" and s["solver"]["mode"] == "moduli"
                   and _geo(s) == (rho, k, phi) and abs(_ei(s) - 0.1) < 1e-12 and s["loading"]["max_strain"]
                   is None)
    out = []
    keys = {(r["spec"]["geometry"].get("thickness_layers", 4), r["spec"]["geometry"].get("end_gap_width"))
            for r in rs}
    for layers, gap in sorted(keys, key=lambda lg: (lg[0] != 4, lg[0], lg[1] is not None, lg[1] or 0.0)):
        table = _convergence_group(cache, [r for r in rs if r["spec"]["geometry"].get("end_gap_width") == gap
                                           and r["spec"]["geometry"].get("thickness_layers", 4) == layers],
                                   phi, gap, layers, rho, k)
        if table:
            label = ("end gap one particle diameter (the default)" if gap is None else
                     f"end gap fixed at {gap:g} t (`geometry.end_gap_width`)")
            out.append(f"{layers} particle layers in z, {label}:\n\n{table}")
    return "\n".join(out) if out else "_not run_\n"


def _convergence_group(cache: Cache, rs: list[dict[str, Any]], phi: float, gap: float | None,
                       layers: int = 4, rho: float = 20.0, k: float = 0.25) -> str:
    groups: dict[int, list[dict[str, Any]]] = {}
    for r in rs:
        groups.setdefault(r["spec"]["discretization"]["particles"], []).append(r)
    if len(groups) < 2:
        return ""
    et = rs[0]["spec"]["tablet"]["young_modulus"]
    n_ref = max(groups)
    ref = float(np.mean([r["E_x"] for r in groups[n_ref]]))
    # FE continuum of the same cell at each n: with a one-diameter end gap the continuum itself changes
    # with n, and its change is the part of the DEM's that is geometry, not discretization
    fe = {n: fe_reference(cache, rho, k, phi, 0.1, n, layers, gap_t=gap) for n in groups}
    lines = ["| n | seeds | t_i [d] | E_x/E_t (mean ± std) | E_y/E_t | E_x vs largest n | within 3 % | "
             "FE continuum (same gap) | FE vs largest n | DEM vs FE | wall [s] |", "|" + "---|" * 11]
    for n in sorted(groups):
        g = groups[n]
        ex = np.array([r["E_x"] for r in g]) / et
        ey = np.array([r["E_y"] for r in g]) / et
        d = _rel(float(ex.mean()) * et, ref)
        lines.append(f"| {g[0]['particles']} | {len(g)} | {g[0]['interface_thickness_diameters']:.2f} | "
                     f"{ex.mean():.4f}{_sd(ex)} | {ey.mean():.4f} | {_pct(d)} | "
                     f"{_ok(abs(d) <= TOL_CONV) if n != n_ref else ''} | {fe[n]:.4f} | "
                     f"{_pct(_rel(fe[n], fe[n_ref]))} | {_pct(_rel(float(ex.mean()), fe[n]))} | "
                     f"{np.mean([r['wall_s'] for r in g]):.0f} |")
    return "\n".join(lines) + "\n"


def fracture_convergence_table(rows: list[dict[str, Any]], phi: float) -> str:
    """One table per (Σ_t/E_t, KE tolerance) group: different strength scalings are different experiments."""
    rs = [r for r in rows if _convergence_cell(r, phi) and not _predicted(r)]  # the predictor's: `predictor_table`
    out = []
    for som, ke in sorted({(r["som"], r["ke"]) for r in rs}, key=lambda g: (-g[0], g[1])):
        table = _fracture_convergence_group([r for r in rs if (r["som"], r["ke"]) == (som, ke)])
        if table:
            out.append(f"Σ_t/E_t = {som:.4g}, KE tolerance {ke:g}:\n\n{table}")
    return "\n".join(out) if out else "_not run_\n"


def _fracture_convergence_group(rs: list[dict[str, Any]]) -> str:
    groups: dict[int, list[dict[str, Any]]] = {}
    for r in rs:
        groups.setdefault(r["n_req"], []).append(r)
    if len(groups) < 2:
        return ""
    n_ref = max(groups)
    ref = float(np.mean([r["max"] for r in groups[n_ref]]))
    lines = ["| n | seeds | t_i [d] | Σ_max/Σ_t (mean ± std) | Σ_max vs largest n | within 7 % | Σ_init/Σ_t | "
             "W/(Σ_t²/E_t) | regimes | end | wall [s] |", "|" + "---|" * 11]
    for n in sorted(groups):
        g = sorted(groups[n], key=lambda r: r["seed"])
        mx = np.array([r["max"] for r in g])
        ini = np.array([r["init"] for r in g if r["init"] is not None])
        w = np.array([r["W"] for r in g])
        d = _rel(float(mx.mean()), ref)
        lines.append(f"| {g[0]['n']} | {len(g)} | {g[0]['ti']:.2f} | {mx.mean():.3f}{_sd(mx)} | {_pct(d)} | "
                     f"{_ok(abs(d) <= 0.07) if n != n_ref else ''} | "
                     f"{(f'{ini.mean():.3f}' + _sd(ini)) if len(ini) else 'n/a'} | {w.mean():.3g}{_sd(w)} | "
                     f"{', '.join(str(r['regime']) for r in g)} | {', '.join(r['reason'] for r in g)} | "
                     f"{np.mean([r['wall'] for r in g]):.0f} |")
    return "\n".join(lines) + "\n"


#: the contact-column label of a row run with the static predictor
PREDICTOR_TAG = "static predictor"
#: ... and of one run with the Eq 8 tolerance schedule (its near-peak tolerance follows)
SCHEDULE_TAG = "schedule"


def _peak_tol(s: dict[str, Any]) -> float | None:
    """The near-peak Eq 8 tolerance of a row's spec where it ran a schedule (None: one tolerance)."""
    p = s["solver"].get("peak_kinetic_energy_tolerance")
    return None if p is None or p == s["solver"]["kinetic_energy_tolerance"] else float(p)


def fracture_rows(cache: Cache) -> list[dict[str, Any]]:
    out = []
    for r in _rows_for(cache, lambda s: s["solver"]["mode"] == "full" and s["loading"]["directions"] == ["axial"]
                       and s["geometry"]["type"] == "brick_and_mortar"):
        s = r["spec"]
        rho, k, phi = _geo(s)
        st, et = s["tablet"]["strength"], s["tablet"]["young_modulus"]
        out.append({"rho": rho, "k": k, "phi": phi, "rho0": rho * k, "Ei": _ei(s), "Si": _si(s),
                    "n": r["particles"], "ti": r["interface_thickness_diameters"],
                    "init": None if r["sigma_init"] is None else r["sigma_init"] / st,
                    "max": r["sigma_max"] / st, "init_a": r["analytic"]["sigma_init_shear_lag_normalized"],
                    "init_u": r["analytic"]["sigma_init_uniform_normalized"], "regime": r["regime"],
                    "W": r["dissipated_energy"] / (st * st / et), "broken": r["broken_bonds"],
                    "steps": r["steps"], "wall": r["wall_s"], "Si_abs_paper": _si(s) * ALUMINA["S_t"],
                    "som": st / et, "ke": s["solver"]["kinetic_energy_tolerance"],
                    "layers": s["geometry"].get("thickness_layers", 4),
                    "damp": s["solver"].get("damping", DAMPING),
                    "N": s["solver"].get("init_broken_bonds", 50), "cap": s["loading"]["max_strain"],
                    "seed": s["discretization"]["seed"], "reason": (r.get("reason") or {}).get("axial") or "n/a",
                    "n_req": s["discretization"]["particles"],
                    "span": (r.get("tablet_span_share") or {}).get("axial"),
                    "mu": s.get("friction", DEFAULT_FRICTION),
                    # no lateral key: a row from before 'auto' meant plane-strain free, when it meant ε = 0
                    "lateral": s["loading"].get("lateral", "fixed"),
                    # the conditions beyond boundary and μ: the contact law where not the default, and the
                    # static predictor (engine/predictor.py) where the row ran with it
                    "contact": ", ".join([f"{k} {v}" for k, v in sorted((s.get("contact") or {}).items())]
                                         + ([PREDICTOR_TAG] if s["solver"].get("predictor") == "static" else [])
                                         + ([f"{SCHEDULE_TAG} {_peak_tol(s):g}"] if _peak_tol(s) else [])),
                    "fw": (r.get("friction_work") or {}).get("axial"),
                    "lat_at_max": (r.get("lateral_stress_at_max") or {}).get("axial")})
    return out


def _cond(r: dict[str, Any]) -> str:
    """The μ column: friction, the lateral boundary when it is not the Sec. 3.2 one (ε = 0 across) and
    the contact law where it is not the default."""
    extra = [] if _boundary(r) == "fixed" else [f"lateral {_boundary(r)}"]
    extra += [r["contact"]] if r.get("contact") else []
    return f"{r['mu']:g}" + (f" ({'; '.join(extra)})" if extra else "")


def _span(r: dict[str, Any]) -> str:
    """Span share per tablet row at the end of the run (1 whole, 0 cut through); '–' for rows run before
    the tablet-cut rule (their regime is the older count rule's)."""
    return "–" if not r.get("span") else "/".join(f"{v:.2f}" for v in r["span"])


def _boundary(r: dict[str, Any]) -> str:
    """A row's lateral boundary: 'fixed' (ε = 0 across, Sec. 3.2), 'free' (plane strain, Σ_yy = 0 and
    ε_zz = 0; the spec's 'auto' on these cells) or 'free_3d' (both lateral stresses zero)."""
    return "free" if r["lateral"] == "auto" else r["lateral"]


def fig15_set(rows: list[dict[str, Any]], lateral: str = "fixed"
              ) -> tuple[list[dict[str, Any]], tuple[float, float, int]]:
    """The alumina rows of the Fig. 15 study that the plot shows: the (Σ_t/E_t, damping, n) group with the
    most runs (the groups are different experiments and are not mixed in one curve), under one lateral
    boundary (`_boundary`)."""
    al = [r for r in rows if r["rho"] == 14.0 and r["phi"] == 0.9 and _boundary(r) == lateral]
    if not al:
        return [], (0.0, 0.0, 0)
    groups: dict[tuple[float, float, int], list[dict[str, Any]]] = {}
    for r in al:
        groups.setdefault((r["som"], r["damp"], r["n_req"], _cond(r)), []).append(r)
    best = max(groups, key=lambda g: (len(groups[g]), g[2], g[0]))  # ties: the finer n, the paper's strengths
    return groups[best], best[:3]


def fig15_summary(rows: list[dict[str, Any]], values: tuple[float, ...]) -> str:
    """Mean ± std over seeds per Σ_i of the Fig. 15 study, with the regime of each seed."""
    lines = ["| Σ_i (paper units) | Σ_i/Σ_t | Σ_t/E_t | damping | μ | n | seeds | Σ_max/Σ_t (mean ± std) | "
             "W/(Σ_t²/E_t) (mean ± std) | regimes (per seed) |", "|" + "---|" * 10]
    got = False
    for v in values:
        g_all = [r for r in rows if r["rho"] == 14.0 and r["phi"] == 0.9 and abs(r["Si_abs_paper"] - v) / v < 1e-6]
        # one line per strength scaling, damping and resolution: they are different experiments
        for som, damp, n, mu in sorted({(r["som"], r["damp"], r["n_req"], _cond(r)) for r in g_all}):
            g = sorted([r for r in g_all if (r["som"], r["damp"], r["n_req"], _cond(r)) == (som, damp, n, mu)],
                       key=lambda r: r["seed"])
            got = True
            mx = np.array([r["max"] for r in g])
            w = np.array([r["W"] for r in g])
            lines.append(f"| {v / 1e6:.0f} MPa | {g[0]['Si']:.4f} | {som:.3g} | {damp:g} | {mu} | {n} | {len(g)} | "
                         f"{mx.mean():.3f}{_sd(mx)} | {w.mean():.3g}{_sd(w)} | "
                         f"{', '.join(str(r['regime']) for r in g)} |")
    return ("\n".join(lines) + "\n") if got else "_not run_\n"


def fig15_optimum(rows: list[dict[str, Any]], values: tuple[float, ...]) -> str:
    """Per Fig. 15 group (Σ_t/E_t, damping, n, μ and lateral boundary) with at least 5 Σ_i: where the
    regime changes from 1 (crack in the interfaces, tablets whole) to 2 (a tablet cut), by the majority
    regime of the seeds, and the strength and W there against the group's largest mean values. The
    paper puts its optimum at that threshold ("strength close to its maximum value and the crack still
    propagates mainly within the interface", Sec. 5), near Σ_i ≈ 0.1 Σ_t."""
    al = [r for r in rows if r["rho"] == 14.0 and r["phi"] == 0.9 and any(
        abs(r["Si_abs_paper"] - v) / v < 1e-6 for v in values)]
    lines = ["| Σ_t/E_t | damping | μ | n | Σ_i (seeds) | majority regimes, in Σ_i order | last regime 1 | "
             "first regime 2 | Σ_max there / largest mean Σ_max | W there / largest mean W | "
             "Σ_i of the largest mean W |",
             "|" + "---|" * 11]
    got = False
    for key in sorted({(r["som"], r["damp"], r["n_req"], _cond(r)) for r in al}):
        g = [r for r in al if (r["som"], r["damp"], r["n_req"], _cond(r)) == key]
        sig = sorted({r["Si_abs_paper"] for r in g})
        if len(sig) < 5:
            continue
        got = True
        per = []
        for v in sig:
            gv = [r for r in g if r["Si_abs_paper"] == v]
            regs = [r["regime"] for r in gv]
            top = sorted({x for x in regs if regs.count(x) == max(map(regs.count, regs))})
            major = top[0] if len(top) == 1 else "/".join(map(str, top))  # a tie (even seeds) is no majority
            per.append((v, len(gv), major, float(np.mean([r["max"] for r in gv])),
                        float(np.mean([r["W"] for r in gv]))))
        mx, wx = max(p[3] for p in per), max(p[4] for p in per) or 1.0
        ones = [p for p in per if p[2] == 1]
        twos = [p for p in per if p[2] == 2 and (not ones or p[0] > ones[-1][0])]
        last1, first2 = (ones[-1] if ones else None), (twos[0] if twos else None)
        there = "; ".join(f"{p[3] / mx:.2f} at {p[0] / 1e6:.0f} MPa" for p in (last1, first2) if p)
        w_there = "; ".join(f"{p[4] / wx:.2f} at {p[0] / 1e6:.0f} MPa" for p in (last1, first2) if p)
        best_w = max(per, key=lambda p: p[4])
        fmt = lambda p: "none" if p is None else f"{p[0] / 1e6:.0f} MPa ({p[0] / ALUMINA['S_t']:.3f} Σ_t)"  # noqa: E731
        lines.append(f"| {key[0]:.3g} | {key[1]:g} | {key[3]} | {key[2]} | "
                     f"{', '.join(f'{p[0] / 1e6:.0f} ({p[1]})' for p in per)} | {', '.join(str(p[2]) for p in per)} | "
                     f"{fmt(last1)} | {fmt(first2)} | {there or 'n/a'} | {w_there or 'n/a'} | {fmt(best_w)} |")
    return ("\n".join(lines) + "\n") if got else "_not run_\n"


REGIME_FACTOR_SI = (5.0e7, 2.0e8)


def regime_factor_table(rows: list[dict[str, Any]]) -> str:
    """Issue 20's one-factor-at-a-time table: the alumina cell at the paper's strengths (Σ_t/E_t =
    0.01325, damping 0.7) at Σ_i = 50 and 200 MPa, one line per (Σ_i, n, condition): the lateral
    boundary, μ and the contact law of broken bonds (`contact`, default: Sec. 2.2 as the spec reads
    it). The paper has regime 1 at both (Figs 14-15). W is the area under the curve (Σ_t²/E_t);
    friction its part spent in Coulomb slip (`friction_work`, rows run since it is recorded);
    Σ_yy at Σ_max the confining stress (tension positive)."""
    al = [r for r in rows if r["rho"] == 14.0 and r["phi"] == 0.9 and abs(r["som"] - 0.01325) < 1e-4
          and r["damp"] == 0.7 and any(abs(r["Si_abs_paper"] - v) / v < 1e-6 for v in REGIME_FACTOR_SI)]
    if not al:
        return "_not run_\n"
    lines = ["| Σ_i | n | boundary | μ | contact law | seeds | regimes | Σ_max/Σ_t (mean ± std) | "
             "W/(Σ_t²/E_t) | friction share of W | Σ_yy at Σ_max / Σ_max | tablets whole | wall [s] |",
             "|" + "---|" * 13]
    keys = sorted({(r["Si_abs_paper"], r["n_req"], _boundary(r), r["mu"], r.get("contact") or "")
                   for r in al}, key=lambda k: (k[0], k[1], k[2] != "fixed", k[2], -k[3], k[4]))
    for si, n, bnd, mu, law in keys:
        g = sorted([r for r in al if (r["Si_abs_paper"], r["n_req"], _boundary(r), r["mu"], r.get("contact") or "")
                    == (si, n, bnd, mu, law)], key=lambda r: r["seed"])
        mx = np.array([r["max"] for r in g])
        w = np.array([r["W"] for r in g])
        st2 = [(r, r["W"]) for r in g if r.get("fw") is not None and r["W"] > 0]
        fw = [r["fw"] / (r["W"] * (5.3e9 ** 2 / 4.0e11)) for r, _ in st2]  # the rows' strengths: 5.3 GPa, 400 GPa
        lat = [r["lat_at_max"] / (r["max"] * 5.3e9) for r in g if r.get("lat_at_max") is not None]
        whole = sum(1 for r in g if r.get("span") and min(r["span"]) >= 0.5)
        lines.append(f"| {si / 1e6:.0f} MPa | {n} | {bnd} | {mu:g} | {law or 'default'} | {len(g)} | "
                     f"{', '.join(str(r['regime']) for r in g)} | {mx.mean():.3f}{_sd(mx)} | {w.mean():.3g} | "
                     f"{(f'{np.mean(fw):.2f}' if fw else '–')} | {(f'{np.mean(lat):+.3f}' if lat else '–')} | "
                     f"{whole} of {len(g)} | {np.mean([r['wall'] for r in g]):.0f} |")
    return "\n".join(lines) + "\n"


def _predicted(r: dict[str, Any]) -> bool:
    """A row run with the static predictor (the default route to failure, issue 23)."""
    return PREDICTOR_TAG in (r.get("contact") or "")


def _same_case(r: dict[str, Any], label: Any) -> tuple:
    """What makes two rows the same case and packing, apart from the route's `label` (the contact
    and solver tags of `contact`): the old-and-new tables pair rows by it."""
    return (r["rho"], r["phi"], r["rho0"], r["Ei"], r["Si"], r["n_req"], r["seed"], r["som"], r["damp"],
            r["ke"], _boundary(r), r["mu"], label)


def _seq_index(seq_rows: list[dict[str, Any]] | None) -> dict[tuple, dict[str, Any]]:
    """The sequential-linear initiation rows usable as Σ_init's reference, by cell, seed and packing."""
    return {(s["rho0"], s["Ei"], s["seed"], s["n_req"], s["layers"]): s for s in (seq_rows or [])
            if s["max_breaks"] <= INITIATION_EVENTS_MAX and s["init"] is not None}


def predictor_table(rows: list[dict[str, Any]], select: Callable[[dict[str, Any]], bool] | None = None,
                    seq_rows: list[dict[str, Any]] | None = None) -> str:
    """Issue 23's old-and-new table: each row run with the static predictor (the default route to
    failure) beside the row of the same spec on the paper's loading (the explicit route without the
    predictor): steps, wall time, Σ_init, Σ_max, W, regime. `select`: which rows (default: the alumina
    cell, ρ = 14, φ = 0.9); `seq_rows`: sequential-linear initiation runs (`initiation_rows`), the
    quasi-static Σ_init of the same cell, packing and seed where one was run."""
    if select is None:
        def select(r: dict[str, Any]) -> bool:
            return r["rho"] == 14.0 and r["phi"] == 0.9
    new = [r for r in rows if select(r) and _predicted(r)]
    if not new:
        return "_not run_\n"

    def init(r: dict[str, Any]) -> str:
        return "n/a" if r["init"] is None else f"{r['init']:.3f}"

    old = {_same_case(r, r.get("contact") or ""): r for r in rows if select(r) and not _predicted(r)}
    lines = ["| case | n | seed | boundary | explicit: steps | wall [s] | Σ_init/Σ_t | Σ_max/Σ_t | W/(Σ_t²/E_t) | "
             "regime | predicted: steps | wall [s] | Σ_init/Σ_t | Σ_max/Σ_t | W/(Σ_t²/E_t) | regime | "
             "steps new/old | Σ_init new/old | Σ_max new/old | W new/old | Σ_init seq.-lin. | "
             "explicit vs seq.-lin. | predicted vs seq.-lin. |", "|" + "---|" * 23]
    seq = _seq_index(seq_rows)
    for r in sorted(new, key=lambda r: (r["rho"], r["Ei"], r["rho0"], r["Si_abs_paper"], r["som"], r["n_req"],
                                        r["seed"])):
        label = ", ".join(p for p in (r.get("contact") or "").split(", ") if p != PREDICTOR_TAG)
        o = old.get(_same_case(r, label))
        if o is None:
            continue
        case = (f"Σ_i = {r['Si_abs_paper'] / 1e6:.0f} MPa" if r["rho"] == 14.0
                else f"E_i/E_t = {r['Ei']:g}, ρ0 = {r['rho0']:g}, Σ_t/E_t = {r['som']:.3g}")
        w_rel = _pct(_rel(r["W"], o["W"])) if o["W"] else "–"
        i_rel = _pct(_rel(r["init"], o["init"])) if (r["init"] is not None and o["init"]) else "–"
        lines.append(f"| {case} | {r['n_req']} | {r['seed']} | {_boundary(r)} | "
                     f"{o['steps']:,} | {o['wall']:.0f} | {init(o)} | {o['max']:.3f} | {o['W']:.4g} | {o['regime']} | "
                     f"{r['steps']:,} | {r['wall']:.0f} | {init(r)} | {r['max']:.3f} | {r['W']:.4g} | {r['regime']} | "
                     f"{r['steps'] / o['steps']:.2f} | {i_rel} | {_pct(_rel(r['max'], o['max']))} | {w_rel} | "
                     + _seq_cells(seq.get((r["rho0"], r["Ei"], r["seed"], r["n_req"], r["layers"])), o, r))
    return "\n".join(lines) + "\n"


def schedule_table(rows: list[dict[str, Any]], select: Callable[[dict[str, Any]], bool],
                   seq_rows: list[dict[str, Any]] | None = None) -> str:
    """The rows run with the Eq 8 tolerance schedule (the default route since it, `--predictor static`)
    beside the same spec with the predictor at one tolerance (the default route before it) and on the
    paper's loading (no predictor): steps, Σ_init, Σ_max, W, regime, and Σ_init against the
    sequential-linear route of the same cell and seed where one was run."""
    def parts(r: dict[str, Any]) -> list[str]:
        return [p for p in (r.get("contact") or "").split(", ") if p]

    new = [r for r in rows if select(r) and any(p.startswith(SCHEDULE_TAG + " ") for p in parts(r))]
    if not new:
        return "_not run_\n"
    by = {_same_case(r, tuple(parts(r))): r for r in rows if select(r)}
    seq = _seq_index(seq_rows)
    lines = ["| case | n | seed | explicit: steps | Σ_init/Σ_t | Σ_max/Σ_t | W/(Σ_t²/E_t) | predicted, one tolerance: "
             "steps | Σ_init/Σ_t | Σ_max/Σ_t | W/(Σ_t²/E_t) | schedule: steps | Σ_init/Σ_t | Σ_max/Σ_t | "
             "W/(Σ_t²/E_t) | regimes (explicit, one, schedule) | Σ_init seq.-lin. | explicit vs seq.-lin. | "
             "one tolerance vs seq.-lin. | schedule vs seq.-lin. |", "|" + "---|" * 20]
    for r in sorted(new, key=lambda r: (r["rho"], r["Ei"], r["rho0"], r["som"], r["n_req"], r["seed"])):
        rest = tuple(p for p in parts(r) if not p.startswith(SCHEDULE_TAG + " "))
        one = by.get(_same_case(r, rest))
        plain = by.get(_same_case(r, tuple(p for p in rest if p != PREDICTOR_TAG)))
        sq = seq.get((r["rho0"], r["Ei"], r["seed"], r["n_req"], r["layers"]))

        def cells(x: dict[str, Any] | None) -> str:
            if x is None:
                return "– | – | – | –"
            init = "n/a" if x["init"] is None else f"{x['init']:.3f}"
            return f"{x['steps']:,} | {init} | {x['max']:.3f} | {x['W']:.4g}"

        def err(x: dict[str, Any] | None, sq: dict[str, Any] | None = sq) -> str:
            return "–" if x is None or x["init"] is None or sq is None else _pct(_rel(x["init"], sq["init"]))

        regimes = ", ".join("–" if x is None else str(x["regime"]) for x in (plain, one, r))
        case = f"E_i/E_t = {r['Ei']:g}, ρ0 = {r['rho0']:g}, Σ_t/E_t = {r['som']:.3g}"
        lines.append(f"| {case} | {r['n_req']} | {r['seed']} | {cells(plain)} | {cells(one)} | {cells(r)} | "
                     f"{regimes} | {'–' if sq is None else format(sq['init'], '.3f')} | "
                     f"{err(plain)} | {err(one)} | {err(r)} |")
    return "\n".join(lines) + "\n"


def _seq_cells(s: dict[str, Any] | None, old: dict[str, Any], new: dict[str, Any]) -> str:
    """The sequential-linear Σ_init of a row's cell and the two routes' errors against it."""
    if s is None:
        return "– | – | – |"

    def err(r: dict[str, Any]) -> str:
        return "–" if r["init"] is None else _pct(_rel(r["init"], s["init"]))

    return f"{s['init']:.3f} | {err(old)} | {err(new)} |"


def _fracture_cell(r: dict[str, Any]) -> bool:
    """The (d) cells: ρ = 10, φ = 0.87, Σ_i/Σ_t = 1/6."""
    return r["rho"] == 10.0 and abs(r["Si"] - 1 / 6) < 1e-9


def _convergence_cell(r: dict[str, Any], phi: float) -> bool:
    """The (c) fracture convergence cells: ρ = 20, E_i/E_t = 0.1, at φ, n ≥ 5,000."""
    return r["rho"] == 20.0 and r["phi"] == phi and abs(r["Ei"] - 0.1) < 1e-12 and r["n_req"] >= 5000


def fracture_table(rows: list[dict[str, Any]]) -> str:
    """The (d) runs on the paper's loading (the predictor rows are in `predictor_table`)."""
    rs = [r for r in rows if _fracture_cell(r) and not _predicted(r)]
    rs.sort(key=lambda r: (r["n_req"], r["som"], r["Ei"], r["rho0"], -r["ke"], r["N"], r["seed"]))
    if not rs:
        return "_not run_\n"
    lines = ["| E_i/E_t | ρ0 | seed | n | t_i [d] | Σ_t/E_t (damping) | N | Σ_init/Σ_t DEM | Eq 30 cons. | err | "
             "≤ 25 % | Eq 29 cons. | Σ_max/Σ_t DEM | vs 0.4 | regime | tablets whole (span share) | "
             "broken (int/tab/mixed) | KE tol | steps | wall [s] |", "|" + "---|" * 20]
    for r in rs:
        e = _rel(r["init"], r["init_a"])
        b = r["broken"]
        init = "n/a" if r["init"] is None else f"{r['init']:.3f}"
        lines.append(f"| {r['Ei']:g} | {r['rho0']:g} | {r['seed']} | {r['n']} | {r['ti']:.2f} | "
                     f"{r['som']:.3g} ({r['damp']:g}) | {r['N']} | {init} | "
                     f"{r['init_a']:.3f} | "
                     f"{_pct(e)} | {_ok(None if e is None else abs(e) <= TOL_INIT)} | {r['init_u']:.3f} | "
                     f"{r['max']:.3f} | {_pct(_rel(r['max'], PLATEAU))} | {r['regime']} | {_span(r)} | "
                     f"{b['interface']}/{b['tablet']}/{b['mixed']} | {r['ke']:g} | {r['steps']} | {r['wall']:.0f} |")
    return "\n".join(lines) + "\n"


def initiation_rows(cache: Cache) -> list[dict[str, Any]]:
    out = []
    for r in _rows_for(cache, lambda s: s["solver"]["mode"] == "sequential_linear"):
        s = r["spec"]
        rho, k, phi = _geo(s)
        st = s["tablet"]["strength"]
        sl = (r.get("sequential_linear") or {}).get("axial") or {}
        out.append({"rho0": rho * k, "Ei": _ei(s), "seed": s["discretization"]["seed"], "n": r["particles"],
                    "n_req": s["discretization"]["particles"], "ti": r["interface_thickness_diameters"],
                    "layers": s["geometry"]["thickness_layers"],
                    "init": None if r["sigma_init"] is None else r["sigma_init"] / st,
                    "first": None if sl.get("first_break_stress") is None else sl["first_break_stress"] / st,
                    "peak": r["sigma_max"] / st, "init_a": r["analytic"]["sigma_init_shear_lag_normalized"],
                    "init_u": r["analytic"]["sigma_init_uniform_normalized"], "regime": r["regime"],
                    "broken": r["broken_bonds"], "events": sl.get("events"), "cg": sl.get("cg_iterations"),
                    "max_breaks": int(s["solver"].get("max_breaks", 1000)), "end": sl.get("end_reason"),
                    "strain_at_max": r.get("strain_at_max"), "cut": r.get("tablets_cut"),
                    "E_x": r["E_x"] / s["tablet"]["young_modulus"], "wall": r["wall_s"]})
    return out


#: sequential-linear runs with at most this many break events are the initiation runs (60 events:
#: Σ_init at N = 50); longer ones run to failure for Σ_max (`sequential_failure_table`)
INITIATION_EVENTS_MAX = 100


def sequential_failure_table(cache: Cache) -> str:
    """Sequential-linear runs to failure: the elastic-brittle Σ_max (no friction or contact after a
    break), with the regime and the end reason of each run."""
    rows = sorted([r for r in initiation_rows(cache) if r["max_breaks"] > INITIATION_EVENTS_MAX],
                  key=lambda r: (r["n_req"], r["Ei"], r["rho0"], r["seed"]))
    if not rows:
        return "_not run_\n"
    lines = ["| E_i/E_t | ρ0 | seed | n | t_i [d] | E_x/E_t | Σ_init/Σ_t | Σ_max/Σ_t | vs 0.4 plateau | "
             "strain at Σ_max | regime | tablets cut | broken (int/tab/mixed) | events | end | "
             "CG iterations | wall [s] |", "|" + "---|" * 17]
    for r in rows:
        b = r["broken"]
        init = "n/a" if r["init"] is None else f"{r['init']:.3f}"
        eps = "n/a" if r["strain_at_max"] is None else f"{r['strain_at_max']:.3g}"
        # a run stopped by its event budget before failure has not necessarily passed its peak
        bound = "≥ " if r["end"] == "max_breaks" else ""
        lines.append(f"| {r['Ei']:g} | {r['rho0']:g} | {r['seed']} | {r['n']} | {r['ti']:.2f} | {r['E_x']:.4f} | "
                     f"{init} | {bound}{r['peak']:.3f} | {bound}{_pct(_rel(r['peak'], PLATEAU))} | {eps} | "
                     f"{r['regime']} | {r['cut']} | {b['interface']}/{b['tablet']}/{b['mixed']} | {r['events']} | "
                     f"{r['end']} | {r['cg']} | {r['wall']:.0f} |")
    return "\n".join(lines) + "\n"


def initiation_table(cache: Cache, fr: list[dict[str, Any]]) -> str:
    rows = sorted([r for r in initiation_rows(cache) if r["max_breaks"] <= INITIATION_EVENTS_MAX],
                  key=lambda r: (r["n_req"], r["Ei"], r["rho0"], r["seed"]))
    if not rows:
        return "_not run_\n"
    # the paper's loading only (no predictor, the default contact law, ε = 0 across): the predicted
    # rows of the same cells are in `predictor_table` and `schedule_table`
    plain = [r for r in fr if r["rho"] == 10.0 and abs(r["Si"] - 1 / 6) < 1e-9 and r["N"] == 50 and r["ke"] == 1e-6
             and not r.get("contact") and _boundary(r) == "fixed"]
    explicit = {(r["Ei"], r["rho0"], r["seed"], r["n_req"]): r for r in plain if abs(r["som"] - 2e-4) < 1e-12}
    paper = {(r["Ei"], r["rho0"], r["seed"], r["n_req"]): r for r in plain if abs(r["som"] - 0.01325) < 1e-9}
    lines = []
    for e in sorted({r["Ei"] for r in rows}):
        for n in sorted({r["n_req"] for r in rows}):
            sel = [r for r in rows if r["Ei"] == e and r["n_req"] == n and r["init"] is not None]
            if sel:
                ok = sum(abs(_rel(r["init"], r["init_a"])) <= TOL_INIT for r in sel)
                errs = [_rel(r["init"], r["init_a"]) for r in sel]
                lines.append(f"- E_i/E_t = {e:g}, {n} particles: **{ok} of {len(sel)} within 25 %** of consistent "
                             f"Eq 30 ({_pct(min(errs))} to {_pct(max(errs))}).")
    lines += ["", "| E_i/E_t | ρ0 | seed | n | t_i [d] | Σ_init/Σ_t (sequential linear) | Eq 30 cons. | err | ≤ 25 % | "
              "Eq 29 cons. | first break Σ/Σ_t | peak of the events run | regime | broken (int/tab/mixed) | "
              "explicit Σ_init (KE 1e-6, Σ_t/E_t = 2e-4) | explicit vs sequential | explicit Σ_init (KE 1e-6, "
              "Σ_t/E_t = 0.01325) | explicit vs sequential | events | CG iterations | wall [s] |",
              "|" + "---|" * 21]
    for r in rows:
        e = _rel(r["init"], r["init_a"])
        b = r["broken"]
        ex = explicit.get((r["Ei"], r["rho0"], r["seed"], r["n_req"]))
        ex_init = None if ex is None else ex["init"]
        pp = paper.get((r["Ei"], r["rho0"], r["seed"], r["n_req"]))
        pp_init = None if pp is None else pp["init"]
        f3 = lambda v: "n/a" if v is None else f"{v:.3f}"  # noqa: E731
        lines.append(f"| {r['Ei']:g} | {r['rho0']:g} | {r['seed']} | {r['n']} | {r['ti']:.2f} | {f3(r['init'])} | "
                     f"{r['init_a']:.3f} | {_pct(e)} | {_ok(None if e is None else abs(e) <= TOL_INIT)} | "
                     f"{r['init_u']:.3f} | {f3(r['first'])} | {r['peak']:.3f} | {r['regime']} | "
                     f"{b['interface']}/{b['tablet']}/{b['mixed']} | {f3(ex_init)} | "
                     f"{_pct(_rel(ex_init, r['init']))} | {f3(pp_init)} | {_pct(_rel(pp_init, r['init']))} | "
                     f"{r['events']} | {r['cg']} | {r['wall']:.0f} |")
    return "\n".join(lines) + "\n"


def alumina_table(rows: list[dict[str, Any]], values: tuple[float, ...], expect: dict[float, int]) -> str:
    rs = sorted([r for r in rows if r["rho"] == 14.0 and r["phi"] == 0.9],
                key=lambda r: (r["Si"], -r["som"], r["damp"], -r["mu"], r["n_req"], r["N"], r["seed"]))
    rs = [r for r in rs if any(abs(r["Si_abs_paper"] - v) / v < 1e-6 for v in values)]
    if not rs:
        return "_not run_\n"
    lines = ["| Σ_i (paper units) | Σ_i/Σ_t | Σ_t/E_t | damping | μ | seed | n | t_i [d] | N | Σ_init/Σ_t | "
             "Σ_max/Σ_t | W/(Σ_t²/E_t) | regime | paper | tablets whole (span share) | broken (int/tab/mixed) | KE tol "
             "| end | wall [s] |", "|" + "---|" * 19]
    for r in rs:
        want = next((v for k, v in expect.items() if abs(r["Si_abs_paper"] - k) / k < 1e-6), None)
        b = r["broken"]
        init = "n/a" if r["init"] is None else f"{r['init']:.3f}"
        cap = "" if r["cap"] is None else f" (max_strain {r['cap']:g})"
        lines.append(f"| {r['Si_abs_paper'] / 1e6:.0f} MPa | {r['Si']:.4f} | {r['som']:.3g} | {r['damp']:g} | "
                     f"{_cond(r)} | "
                     f"{r['seed']} | {r['n']} | {r['ti']:.2f} | "
                     f"{r['N']} | "
                     f"{init} | "
                     f"{r['max']:.3f} | {r['W']:.3g} | {r['regime']} | "
                     f"{'' if want is None else want} | {_span(r)} | {b['interface']}/{b['tablet']}/{b['mixed']} | "
                     f"{r['ke']:g}{cap} | {r['reason']} | {r['wall']:.0f} |")
    return "\n".join(lines) + "\n"


def fracture_svg(rows: list[dict[str, Any]], init_rows: list[dict[str, Any]] | None = None) -> str:
    """Left: Σ_init of the sequential-linear route (seed means, filled) and of the explicit runs at
    Σ_t/E_t = 2e-4 (hollow) against consistent Eq 30, Σ_max of the explicit runs; right: Fig. 15."""
    from engine.svg_panel import panel

    cols = {1e-3: "#1f77b4", 0.1: "#2ca02c", 1.0: "#d62728"}
    rs = [r for r in rows if r["rho"] == 10.0 and abs(r["Si"] - 1 / 6) < 1e-9 and abs(r["som"] - 2e-4) < 1e-12]
    n_plot = max((r["n_req"] for r in rs), default=0)  # the finest resolution run (the issue's: 20,000)
    rs = [r for r in rs if r["n_req"] == n_plot]
    from engine import analytic as an

    series: list[dict[str, Any]] = []
    r0 = list(np.linspace(0.2, 5.5, 60))
    for ei, col in cols.items():
        beta = an.beta_shear_lag(10.0, 0.87, 1.0, ei, NU)
        series.append({"kind": "line", "x": r0, "y": [an.init_shear_lag_ratio(beta, 10.0, x / 10.0, 0.87, 1 / 6)
                                                    for x in r0], "color": col,
                       "label": f"Eq 30 consistent, E_i/E_t = {ei:g}"})
        pts = sorted([r for r in rs if abs(r["Ei"] - ei) < 1e-12 and r["init"] is not None],
                     key=lambda r: r["rho0"])
        if pts:
            series.append({"x": [r["rho0"] for r in pts], "y": [r["init"] for r in pts], "color": col,
                           "symbol": "circle-open", "label": f"explicit Σ_init (KE 1e-6), E_i/E_t = {ei:g}"})
        sl = [r for r in (init_rows or []) if abs(r["Ei"] - ei) < 1e-12 and r["init"] is not None
              and r["n_req"] == n_plot]
        if sl:
            xs = sorted({r["rho0"] for r in sl})
            series.append({"x": xs, "y": [float(np.mean([r["init"] for r in sl if r["rho0"] == x])) for x in xs],
                           "color": col, "symbol": "square", "label": f"sequential-linear Σ_init, E_i/E_t = {ei:g}"})
    series.append({"kind": "line", "x": [0.2, 5.5], "y": [PLATEAU, PLATEAU], "color": "#888", "dash": True,
                   "label": "paper plateau 0.4 Σ_t"})
    paper = [r for r in rows if r["rho"] == 10.0 and abs(r["Si"] - 1 / 6) < 1e-9 and abs(r["som"] - 0.01325) < 1e-9
             and r["n_req"] == n_plot]
    peak_rows, peak_label = (paper, "explicit Σ_max at Σ_t/E_t = 0.013 (E_i/E_t = 0.1, 1)") if paper else (
        rs, "explicit Σ_max (all E_i)")
    if peak_rows:
        series.append({"x": [r["rho0"] for r in peak_rows], "y": [r["max"] for r in peak_rows], "color": "#9467bd",
                       "symbol": "star", "label": peak_label})
    pa = panel(70, 40, 480, 320, (0.0, 5.5), (0.0, 0.6), f"Σ/Σ_t, ρ = 10, φ = 0.87, Σ_i/Σ_t = 1/6, n = {n_plot}", "ρ0",
                "Σ/Σ_t", series)
    pb = _fig15_panel(660, 40, *fig15_set(rows), "ε_yy = ε_zz = 0")
    pc = _fig15_panel(660, 430, *fig15_set(rows, "free"), "plane strain, Σ_yy = 0")
    pd = _fig15_panel(70, 430, *fig15_set(rows, "free_3d"), "Σ_yy = Σ_zz = 0 (free_3d)")
    h = 800 if (pc or pd) else 410
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="1200" height="{h}" font-family="sans-serif">\n'
            f'<rect width="1200" height="{h}" fill="white"/>\n' + pa + "\n" + pb + "\n" + pc + "\n" + pd
            + "\n</svg>\n")


def _fig15_panel(x0: float, y0: float, al: list[dict[str, Any]], group: tuple[float, float, int], boundary: str) -> str:
    """Σ_max (per seed, coloured by regime; mean line) and mean W (scaled) against Σ_i/Σ_t (log)."""
    from engine.svg_panel import panel

    som, damp, n_req = group
    if len({r["Si"] for r in al}) < 3:  # a sweep needs a few Σ_i
        return ""
    sig = sorted({r["Si"] for r in al})
    mean_max = [float(np.mean([r["max"] for r in al if r["Si"] == v])) for v in sig]
    mean_w = [float(np.mean([r["W"] for r in al if r["Si"] == v])) for v in sig]
    regc = {1: "#1f77b4", 2: "#2ca02c", 3: "#d62728"}
    s2 = [{"kind": "line", "x": sig, "y": mean_max, "color": "#444", "label": "Σ_max/Σ_t (mean of seeds)"}]
    for g in (1, 2, 3):
        pts = [r for r in al if r["regime"] == g]
        if pts:
            s2.append({"x": [r["Si"] for r in pts], "y": [r["max"] for r in pts], "color": regc[g],
                       "label": f"regime {g}"})
    wmax = max(mean_w) or 1.0
    s2.append({"kind": "line", "x": sig, "y": [0.6 * w / wmax for w in mean_w], "color": "#ff7f0e",
               "dash": True, "label": f"W mean (scaled: 0.6 = {wmax:.3g} Σ_t²/E_t)"})
    return panel(x0, y0, 480, 320, (min(sig) * 0.8, max(sig) * 1.25), (0.0, 0.6),
                  f"Alumina (Fig. 15), {boundary}, n = {n_req}, Σ_t/E_t = {som:.3g}, damping {damp:g}",
                  "Σ_i/Σ_t (log)", "Σ_max/Σ_t", s2, logx=True)


def fracture_section(cache: Cache, fr: list[dict[str, Any]], a: argparse.Namespace) -> list[str]:
    """The (d) part of docs/validation.md: fracture, initiation, alumina regimes, the new default's
    old-and-new tables, Fig. 15 and the run settings."""
    return [
        "## (d) Fracture",
        "",
        "Explicit quasi-static runs to failure, axial direction only (Σ_init, Σ_max and the regime are "
        "axial quantities). Strengths are scaled (module docstring of the bench): Σ_t/E_t as in the "
        "`som` column below, every strength ratio kept; results normalised by Σ_t, dissipated energy W by "
        "Σ_t²/E_t. Σ_init is the axial stress at 50 broken bonds. Regime rule: `engine.metrics.failure_regime` "
        "(3 if at least half of the first 50 broken bonds are tablet bonds; else 2 if a tablet has been cut "
        "through: fewer than half of the particles on its end-gap faces are still joined from one face to the "
        "other by intact tablet bonds (`tablet_span_share`); else 1). The `cut` column gives the span share "
        "of each tablet row at the end of the run (1 whole, 0 cut through).",
        "",
        "### ρ = 10, φ = 0.87, Σ_i/Σ_t = 1/6: Σ_init vs consistent Eq 30, Σ_max vs the 0.4 Σ_t plateau",
        "",
        fracture_table(fr),
        "### The same Σ_init by the sequential-linear route (no time stepping)",
        "",
        "`solver.mode = \"sequential_linear\"` (`engine/sequential_linear.py`): the intact network is solved "
        "once, then one bond is broken per event at the strain where it reaches its Rankine strength "
        "(Eq 7), and the network solved again (AMG-preconditioned CG, warm-started). This is the exact "
        "quasi-static elastic-brittle answer the explicit route tends to as its Eq 8 tolerance goes to 0 "
        "(4,000 particles, ρ0 = 2.5, E_i/E_t = 0.1: explicit Σ_init 0.387 Σ_t at KE 1e-6, 0.305 at 1e-8, "
        "sequential linear 0.301; `tests/engine/test_sequential_linear.py`), without friction or contact "
        "after breakage, so it reads initiation, not Σ_max. It is scale-free in the strengths (a linear "
        "network), and it is the only route here that reaches E_i/E_t = 1e-3 (the explicit route needs "
        "~10⁵ steps per quasi-static state there). Same cells as above: 20,000 particles, 4 layers, "
        "60 events per run, one thread, `OPENBLAS_NUM_THREADS=1`.",
        "",
        initiation_table(cache, fr),
        "### Σ_max at E_i/E_t = 1e-3 by the sequential-linear route, to failure",
        "",
        "The explicit route needs 3-4 hours per run before the first break at this contrast ((d) above), so "
        "Σ_max of the soft interface is read on the sequential-linear route run to failure (`--parts "
        "initiation --initiation-ei 0.001 --initiation-breaks 300`, 20,000 particles, 4 layers, one "
        "thread). Σ_max is the peak of the events run; a run that its 300 events stopped before failure "
        "(`end` max_breaks) may not have passed its peak, so its Σ_max is printed as a lower bound (≥). It is "
        "the elastic-brittle peak: a broken bond carries nothing afterwards, so there is no "
        "friction, contact or interlocking of the crack faces. Where the tablets are cut (regime 3) that "
        "is the peak the explicit route would find (a cut tablet has nothing to slide on); where the "
        "interface fails first (regime 1) it is a lower bound of the frictional Σ_max.",
        "",
        sequential_failure_table(cache),
        "### Nacre-like alumina (Sec. 5): regime at Σ_i = 200 MPa, 1.3 GPa, 4 GPa (paper: 1, 2, 3)",
        "",
        alumina_table(fr, ALUMINA_SI, {2.0e8: 1, 1.3e9: 2, 4.0e9: 3}),
        "### What decides the regime after an interface cracks (issue 20)",
        "",
        "One factor at a time against the default (ε_yy = 0 across, the default contact law), then the "
        "combination; `--parts alumina --n-alumina 20000 --layers-alumina 3 --strength-over-modulus 0.01325 "
        "--damping 0.7 --ke-tol 1e-6 --alumina-si 2e8` (and `5e7`) with `--lateral free` (plane strain, "
        "Σ_yy = 0, ε_zz = 0), `--lateral free_3d`, `--friction`, or `--contact key=value` (`engine.spec.Contact`).",
        "",
        regime_factor_table(fr),
        "### The new default route to failure against the paper's loading (issue 23)",
        "",
        "The alumina rows run with the static predictor (`solver.predictor = \"static\"`, what `solver.mode = "
        "\"auto\"` loads to failure with: `--predictor static`) beside the same spec on the explicit route "
        "without it (the paper's loading). Same packing and seed, so the differences are the route's; both at "
        "the Eq 8 tolerance 1e-6.",
        "",
        predictor_table(fr),
        "The (d) cells (ρ = 10, φ = 0.87, Σ_i/Σ_t = 1/6, axial, ε = 0 across) on the new default beside the "
        "rows of the same spec above (`--parts fracture --predictor static`, the other arguments as those rows'); "
        "Σ_init's reference is the sequential-linear route's (d′) table, Σ_max's and W's the explicit route "
        "at a tight tolerance where it was run (docs/benchmarks.md):",
        "",
        predictor_table(fr, _fracture_cell, initiation_rows(cache)),
        "The same (d) cells on the default route with the Eq 8 tolerance schedule (issue 23, eleventh session: "
        "`solver.peak_kinetic_energy_tolerance`, 1e-7 until Σ_init's N breaks and while the stress is within 0.8 "
        "of its peak, the row's 1e-6 after; `--parts fracture --predictor static`, the other arguments as those "
        "rows') beside the predicted rows at one tolerance above and the paper's loading:",
        "",
        schedule_table(fr, _fracture_cell, initiation_rows(cache)),
        "The (c) fracture convergence cells (ρ = 20, k = 0.25, E_i/E_t = 0.1) on the new default "
        "(`--parts fracture_convergence --predictor static`):",
        "",
        predictor_table(fr, lambda r: _convergence_cell(r, a.phi_convergence)),
        "### Interface-strength study (Fig. 15)",
        "",
        fig15_summary(fr, FIG15_SI),
        "Where the regime changes from 1 to 2 (the paper's optimum), per group with at least 5 Σ_i "
        "(`fig15_optimum`: majority regime of the seeds; strength and W against the group's largest means):",
        "",
        fig15_optimum(fr, FIG15_SI),
        "Every run:",
        "",
        alumina_table(fr, FIG15_SI, {2.0e8: 1, 1.3e9: 2, 4.0e9: 3}),
        "![fracture](validation_fracture.svg)",
        "",
        "## Run settings of the fracture rows",
        "",
        "| case | n | layers | Σ_t/E_t used | KE tolerance |\n|---|---|---|---|---|\n" + "\n".join(
            sorted({f"| ρ = {r['rho']:g}, φ = {r['phi']:g} | {r['n']} | "
                    f"{r['layers']} | "
                    f"{r['som']:.3g} | "
                    f"{r['ke']:g} |" for r in fr})),
        "",
    ]


def render(cache: Cache, a: argparse.Namespace, bulk: dict[str, Any] | None, notes: str = "") -> str:
    el_md, el_rows = elastic_table(cache)
    (ROOT / "docs" / "validation_elastic.svg").write_text(elastic_svg(el_rows), encoding="utf-8")
    fr = fracture_rows(cache)
    initiation_runs = [r for r in initiation_rows(cache) if r["max_breaks"] <= INITIATION_EVENTS_MAX]
    (ROOT / "docs" / "validation_fracture.svg").write_text(fracture_svg(fr, initiation_runs), encoding="utf-8")
    bulk_md = "_not run_"
    if bulk is not None:
        pe = bulk["E_x"] / (E_T / (1 - NU**2))
        bulk_md = (f"bulk sample (box 10:1:1, {bulk['particles']} particles, seed 101, not a calibration seed; "
                   f"table measured at n = {bulk['tablet_calibration']['table_n']}): plane-strain modulus "
                   f"E_x = {bulk['E_x'] / E_T:.4f} E_t, E_y = {bulk['E_y'] / E_T:.4f} E_t against "
                   f"E_t/(1 − ν²) = {1 / (1 - NU**2):.4f} E_t: ratio {pe:.4f} ({_pct(pe - 1)})")
    parts = [
        "# Validation of the brick-and-mortar RVE (issue 5)",
        "",
        "Generated by `bench/validation_rve.py` (re-run it to refresh; every number below comes from "
        "`engine.run` on this engine version). Moduli are normalised by the requested tablet modulus "
        "E_t, which the measured calibration (`engine/data/calibration.json`) reproduces within the "
        "bulk check below; stresses by the requested tablet strength Σ_t. Analytic values: "
        "`engine.analytic` in the consistent forms of PHYSICS.md, the paper's printed forms beside them.",
        "",
        notes,
        "",
        "## Calibration check (normalisation)",
        "",
        bulk_md,
        "",
        "## (a) Elasticity: E_x vs Eq 24, E_y vs Eq 27 (static solve, `solver.mode = \"moduli\"`)",
        "",
        "ρ = 20, E_i/E_t = 0.1, ν = 0.2 in both phases, 4 particle layers in z, k = ρ0/ρ. Mean ± standard "
        "deviation over the seeds listed; t_i [d] is the interface thickness in mean particle diameters. "
        "Acceptance (issue 5): E_x within 15 % of consistent Eq 24, E_y within 10 % of corrected Eq 27.",
        "",
        el_md,
        "![elasticity](validation_elastic.svg)",
        "",
        "### Soft interface: E_i/E_t = 1e-3, ρ = 10, k = 0.5, φ = 0.87 (acceptance: E_x/E_t in [0.045, 0.065])",
        "",
        soft_table(cache),
        "## (b) Static solve vs explicit quasi-static run",
        "",
        "Same RVE (ρ = 20, k = 0.25, φ = 0.5, E_i/E_t = 0.1, seed 1); the explicit route loads each direction "
        "to a small max_strain with no bond broken and fits the slope (engine.metrics.elastic_slopes); "
        "acceptance: agreement within 1 %.",
        "",
        routes_table(cache),
        f"## (c) Convergence of E_x with resolution (static route; ρ = 20, k = 0.25, φ = {a.phi_convergence:g}, "
        "E_i/E_t = 0.1, mean over the seeds listed)",
        "",
        "Acceptance (issue 5): E_x at 10,000 and 40,000 particles within 3 %.",
        "",
        convergence_table(cache, a.phi_convergence),
        "The paper's own convergence case (Sec. 3.3, Fig. 6: ρ = 16, k = 0.5, φ = 0.87; E_i/E_t = 0.1 "
        "here), static route, 6 seeds (`--parts convergence --rho-convergence 16 --k-convergence 0.5 "
        "--phi-convergence 0.87 --n-convergence 10000,20000,40000 --seeds-convergence 6`):",
        "",
        convergence_table(cache, 0.87, 16.0, 0.5),
        "Σ_max at the same two resolutions (explicit runs to failure, axial; Σ_i/Σ_t = 0.1, damping 0.7; "
        "acceptance (issue 5): within 7 %), one table per strength scaling Σ_t/E_t (0.01325 is the paper's "
        "alumina ratio, 2e-4 the scaled runs of earlier sessions):",
        "",
        fracture_convergence_table(fr, a.phi_convergence),
    ] + fracture_section(cache, fr, a)
    text = "\n".join(parts)
    return text


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--parts", default="", help=f"comma-separated parts to run: {','.join(PARTS)}")
    ap.add_argument("--render", action="store_true", help="write docs/validation.md (also after --parts)")
    ap.add_argument("--cache", default=str(CACHE))
    ap.add_argument("--notes", default=str(Path(__file__).with_name("validation_notes.md")),
                    help="markdown file whose text goes under the title (resolution, "
                                               "findings)")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--n-elastic", type=int, default=20000)
    ap.add_argument("--n-elastic-phi09", type=int, default=20000)
    ap.add_argument("--seeds-phi09", type=int, default=3)
    ap.add_argument("--n-soft", type=int, default=20000)
    ap.add_argument("--soft-gap-t", type=float, default=None,
                    help="fix the soft cell's end gap at this fraction of t (default: one particle diameter)")
    ap.add_argument("--n-bulk", type=int, default=3000)
    ap.add_argument("--n-routes", type=int, default=2000)
    ap.add_argument("--routes-strain", type=float, default=2e-4,
                    help="max_strain of the explicit route: the slope is fitted below 30 %% of it (the elastic "
                         "window of a run to failure); 2e-5 puts the window inside the start-up transient")
    ap.add_argument("--routes-ke-tol", type=lambda s: [float(x) for x in s.split(",")], default=[1e-7, 1e-9],
                    help="KE tolerances of the explicit route (the spec default first)")
    ap.add_argument("--n-convergence", type=lambda s: [int(x) for x in s.split(",")], default=[10000, 40000])
    ap.add_argument("--phi-convergence", type=float, default=0.75)
    ap.add_argument("--rho-convergence", type=float, default=20.0,
                    help="ρ of the E_x convergence cells (the paper's Sec. 3.3 case: 16, with k 0.5 and φ 0.87)")
    ap.add_argument("--k-convergence", type=float, default=0.25, help="k of the E_x convergence cells")
    ap.add_argument("--convergence-gap-t", type=float, default=None,
                    help="fix the end gap of the E_x convergence runs at this fraction of t (default: 1 diameter)")
    ap.add_argument("--seeds-convergence", type=int, default=3)
    ap.add_argument("--layers-convergence", type=int, default=4,
                    help="geometry.thickness_layers of the E_x convergence cells (the paper: 4 ± 1)")
    ap.add_argument("--seeds-fracture", type=int, default=3, help="seeds of the fracture, alumina and Fig. 15 runs")
    ap.add_argument("--first-seed", type=int, default=1,
                    help="first seed of the fracture, alumina and Fig. 15 runs (seeds first..--seeds-fracture: "
                         "lets two processes share a study)")
    ap.add_argument("--n-fracture", type=int, default=20000)
    ap.add_argument("--fracture-rho0", type=lambda s: [float(x) for x in s.split(",")], default=list(FRACTURE_RHO0),
                    help="ρ0 values of the ρ = 10 fracture part")
    ap.add_argument("--progress-every", type=float, default=0.0,
                    help="log each run's progress every this many seconds (0: off)")
    ap.add_argument("--n-initiation", type=int, default=20000)
    ap.add_argument("--initiation-ei", type=lambda s: [float(x) for x in s.split(",")], default=list(FRACTURE_EI))
    ap.add_argument("--initiation-rho0", type=lambda s: [float(x) for x in s.split(",")], default=list(FRACTURE_RHO0),
                    help="ρ0 of the sequential-linear runs (comma-separated)")
    ap.add_argument("--initiation-breaks", type=int, default=60,
                    help="sequential-linear break events per run (at least N = 50 of Σ_init)")
    ap.add_argument("--layers-fracture", type=int, default=4)
    ap.add_argument("--fracture-ei", type=lambda s: [float(x) for x in s.split(",")], default=list(FRACTURE_EI),
                    help="E_i/E_t values of the fracture part")
    ap.add_argument("--init-per-20000", type=float, default=0.0,
                    help="N of Σ_init scaled with n: N = this x n/20000 (50: the paper's fraction); 0: N = 50")
    ap.add_argument("--max-steps", type=int, default=0, help="solver.max_steps of the fracture part (0: none)")
    ap.add_argument("--fig15-max-strain", type=float, default=0.0,
                    help="max_strain of the Fig. 15 runs not yet cached (0: none, load to failure)")
    ap.add_argument("--n-alumina", type=int, default=20000)
    ap.add_argument("--alumina-si", type=lambda s: [float(x) for x in s.split(",")], default=list(ALUMINA_SI),
                    help="Σ_i [Pa] of the alumina part (default: 200 MPa, 1.3 GPa, 4 GPa)")
    ap.add_argument("--layers-alumina", type=int, default=4)
    ap.add_argument("--strength-over-modulus", type=float, default=2e-4,
                    help="Σ_t/E_t of the explicit fracture runs")
    ap.add_argument("--ke-tol", type=float, default=1e-7, help="kinetic_energy_tolerance of the explicit runs")
    ap.add_argument("--damping", type=float, default=None,
                    help=f"solver.damping of the fracture, alumina and Fig. 15 runs (default: {DAMPING}, as cached)")
    ap.add_argument("--friction", type=float, default=None,
                    help="friction μ of the alumina and Fig. 15 runs (default: the spec default, as cached)")
    ap.add_argument("--contact", type=lambda s: dict(kv.split("=") for kv in s.split(",")) if s else None,
                    default=None, help="contact law of the alumina and Fig. 15 runs, e.g. "
                                       "moment=none,tangential=mindlin (default: the spec's)")
    ap.add_argument("--lateral", default=None, choices=("fixed", "free", "free_3d", "auto"),
                    help="loading.lateral of the alumina and Fig. 15 runs (default: 'fixed', ε = 0 across, as "
                         "the cached rows; 'auto' is 'free' on these cells)")
    ap.add_argument("--predictor", default=None, choices=("static", "none"),
                    help="solver.predictor of the alumina and Fig. 15 runs (default: none given, mode full's "
                         "own: the paper's loading, as the cached rows; 'static': the default route's)")
    ap.add_argument("--peak-ke-tol", type=float, default=None,
                    help="with --predictor static: solver.peak_kinetic_energy_tolerance (default: the route's, "
                         "min(1e-7, --ke-tol); --ke-tol itself: one tolerance throughout, as the rows made before "
                         "the tolerance schedule)")
    ap.add_argument("--refresh-regime", action="store_true",
                    help="rerun the cached fracture rows that predate the tablet-cut regime rule")
    a = ap.parse_args(argv)
    cache = Cache(Path(a.cache), refresh_regime=a.refresh_regime, progress_every_s=a.progress_every)

    def log(m: str) -> None:
        print(time.strftime("%H:%M:%S"), m, flush=True)

    for p in [p for p in a.parts.split(",") if p]:
        log(f"part {p}")
        PARTS[p](a, cache, log)
    if a.render or not a.parts:
        bulk = next((r for r in cache.data.values() if r["spec"]["geometry"]["type"] == "bulk"), None)
        notes = Path(a.notes).read_text(encoding="utf-8") if a.notes else ""
        DOC.write_text(render(cache, a, bulk, notes), encoding="utf-8")
        log(f"wrote {DOC}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
