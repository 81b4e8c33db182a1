"""Time to solution of a test to failure, per route, in seconds and in explicit step-equivalents.

Cases (brick-and-mortar cells of ρ = 6, k = 0.5, φ = 0.75, 3 layers, Σ_t/E_t = 3e-3 unless said):
- `nacre`: E_i/E_t = 0.1, Σ_i/Σ_t = 1/6 (the cell of tests/engine/test_runner.py);
- `soft`: E_i/E_t = 1e-3, Σ_t/E_t = 5e-4, Σ_i/Σ_t = 1/6 (issue 23's soft interface, Σ_i/E_i = 0.083);
- `mid`: E_i/E_t = 1e-2, the strengths of `soft`;
- `alumina`: examples/alumina.json (the nacre-like alumina of Sec. 5, 4 layers, both directions, the
  loading's defaults: issue 23's target case);
- `soft_rho1`: ρ = 10, ρ0 = 1, φ = 0.87, E_i/E_t = 1e-3, Σ_t/E_t = 5e-4, Σ_i/Σ_t = 1/6, 4 layers, both
  directions (issue 23's soft-interface target).

Each case runs on the routes asked (`--routes`): `explicit` (solver.mode full at the default Eq 8
tolerance), `explicit_tight` (tolerance 1e-8: the reference of Σ_max, W and friction), `predicted`
(the explicit route with the static predictor, what `solver.mode = "auto"` runs; `predicted_tight` at
tolerance 1e-7), `implicit`,
`sequential_linear` (the reference of Σ_init), and `implicit_half`, `implicit_quarter` (the implicit
route at half and a quarter of its default strain increment: its convergence). For each: particles,
bonds, steps (explicit) or linear solves (implicit, sequential), the wall time split into packing,
compile, static check and solve, the cost of one intact explicit step on the same packing (median
over 5 chunks of 100 steps, same thread count, measured in this run), the run in step-equivalents =
(wall − packing − compile) ÷ that step cost, and the errors of E_x, Σ_init, Σ_max, W, friction work
against the references and the regime. Results are cached in bench/results/time_to_solution.json (a
row per case, route and n); `--refresh` recomputes.

    python bench/time_to_solution.py --particles 1500 --cases nacre,soft --routes explicit,implicit,sequential_linear
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from bench.results_cache import merge_into

CACHE = Path(__file__).with_name("results") / "time_to_solution.json"


EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def case_spec(case: str, n: int, seed: int = 1) -> dict[str, Any]:
    """The spec of a case (axial direction, to failure; `alumina` and `soft_rho1`: both directions, the
    loading's defaults)."""
    if case == "alumina":  # issue 23's target: examples/alumina.json (4 layers, both directions)
        spec = json.loads((EXAMPLES / "alumina.json").read_text())
        spec["discretization"] = {**spec["discretization"], "particles": n, "seed": seed}
        return spec
    if case == "soft_rho1":  # issue 23's soft target: ρ = 10, ρ0 = 1, φ = 0.87, E_i/E_t = 1e-3, 4 layers
        return {"name": "time to solution: soft_rho1",
                "geometry": {"type": "brick_and_mortar", "aspect_ratio": 10, "overlap_ratio": 0.1,
                             "tablet_fraction": 0.87, "thickness_layers": 4},
                "tablet": {"young_modulus": 1e11, "poisson_ratio": 0.2, "strength": 5e7},
                "interface": {"young_modulus": 1e8, "poisson_ratio": 0.2, "strength": 5e7 / 6},
                "loading": {"directions": ["axial", "transverse"], "max_strain": None},
                "discretization": {"particles": n, "seed": seed}}
    et = 1.0e11
    if case == "nacre":
        st, ei = 3.0e8, 1.0e10
    elif case == "soft":
        st, ei = 5.0e-4 * et, 1.0e-3 * et
    elif case == "mid":
        st, ei = 5.0e-4 * et, 1.0e-2 * et
    else:
        raise SystemExit(f"unknown case {case!r}")
    return {"name": f"time to solution: {case}",
            "geometry": {"type": "brick_and_mortar", "aspect_ratio": 6, "overlap_ratio": 0.5,
                         "tablet_fraction": 0.75, "thickness_layers": 3},
            "tablet": {"young_modulus": et, "poisson_ratio": 0.2, "strength": st},
            "interface": {"young_modulus": ei, "poisson_ratio": 0.2, "strength": st / 6.0},
            # ε = 0 across, as the sequential-linear reference (its only boundary) and the cached rows
            "loading": {"directions": ["axial"], "max_strain": None, "lateral": "fixed"},
            "discretization": {"particles": n, "seed": seed}}


ROUTE_SOLVER = {"explicit": {"mode": "full"}, "explicit_tight": {"mode": "full", "kinetic_energy_tolerance": 1e-8},
                # the explicit route with the static predictor (engine/predictor.py): what `auto` loads to
                # failure with; `predicted_tight` is it at 1e-7, its own convergence in the tolerance
                "predicted": {"mode": "full", "predictor": "static"},
                "predicted_tight": {"mode": "full", "predictor": "static", "kinetic_energy_tolerance": 1e-7},
                "implicit": {"mode": "implicit"}, "sequential_linear": {"mode": "sequential_linear"},
                # the implicit route's convergence in its load increment (default 1e-4, halved twice)
                "implicit_half": {"mode": "implicit", "strain_increment": 5e-5},
                "implicit_quarter": {"mode": "implicit", "strain_increment": 2.5e-5}}


def step_cost(spec: dict[str, Any]) -> float:
    """Median wall time [s] of one intact explicit step on the spec's packing (5 chunks of 100 steps,
    after 50 warm-up steps that also load the compiled kernels)."""
    from engine.routes.explicit import make_loading
    from engine.runner import build_scene, per_bond_parameters, phase_bond_parameters
    from engine.spec import validate_spec

    sd = validate_spec({**spec, "solver": {"mode": "full"}}).model_dump(mode="json")
    sc = build_scene(sd)
    sn, st, sr = per_bond_parameters(sc.bond_phase, phase_bond_parameters(sd))
    lr = make_loading(sc, sn, st, sr, sd, "axial")
    lr.advance(max_steps=50)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        lr.advance(max_steps=100)
        times.append((time.perf_counter() - t0) / 100)
    return float(statistics.median(times))


def run_route(case: str, route: str, n: int) -> dict[str, Any]:
    import engine

    spec = case_spec(case, n)
    spec["solver"] = dict(ROUTE_SOLVER[route])
    t0 = time.perf_counter()
    res = engine.run(spec)
    wall = time.perf_counter() - t0
    s = res.summary
    d = s["directions"]["axial"]
    c = res.curves["axial"]
    return {"case": case, "route": route, "particles": s["particles"], "bonds": s["bonds"], "steps": s["steps"],
            "wall_s": wall, "timings": s["timings"], "E_x": s["E_x"], "E_x_explicit": s.get("E_x_explicit"),
            "slope": (d["slope"] or [None])[0], "sigma_init": d["sigma_init"], "sigma_max": d["sigma_max"],
            "dissipated_energy": d["dissipated_energy"], "friction_work": d["friction_work"], "regime": s["regime"],
            "end_reason": d["end_reason"], "energy_balance_error": s["energy_balance_error"],
            "max_equilibrium_residual": float(np.max(c["ke_normalized"])) if route.startswith("implicit") else None,
            "broken": int(sum(d["broken_bonds"].values())), "threads": int(os.environ.get("NUMBA_NUM_THREADS", 0)),
            "steps_by_direction": {k: v["steps"] for k, v in s["directions"].items()},
            "E_y": s["E_y"], "E_y_explicit": s.get("E_y_explicit"),
            "sigma_max_by_direction": {k: v["sigma_max"] for k, v in s["directions"].items()},
            "predictor": s.get("predictor")}


def _err(v: Any, ref: Any) -> str:
    if v is None or ref is None or not ref:
        return ""
    return f"{100.0 * (float(v) / float(ref) - 1.0):+.1f} %"


def table(rows: dict[str, Any], costs: dict[str, float]) -> str:
    head = ("| case | route | particles | bonds | steps or solves | wall [s] | packing | compile | static check | "
            "solve | step [ms] | step-equivalents | E_x slope vs static | Σ_init vs seq.-lin. | Σ_max vs tight | "
            "W vs tight | friction vs tight | regime | end |")
    out = [head, "|" + "---|" * (head.count("|") - 1)]
    for key in sorted(rows):
        r = rows[key]
        case, route, n = key.split(":")  # n: the requested particle count (the packing gives a few more)
        ref = rows.get(f"{case}:explicit_tight:{n}")
        seq = rows.get(f"{case}:sequential_linear:{n}")
        t = r["timings"]
        cost = costs.get(f"{case}:{n}")
        net = r["wall_s"] - t.get("packing", 0.0) - t.get("compile", 0.0)
        out.append("| " + " | ".join([
            case, route, str(r["particles"]), str(r["bonds"]), str(r["steps"]), f"{r['wall_s']:.1f}",
            f"{t.get('packing', 0):.1f}", f"{t.get('compile', 0):.1f}", f"{t.get('static_check', 0):.1f}",
            f"{t.get('solve', 0):.1f}", f"{1e3 * cost:.3f}" if cost else "",
            f"{net / cost:,.0f}" if cost else "",
            _err(r["slope"], r["E_x"]) if r["route"] != "sequential_linear" else "",
            _err(r["sigma_init"], seq["sigma_init"]) if seq else "not run",
            _err(r["sigma_max"], ref["sigma_max"]) if ref else "not run",
            _err(r["dissipated_energy"], ref["dissipated_energy"]) if ref else "not run",
            _err(r["friction_work"], ref["friction_work"]) if ref else "not run",
            str(r["regime"]) + ("" if not ref else (" (same)" if r["regime"] == ref["regime"] else " (differs)")),
            r["end_reason"][:40]]) + " |")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--particles", type=int, default=1500)
    ap.add_argument("--cases", default="nacre,soft")
    ap.add_argument("--routes", default="explicit,implicit,sequential_linear")
    ap.add_argument("--refresh", action="store_true")
    a = ap.parse_args()
    cache = json.loads(CACHE.read_text()) if CACHE.exists() else {}
    for case in a.cases.split(","):
        ck = f"cost:{case}:{a.particles}"
        if a.refresh or ck not in cache:
            cache = merge_into(CACHE, {ck: step_cost(case_spec(case, a.particles))})
        for route in a.routes.split(","):
            key = f"{case}:{route}:{a.particles}"
            if a.refresh or key not in cache:
                print(f"running {key} ...", flush=True)
                cache = merge_into(CACHE, {key: run_route(case, route, a.particles)})
    costs = {k[len("cost:"):]: v for k, v in cache.items() if k.startswith("cost:")}
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', 'all')}")
    print(table({k: v for k, v in cache.items() if not k.startswith("cost:")}, costs))


if __name__ == "__main__":
    main()
