"""Bias of the Eq 8 tolerance on the default route to failure, told apart from seed scatter.

One run per (case, seed, tolerance) on the explicit route with the static predictor (what
`solver.mode = "auto"` loads to failure with), the cases of `bench/time_to_solution.py`. A fracture
trajectory is chaotic: one seed's Σ_max or W at two tolerances differs by the solver's bias plus a
trajectory's scatter. Paired by seed (same packing, only the tolerance differs), the mean of the
per-seed differences d = X(tol) − X(reference tol), over its standard error, says whether a bias is
resolved; the table gives mean(d) / mean(X_ref) ± its standard error (sem / mean(X_ref)) and the
seed scatter of X_ref itself (std / mean). Results are cached in bench/results/tolerance_bias.json.

    NUMBA_NUM_THREADS=1 python -m bench.tolerance_bias --cases nacre,soft --particles 600 --seeds 8 \
        --tolerances 1e-6,1e-7,1e-8

A setting is one tolerance ("1e-6": the same tolerance throughout) or a schedule "PEAK/TAIL"
("1e-7/1e-6": solver.peak_kinetic_energy_tolerance up to and around the peak, kinetic_energy_tolerance
in the post-peak tail; `engine.loading.LoadingRun`).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from bench.results_cache import merge_into
from bench.time_to_solution import case_spec

CACHE = Path(__file__).with_name("results") / "tolerance_bias.json"
#: the quantities compared (summary keys of the axial direction)
QUANTITIES = ("sigma_init", "sigma_max", "dissipated_energy", "friction_work")


def parse_setting(text: str) -> tuple[float | None, float]:
    """(peak tolerance or None, tolerance) of a setting "TOL" or "PEAK/TAIL"."""
    if "/" in text:
        peak, tail = text.split("/")
        return float(peak), float(tail)
    return None, float(text)


def setting_of(r: dict[str, Any]) -> str:
    """The setting of a cached row (rows from before the schedule ran at one tolerance)."""
    return r.get("setting") or f"{r['tol']:g}"


def run_one(case: str, n: int, seed: int, setting: str) -> dict[str, Any]:
    """One run to failure on the default route at an Eq 8 tolerance setting (module docstring)."""
    import engine

    peak, tol = parse_setting(setting)
    spec = case_spec(case, n, seed)
    spec["solver"] = {"mode": "full", "predictor": "static", "kinetic_energy_tolerance": tol,
                      "peak_kinetic_energy_tolerance": tol if peak is None else peak}
    t0 = time.perf_counter()
    res = engine.run(spec)
    d = res.summary["directions"]["axial"]
    return {"case": case, "n": n, "seed": seed, "tol": tol, "peak_tol": peak, "setting": setting,
            "steps": res.summary["steps"], "wall_s": time.perf_counter() - t0, "regime": res.summary["regime"],
            **{q: d[q] for q in QUANTITIES}}


def normalised(setting: str) -> str:
    """One spelling per setting ("1e-07" and "1E-7" are "1e-07"; "PEAK/TAIL" likewise)."""
    peak, tol = parse_setting(setting)
    return f"{tol:g}" if peak is None else f"{peak:g}/{tol:g}"


def key(case: str, n: int, seed: int, setting: str) -> str:
    return f"{case}:{n}:{seed}:{normalised(setting)}"


def bias(rows: list[dict[str, Any]], q: str, tol: str, ref: str) -> tuple[float, float, float, int] | None:
    """(mean(d)/mean(X_ref), sem(d)/mean(X_ref), std(X_ref)/mean(X_ref), seeds) of quantity q between
    setting `tol` and `ref`, paired by seed; None with fewer than 2 pairs."""
    by = {(r["seed"], setting_of(r)): r for r in rows}
    pairs = [(by[(s, tol)][q], by[(s, ref)][q]) for s, t in by if t == ref and (s, tol) in by
             and by[(s, tol)][q] is not None and by[(s, ref)][q] is not None]
    if len(pairs) < 2:
        return None
    x, x_ref = np.array(pairs, float).T
    m = float(x_ref.mean())
    if m == 0.0:
        return None
    d = x - x_ref
    return (float(d.mean() / m), float(d.std(ddof=1) / np.sqrt(len(d)) / m), float(x_ref.std(ddof=1) / m), len(d))


def table(rows: dict[str, Any], ref: str) -> str:
    out = ["| case | n | tolerance | seeds | steps (mean) | Σ_init bias | Σ_max bias | W bias | friction bias | "
           "regimes | seed scatter of the reference (Σ_init, Σ_max, W, friction) |", "|" + "---|" * 11]
    groups = sorted({(r["case"], r["n"]) for r in rows.values()})
    for case, n in groups:
        g = [r for r in rows.values() if r["case"] == case and r["n"] == n]
        for tol in sorted({setting_of(r) for r in g}, key=lambda t: tuple(-x for x in _order(t))):
            at = [r for r in g if setting_of(r) == tol]
            cells, scatter = [], []
            for q in QUANTITIES:
                b = bias(g, q, tol, ref) if tol != ref else None
                cells.append("" if b is None else f"{100 * b[0]:+.1f} ± {100 * b[1]:.1f} %")
                s = bias(g, q, ref, ref)
                scatter.append("–" if s is None else f"{100 * s[2]:.1f} %")
            regimes = "".join(str(r["regime"]) for r in sorted(at, key=lambda r: r["seed"]))
            out.append(f"| {case} | {n} | {tol}{' (reference)' if tol == ref else ''} | {len(at)} | "
                       f"{np.mean([r['steps'] for r in at]):,.0f} | " + " | ".join(cells) +
                       f" | {regimes} | {', '.join(scatter) if tol == ref else ''} |")
    return "\n".join(out) + "\n"


def _order(setting: str) -> tuple[float, float]:
    """Sort key of a setting: its tail tolerance, then its peak tolerance (a schedule after its tail's
    single tolerance)."""
    peak, tol = parse_setting(setting)
    return tol, peak if peak is not None else tol * 10


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", default="nacre,soft")
    ap.add_argument("--particles", type=int, default=600)
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--tolerances", default="1e-6,1e-7,1e-8",
                    help="settings (TOL or PEAK/TAIL, module docstring); the last is the reference")
    ap.add_argument("--refresh", action="store_true")
    a = ap.parse_args(argv)
    tols = [normalised(t) for t in a.tolerances.split(",")]
    rows = json.loads(CACHE.read_text()) if CACHE.exists() else {}
    for case in a.cases.split(","):
        for seed in range(1, a.seeds + 1):
            for tol in tols:
                k = key(case, a.particles, seed, tol)
                if k in rows and not a.refresh:
                    continue
                rows[k] = run_one(case, a.particles, seed, tol)
                print(f"{k}: {rows[k]['steps']} steps, {rows[k]['wall_s']:.1f} s", flush=True)
                rows = merge_into(CACHE, {k: rows[k]})
    sel = {k: r for k, r in rows.items() if r["case"] in a.cases.split(",") and r["n"] == a.particles
           and setting_of(r) in tols and r["seed"] <= a.seeds}
    print(f"\nMachine: {platform.processor() or platform.machine()}; bias = mean over seeds of X(tol) − "
          f"X({tols[-1]}) over the mean of X at the reference, ± its standard error\n")
    print(table(sel, tols[-1]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
