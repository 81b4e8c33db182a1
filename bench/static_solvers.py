"""The static solve's two solvers on the same network: SuperLU against AMG-preconditioned CG.

`engine.static_solve.BondNetwork(solver="auto")` picks SuperLU below a size and AMG-CG from it on
(`auto_solver`: from AMG_ABOVE_STIFF particles where every bond is within STIFF_CONTRAST of the
stiffest, from AMG_ABOVE otherwise). This measures both on each case's intact network (the three
normal-strain columns, as the explicit route's static check and predictor solve them), with the
wall time of the whole network build (assembly, factorisation or AMG setup, solves) and the largest
difference of the condensed stiffness C between them.

    OPENBLAS_NUM_THREADS=1 python -m bench.static_solvers --cases alumina:20000,nacre:10000,soft:10000
"""

from __future__ import annotations

import argparse
import platform
import time
from typing import Any

import numpy as np

from bench.time_to_solution import case_spec


def network_inputs(case: str, n: int) -> tuple[Any, ...]:
    """(position, radius, box, pairs, σ_N, σ_T) of the case's intact network."""
    from engine import runner
    from engine.spec import validate_spec

    sd = validate_spec(case_spec(case, n)).model_dump(mode="json")
    scene = runner.build_scene(sd)
    sn, st, _ = runner.per_bond_parameters(scene.bond_phase, runner.phase_bond_parameters(sd))
    return scene.position, scene.radius, scene.box, scene.pairs, sn, st


def measure(case: str, n: int) -> dict[str, Any]:
    from engine.static_solve import BondNetwork, auto_solver

    args = network_inputs(case, n)
    out: dict[str, Any] = {"case": case, "particles": len(args[1]), "bonds": len(args[3]),
                           "auto": auto_solver(len(args[1]), args[4])}
    C = {}
    for solver in ("amg", "direct"):
        t0 = time.perf_counter()
        net = BondNetwork(*args, columns=(0, 1, 2), solver=solver)
        out[solver] = time.perf_counter() - t0
        C[solver] = net.C[:3, :3]
    out["dC"] = float(np.abs(C["amg"] - C["direct"]).max() / np.abs(C["direct"]).max())
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", default="alumina:20000,nacre:10000,soft:10000", help="case:particles,...")
    a = ap.parse_args(argv)
    print(f"Machine: {platform.processor() or platform.machine()}\n")
    print("| case | particles | bonds | SuperLU [s] | AMG-CG [s] | SuperLU / AMG | max abs(ΔC) / max abs(C) | "
          "auto picks |")
    print("|---|---|---|---|---|---|---|---|")
    for item in a.cases.split(","):
        case, n = item.split(":")
        r = measure(case, int(n))
        print(f"| {case} | {r['particles']} | {r['bonds']} | {r['direct']:.1f} | {r['amg']:.1f} | "
              f"{r['direct'] / r['amg']:.2f} | {r['dC']:.1e} | {r['auto']} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
