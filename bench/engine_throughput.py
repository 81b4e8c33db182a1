"""Engine throughput: full quasi-static steps of a bonded periodic packing (not a timed test).

A full step is what a loading run does every step: control (Eq 8), kicks and drift with rotations,
affine cell strain, the beam law with Rankine check for every bond, CSR gather, damping, kinetic
energy, Love stress and the energy ledger (and contacts, in the broken case).

Cases: `intact` (unbreakable bonds) and `broken10` (10 % of the bonds broken at random, contacts
on). Every (size, case, threads) runs in a fresh subprocess so that compile/cache-load time and
peak memory (max RSS) are its own. On a shared machine the wall-clock figures include the time the
process waited for a core; `cpu s` is the CPU time of the measured steps and `idle est.` =
bond-steps x threads / CPU time, the throughput the same work would give with the cores to itself
(it leaves out synchronisation waits, so it is an upper estimate for 2 threads).
Packings: `engine.packing.make_packing` (cached on disk) up to
--real-max particles, a jittered cubic lattice (Z_b ~ 6) above, marked in the table.

    .venv/bin/python bench/engine_throughput.py                # 5k, 20k, 100k, 1M; 1 and 2 threads
    .venv/bin/python bench/engine_throughput.py --sizes 20000 --threads 2
    .venv/bin/python bench/engine_throughput.py --sizes 20000 --cell-order   # spatially ordered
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


def lattice(n: int, seed: int = 1):
    """Jittered cubic lattice with ~n particles, 5 % dispersion, bonds within 1.075 (R_i + R_j)."""
    import numpy as np

    from engine.cell import min_image_np, wrap
    from engine.neighbors import contact_candidates

    R = 1e-6
    k = round(n ** (1 / 3))
    m = (k, k, max(3, round(n / (k * k))))
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(*[np.arange(a) for a in m], indexing="ij"), axis=-1).reshape(-1, 3)
    box = np.array(m, dtype=float) * 2 * R
    x = wrap((g + 0.5) * 2 * R + rng.normal(0, 0.04 * R, size=g.shape), box)
    r = R * (1 + 0.05 * rng.uniform(-1, 1, size=len(x)))
    cand = contact_candidates(x, r, box, 0.17 * R, np.zeros(0, np.int64))
    d = np.linalg.norm(min_image_np(x[cand[:, 1]] - x[cand[:, 0]], box), axis=1)
    pairs = cand[d <= 1.075 * (r[cand[:, 0]] + r[cand[:, 1]])]
    return x, r, box, pairs


def cell_order(x, box, pairs, cell: float):
    """The same packing with particles renumbered in cell order (bonds re-sorted): what the step
    would see if the packing generator returned spatially ordered particles."""
    import numpy as np

    c = np.floor(x / cell).astype(np.int64)
    nc = c.max(axis=0) + 1
    perm = np.argsort((c[:, 0] * nc[1] + c[:, 1]) * nc[2] + c[:, 2], kind="stable")
    inv = np.empty_like(perm)
    inv[perm] = np.arange(len(perm))
    pr = np.sort(inv[pairs], axis=1)
    return perm, pr[np.lexsort((pr[:, 1], pr[:, 0]))]


def one(n: int, case: str, threads: int, steps: int | None, real_max: int, ordered: bool = False) -> dict:
    """Run one case in this process; returns the table row."""
    os.environ.setdefault("NACRELAB_DATA_DIR", str(ROOT / ".pytest-data"))
    import numba
    import numpy as np

    import engine.config  # noqa: F401  (sets the OpenMP wait policy before numba starts its threads)

    numba.set_num_threads(threads)
    t0 = time.perf_counter()
    kind = "lattice"
    if n <= real_max:
        from engine.packing import make_packing

        pk = make_packing(n, seed=1)
        x, r, box, pairs = pk.position, pk.radius, pk.box, pk.pairs
        kind = "packing"
    else:
        x, r, box, pairs = lattice(n)
    if ordered:
        perm, pairs = cell_order(x, box, pairs, 2.2 * float(r.mean()))
        x, r = x[perm], r[perm]
        kind += "*"
    t_pack = time.perf_counter() - t0
    from engine.loading import LoadingRun
    from engine.simulation import Simulation

    nb = len(pairs)
    t0 = time.perf_counter()
    sim = Simulation(x, r, box, pairs, np.full(nb, 1.2e12), np.full(nb, 0.24e12), np.full(nb, np.inf))
    if case == "broken10":
        rng = np.random.default_rng(2)
        sim.bonds.broken[rng.random(nb) < 0.10] = 1
        sim._enable_contacts()
    t_setup = time.perf_counter() - t0
    run = LoadingRun(sim, "x", "fixed", max_strain=1.0, strain_step_max=1e-7, record_every=10**9)
    t0 = time.perf_counter()
    run.advance(max_steps=2)  # first call: compile or load the cached kernels
    t_compile = time.perf_counter() - t0
    run.advance(max_steps=3)  # warm caches
    if steps is None:
        steps = int(min(2000, max(10, 4e7 / nb)))
    t0 = time.perf_counter()
    c0 = time.process_time()
    run.advance(max_steps=steps)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2  # KiB -> GiB
    return {"case": case, "packing": kind, "particles": sim.n, "bonds": nb, "threads": threads, "steps": steps,
            "wall_s": wall, "bond_steps_per_s": nb * steps / wall, "particle_steps_per_s": sim.n * steps / wall,
            "ns_per_bond_step": wall / (nb * steps) * 1e9, "cpu_s": cpu,
            "bond_steps_per_cpu_s_x_threads": nb * steps * threads / cpu,
            "load_average": os.getloadavg()[0], "compile_s": t_compile, "setup_s": t_setup,
            "packing_s": t_pack, "peak_rss_gib": rss, "contacts": int(len(sim.contacts.pairs))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[5000, 20000, 100000, 1000000])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--cases", nargs="+", default=["intact", "broken10"])
    ap.add_argument("--steps", type=int, default=None, help="steps per case (default: ~4e7 bond-steps)")
    ap.add_argument("--real-max", type=int, default=20000, help="largest n built with make_packing")
    ap.add_argument("--cell-order", action="store_true",
                    help="renumber particles in cell order first (marked * in the packing column)")
    ap.add_argument("--one", nargs=3, metavar=("N", "CASE", "THREADS"), help=argparse.SUPPRESS)
    ap.add_argument("--json", action="store_true", help="print rows as JSON lines too")
    a = ap.parse_args()
    if a.one:
        row = one(int(a.one[0]), a.one[1], int(a.one[2]), a.steps, a.real_max, a.cell_order)
        print("ROW " + json.dumps(row))
        return
    head = (f"{'case':<9} {'packing':<8} {'particles':>9} {'bonds':>9} {'thr':>3} {'steps':>5} {'wall s':>7} "
            f"{'bond-steps/s':>12} {'part-steps/s':>12} {'ns/bond-step':>12} {'cpu s':>6} {'idle est.':>10} "
            f"{'compile s':>9} {'peak GiB':>8} {'load':>5}")
    print(head)
    print("-" * len(head))
    for n in a.sizes:
        for case in a.cases:
            for t in a.threads:
                cmd = [sys.executable, __file__, "--one", str(n), case, str(t), "--real-max", str(a.real_max)]
                if a.steps:
                    cmd += ["--steps", str(a.steps)]
                if a.cell_order:
                    cmd += ["--cell-order"]
                env = dict(os.environ, NUMBA_NUM_THREADS=str(max(a.threads)))
                out = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
                rows = [ln[4:] for ln in out.stdout.splitlines() if ln.startswith("ROW ")]
                if not rows:
                    print(f"{case:<9} n={n} threads={t}: FAILED\n{out.stderr[-2000:]}")
                    continue
                r = json.loads(rows[0])
                print(f"{r['case']:<9} {r['packing']:<8} {r['particles']:>9} {r['bonds']:>9} {r['threads']:>3} "
                      f"{r['steps']:>5} {r['wall_s']:>7.2f} {r['bond_steps_per_s'] / 1e6:>10.2f} M "
                      f"{r['particle_steps_per_s'] / 1e6:>10.2f} M {r['ns_per_bond_step']:>12.1f} "
                      f"{r['cpu_s']:>6.2f} {r['bond_steps_per_cpu_s_x_threads'] / 1e6:>8.2f} M "
                      f"{r['compile_s']:>9.2f} {r['peak_rss_gib']:>8.2f} {r['load_average']:>5.1f}", flush=True)
                if a.json:
                    print("JSON " + json.dumps(r), flush=True)


if __name__ == "__main__":
    main()
