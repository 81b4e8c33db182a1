"""Cost growth: wall time and memory against particle count for a fixed strain increment (issue 8).

Every size loads the same imposed axial strain increment (plane strain, lateral fixed) with the
same strain step per time step, so the step count is the same at every size and the fitted
exponent of wall time against n is the cost of one step's growth (ideal: 1, linear in bonds). Peak
memory is the max RSS of a fresh subprocess per size (packing, state, CSR, curves), minus nothing.
Packings: `engine.packing.make_packing` up to --real-max particles (cached on disk), the jittered
cubic lattice of bench/engine_throughput.py above (marked in the table). Compile/cache-load time
is measured separately and kept out of the step figures.

    .venv/bin/python bench/cost_growth.py                     # 2k ... 1M, 1 thread
    .venv/bin/python bench/cost_growth.py --threads 2 --sizes 2000 20000 200000
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

STRAIN_INCREMENT = 2.0e-6  # total imposed strain per size [-]
STRAIN_STEP = 1.0e-8  # imposed strain per time step [-] (non-adaptive: the same steps at every size)


def one(n: int, threads: int, real_max: int) -> dict:
    os.environ.setdefault("NACRELAB_DATA_DIR", str(ROOT / ".pytest-data"))
    import numba
    import numpy as np

    import engine.config  # noqa: F401  (OpenMP wait policy before numba starts its threads)

    numba.set_num_threads(threads)
    t0 = time.perf_counter()
    if n <= real_max:
        from engine.packing import make_packing

        pk = make_packing(n, seed=1)
        x, r, box, pairs, kind = pk.position, pk.radius, pk.box, pk.pairs, "packing"
    else:
        from engine_throughput import lattice

        (x, r, box, pairs), kind = lattice(n), "lattice"
    t_pack = time.perf_counter() - t0
    from engine.loading import LoadingRun
    from engine.simulation import Simulation

    nb = len(pairs)
    sim = Simulation(x, r, box, pairs, np.full(nb, 1.2e12), np.full(nb, 0.24e12), np.full(nb, np.inf))
    steps = int(round(STRAIN_INCREMENT / STRAIN_STEP))
    run = LoadingRun(sim, "x", "fixed", max_strain=STRAIN_INCREMENT + 3 * STRAIN_STEP, strain_step_max=STRAIN_STEP,
                     strain_step_initial=STRAIN_STEP, adaptive=False, record_every=50)
    t0 = time.perf_counter()
    run.advance(max_steps=1)  # compile or load the cached kernels
    t_compile = time.perf_counter() - t0
    t0 = time.perf_counter()
    run.advance(max_steps=steps)
    wall = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2  # KiB -> GiB
    return {"packing": kind, "particles": sim.n, "bonds": nb, "threads": threads, "steps": run.steps - 1,
            "strain": float(sim.eps[0]), "wall_s": wall, "ns_per_bond_step": wall / (nb * steps) * 1e9,
            "particle_steps_per_s": sim.n * steps / wall, "compile_s": t_compile, "packing_s": t_pack,
            "peak_rss_gib": rss, "load_average": os.getloadavg()[0]}


def fit_exponent(n: list[float], y: list[float]) -> float:
    import numpy as np

    return float(np.polyfit(np.log(n), np.log(y), 1)[0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[2000, 8000, 32000, 128000, 512000, 1000000])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--real-max", type=int, default=32000)
    ap.add_argument("--one", nargs=2, metavar=("N", "THREADS"), help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.one:
        print("ROW " + json.dumps(one(int(a.one[0]), int(a.one[1]), a.real_max)))
        return
    print(f"fixed strain increment {STRAIN_INCREMENT:g} at {STRAIN_STEP:g} per step; {a.threads} thread(s)")
    head = ("| case | packing | particles | bonds | steps | wall [s] | ns/bond-step | particle-steps/s | "
            "compile [s] | packing [s] | peak RSS [GiB] | load |")
    print(head)
    print("|" + "---|" * 12)
    rows = []
    for n in a.sizes:
        env = dict(os.environ, NUMBA_NUM_THREADS=str(a.threads))
        out = subprocess.run([sys.executable, __file__, "--one", str(n), str(a.threads), "--real-max",
                              str(a.real_max)], capture_output=True, text=True, env=env, cwd=ROOT)
        got = [ln[4:] for ln in out.stdout.splitlines() if ln.startswith("ROW ")]
        if not got:
            print(f"| n={n} | FAILED | {out.stderr[-500:]!r} |")
            continue
        r = json.loads(got[0])
        rows.append(r)
        print(f"| fixed Δε | {r['packing']} | {r['particles']} | {r['bonds']} | {r['steps']} | {r['wall_s']:.2f} | "
              f"{r['ns_per_bond_step']:.1f} | {r['particle_steps_per_s'] / 1e6:.2f} M | {r['compile_s']:.2f} | "
              f"{r['packing_s']:.1f} | {r['peak_rss_gib']:.2f} | {r['load_average']:.1f} |", flush=True)
    if len(rows) >= 2:
        ns = [r["particles"] for r in rows]
        a_wall = fit_exponent(ns, [r["wall_s"] for r in rows])
        # memory above the interpreter + libraries (the RSS of the smallest case), over n >= 100,000
        base = min(r["peak_rss_gib"] for r in rows)
        big = [r for r in rows if r["particles"] >= 100000 and r["peak_rss_gib"] > base]
        b_mem = fit_exponent([r["particles"] for r in big], [r["peak_rss_gib"] - base for r in big]) \
            if len(big) >= 2 else float("nan")
        print(f"\nfitted exponent, wall time ~ n^a over all sizes: a = {a_wall:.3f}; memory above the "
              f"{base:.2f} GiB baseline (interpreter, NumPy, Numba) ~ n^b over n >= 100,000: b = {b_mem:.3f}")

if __name__ == "__main__":
    main()
