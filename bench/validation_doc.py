"""The text of docs/validation.md: its sections in order, the prose around each table, and the
writing of its two SVG plots beside it (`render`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from validation_cache import Cache
from validation_plots import elastic_svg, fracture_svg
from validation_specs import ALUMINA_SI, FIG15_SI
from validation_tables import (
    INITIATION_EVENTS_MAX,
    alumina_table,
    bulk_summary,
    convergence_cell,
    convergence_table,
    elastic_table,
    fig15_optimum,
    fig15_summary,
    fracture_cell,
    fracture_convergence_table,
    fracture_rows,
    fracture_table,
    initiation_rows,
    initiation_table,
    predictor_table,
    regime_factor_table,
    routes_table,
    schedule_table,
    sequential_failure_table,
    soft_table,
)

DOC = Path(__file__).resolve().parents[1] / "docs" / "validation.md"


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
        predictor_table(fr, fracture_cell, initiation_rows(cache)),
        "The same (d) cells on the default route with the Eq 8 tolerance schedule (issue 23, eleventh session: "
        "`solver.peak_kinetic_energy_tolerance`, 1e-7 until Σ_init's N breaks and while the stress is within 0.8 "
        "of its peak, the row's 1e-6 after; `--parts fracture --predictor static`, the other arguments as those "
        "rows') beside the predicted rows at one tolerance above and the paper's loading:",
        "",
        schedule_table(fr, fracture_cell, initiation_rows(cache)),
        "The (c) fracture convergence cells (ρ = 20, k = 0.25, E_i/E_t = 0.1) on the new default "
        "(`--parts fracture_convergence --predictor static`):",
        "",
        predictor_table(fr, lambda r: convergence_cell(r, a.phi_convergence)),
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
    (DOC.parent / "validation_elastic.svg").write_text(elastic_svg(el_rows), encoding="utf-8")
    fr = fracture_rows(cache)
    initiation_runs = [r for r in initiation_rows(cache) if r["max_breaks"] <= INITIATION_EVENTS_MAX]
    (DOC.parent / "validation_fracture.svg").write_text(fracture_svg(fr, initiation_runs), encoding="utf-8")
    bulk_md = bulk_summary(bulk)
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
