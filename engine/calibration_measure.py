"""The measurement that regenerates the calibration table (engine/data/calibration.json), on the
engine's own packings (`engine.packing.make_packing`, `PACKING` of `engine.calibration`):

- elasticity, by the direct static solve of the intact network (`engine.static_solve`): tension
  along x with both lateral stresses free gives Ẽ = E/σ_N and ν as functions of α over a grid;
- strength, by explicit quasi-static tension runs to failure (`engine.loading.LoadingRun`,
  direction x, lateral free): Σ̃ = Σ_max/σ_Rc at a few α (Σ̃ depends on α through the tangential
  part of the Rankine stress, Eq 7);
- Sec. 2.5's xy pure shear (σ_yy enforced): in the periodic orthorhombic cell the stress state
  diag(τ, −τ, 0) (lateral = "shear" of `engine.loading`) is a pure shear τ on the 45° planes;
  G/σ_N by the static solve and τ_max/σ_Rc by explicit runs (`--shear`, the table's `shear`
  section; a record and a check of isotropy, not used by the inverse);
- the Z_b·D scan (`--zbd-scan`): Ẽ and ν of one packing re-bonded at several κ.

Run through `python -m engine.calibration --regenerate` (and `--zbd-scan`, `--shear`).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import time
from typing import Any

import numpy as np

from engine.calibration import CALIBRATION_PATH, PACKING, clear_loaded_tables, table_from_dict

#: α grid of the elastic table: wide enough that ν spans [0, 0.3] (issue 4 acceptance).
ALPHA_GRID = (0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.21, 0.3, 0.5, 0.7, 1.0, 1.5, 2.5)
#: α values of the strength runs (ν from 0.31 to −0.03: the acceptance range ν ∈ [0, 0.3] lies inside).
STRENGTH_ALPHAS = (0.02, 0.21, 1.0, 1.5)
#: Imposed strain at the expected peak in the strength runs (sets σ_Rc relative to σ_N; the
#: result Σ_max/σ_Rc does not depend on it in the small-strain regime).
STRENGTH_PEAK_STRAIN = 6e-4
#: Eq 8 tolerance of the strength runs: the value the committed table was measured with (the spec
#: default is looser since; the table's strengths stay those of this tolerance)
STRENGTH_KE_TOLERANCE = 1e-7


def _packing(n: int, seed: int, packing: dict[str, Any]) -> Any:
    from engine.packing import make_packing

    return make_packing(n, seed=seed, box_aspect=tuple(packing["box_aspect"]), kappa=packing["kappa"],
                        dispersion=packing["dispersion"], D_jammed=packing["D_jammed"],
                        D_final=packing["D_final"])


def measure_elastic(pk: Any, alphas: tuple[float, ...] = ALPHA_GRID, sigma_n: float = 1.0e9,
                    strength: float | None = None) -> dict[str, list[float]]:
    """Ẽ = E/σ_N, ν (tension along x, lateral stresses free) and the linear first-break Σ/σ_Rc of
    one packing `pk` for each α, by the static solve (three unit-strain solves per α)."""
    from engine.static_solve import BondNetwork, first_break_stress, youngs_modulus_and_poisson

    out: dict[str, list[float]] = {"E_over_sigma_n": [], "nu": [], "first_break_over_sigma_rc": []}
    for a in alphas:
        net = BondNetwork(pk.position, pk.radius, pk.box, pk.pairs, sigma_n, a * sigma_n, columns=(0, 1, 2))
        E, nu = youngs_modulus_and_poisson(net.C, "x")
        out["E_over_sigma_n"].append(E / sigma_n)
        out["nu"].append(nu)
        out["first_break_over_sigma_rc"].append(first_break_stress(net, 1.0, "x", "free")["stress"])
    return out


def measure_strength(pk: Any, alpha: float, e_over_sigma_n: float, sigma_n: float = 1.0e9,
                     max_wall_s: float = 1800.0, finish_fraction: float = 0.5,
                     lateral: str = "free") -> dict[str, Any]:
    """Σ_max/σ_Rc of one packing by an explicit quasi-static run along x to failure.

    lateral = "free": tension, lateral stresses free; lateral = "shear": pure shear Σ = diag(τ, −τ, 0)
    (τ on the 45° planes; the result is τ_max/σ_Rc). σ_Rc is set so that the tension peak comes
    near STRENGTH_PEAK_STRAIN (with Σ̃ ≈ 0.45); the run stops once the stress falls below
    `finish_fraction` of its peak (the peak is all the table needs).
    """
    from engine.loading import LoadingRun
    from engine.simulation import Simulation

    nb = len(pk.pairs)
    src = STRENGTH_PEAK_STRAIN * e_over_sigma_n * sigma_n / 0.45
    sim = Simulation(pk.position, pk.radius, pk.box, pk.pairs, np.full(nb, sigma_n), np.full(nb, alpha * sigma_n),
                     np.full(nb, src))
    run = LoadingRun(sim, direction="x", lateral=lateral, finish_fraction=finish_fraction,
                     ke_tolerance=STRENGTH_KE_TOLERANCE)
    t0 = time.perf_counter()
    run.advance(max_wall_s=max_wall_s)
    cv = run.curve
    k = int(np.argmax(cv["stress"][:, 0]))
    broken = cv["broken_interface"] + cv["broken_tablet"] + cv["broken_mixed"]
    return {"strength_over_sigma_rc": run.peak_stress / src, "strain_at_peak": float(cv["strain"][k]),
            "shear_strain_at_peak": float(cv["strain"][k] - cv["lateral_strain"][k, 0]),
            "broken_at_peak": int(broken[k]), "bonds": nb, "finished": bool(run.finished), "reason": run.reason,
            "steps": int(run.steps), "wall_s": time.perf_counter() - t0}


def measure_zbd_scan(n: int = 3000, seed: int = 1, kappas: tuple[float, ...] = (1.0, 1.025, 1.05, 1.075, 1.1, 1.15),
                     alpha: float = 0.21) -> dict[str, list[float]]:
    """Ẽ and ν at α against Z_b·D, by re-bonding one packing with other interaction ranges κ.

    Bonding is the last step of the protocol (Eq 10), so the positions of the κ = 1.075 packing
    serve every κ; this gives Fig. 4a's axis without new packings. Not used by the inverse.
    """
    from scipy.spatial import cKDTree

    from engine.static_solve import BondNetwork, minimum_image, youngs_modulus_and_poisson

    pk = _packing(n, seed, PACKING)
    r = pk.radius
    tree = cKDTree(pk.position, boxsize=pk.box)
    cand = tree.query_pairs(max(kappas) * 2.0 * r.max(), output_type="ndarray")
    dist = np.linalg.norm(minimum_image(pk.position, pk.box, cand), axis=1)
    d_rel = 4.0 / 3.0 * np.pi * np.sum(r**3) / np.prod(pk.box)
    out: dict[str, list[float]] = {"kappa": [], "Z_b": [], "Z_b_D": [], "E_over_sigma_n": [], "nu": []}
    for kap in kappas:
        pairs = cand[dist <= kap * (r[cand[:, 0]] + r[cand[:, 1]])]
        net = BondNetwork(pk.position, r, pk.box, pairs, 1.0, alpha, columns=(0, 1, 2))
        E, nu = youngs_modulus_and_poisson(net.C, "x")
        zb = 2.0 * len(pairs) / len(r)
        for k, v in (("kappa", kap), ("Z_b", zb), ("Z_b_D", zb * d_rel), ("E_over_sigma_n", E), ("nu", nu)):
            out[k].append(float(v))
    return {"n": n, "seed": seed, "alpha": alpha, **out}


def _mean_std(rows: list[list[float]]) -> tuple[list[float], list[float]]:
    a = np.asarray(rows, float)
    std = a.std(axis=0, ddof=1) if a.shape[0] > 1 else np.zeros(a.shape[1])
    return a.mean(axis=0).tolist(), std.tolist()


def _mean_std_by_alpha(runs: list[dict[str, Any]], alphas: tuple[float, ...], key: str
                       ) -> tuple[list[float], list[float]]:
    """Mean and sample std over seeds of `key` for each α of `alphas` (runs carry their "alpha")."""
    m, sd = [], []
    for a in alphas:
        v = [r[key] for r in runs if r["alpha"] == a]
        m.append(float(np.mean(v)))
        sd.append(float(np.std(v, ddof=1)) if len(v) > 1 else 0.0)
    return m, sd


def _elastic_task(n: int, seed: int, alphas: tuple[float, ...]) -> dict[str, Any]:
    pk = _packing(n, seed, PACKING)
    t0 = time.perf_counter()
    row = measure_elastic(pk, alphas)
    st = pk.stats
    row["stats"] = {k: st.get(k) for k in ("seed", "n", "D", "Z", "Z_b", "Z_b_D")}
    row["wall_s"] = time.perf_counter() - t0
    return row


def _strength_task(n: int, seed: int, alpha: float, max_wall_s: float) -> dict[str, Any]:
    from engine.static_solve import BondNetwork

    pk = _packing(n, seed, PACKING)
    e_tilde = BondNetwork(pk.position, pk.radius, pk.box, pk.pairs, 1.0, alpha, columns=(0,)).C[0, 0]
    r = measure_strength(pk, alpha, float(e_tilde), max_wall_s=max_wall_s)
    r.update({"alpha": alpha, "seed": seed, "n": n, "Z_b_D": pk.stats.get("Z_b_D")})
    return r


def _shear_task(n: int, seed: int, alpha: float, max_wall_s: float) -> dict[str, Any]:
    from engine.static_solve import BondNetwork, pure_shear_modulus, youngs_modulus_and_poisson

    pk = _packing(n, seed, PACKING)
    net = BondNetwork(pk.position, pk.radius, pk.box, pk.pairs, 1.0, alpha, columns=(0, 1, 2))
    e_tilde, nu = youngs_modulus_and_poisson(net.C, "x")
    g_tilde = pure_shear_modulus(net.C, "x")
    r = measure_strength(pk, alpha, float(e_tilde), max_wall_s=max_wall_s, lateral="shear")
    r.update({"alpha": alpha, "seed": seed, "n": n, "Z_b_D": pk.stats.get("Z_b_D"), "G_over_sigma_n": g_tilde,
              "G_isotropic_over_sigma_n": e_tilde / (2.0 * (1.0 + nu))})
    return r


def measure_shear_section(n: int, seeds: int, alphas: tuple[float, ...], max_wall_s: float = 1800.0,
                          jobs: int = 1, log: Any = print) -> dict[str, Any]:
    """Sec. 2.5's pure-shear test on seeds 1..`seeds`: G/σ_N (static solve) and τ_max/σ_Rc (explicit
    run to failure) at each α; the `shear` section of the table (not used by the inverse, which
    takes the tensile strength Σ of the spec)."""
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    t0 = time.perf_counter()
    args = [(n, s, a, max_wall_s) for a in alphas for s in range(1, seeds + 1)]
    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as ex:
            runs = list(ex.map(_shear_task, *zip(*args, strict=True)))
    else:
        runs = []
        for i, a in enumerate(args):
            runs.append(_shear_task(*a))
            log(f"shear run {i + 1}/{len(args)} done ({time.perf_counter() - t0:.0f} s)")
    out: dict[str, Any] = {"method": "pure shear Sigma = diag(tau, -tau, 0) in the periodic cell "
                                     "(engine.loading lateral='shear'): tau on the 45-degree planes; "
                                     "G by the static solve, tau_max by explicit runs to failure",
                           "n": n, "seeds": list(range(1, seeds + 1)), "alpha": list(alphas), "runs": runs,
                           "command": f"python -m engine.calibration --shear --n {n} --seeds {seeds} "
                                      "--strength-alphas " + ",".join(f"{a:g}" for a in alphas)}
    for key in ("strength_over_sigma_rc", "G_over_sigma_n", "G_isotropic_over_sigma_n"):
        out[key], out[key + "_std"] = _mean_std_by_alpha(runs, alphas, key)
    out["wall_s"] = time.perf_counter() - t0
    return out


def regenerate(n: int = 7000, seeds: int = 5, strength_seeds: int | None = None,
               alphas: tuple[float, ...] = ALPHA_GRID, strength_alphas: tuple[float, ...] = STRENGTH_ALPHAS,
               out: str | os.PathLike[str] = CALIBRATION_PATH, skip_strength: bool = False,
               max_wall_s: float = 1800.0, log: Any = print, strength_n: int | None = None,
               jobs: int = 1) -> dict[str, Any]:
    """Measure the calibration on seeds 1..`seeds` and write the JSON table atomically to `out`.

    strength_n: particles of the strength packings (default n); jobs: worker processes (spawned;
    one task per elastic seed and per strength run). With skip_strength the strength section of
    the existing file at `out` is kept.
    """
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    from engine import ENGINE_VERSION
    from engine.packing import PROTOCOL

    t_start = time.perf_counter()
    strength_seeds = seeds if strength_seeds is None else strength_seeds
    strength_n = n if strength_n is None else strength_n
    tasks: list[tuple[Any, tuple]] = [(_elastic_task, (n, s, tuple(alphas))) for s in range(1, seeds + 1)]
    if not skip_strength:
        tasks += [(_strength_task, (strength_n, s, a, max_wall_s)) for a in strength_alphas
                  for s in range(1, strength_seeds + 1)]
    results: list[Any] = [None] * len(tasks)
    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as ex:
            futs = {ex.submit(f, *args): i for i, (f, args) in enumerate(tasks)}
            for fut, i in futs.items():
                results[i] = fut.result()
                log(f"task {i + 1}/{len(tasks)} done ({time.perf_counter() - t_start:.0f} s)")
    else:
        for i, (f, args) in enumerate(tasks):
            results[i] = f(*args)
            log(f"task {i + 1}/{len(tasks)} done ({time.perf_counter() - t_start:.0f} s)")
    el_rows = results[:seeds]
    pstats = [r.pop("stats") for r in el_rows]
    e_mean, e_std = _mean_std([r["E_over_sigma_n"] for r in el_rows])
    nu_mean, nu_std = _mean_std([r["nu"] for r in el_rows])
    fb_mean, fb_std = _mean_std([r["first_break_over_sigma_rc"] for r in el_rows])
    elastic = {"method": "static solve of the intact network (engine.static_solve), tension along x, "
                         "lateral stresses free", "alpha": list(alphas), "E_over_sigma_n": e_mean,
               "E_over_sigma_n_std": e_std, "nu": nu_mean, "nu_std": nu_std,
               "first_break_over_sigma_rc": fb_mean, "first_break_over_sigma_rc_std": fb_std,
               "per_seed": el_rows}
    if skip_strength:
        with open(out, encoding="utf-8") as fh:
            strength = json.load(fh)["strength"]
    else:
        runs = results[seeds:]
        s_mean, s_std = _mean_std_by_alpha(runs, strength_alphas, "strength_over_sigma_rc")
        strength = {"method": "explicit quasi-static tension (engine.loading.LoadingRun), x, lateral free, "
                              "Sigma_max / sigma_Rc", "n": strength_n, "alpha": list(strength_alphas),
                    "strength_over_sigma_rc": s_mean, "strength_over_sigma_rc_std": s_std,
                    "seeds": list(range(1, strength_seeds + 1)), "runs": runs,
                    "peak_strain_target": STRENGTH_PEAK_STRAIN}
    zbd = [p["Z_b_D"] for p in pstats]
    cmd = f"python -m engine.calibration --regenerate --n {n} --seeds {seeds}"
    if strength_seeds != seeds:
        cmd += f" --strength-seeds {strength_seeds}"
    if strength_n != n:
        cmd += f" --strength-n {strength_n}"
    if tuple(alphas) != ALPHA_GRID:
        cmd += " --alphas " + ",".join(f"{a:g}" for a in alphas)
    if tuple(strength_alphas) != STRENGTH_ALPHAS:
        cmd += " --strength-alphas " + ",".join(f"{a:g}" for a in strength_alphas)
    low = n < 7000 or strength_n < 7000
    data = {
        "engine_version": ENGINE_VERSION,
        "generated": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "command": cmd,
        "resolution": {"n": n, "strength_n": strength_n, "paper_n": 7000,
                       "note": (f"development resolution: elastic table at {n} particles, strength runs at "
                                f"{strength_n} (the paper and the issue-4 acceptance use 7000)") if low
                       else "full resolution (7000 particles, as the paper)"},
        "packing": dict(PACKING, protocol=PROTOCOL, generator="engine.packing.make_packing"),
        "seeds": list(range(1, seeds + 1)),
        "packing_stats": pstats,
        "Z_b_D": float(np.mean(zbd)), "Z_b_D_std": float(np.std(zbd, ddof=1)) if len(zbd) > 1 else 0.0,
        "Z_b": float(np.mean([p["Z_b"] for p in pstats])), "D": float(np.mean([p["D"] for p in pstats])),
        "bond_law": "Eqs 3-6 as printed (k_n = 4 sigma_N R*, k_t = 4 sigma_T R*, k_twist = 8 sigma_T R*^3, "
                    "k_bend = 4 sigma_N R*^3); Rankine Eq 7 with area 4 pi R*^2",
        "wall_s": time.perf_counter() - t_start,
        "elastic": elastic,
        "strength": strength,
    }
    table_from_dict(data)  # refuse to write a table whose inverse would be ambiguous
    from engine.atomic import atomic_write

    atomic_write(out, json.dumps(data, indent=1) + "\n")
    clear_loaded_tables()
    return data
