"""Speed against error (issue 8): what a resolution and a solver tolerance cost, and how wrong they are.

Two scenes:
- `alumina`: the nacre-like alumina RVE of Sec. 5 at Σ_i = 530 MPa (examples/alumina.json with the
  paper's strengths, unscaled), axial and transverse to complete failure, through `engine.run`
  (the route of `nacrelab simulate`). Varied: particle count, Eq 8 kinetic-energy tolerance,
  time-step factor, seed. 3 particle layers in z for every run (the fewest the cell allows; at 4
  layers the φ = 0.9 interface cannot be resolved by one diameter below 17,832 particles).
- `fig8`: one Fig. 8 point (ρ = 20, ρ0 = 5, φ = 0.75, E_i/E_t = 0.1), elastic only, by the static
  route (`solver.mode = "moduli"`, the default for moduli), particle count 2,000 to 80,000.

For each run: wall time (and its parts: packing, calibration lookup, compile/cache load, elastic part
= loading up to the first broken bond, fracture part = the rest), steps, particle-steps/s, and the
relative error of E_x, E_y, Σ_init, Σ_max against the reference (the largest, tightest run; its seed
spread is reported beside it) and against the analytic models (consistent Eq 24, corrected Eq 27,
consistent Eq 30; FE continuum for fig8). Runs are cached in bench/results/speed_vs_error.json.

    .venv/bin/python bench/speed_vs_error.py --scene alumina --runs 9500:1e-6:0.5:1 20000:1e-7:0.5:1
    .venv/bin/python bench/speed_vs_error.py --scene fig8 --sizes 2000 5000 10000 20000 40000 80000
    .venv/bin/python bench/speed_vs_error.py --render          # tables + docs/speed_vs_error.svg
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for _p in (ROOT, ROOT / "bench"):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))
CACHE = ROOT / "bench" / "results" / "speed_vs_error.json"
SVG = ROOT / "docs" / "speed_vs_error.svg"
DEFAULT_KE, DEFAULT_DT, DEFAULT_DAMPING = 1e-6, 0.5, 0.7  # the spec defaults (engine.spec)
LAYERS = 3


def alumina_spec(n: int, ke: float, dtf: float, seed: int, s_i: float = 5.3e8, damping: float = DEFAULT_DAMPING
                 ) -> dict[str, Any]:
    s = json.loads((ROOT / "examples" / "alumina.json").read_text())
    s["name"] = "speed vs error: alumina"
    s["geometry"]["thickness_layers"] = LAYERS
    s["interface"]["strength"] = s_i
    s["discretization"].update({"particles": int(n), "seed": int(seed)})
    s["solver"] = {"kinetic_energy_tolerance": ke, "time_step_factor": dtf, "damping": damping}
    return s


REFERENCE_NAME = "speed vs error: alumina reference"
DIRECTION_AXIS = {"axial": 0, "transverse": 1}  # Voigt column of the loaded axis in the curves' stress


def reference_specs(n: int, seed: int, ke: float = DEFAULT_KE, n_init: int | None = None
                    ) -> tuple[dict[str, Any], dict[str, Any]]:
    """The two runs of a reference row at n particles: the axial direction alone to complete failure
    (Σ_init, Σ_max, regime: the same numbers as the axial half of a full run of the same spec, since each
    direction starts from the intact sample) and the static route for E_x, E_y (Eqs 22-23 from the
    linear solve of the intact network: the zero-tolerance limit of the explicit elastic part, which
    at KE 1e-6 is up to 3 % stiffer on large cells). The transverse run to failure, 60-70 % of a
    full run's steps, is what this leaves out."""
    axial = alumina_spec(n, ke, DEFAULT_DT, seed)
    axial["name"] = REFERENCE_NAME
    axial["loading"]["directions"] = ["axial"]
    if n_init is not None:  # Σ_init read at another broken-bond count (e.g. the same bond fraction)
        axial["solver"]["init_broken_bonds"] = int(n_init)
    static = alumina_spec(n, ke, DEFAULT_DT, seed)
    static["name"] = REFERENCE_NAME + " (static moduli)"
    static["solver"] = {"mode": "moduli"}
    return axial, static


def run_static(n: int, seed: int) -> dict[str, Any]:
    """The static-route moduli of the alumina packing (n, seed): the zero-tolerance limit of the
    explicit elastic part (no time stepping), stored as its own cache row."""
    import engine

    _, static = reference_specs(n, seed)
    t0 = time.perf_counter()
    st = engine.run(copy.deepcopy(static)).summary
    return {"spec": static, "E_x": st.get("E_x"), "E_y": st.get("E_y"), "static_solver": st.get("static_solver"),
            "particles": st.get("particles"), "wall_s": time.perf_counter() - t0, "threads": threads(),
            "commit": commit(), "E_x_analytic": st["analytic"].get("E_x_barthelat"),
            "E_y_analytic": st["analytic"].get("E_y_bertoldi")}


def static_moduli(data: dict[str, Any], n: int, seed: int) -> dict[str, float] | None:
    """E_x, E_y of the static route for the alumina packing (n, seed): from a reference row or a
    `--static` row (the packing, hence the answer, depends on n and seed only)."""
    for r in data.values():
        name = r["spec"]["name"]
        if name in (REFERENCE_NAME, REFERENCE_NAME + " (static moduli)") and \
                r["spec"]["discretization"]["particles"] == n and r["spec"]["discretization"]["seed"] == seed:
            return {"E_x": r["E_x"], "E_y": r["E_y"]}
    return None


def run_reference(n: int, seed: int, ke: float = DEFAULT_KE, n_init: int | None = None) -> dict[str, Any]:
    """One reference row: the axial run to failure plus the static moduli (`reference_specs`)."""
    axial, _ = reference_specs(n, seed, ke, n_init)
    row = run(axial)
    st = run_static(n, seed)
    row.update({"E_x": st["E_x"], "E_y": st["E_y"], "route": "axial + static", "static_wall_s": st["wall_s"],
                "static_solver": st["static_solver"], "E_x_analytic": st["E_x_analytic"],
                "E_y_analytic": st["E_y_analytic"]})
    row["analytic"].update({"E_x_barthelat": st["E_x_analytic"], "E_y_bertoldi": st["E_y_analytic"]})
    row["wall_s"] += row["static_wall_s"]
    return row


SEQUENTIAL_NAME = "speed vs error: alumina sequential linear"


def sequential_spec(n: int, seed: int, max_breaks: int = 100) -> dict[str, Any]:
    """The alumina RVE's axial direction by the sequential-linear route (`solver.mode =
    "sequential_linear"`): no time stepping, one linear solve per bond break, `max_breaks` events
    (Σ_init needs 50); E_x, E_y from the static solve of the same packing."""
    s = alumina_spec(n, DEFAULT_KE, DEFAULT_DT, seed)
    s["name"] = SEQUENTIAL_NAME
    s["loading"]["directions"] = ["axial"]
    s["solver"] = {"mode": "sequential_linear", "max_breaks": int(max_breaks)}
    return s


def sequential_table(data: dict[str, Any]) -> str:
    """The sequential-linear rows against the explicit rows of the same packing (n, seed) and the
    explicit reference (Σ_init; Σ_max is the elastic-brittle peak of the events run: no friction or
    contact after breakage, so not the explicit route's Σ_max)."""
    rows = sorted((r for r in data.values() if r["spec"]["name"] == SEQUENTIAL_NAME),
                  key=lambda r: (r["spec"]["discretization"]["particles"], r["spec"]["discretization"]["seed"]))
    if not rows:
        return "_not run_\n"
    explicit = alumina_rows(data)
    ref, reps = reference_of(explicit)
    ref_init = float(np.mean([r["sigma_init"] for r in reps if r["sigma_init"] is not None]))
    lines = ["| n | seed | threads | particles | bonds | events | CG iterations | wall [s] | s per event | "
             "Σ_init [MPa] | explicit Σ_init, same packing (KE tol) | sequential vs explicit | "
             f"vs reference ({ref['spec']['discretization']['particles']}, {len(reps)} seeds, explicit) | "
             "peak of the events run [MPa] | explicit Σ_max, same packing |", "|" + "---|" * 15]
    for r in rows:
        n, seed = r["spec"]["discretization"]["particles"], r["spec"]["discretization"]["seed"]
        same = sorted((q for q in explicit if q["spec"]["discretization"]["particles"] == n
                       and q["spec"]["discretization"]["seed"] == seed and q["sigma_init"] is not None
                       and q["spec"]["solver"].get("time_step_factor") == DEFAULT_DT
                       and q["spec"]["solver"].get("damping") == DEFAULT_DAMPING),
                      key=lambda q: (-q["spec"]["solver"]["kinetic_energy_tolerance"], engine_age(q)))
        by_tol: dict[float, dict[str, Any]] = {}
        for q in same:  # the newest engine's row per tolerance
            by_tol[q["spec"]["solver"]["kinetic_energy_tolerance"]] = q
        ex = "; ".join(f"{q['sigma_init'] / 1e6:.0f} ({t:g})" for t, q in sorted(by_tol.items(), reverse=True))
        gap = "; ".join(f"{_pct(_rel(r['sigma_init'], q['sigma_init']))} ({t:g})"
                        for t, q in sorted(by_tol.items(), reverse=True))
        exmax = "; ".join(f"{q['sigma_max'] / 1e6:.0f} ({t:g})" for t, q in sorted(by_tol.items(), reverse=True))
        ev = int(r["steps"])
        solve = float(r["timings"].get("solve", r["wall_s"]))
        its = (r.get("sequential_linear") or {}).get("cg_iterations", "")
        lines.append(f"| {n} | {seed} | {r['threads']} | {r['particles']} | {r['bonds']} | {ev} | {its} | "
                     f"{r['wall_s']:.1f} | {solve / max(ev, 1):.2f} | {r['sigma_init'] / 1e6:.0f} | {ex} | {gap} | "
                     f"{_pct(_rel(r['sigma_init'], ref_init))} | {r['sigma_max'] / 1e6:.0f} | {exmax} |")
    return "\n".join(lines) + "\n"


def fig8_spec(n: int, seed: int) -> dict[str, Any]:
    return {"name": "speed vs error: fig8", "geometry": {"type": "brick_and_mortar", "aspect_ratio": 20.0,
            "overlap_ratio": 0.25, "tablet_fraction": 0.75, "thickness_layers": 4},
            "tablet": {"young_modulus": 1e11, "poisson_ratio": 0.2, "strength": 1e9},
            "interface": {"young_modulus": 1e10, "poisson_ratio": 0.2, "strength": 1e8},
            # ε = 0 across: the boundary of every cached row and of the static references
            "loading": {"directions": ["axial", "transverse"], "lateral": "fixed"},
            "discretization": {"particles": int(n), "seed": int(seed)}, "solver": {"mode": "moduli"}}


def load() -> dict[str, Any]:
    return json.loads(CACHE.read_text()) if CACHE.exists() else {}


def save(data: dict[str, Any]) -> None:
    """Merge `data` into the cache file (several bench processes may run at once)."""
    from results_cache import merge_into

    data.update(merge_into(CACHE, data))


def run(spec: dict[str, Any]) -> dict[str, Any]:
    """engine.run with the elastic/fracture split of each direction's wall time (first broken bond)."""
    import engine

    t0 = time.perf_counter()
    first_break: dict[str, float] = {}
    start: dict[str, float] = {}

    last_print = [0.0]

    timeline: list[list[Any]] = []  # one entry per progress report (about 1 s apart): where the time goes

    def progress(p: dict[str, Any]) -> None:
        d = p.get("direction")
        now = time.perf_counter() - t0
        start.setdefault(d, now)
        timeline.append([round(now, 3), d, p.get("step"), p.get("strain"), p.get("stress"), p.get("broken_bonds")])
        if p.get("broken_bonds", 0) > 0 and d not in first_break:
            first_break[d] = now
        if now - last_print[0] >= 60.0:  # a line a minute on stderr, so that a long run can be watched
            last_print[0] = now
            eta = p.get("eta_s")
            print(f"  [{now:7.0f} s] {d}: step {p.get('step')}, strain {p.get('strain', 0):.3e}, "
                  f"stress {p.get('stress', 0):.3e} Pa, broken {p.get('broken_bonds')}, "
                  f"done {100 * p.get('fraction', 0):.0f} %, ETA {eta if eta is None else round(eta)} s",
                  file=sys.stderr, flush=True)

    res = engine.run(copy.deepcopy(spec), progress=progress)
    wall = time.perf_counter() - t0
    sm = res.summary
    tm = sm.get("timings", {})
    dirs = sm.get("directions", {})
    steps = int(sm.get("steps") or 0)
    elastic_s = sum(first_break[d] - start[d] for d in first_break)
    row = {"spec": spec, "wall_s": wall, "timings": tm, "steps": steps, "particles": sm["particles"],
           # the explicit route's own slopes (its summary's E_x, E_y are the static solve's)
           "bonds": sm["bonds"], "E_x": sm.get("E_x_explicit", sm.get("E_x")),
           "E_y": sm.get("E_y_explicit", sm.get("E_y")), "sigma_init": sm.get("sigma_init"),
           "sigma_max": sm.get("sigma_max"), "regime": sm.get("regime"),
           "energy_balance_error": sm.get("energy_balance_error"), "elastic_s": elastic_s,
           "fracture_s": max(float(tm.get("solve", 0.0)) - elastic_s, 0.0),
           "steps_by_direction": {d: v.get("steps") for d, v in dirs.items()},
           "analytic": {k: sm["analytic"].get(k) for k in ("E_x_barthelat", "E_y_bertoldi", "sigma_init_shear_lag")},
           "load_average": os.getloadavg()[0], "threads": threads(), "commit": commit(),
           "curves": {d: {"step": np.asarray(c["step"]).tolist(), "strain": np.asarray(c["strain"]).tolist(),
                          "broken": (np.asarray(c["broken_interface"]) + np.asarray(c["broken_tablet"])
                                     + np.asarray(c["broken_mixed"])).tolist(),
                          # the loaded axis' stress, so that Σ_init can be re-read at another N later
                          "stress": np.asarray(c["stress"])[:, DIRECTION_AXIS[d]].tolist()}
                      for d, c in res.curves.items()}}
    if sm.get("sequential_linear"):  # events, CG iterations and residual of the sequential-linear route
        row["sequential_linear"] = sm["sequential_linear"].get("axial")
    row["timeline"] = timeline
    row["timeline_end_s"] = wall
    if sm.get("timings", {}).get("solve") and steps:
        row["particle_steps_per_s"] = sm["particles"] * steps / float(tm["solve"])
    return row


def threads() -> int:
    """Numba threads of this process (NUMBA_NUM_THREADS, else all cores)."""
    return int(os.environ.get("NUMBA_NUM_THREADS", "0") or 0) or (os.cpu_count() or 1)


def key(spec: dict[str, Any], nthreads: int = 1, rev: str = "") -> str:
    """Cache key: the spec (results depend on it and on the code only: the kernels are bit-identical
    for any thread count), the thread count when it is not 1 (wall times depend on it), and the
    commit of a re-run (`--force`: the same spec measured again on newer code is a new row)."""
    from results_cache import legacy_key_form

    return (json.dumps(legacy_key_form(spec), sort_keys=True) + ("" if nthreads == 1 else f"|threads={nthreads}")
            + (f"|commit={rev}" if rev else ""))


def commit() -> str:
    """Short hash of the engine version that produced a row."""
    import subprocess

    try:
        # the engine's version: the last commit that changed engine/ (bench or docs commits do not
        # change a run's numbers)
        return subprocess.run(["git", "-C", str(ROOT), "log", "-1", "--format=%h", "--", "engine"],
                              capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return ""


def _rel(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None or b == 0 else a / b - 1.0


def _pct(v: float | None) -> str:
    return "" if v is None else f"{v * 100:+.1f} %"


QUANTITIES = ("E_x", "E_y", "sigma_init", "sigma_max")


def alumina_rows(data: dict[str, Any]) -> list[dict[str, Any]]:
    """Full runs (axial + transverse to failure) and reference rows (axial to failure + static moduli)."""
    return [r for r in data.values() if r["spec"]["name"] in ("speed vs error: alumina", REFERENCE_NAME)]


def is_reference_route(r: dict[str, Any]) -> bool:
    return r["spec"]["name"] == REFERENCE_NAME


def route_label(r: dict[str, Any]) -> str:
    """`full` or `axial + static`, with the Σ_init count N where it is not the default 50."""
    n_init = r["spec"]["solver"].get("init_broken_bonds")
    return ("axial + static" if is_reference_route(r) else "full") + ("" if n_init is None else f", N = {n_init}")


#: The engine commit of the current explicit route (the Eq 8 controller cuts the increment once per
#: hold from here on); rows of older engines are listed but not plotted.
CONTROLLER_SINCE = "351e2a7"
_ENGINE_LOG: list[str] | None = None


def engine_age(row: dict[str, Any]) -> int:
    """0 for a row of the newest engine commit, 1 for the one before, ...; unlabelled rows are oldest."""
    global _ENGINE_LOG
    if _ENGINE_LOG is None:
        import subprocess

        try:
            _ENGINE_LOG = subprocess.run(["git", "-C", str(ROOT), "log", "--format=%h", "--", "engine"],
                                         capture_output=True, text=True, check=True).stdout.split()
        except (OSError, subprocess.CalledProcessError):
            _ENGINE_LOG = []
    c = row.get("commit")
    return _ENGINE_LOG.index(c) if c in _ENGINE_LOG else len(_ENGINE_LOG) + 1


#: The reference is the largest n run with at least this many seeds (a seed spread is part of the
#: reference, and one seed of Σ_max carries a ~6 % seed scatter); a larger n with a single seed is a
#: convergence check against it, not the reference.
REFERENCE_MIN_SEEDS = 2


def reference_of(rows: list[dict[str, Any]]) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The largest n with `REFERENCE_MIN_SEEDS` seeds (else the largest n), then the tightest
    tolerance and smallest dt factor; and its seed replicas.

    One row per seed, from either route: a full run and a reference row (axial to failure + static
    moduli) of the same n, seed and solver settings have the same Σ_init, Σ_max (the same axial run);
    their E_x, E_y differ by the explicit route's bias; the reference row wins where a seed has both."""
    by_n: dict[int, list[dict[str, Any]]] = {}
    for r in rows:
        by_n.setdefault(r["spec"]["discretization"]["particles"], []).append(r)
    for n in sorted(by_n, reverse=True):
        ref, reps = _reference_at(by_n[n])
        if len(reps) >= REFERENCE_MIN_SEEDS:
            return ref, reps
    return _reference_at(by_n[max(by_n)])


def _reference_at(rows: list[dict[str, Any]]) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    def rank(r):
        s = r["spec"]["solver"]
        return (r["spec"]["discretization"]["particles"], -s["kinetic_energy_tolerance"], -s["time_step_factor"],
                -s.get("damping", 0.05))

    ref = max(rows, key=lambda r: (rank(r), is_reference_route(r), -engine_age(r)))
    by_seed: dict[int, dict[str, Any]] = {}
    # the reference route first, then the newest engine version (a seed re-timed with another thread
    # count has the same results)
    for r in sorted(rows, key=lambda r: (not is_reference_route(r), engine_age(r))):
        if rank(r) == rank(ref):
            by_seed.setdefault(r["spec"]["discretization"]["seed"], r)
    return ref, [by_seed[k] for k in sorted(by_seed)]


def seed_spread(rows: list[dict[str, Any]], ref: dict[str, Any],
                moduli: Callable[[dict[str, Any]], dict[str, float] | None] | None = None
                ) -> tuple[dict[str, float | None], str]:
    """Seed spread (std/mean over seeds) at the reference's n, dt factor and damping, at the
    tolerance with the most seeds (the reference tolerance itself when it has several). Where the
    reference's n has a single seed, the spread of the largest n with several seeds stands in (the
    label says which n it is)."""
    if moduli is not None:  # E_x, E_y of each row from `moduli` (the static route) where it has them
        rows = [dict(r, **(moduli(r) or {})) for r in rows]
    out, at = _seed_spread_at(rows, ref, ref["spec"]["discretization"]["particles"])
    if at:
        return out, at
    b = ref["spec"]["solver"]
    ns = sorted({r["spec"]["discretization"]["particles"] for r in rows
                 if r["spec"]["solver"]["time_step_factor"] == b["time_step_factor"]
                 and r["spec"]["solver"].get("damping") == b.get("damping")}, reverse=True)
    for n in ns:
        out, at = _seed_spread_at(rows, ref, n)
        if at:
            return out, at + "; the reference's n has one seed"
    return out, ""


def _seed_spread_at(rows: list[dict[str, Any]], ref: dict[str, Any], n: int) -> tuple[dict[str, float | None], str]:
    def same(r):
        a, b = r["spec"], ref["spec"]
        return (a["discretization"]["particles"] == n
                and a["solver"]["time_step_factor"] == b["solver"]["time_step_factor"]
                and a["solver"].get("damping") == b["solver"].get("damping"))

    by_tol: dict[float, dict[int, dict[str, Any]]] = {}
    # per seed, the reference route's row, else the newest engine's row, wins (as in `reference_of`)
    for r in sorted(rows, key=lambda r: (not is_reference_route(r), engine_age(r)), reverse=True):
        if same(r):
            tol = r["spec"]["solver"]["kinetic_energy_tolerance"]
            by_tol.setdefault(tol, {})[r["spec"]["discretization"]["seed"]] = r
    if not by_tol:
        return {q: None for q in QUANTITIES}, ""
    tol = min(by_tol, key=lambda t: (-len(by_tol[t]), t))
    grp = list(by_tol[tol].values())
    if len(grp) < 2:
        return {q: None for q in QUANTITIES}, ""
    out = {}
    for q in QUANTITIES:
        v = [r[q] for r in grp if r[q] is not None]
        out[q] = float(np.std(v, ddof=1) / np.mean(v)) if len(v) > 1 else None
    return out, (f"n = {n}, KE tolerance {tol:g}, seeds "
                 + ", ".join(str(k) for k in sorted(by_tol[tol])))


def sigma_at_broken(r: dict[str, Any], n_broken: int) -> float | None:
    """The axial stress when n_broken bonds have broken, read from a row's stored axial curve the
    way the engine reads Σ_init (`engine.metrics.fracture_metrics`); None for rows stored without
    the stress curve or with fewer breaks."""
    from engine.metrics import fracture_metrics

    c = (r.get("curves") or {}).get("axial") or {}
    if "stress" not in c or not c["broken"]:
        return None
    return fracture_metrics(c["strain"], c["stress"], c["broken"], n_init=n_broken).sigma_init


def alumina_table(data: dict[str, Any]) -> tuple[str, list[dict[str, Any]]]:
    rows = alumina_rows(data)
    if not rows:
        return "_not run_\n", []
    ref, reps = reference_of(rows)
    refv = {q: float(np.mean([r[q] for r in reps if r[q] is not None])) for q in QUANTITIES}
    # the moduli reference is the static route (the zero-tolerance limit of the explicit elastic part)
    # wherever every replica seed has it
    stat = [static_moduli(data, r["spec"]["discretization"]["particles"], r["spec"]["discretization"]["seed"])
            for r in reps]
    moduli_static = all(m is not None for m in stat)
    if moduli_static:
        for q in ("E_x", "E_y"):
            refv[q] = float(np.mean([m[q] for m in stat]))
    def moduli_of(r: dict[str, Any]) -> dict[str, float] | None:
        return static_moduli(data, r["spec"]["discretization"]["particles"], r["spec"]["discretization"]["seed"])

    spread, spread_at = seed_spread(rows, ref, moduli_of if moduli_static else None)
    lines = ["| n | route | KE tol | dt factor | damping | seed | threads | commit | particles | bonds | steps | "
             "wall [s] | particle-steps/s | "
             "packing [s] | compile [s] | elastic [s] | fracture [s] | E_x err | E_y err | Σ_init err | Σ_max err | "
             "max err | max err vs same n | Σ_init err at the reference's bond fraction (N) | "
             "E_x, E_y explicit vs static | E_x vs Eq 24 | E_y vs Eq 27 | "
             "Σ_init vs Eq 30 | regime | energy balance |",
             "|" + "---|" * 30]
    # Σ_init read at the broken-bond fraction of the reference's own N (50 of its bonds by default)
    ref_fraction = float(np.mean([(q["spec"]["solver"].get("init_broken_bonds") or 50) / q["bonds"] for q in reps]))
    current = [r for r in rows if engine_age(r) <= engine_age({"commit": CONTROLLER_SINCE})]

    def same_n_ref(r):
        """The tightest-tolerance current row at r's n and seed (dt factor 0.5, damping 0.7)."""
        c = [q for q in current if q["spec"]["discretization"] == r["spec"]["discretization"]
             and q["spec"]["solver"]["time_step_factor"] == 0.5 and q["spec"]["solver"].get("damping") == 0.7
             and is_reference_route(q) == is_reference_route(r)]
        return min(c, key=lambda q: (q["spec"]["solver"]["kinetic_energy_tolerance"], engine_age(q))) if c else None

    out = []
    for r in sorted(rows, key=lambda r: (r["spec"]["discretization"]["particles"], is_reference_route(r),
                                         -r["spec"]["solver"]["kinetic_energy_tolerance"],
                                         r["spec"]["solver"]["time_step_factor"], r["spec"]["discretization"]["seed"])):
        s = r["spec"]
        errs = {q: _rel(r[q], refv[q]) for q in QUANTITIES}
        # a re-timing of a reference row (same spec and engine, other thread count) is the reference too
        is_ref = r in reps or any(r["spec"] == q["spec"] and r.get("commit") == q.get("commit") for q in reps)
        mx = None if is_ref else max(abs(v) for v in errs.values() if v is not None)
        loc = same_n_ref(r) if r in current else None
        if loc is None:
            loc_txt = ""
        elif loc["spec"] == r["spec"]:
            loc_txt = "local ref"
        else:
            loc_txt = _pct(max(abs(_rel(r[q], loc[q])) for q in QUANTITIES if r[q] is not None and loc[q] is not None))
            loc_txt += f" (vs {loc['spec']['solver']['kinetic_energy_tolerance']:g})"
        an = r["analytic"]
        tm = r["timings"]
        sm_ = None if is_reference_route(r) else static_moduli(data, s["discretization"]["particles"],
                                                                s["discretization"]["seed"])
        route_gap = "" if sm_ is None else f"{_pct(_rel(r['E_x'], sm_['E_x']))}, {_pct(_rel(r['E_y'], sm_['E_y']))}"
        n_frac = max(1, round(ref_fraction * r["bonds"]))
        s_frac = sigma_at_broken(r, n_frac)
        frac_txt = "" if s_frac is None else ("ref" if is_ref and n_frac == (s["solver"].get("init_broken_bonds") or 50)
                                              else f"{_pct(_rel(s_frac, refv['sigma_init']))} ({n_frac})")
        lines.append(
            f"| {s['discretization']['particles']} | {route_label(r)} | "
            f"{s['solver']['kinetic_energy_tolerance']:g} | "
            f"{s['solver']['time_step_factor']:g} | {s['solver'].get('damping', 0.05):g} | "
            f"{s['discretization']['seed']} | {r.get('threads') or 1} | {r.get('commit') or '≤25be3a3'} | "
            f"{r['particles']} | {r['bonds']} | "
            f"{r['steps']} | {r['wall_s']:.1f} | {r.get('particle_steps_per_s', 0) / 1e6:.2f} M | "
            f"{tm.get('packing', 0):.1f} | {tm.get('compile', 0):.2f} | {r['elastic_s']:.1f} | {r['fracture_s']:.1f} | "
            + " | ".join("ref" if is_ref else _pct(errs[q]) for q in QUANTITIES)
            + f" | {'ref' if is_ref else _pct(mx)} | {loc_txt} | {frac_txt} | {route_gap} | "
            f"{_pct(_rel(r['E_x'], an['E_x_barthelat']))} | "
            f"{_pct(_rel(r['E_y'], an['E_y_bertoldi']))} | {_pct(_rel(r['sigma_init'], an['sigma_init_shear_lag']))} | "
            f"{r['regime']} | {r['energy_balance_error']:.2e} |")
        if engine_age(r) > engine_age({"commit": CONTROLLER_SINCE}) or is_reference_route(r):
            continue  # the plot shows full runs of the current explicit route only (the rest stay in the table)
        out.append({"wall": r["wall_s"], "err": mx, "n": s["discretization"]["particles"], "threads": r.get("threads"),
                    "ke": s["solver"]["kinetic_energy_tolerance"], "dt": s["solver"]["time_step_factor"],
                    "seed": s["discretization"]["seed"], "ref": is_ref, "damping": s["solver"].get("damping", 0.05)})
    sp = ", ".join(f"{q} {v * 100:.1f} %" for q, v in spread.items() if v is not None)
    if sp:
        sp += f" ({spread_at})"
    rs = ref["spec"]["solver"]
    head = (f"Reference: n = {ref['spec']['discretization']['particles']}, KE tolerance "
            f"{rs['kinetic_energy_tolerance']:g}, dt factor {rs['time_step_factor']:g}"
            f" ({len(reps)} seed(s): " + ", ".join(f"{r['spec']['discretization']['seed']} "
                                                    f"({'axial + static' if is_reference_route(r) else 'full'})"
                                                    for r in reps) + "; "
            + (f"seed spread (std/mean): {sp}" if sp else "one seed: no spread measured")
            + "). E_x, E_y of the reference: " + ("the static route of the same packings (mean over the seeds)"
                                                  if moduli_static else "the rows' own (explicit) values")
            + ". Reference values: " + ", ".join(f"{q} = {v:.4g}" for q, v in refv.items()) + ".")
    n_ref = ref["spec"]["discretization"]["particles"]
    larger = sorted({r["spec"]["discretization"]["particles"] for r in rows} - set(range(n_ref + 1)))
    if larger:
        head += (" Larger cells run with fewer than " f"{REFERENCE_MIN_SEEDS} seeds ("
                 + ", ".join(f"{n:,}" for n in larger) + "): their rows are the convergence check against this"
                 " reference, not the reference (one seed's Σ_max carries the seed scatter above).")
    head += (" The regime column is the rule of each row's own engine: rows cached before ced25a3 (all of them"
             " so far) used the earlier count rule (broken tablet bonds ≥ half a tablet cross-section), later"
             " ones the tablet-cut rule (docs/validation.md).")
    head += "\n\n"
    return head + "\n".join(lines) + "\n", out


#: Post-peak stages of `time_profile`: the loaded stress falls below these fractions of its peak.
PROFILE_STAGES = (0.5, 0.2)


def time_profile(r: dict[str, Any]) -> str:
    """Where the wall time of a full run goes, from its progress timeline (a report about every
    second): before the first progress report (packing, calibration, compile, scene build), then per
    direction the elastic part (to the first broken bond), the hardening part (to the peak stress),
    and the post-peak stages (peak to 50 % of the peak, 50 % to 20 %, 20 % to the end: the tail where
    frictional pull-out goes on at low stress). Times are those of the reports that open each stage
    (±1 s)."""
    tl = r.get("timeline") or []
    if not tl:
        return ""
    end = float(r.get("timeline_end_s") or tl[-1][0])
    check = ", static check" if "static_check" in (r.get("timings") or {}) else ""  # solver.elastic_check
    rows: list[tuple[str, float, int]] = [(f"setup (packing, calibration, compile, scene{check})", tl[0][0], 0)]
    for d in dict.fromkeys(e[1] for e in tl):
        ev = [e for e in tl if e[1] == d and e[4] is not None]
        if not ev:
            continue
        t = np.array([e[0] for e in ev])
        step = np.array([e[2] for e in ev])
        stress = np.array([e[4] for e in ev])
        broken = np.array([e[5] for e in ev])
        nxt = [e[0] for e in tl if e[0] > t[-1]]
        t_end = nxt[0] if nxt else end
        ip = int(np.argmax(stress))
        marks = [(f"{d}: elastic (to the first broken bond)", int(np.argmax(broken > 0)) if (broken > 0).any() else ip),
                 (f"{d}: hardening (to the peak stress)", ip)]
        lo = ip
        for f in PROFILE_STAGES:
            below = np.nonzero(stress[ip:] < f * stress[ip])[0]
            j = ip + int(below[0]) if len(below) else len(t) - 1
            marks.append((f"{d}: peak to {100 * f:.0f} % of the peak" if lo == ip
                          else f"{d}: to {100 * f:.0f} % of the peak", j))
            lo = j
        why = "max strain" if r["spec"]["loading"].get("max_strain") else "failure complete"
        last = f"{d}: to the end ({why}; with the direction's post-processing)"
        marks.append((last, len(t) - 1))
        t_prev, s_prev = t[0], 0
        for name, j in marks:
            t_here = t_end if name == last else t[j]
            s_here = int(r["steps_by_direction"].get(d) or step[-1]) if name == last else int(step[j])
            rows.append((name, float(t_here - t_prev), s_here - s_prev))
            t_prev, s_prev = t_here, s_here
    total = end
    lines = ["| stage | wall [s] | share | steps | ms/step |", "|---|---|---|---|---|"]
    for name, w, n in rows:
        lines.append(f"| {name} | {w:.1f} | {100 * w / total:.1f} % | {n} | {'' if n <= 0 else f'{1e3 * w / n:.2f}'} |")
    lines.append(f"| total | {total:.1f} | | {int(r['steps'])} | |")
    s_ = r["spec"]
    return (f"Where the time goes: n = {s_['discretization']['particles']}, seed {s_['discretization']['seed']}, "
            f"KE tolerance {s_['solver']['kinetic_energy_tolerance']:g}, {r.get('threads') or 1} thread(s), "
            f"engine {r.get('commit')}, load average {r.get('load_average', float('nan')):.2f} at the end\n\n"
            + "\n".join(lines) + "\n")


def fig8_table(data: dict[str, Any]) -> str:
    rows = [r for r in data.values() if r["spec"]["name"] == "speed vs error: fig8"]
    if not rows:
        return "_not run_\n"
    from engine.continuum import cell_moduli
    from engine.rve import rve_sizing

    rows.sort(key=lambda r: r["spec"]["discretization"]["particles"])
    ref = rows[-1]
    from engine.static_solve import AMG_ABOVE

    solver_name = {"direct": "SuperLU", "amg": "AMG-CG", "cg": "CG"}
    lines = ["| n | particles | bonds | steps | solver | wall [s] | E_x/E_t | E_y/E_t | E_x vs largest | "
             "E_y vs largest | E_x vs FE | E_x vs Eq 24 | E_y vs Eq 27 |", "|" + "---|" * 13]
    for r in rows:
        n = r["spec"]["discretization"]["particles"]
        gap = 1.0 / rve_sizing(20.0, 0.75, 4, n, overlap_ratio=0.25).tablet_thickness_d
        fe = cell_moduli(20.0, 0.25, 0.75, 1.0, 0.2, 0.1, 0.2, gap_width=gap, elements_per_t=16).E_x
        et = 1e11
        an = r["analytic"]
        # the solver the row ran (its summary), else the size rule of the rows cached before the key
        solver = solver_name.get(r.get("static_solver") or ("direct" if r["particles"] < AMG_ABOVE else "amg"))
        lines.append(f"| {n} | {r['particles']} | {r['bonds']} | 0 (static) | {solver} | {r['wall_s']:.1f} | "
                     f"{r['E_x'] / et:.4f} | "
                     f"{r['E_y'] / et:.4f} | {'ref' if r is ref else _pct(_rel(r['E_x'], ref['E_x']))} | "
                     f"{'ref' if r is ref else _pct(_rel(r['E_y'], ref['E_y']))} | {_pct(_rel(r['E_x'] / et, fe))} | "
                     f"{_pct(_rel(r['E_x'], an['E_x_barthelat']))} | {_pct(_rel(r['E_y'], an['E_y_bertoldi']))} |")
    return "\n".join(lines) + "\n"


def pareto_svg(points: list[dict[str, Any]]) -> str:
    """Max relative error (of E_x, E_y, Σ_init, Σ_max) against wall time, log-log; defaults marked."""
    pts = [p for p in points if p["err"] is not None and p["err"] > 0]
    if not pts:
        return ""
    W, H, x0, y0, w, h = 640, 400, 70, 30, 520, 310
    xs = [p["wall"] for p in pts]
    ys = [p["err"] for p in pts]
    lx = (math.log10(min(xs)) - 0.1, math.log10(max(xs)) + 0.1)
    ly = (math.log10(min(ys)) - 0.2, math.log10(max(ys)) + 0.2)

    def X(v):
        return x0 + (math.log10(v) - lx[0]) / (lx[1] - lx[0]) * w

    def Y(v):
        return y0 + h - (math.log10(v) - ly[0]) / (ly[1] - ly[0]) * h

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif">',
           f'<rect width="{W}" height="{H}" fill="white"/>',
           f'<rect x="{x0}" y="{y0}" width="{w}" height="{h}" fill="none" stroke="#444"/>',
           f'<text x="{x0 + w / 2}" y="{H - 8}" text-anchor="middle" font-size="12">wall time [s] (log)</text>',
           f'<text x="16" y="{y0 + h / 2}" font-size="12" transform="rotate(-90 16 {y0 + h / 2})" '
           f'text-anchor="middle">max error vs reference (log)</text>',
           f'<text x="{x0 + w / 2}" y="20" text-anchor="middle" font-size="13">Alumina RVE (Σ_i = 530 MPa): '
           f'error against cost</text>']
    for e in range(math.ceil(lx[0]), math.floor(lx[1]) + 1):
        out.append(f'<text x="{X(10**e):.1f}" y="{y0 + h + 16}" text-anchor="middle" font-size="10">{10**e:g}</text>')
    for e in range(math.ceil(ly[0]), math.floor(ly[1]) + 1):
        out.append(f'<text x="{x0 - 6}" y="{Y(10**e) + 3:.1f}" text-anchor="end" font-size="10">{10**e:g}</text>')
    front = []
    best = float("inf")
    for p in sorted(pts, key=lambda p: p["wall"]):
        if p["err"] < best:
            best = p["err"]
            front.append(p)
    out.append('<polyline fill="none" stroke="#2ca02c" stroke-dasharray="4,3" points="'
               + " ".join(f"{X(p['wall']):.1f},{Y(p['err']):.1f}" for p in front) + '"/>')
    colors = {9500: "#1f77b4", 20000: "#ff7f0e", 40000: "#d62728"}
    for p in pts:
        default = p["ke"] == DEFAULT_KE and p["dt"] == DEFAULT_DT and p["damping"] == DEFAULT_DAMPING
        c = colors.get(p["n"], "#555")
        if default:
            out.append(f'<rect x="{X(p["wall"]) - 5:.1f}" y="{Y(p["err"]) - 5:.1f}" width="10" height="10" '
                       f'fill="none" stroke="#000" stroke-width="2"/>')
        out.append(f'<circle cx="{X(p["wall"]):.1f}" cy="{Y(p["err"]):.1f}" r="4" fill="{c}"/>'
                   f'<text x="{X(p["wall"]) + 6:.1f}" y="{Y(p["err"]) - 4:.1f}" font-size="9">'
                   f'{p["n"] // 1000}k, {p["ke"]:g}, {p["dt"]:g}, {p["damping"]:g}'
                   f'{", 2 thr" if (p.get("threads") or 1) > 1 else ""}</text>')
    ly0 = y0 + 14
    for n, c in colors.items():
        out.append(f'<circle cx="{x0 + 12}" cy="{ly0 - 4}" r="4" fill="{c}"/><text x="{x0 + 20}" y="{ly0}" '
                   f'font-size="10">n = {n}</text>')
        ly0 += 14
    out.append(f'<rect x="{x0 + 7}" y="{ly0 - 9}" width="10" height="10" fill="none" stroke="#000" stroke-width="2"/>'
               f'<text x="{x0 + 20}" y="{ly0}" font-size="10">spec defaults (KE {DEFAULT_KE:g}, dt {DEFAULT_DT:g}, '
               f'damping {DEFAULT_DAMPING:g})</text>')
    out.append(f'<text x="{x0 + 20}" y="{ly0 + 14}" font-size="10" fill="#2ca02c">Pareto front (dashed)</text>')
    out.append("</svg>")
    return "\n".join(out) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", choices=("alumina", "fig8"), default="alumina")
    ap.add_argument("--runs", nargs="*", default=[], help="alumina runs as N:KE_TOL:DT_FACTOR:SEED[:DAMPING]")
    ap.add_argument("--sizes", type=int, nargs="*", default=[], help="fig8 particle counts")
    ap.add_argument("--static", nargs="*", default=[],
                    help="static-route moduli of alumina packings as N:SEED (the moduli reference)")
    ap.add_argument("--reference", nargs="*", default=[],
                    help="alumina reference rows as N:SEED[:KE_TOL[:N_INIT]] (axial to failure + static moduli)")
    ap.add_argument("--sequential", nargs="*", default=[],
                    help="alumina axial runs by the sequential-linear route as N:SEED[:MAX_BREAKS]")
    ap.add_argument("--render", action="store_true")
    ap.add_argument("--force", action="store_true", help="re-run cached runs (re-timing)")
    a = ap.parse_args()
    data = load()
    todo = []
    if a.scene == "alumina":
        for r in a.runs:
            n, ke, dt, seed, *damp = r.split(":")
            todo.append(alumina_spec(int(n), float(ke), float(dt), int(seed),
                                     damping=float(damp[0]) if damp else DEFAULT_DAMPING))
    else:
        todo = [fig8_spec(n, 1) for n in a.sizes]
    for r in a.static:
        n, seed = (int(v) for v in r.split(":"))
        _, st = reference_specs(n, seed)
        if key(st) in data and not a.force:
            continue
        print(time.strftime("%H:%M:%S"), "static", st["discretization"], flush=True)
        data[key(st)] = run_static(n, seed)
        save(data)
        print(f"  wall {data[key(st)]['wall_s']:.1f} s, E_x {data[key(st)]['E_x']}, E_y {data[key(st)]['E_y']}",
              flush=True)
    for r in a.reference:
        n, seed, *opt = r.split(":")
        ke = float(opt[0]) if opt else DEFAULT_KE
        n_init = int(opt[1]) if len(opt) > 1 else None
        ax, _ = reference_specs(int(n), int(seed), ke, n_init)
        k = key(ax, threads())
        if k in data and not a.force:
            continue
        if k in data:
            k = key(ax, threads(), commit())
            if k in data:
                continue
        print(time.strftime("%H:%M:%S"), "reference", ax["discretization"], ax["solver"], flush=True)
        data[k] = run_reference(int(n), int(seed), ke, n_init)
        save(data)
        q = data[k]
        print(f"  wall {q['wall_s']:.1f} s (static {q['static_wall_s']:.1f} s), steps {q['steps']}, E_x {q['E_x']}, "
              f"Σ_init {q['sigma_init']}, Σ_max {q['sigma_max']}", flush=True)
    for r in a.sequential:
        n, seed, *mb = (int(v) for v in r.split(":"))
        sq = sequential_spec(n, seed, *mb)
        k = key(sq, threads())
        if k in data and not a.force:
            continue
        print(time.strftime("%H:%M:%S"), "sequential linear", sq["discretization"], flush=True)
        row = run(sq)
        data[k] = row
        save(data)
        print(f"  wall {row['wall_s']:.1f} s, events {row['steps']}, Σ_init {row['sigma_init']}", flush=True)
    for s in todo:
        k = key(s, threads())
        if k in data:
            if not a.force:
                continue
            k = key(s, threads(), commit())
            if k in data:
                continue
        print(time.strftime("%H:%M:%S"), "run", s["discretization"], s["solver"], flush=True)
        data[k] = run(s)
        save(data)
        r = data[k]
        print(f"  wall {r['wall_s']:.1f} s, steps {r['steps']}, E_x {r['E_x']}, Σ_max {r['sigma_max']}", flush=True)
    if a.render:
        md, pts = alumina_table(data)
        print("## Alumina (Σ_i = 530 MPa), axial + transverse to failure\n")
        print(md)
        for r in sorted((q for q in alumina_rows(data) if q.get("timeline")),
                        key=lambda q: q["spec"]["discretization"]["particles"]):
            print("## Time profile\n")
            print(time_profile(r))
        print("## Sequential-linear route (alumina, axial, no time stepping)\n")
        print(sequential_table(data))
        print("## Fig. 8 point (ρ = 20, ρ0 = 5, φ = 0.75, E_i/E_t = 0.1), static route\n")
        print(fig8_table(data))
        svg = pareto_svg(pts)
        if svg:
            SVG.write_text(svg, encoding="utf-8")
            print(f"wrote {SVG}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
