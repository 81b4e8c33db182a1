"""How much stiffness the bond network loses at a tablet/interface boundary (a diagnostic of issue 5's
E_x convergence).

The RVE's E_x at 10,000 particles sits 3-5 % below its value at 40,000 (docs/validation.md, (c)). This
bench removes the end gaps and the shear lag and keeps only the material boundaries: the same packing
as the RVE (`engine.rve.rve_sizing`, `engine.packing.make_packing`), its particles assigned to two
tablet bands and two interface bands by the centre's y exactly as `engine.rve.build_rve` does, but
no particle removed. That laminate has an exact elastic answer from its phases alone (Backus
averaging for layers normal to y, loading with ε_yy = ε_zz = 0 as Sec. 3.2):

    C_xx,lam = A (C11 − C12²/C22) + H C12²/C22,    C_yy,lam = H C22,
    A = φ + (1 − φ) r,   H = 1 / (φ + (1 − φ)/r),

where C11, C12, C22 [Pa] are the Voigt entries of the same packing with every bond a tablet bond,
and r = σ_N,i/σ_N,t (= σ_T,i/σ_T,t: equal ν, so the interface network is the tablet's scaled by r).
Anything the DEM laminate misses against that is the discretization of the boundaries: the mixed
bonds (Eq 2, in series) and the particles' band assignment. Rows:

- `Eq 2 (the engine)`: mixed bonds in series, as `engine.runner.per_bond_parameters`;
- `midpoint rule`: each bond takes the phase of its midpoint's band (no mixed bond), for comparison.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/laminate_boundary.py --particles 10000,40000 --seeds 3

Prints a markdown table (case, particles, bonds, t and t_i in diameters, C_xx and C_yy of the DEM
laminate against the Backus value, wall time) for docs/validation.md.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from engine.packing import make_packing
from engine.runner import per_bond_parameters, phase_bond_parameters
from engine.rve import rve_sizing, tablet_row
from engine.static_solve import elastic_response, minimum_image

E_T, NU = 1.0e11, 0.2


def laminate(n: int, seed: int, rho: float, k: float, phi: float, e_ratio: float) -> list[dict]:
    sizing = rve_sizing(rho, phi, 4, n, overlap_ratio=k)
    p = make_packing(sizing.n_packing, seed=seed, box_aspect=sizing.box_d)
    box = np.asarray(p.box, float)
    ly = float(box[1])
    t = phi * ly / 2.0
    ti = ly / 2.0 - t
    d = 2.0 * float(np.mean(p.radius))
    particle_phase = np.where(tablet_row(p.position[:, 1], t, ti) >= 0, 0, 1).astype(np.int8)
    pa, pb = particle_phase[p.pairs[:, 0]], particle_phase[p.pairs[:, 1]]
    bond_phase = np.where(pa == pb, pa, 2).astype(np.int8)
    spec = {"geometry": {"type": "brick_and_mortar"},
            "tablet": {"young_modulus": E_T, "poisson_ratio": NU, "strength": 1e9},
            "interface": {"young_modulus": e_ratio * E_T, "poisson_ratio": NU, "strength": 1e8}}
    params = phase_bond_parameters(spec)
    r = params["interface"]["sigma_n"] / params["tablet"]["sigma_n"]
    assert abs(params["interface"]["sigma_t"] / params["tablet"]["sigma_t"] - r) < 1e-12 * r  # equal ν

    def solve(sn: np.ndarray, st: np.ndarray) -> tuple[np.ndarray, float]:
        t0 = time.perf_counter()
        C = elastic_response(p.position, p.radius, box, p.pairs, sn, st, solver="auto", columns=(0, 1))
        return C, time.perf_counter() - t0

    nb = len(p.pairs)
    C_t, w_t = solve(np.full(nb, params["tablet"]["sigma_n"]), np.full(nb, params["tablet"]["sigma_t"]))
    a = phi + (1.0 - phi) * r
    h = 1.0 / (phi + (1.0 - phi) / r)
    c11, c12, c22 = C_t[0, 0], C_t[0, 1], C_t[1, 1]
    backus_xx = a * (c11 - c12**2 / c22) + h * c12**2 / c22
    backus_yy = h * c22
    rows = []
    sn, st, _ = per_bond_parameters(bond_phase, params)
    # the midpoint rule: the band of the bond's midpoint (minimum image) decides its phase
    mid_y = (p.position[p.pairs[:, 0], 1] + 0.5 * minimum_image(p.position, box, p.pairs)[:, 1]) % ly
    mid_phase = np.where(tablet_row(mid_y, t, ti) >= 0, 0, 1).astype(np.int8)
    sn_m, st_m, _ = per_bond_parameters(mid_phase, params)
    for case, (a_n, a_t) in (("Eq 2 (the engine)", (sn, st)), ("midpoint rule", (sn_m, st_m))):
        C, wall = solve(a_n, a_t)
        rows.append({"case": case, "n": len(p.radius), "seed": seed, "bonds": nb,
                     "mixed": int((bond_phase == 2).sum()) if case.startswith("Eq 2") else 0,
                     "t_d": t / d, "ti_d": ti / d, "xx": C[0, 0] / backus_xx - 1.0, "yy": C[1, 1] / backus_yy - 1.0,
                     "wall": wall + w_t})
    return rows


def _sd(v: np.ndarray) -> str:
    """' ± std' in percent for more than one seed."""
    return f" ± {100 * v.std(ddof=1):.1f}" if len(v) > 1 else ""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--particles", type=lambda s: [int(x) for x in s.split(",")], default=[10000, 40000])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--rho", type=float, default=20.0)
    ap.add_argument("--k", type=float, default=0.25)
    ap.add_argument("--phi", type=float, default=0.75)
    ap.add_argument("--e-ratio", type=float, default=0.1)
    a = ap.parse_args()
    rows = [r for n in a.particles for s in range(1, a.seeds + 1)
            for r in laminate(n, s, a.rho, a.k, a.phi, a.e_ratio)]
    print(f"Laminate of the ρ = {a.rho:g}, φ = {a.phi:g} RVE's bands (no end gap), E_i/E_t = {a.e_ratio:g}, "
          f"4 layers in z; mean ± std over {a.seeds} seed(s)\n")
    print("| case | particles | bonds | mixed bonds | t [d] | t_i [d] | C_xx vs Backus | C_yy vs Backus | wall [s] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for n in a.particles:
        for case in ("Eq 2 (the engine)", "midpoint rule"):
            g = [r for r in rows if r["case"] == case and abs(r["n"] - n) < 0.05 * n]
            xx = np.array([r["xx"] for r in g])
            yy = np.array([r["yy"] for r in g])
            print(f"| {case} | {round(np.mean([r['n'] for r in g]))} | {round(np.mean([r['bonds'] for r in g]))} | "
                  f"{round(np.mean([r['mixed'] for r in g]))} | {g[0]['t_d']:.2f} | {g[0]['ti_d']:.2f} | "
                  f"{100 * xx.mean():+.1f}{_sd(xx)} % | {100 * yy.mean():+.1f}{_sd(yy)} % | "
                  f"{np.mean([r['wall'] for r in g]):.0f} |")


if __name__ == "__main__":
    main()
