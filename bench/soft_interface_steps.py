"""Hard case of issue 8: what a soft interface (E_i/E_t = 1e-3) costs each route.

The cell: ρ = 10, ρ0 = 2.5, φ = 0.87, 3 layers, Σ_i/Σ_t = 1/6 (the hard-case cell of
tests/engine/test_hard_cases.py). The tablets set the explicit time step; the interface relaxes
~√(E_t/E_i) ≈ 30× slower, so each quasi-static state needs far more steps. Rows:

- `static`: E_x, E_y by one solve of the intact network (the exact linear answer, the reference);
- `explicit, KE tol T`: axial and transverse loading to `--max-strain` (elastic: no bond breaks
  below it), E_x, E_y from the curves' slopes (Eqs 22-23), steps and wall time;
- `sequential linear`: 60 break events (Σ_init at 50), no time stepping.

    OPENBLAS_NUM_THREADS=1 NUMBA_NUM_THREADS=1 .venv/bin/python bench/soft_interface_steps.py

Prints a markdown table (case, particles, bonds, steps, wall time, ns per bond-step, error of E_x and
E_y against the static route) for docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import copy
import os
import time

import engine


def cell(n: int, e_ratio: float) -> dict:
    return {"name": "soft interface steps", "geometry": {"type": "brick_and_mortar", "aspect_ratio": 10.0,
                                                          "overlap_ratio": 0.25, "tablet_fraction": 0.87,
                                                          "thickness_layers": 3},
            "tablet": {"young_modulus": 1e11, "poisson_ratio": 0.2, "strength": 2e7},
            "interface": {"young_modulus": e_ratio * 1e11, "poisson_ratio": 0.2, "strength": 2e7 / 6},
            "loading": {"directions": ["axial", "transverse"], "lateral": "fixed"},  # as the cached rows
            "discretization": {"particles": n, "seed": 1},
            "solver": {}}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--particles", type=int, default=4000)
    ap.add_argument("--e-ratio", type=float, default=1e-3)
    ap.add_argument("--max-strain", type=float, default=4e-4)
    ap.add_argument("--ke-tol", type=float, nargs="*", default=[1e-6, 1e-8],
                    help="explicit rows (none: `--ke-tol` alone runs the static and sequential-linear rows only)")
    a = ap.parse_args()
    rows = []
    s = cell(a.particles, a.e_ratio)
    s["solver"] = {"mode": "moduli"}
    t0 = time.perf_counter()
    ref = engine.run(copy.deepcopy(s)).summary
    rows.append(("static", ref, time.perf_counter() - t0))
    for tol in a.ke_tol:
        s = cell(a.particles, a.e_ratio)
        s["loading"]["max_strain"] = a.max_strain
        s["solver"] = {"mode": "full", "kinetic_energy_tolerance": tol}  # auto would take the static route
        t0 = time.perf_counter()
        sm = engine.run(copy.deepcopy(s)).summary
        if sum(sm["broken_bonds"].values()):
            print(f"warning: {sum(sm['broken_bonds'].values())} bonds broke below max_strain = {a.max_strain:g}")
        rows.append((f"explicit, KE tol {tol:g}, to ε = {a.max_strain:g}", sm, time.perf_counter() - t0))
    s = cell(a.particles, a.e_ratio)
    s["loading"]["directions"] = ["axial"]
    s["solver"] = {"mode": "sequential_linear", "max_breaks": 60}
    t0 = time.perf_counter()
    sl = engine.run(copy.deepcopy(s)).summary
    rows.append(("sequential linear, 60 events (axial)", sl, time.perf_counter() - t0))
    print(f"E_i/E_t = {a.e_ratio:g}, {a.particles} particles; threads: NUMBA {os.environ.get('NUMBA_NUM_THREADS')}, "
          f"OpenBLAS {os.environ.get('OPENBLAS_NUM_THREADS')}\n")
    print("| case | particles | bonds | steps | wall [s] | ns/bond-step | E_x/E_t | E_y/E_t | E_x vs static | "
          "E_y vs static | Σ_init/Σ_t | end |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, sm, wall in rows:
        def pct(q: str, sm: dict = sm) -> str:
            return "ref" if sm is ref else f"{100 * (sm[q] / ref[q] - 1):+.1f} %"

        nsb = sm.get("ns_per_bond_step") if sm.get("route") == "explicit" else None
        init = sm.get("sigma_init")
        print(f"| {name} | {sm['particles']} | {sm['bonds']} | {sm['steps']} | {wall:.1f} | "
              f"{'' if not nsb else f'{nsb:.0f}'} | {sm['E_x'] / 1e11:.4f} | {sm['E_y'] / 1e11:.4f} | {pct('E_x')} | "
              f"{pct('E_y')} | {'' if init is None else f'{init / 2e7:.3f}'} | "
              f"{', '.join(sorted({str(d.get('end_reason')) for d in sm.get('directions', {}).values()}))} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
