"""A/B throughput of two versions of the step kernel in one process (not a timed test).

On a shared machine the speed of a core drifts by 2x within minutes (other tenants), so two
benchmark processes run one after the other compare the machine's moods, not the kernels. Here both
kernels advance the same simulation in alternating blocks of steps, seconds apart: kernel A is this
checkout's `engine.integrate`, kernel B is another version's `engine/integrate.py` (a git worktree
of the revision before a change) loaded under another module name. Every other module is this
checkout's, so B must be call-compatible with it (same arguments and slots).

    git worktree add /tmp/before <rev>
    .venv/bin/python bench/kernel_ab.py /tmp/before/engine/integrate.py            # 20k, 1 thread
    .venv/bin/python bench/kernel_ab.py /tmp/before/engine/integrate.py --threads 2 --blocks 30

Cases as `bench/engine_throughput.py` (`intact`, `broken10`: 10 % of the bonds broken, contacts on).
Reported per case: each kernel's median and best (least disturbed) ns per bond-step over its
blocks, the ratio of the bests, and the median over the block pairs of time(A)/time(B) with its
interquartile range (A after B in half of the pairs, B after
A in the other half, so a steady drift cancels). Compile and cache-load time are spent before the
first block and left out.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import time
from pathlib import Path
from types import ModuleType, SimpleNamespace
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def load_kernel(path: Path) -> ModuleType:
    """Another version's engine/integrate.py as module `kernel_b` (its imports resolve to this checkout)."""
    spec = importlib.util.spec_from_file_location("kernel_b", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["kernel_b"] = mod
    spec.loader.exec_module(mod)
    return mod


def ab_case(case: str, n: int, kernels: dict[str, Any], blocks: int, steps: int) -> dict:
    """Alternate the kernels over `blocks` pairs of `steps` steps on one simulation of `case`."""
    import numpy as np

    import engine.integrate as K
    from engine.loading import LoadingRun
    from engine.packing import make_packing
    from engine.simulation import Simulation

    pk = make_packing(n, seed=1)
    nb = len(pk.pairs)
    sim = Simulation(pk.position, pk.radius, pk.box, pk.pairs, np.full(nb, 1.2e12), np.full(nb, 0.24e12),
                     np.full(nb, np.inf))
    if case == "broken10":
        rng = np.random.default_rng(2)
        sim.bonds.broken[rng.random(nb) < 0.10] = 1
        sim._enable_contacts()
    run = LoadingRun(sim, "x", "fixed", max_strain=1.0, strain_step_max=1e-7, record_every=10**9)

    def use(mod: Any) -> None:
        K.run_steps, K.run_steps_serial = mod.run_steps, mod.run_steps_serial

    for mod in kernels.values():  # compile or load each kernel, and warm the caches
        use(mod)
        run.advance(max_steps=5)
    t = {name: [] for name in kernels}
    names = list(kernels)
    for k in range(blocks):
        for name in (names if k % 2 == 0 else names[::-1]):
            use(kernels[name])
            t0 = time.perf_counter()
            run.advance(max_steps=steps)
            t[name].append(time.perf_counter() - t0)
    use(kernels["A"])
    ta, tb = np.array(t["A"]), np.array(t["B"])
    ratio = ta / tb
    q1, med, q3 = np.percentile(ratio, [25, 50, 75])
    return {"case": case, "particles": sim.n, "bonds": nb, "blocks": blocks, "steps": steps,
            "A_ns": float(np.median(ta)) / (nb * steps) * 1e9, "B_ns": float(np.median(tb)) / (nb * steps) * 1e9,
            "A_best": float(ta.min()) / (nb * steps) * 1e9, "B_best": float(tb.min()) / (nb * steps) * 1e9,
            "ratio": float(med), "q1": float(q1), "q3": float(q3)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("kernel_b", type=Path, help="the other version's engine/integrate.py")
    ap.add_argument("--particles", type=int, default=20000)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--cases", nargs="+", default=["intact", "broken10"])
    ap.add_argument("--blocks", type=int, default=20, help="pairs of blocks per case")
    ap.add_argument("--steps", type=int, default=50, help="steps per block")
    a = ap.parse_args(argv)
    os.environ.setdefault("NACRELAB_DATA_DIR", str(ROOT / ".pytest-data"))
    import numba

    import engine.config  # noqa: F401  (the OpenMP wait policy before numba starts its threads)
    import engine.integrate as K

    numba.set_num_threads(a.threads)
    # A held apart from the module: `use` rebinds engine.integrate's kernels to each in turn
    kernels = {"A": SimpleNamespace(run_steps=K.run_steps, run_steps_serial=K.run_steps_serial),
               "B": load_kernel(a.kernel_b.resolve())}
    print(f"A: {K.__file__}\nB: {a.kernel_b}\nthreads {a.threads}, {os.cpu_count()} cores, load "
          f"{os.getloadavg()[0]:.1f}\n")
    print("| case | particles | bonds | blocks x steps | A ns/bond-step: median, best | B: median, best | "
          "time A/B: median [IQR] | best A/B |")
    print("|---|---|---|---|---|---|---|---|")
    for case in a.cases:
        r = ab_case(case, a.particles, kernels, a.blocks, a.steps)
        print(f"| {r['case']} | {r['particles']} | {r['bonds']} | {r['blocks']} x {r['steps']} | {r['A_ns']:.1f}, "
              f"{r['A_best']:.1f} | {r['B_ns']:.1f}, {r['B_best']:.1f} | {r['ratio']:.3f} "
              f"[{r['q1']:.3f}, {r['q3']:.3f}] | {r['A_best'] / r['B_best']:.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
