"""Packing generation benchmark (Sec. 2.4): wall time and packing statistics per size.

Run: .venv/bin/python bench/packing_speed.py [--sizes 2000 7000 20000] [--seeds 5] [--aspect 1 1 1]
Prints a Markdown table (n, seeds, wall and CPU time per packing, D, Z, Z_b, Z_b·D as mean ± std
over seeds). CPU time is the process time of this (single-threaded) generator: on a shared machine
the wall time can be several times larger. The JIT compile is paid first on a tiny packing and
reported apart. No disk cache is used.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[2000, 7000, 20000])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--aspect", type=float, nargs=3, default=[1.0, 1.0, 1.0])
    args = ap.parse_args()

    from engine.packing import PROTOCOL, make_packing

    t0 = time.perf_counter()
    make_packing(200, seed=1, use_cache=False)
    compile_s = time.perf_counter() - t0
    print(f"protocol {PROTOCOL}; box aspect {tuple(args.aspect)}; {os.cpu_count()} cores "
          f"({platform.processor() or platform.machine()}); first call incl. JIT compile/cache load "
          f"{compile_s:.1f} s\n")
    print("| n | seeds | wall time per packing [s] | CPU time [s] | D | Z (D = 0.5) | Z_b | Z_b·D |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")

    def ms(values: list[float], fmt: str) -> str:
        sd = statistics.stdev(values) if len(values) > 1 else 0.0
        return f"{statistics.mean(values):{fmt}} ± {sd:{fmt}}"

    for n in args.sizes:
        walls, cpus, d, z, zb, zbd = [], [], [], [], [], []
        for seed in range(1, args.seeds + 1):
            t, c = time.perf_counter(), time.process_time()
            p = make_packing(n, seed=seed, box_aspect=tuple(args.aspect), use_cache=False)
            walls.append(time.perf_counter() - t)
            cpus.append(time.process_time() - c)
            s = p.stats
            d.append(s["D"])
            z.append(s["Z"])
            zb.append(s["Z_b"])
            zbd.append(s["Z_b_D"])
        print(f"| {n} | {args.seeds} | {ms(walls, '.2f')} (max {max(walls):.2f}) | {ms(cpus, '.2f')} | "
              f"{ms(d, '.4f')} | "
              f"{ms(z, '.3f')} | {ms(zb, '.3f')} | {ms(zbd, '.3f')} |", flush=True)


if __name__ == "__main__":
    main()
