"""Validation of the brick-and-mortar RVE against the analytic models and the paper (issue 5).

Runs the comparisons through `engine.run` (the same route as `nacrelab simulate`) and writes
docs/validation.md with its tables and SVG plots (docs/validation_*.svg, hand-written SVG through
`engine.svg_panel.panel`). Every run is cached (JSON, keyed by its full spec) so that the parts
can be run one at a time and the document re-rendered without recomputing:

    .venv/bin/python bench/validation_rve.py --parts routes,soft,elastic      # cheap (static solve)
    .venv/bin/python bench/validation_rve.py --parts fracture,alumina,fig15   # explicit, to failure
    .venv/bin/python bench/validation_rve.py --parts convergence
    .venv/bin/python bench/validation_rve.py --render                         # docs only

This file is the command line: the parts (`PARTS`, what `--parts` runs) and `main`. The rest lives
beside it in bench/: `validation_specs.py` (the cases: constants, acceptance tolerances, spec
factories), `validation_cache.py` (the run cache, `run_one`), `validation_tables.py` (the markdown
tables), `validation_plots.py` (the SVG plots) and `validation_doc.py` (the document around them).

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
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
for _p in (ROOT, ROOT / "bench"):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

# bench/ is on sys.path from here: the validation's modules beside this file
from validation_cache import CACHE, Cache, run_one  # noqa: E402
from validation_doc import DOC, render  # noqa: E402
from validation_specs import (  # noqa: E402
    ALUMINA,
    ALUMINA_SI,
    DAMPING,
    E_T,
    ELASTIC_PHI,
    ELASTIC_RHO0,
    FIG15_SI,
    FRACTURE_EI,
    FRACTURE_RHO0,
    NU,
    SOFT_BAND,
    TOL_EX,
    TOL_EY,
    TOL_INIT,
    TOL_ROUTES,
    alumina_spec,
    convergence_spec,
    fracture_convergence_spec,
    fracture_spec,
    initiation_spec,
    scaled_n_init,
    spec,
)

#: what this module offers: its own command line, and the cases and tolerances of `validation_specs`
#: that tests/engine/test_validation_rve.py reads from it (`vr.spec`, `vr.TOL_EX`, ...)
__all__ = ["ALUMINA", "E_T", "ELASTIC_PHI", "ELASTIC_RHO0", "FRACTURE_EI", "FRACTURE_RHO0", "NU", "PARTS",
           "SOFT_BAND", "TOL_EX", "TOL_EY", "TOL_INIT", "TOL_ROUTES", "fracture_convergence_spec", "fracture_spec",
           "initiation_spec", "main", "spec"]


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


def part_convergence(a: argparse.Namespace, cache: Cache, log: Callable[[str], None]) -> None:
    for n in a.n_convergence:
        for seed in range(a.first_seed, a.seeds_convergence + 1):
            run_one(convergence_spec(a, n, seed), cache, log)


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


def part_initiation(a: argparse.Namespace, cache: Cache, log: Callable[[str], None]) -> None:
    for seed in range(a.first_seed, a.seeds_fracture + 1):
        for e_ratio in a.initiation_ei:
            for rho0 in a.initiation_rho0:
                run_one(initiation_spec(a, rho0, seed, e_ratio), cache, log)


def part_alumina(a: argparse.Namespace, cache: Cache, log: Callable[[str], None]) -> None:
    for seed in range(a.first_seed, a.seeds_fracture + 1):
        for s_i in a.alumina_si:
            run_one(alumina_spec(a, s_i, seed), cache, log)


def part_fig15(a: argparse.Namespace, cache: Cache, log: Callable[[str], None]) -> None:
    for s_i, seed in [(v, sd) for sd in range(a.first_seed, a.seeds_fracture + 1) for v in a.fig15_si]:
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
    ap.add_argument("--fig15-si", type=lambda s: [float(x) for x in s.split(",")], default=list(FIG15_SI),
                    help="Σ_i values [Pa] of the fig15 part (default: the 10 of the sweep, 50 MPa to 4 GPa)")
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
