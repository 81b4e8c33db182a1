"""The engine's measured calibration (Radi et al. 2019, Sec. 2.5) and its inverse.

Sec. 2.5 relates the macroscopic Young's modulus E, Poisson's ratio ν and tensile strength Σ of a
bonded packing to the bond parameters σ_N, σ_T = α σ_N and σ_Rc. Eqs 11-15 (Kumar et al. 2016;
`engine.analytic`) are approximate fits of another code's packings; PHYSICS.md asks the engine to
measure its own, on its own packings (`engine.packing.make_packing`, κ = 1.075, `bulk` geometry:
periodic box of aspect 10:1:1 as the paper's 165R × 16.5R × 16.5R samples):

- elasticity, by the direct static solve of the intact network (`engine.static_solve`): tension
  along x with both lateral stresses free gives Ẽ = E/σ_N and ν as functions of α over a grid;
- strength, by explicit quasi-static tension runs to failure (`engine.loading.LoadingRun`,
  direction x, lateral free): Σ̃ = Σ_max/σ_Rc at a few α (Σ̃ depends on α through the tangential
  part of the Rankine stress, Eq 7);
- Sec. 2.5's xy pure shear (σ_yy enforced): in the periodic orthorhombic cell the stress state
  diag(τ, −τ, 0) (lateral = "shear" of `engine.loading`) is a pure shear τ on the 45° planes;
  G/σ_N by the static solve and τ_max/σ_Rc by explicit runs (`--shear`, the table's `shear`
  section; a record and a check of isotropy, not used by the inverse).

Ẽ and Σ̃ are independent of the particle size and of the absolute σ values (linear bonds; the
strength is reached at small strain), so one table serves every material.

The table is package data (`engine/data/calibration.json`) with the engine version, the packing
parameters, the seeds and the resolution. Regenerate it with

    python -m engine.calibration --regenerate [--n 7000 --seeds 5]

The inverse used by every spec is `bond_parameters(E, ν, Σ)`: ν → α (interpolated in the measured
ν(α), monotone decreasing), then σ_N = E/Ẽ(α), σ_T = α σ_N, σ_Rc = Σ/Σ̃(α).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import functools
import json
import math
import numbers
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from engine.errors import SetupError

CALIBRATION_PATH = Path(__file__).resolve().parent / "data" / "calibration.json"

#: α grid of the elastic table: wide enough that ν spans [0, 0.3] (issue 4 acceptance).
ALPHA_GRID = (0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.21, 0.3, 0.5, 0.7, 1.0, 1.5, 2.5)
#: α values of the strength runs (ν from 0.31 to −0.03: the acceptance range ν ∈ [0, 0.3] lies inside).
STRENGTH_ALPHAS = (0.02, 0.21, 1.0, 1.5)
#: Packing of the calibration (the `bulk` geometry of DESIGN.md, Sec. 2.4-2.5).
PACKING = {"kappa": 1.075, "dispersion": 0.05, "D_jammed": 0.5, "D_final": 0.65, "box_aspect": [10.0, 1.0, 1.0]}
#: Imposed strain at the expected peak in the strength runs (sets σ_Rc relative to σ_N; the
#: result Σ_max/σ_Rc does not depend on it in the small-strain regime).
STRENGTH_PEAK_STRAIN = 6e-4
#: Eq 8 tolerance of the strength runs: the value the committed table was measured with (the spec
#: default is looser since; the table's strengths stay those of this tolerance)
STRENGTH_KE_TOLERANCE = 1e-7
#: Paper values (Table 1, Eqs 16-17) at Z_b·D = 4.34, for comparison only.
PAPER_SIGMA_N_OVER_E = 3.33
PAPER_SIGMA_RC_OVER_STRENGTH = 2.12


class CalibrationRangeError(SetupError):
    """A requested material the measured calibration cannot represent (ν outside the reachable range)."""


# ---------------------------------------------------------------------------------------------
# The table and its inverse
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class CalibrationTable:
    """The measured calibration: Ẽ(α), ν(α) (elastic grid), Σ̃(α) (strength grid), and metadata."""

    alpha: np.ndarray  # (m,) [-] elastic grid, increasing
    e_over_sigma_n: np.ndarray  # (m,) [-] Ẽ = E/σ_N, mean over seeds
    nu: np.ndarray  # (m,) [-] ν, mean over seeds (decreasing in α)
    strength_alpha: np.ndarray  # (k,) [-]
    strength_over_sigma_rc: np.ndarray  # (k,) [-] Σ̃ = Σ_max/σ_Rc, mean over seeds
    meta: dict[str, Any]

    @property
    def nu_range(self) -> tuple[float, float]:
        """Reachable (ν_min, ν_max) [-]: the measured ν at the ends of the α grid."""
        return float(self.nu.min()), float(self.nu.max())

    def alpha_for_nu(self, nu: float) -> float:
        """α = σ_T/σ_N giving ν, by linear interpolation of ν against log α."""
        lo, hi = self.nu_range
        if not (lo <= nu <= hi):
            raise CalibrationRangeError(
                f"poisson_ratio = {nu:g} is outside the range the bond model reaches on the engine's packings: "
                f"{lo:.3f} <= nu <= {hi:.3f} (alpha = sigma_T/sigma_N from {self.alpha.max():g} to "
                f"{self.alpha.min():g}; measured calibration, engine {self.meta.get('engine_version')})")
        order = np.argsort(self.nu)
        return float(np.exp(np.interp(nu, self.nu[order], np.log(self.alpha[order]))))

    def e_over_sigma_n_at(self, alpha: float) -> float:
        """Ẽ(α) [-], linear in log α."""
        return float(np.interp(np.log(alpha), np.log(self.alpha), self.e_over_sigma_n))

    def nu_at(self, alpha: float) -> float:
        return float(np.interp(np.log(alpha), np.log(self.alpha), self.nu))

    def strength_over_sigma_rc_at(self, alpha: float) -> float:
        """Σ̃(α) [-], linear in log α between the measured α, constant beyond them."""
        if self.strength_alpha.size == 1:
            return float(self.strength_over_sigma_rc[0])
        return float(np.interp(np.log(alpha), np.log(self.strength_alpha), self.strength_over_sigma_rc))


def table_from_dict(data: dict[str, Any]) -> CalibrationTable:
    """Build a `CalibrationTable` from the JSON layout written by `regenerate`."""
    el = data["elastic"]
    st = data.get("strength") or {}
    alpha = np.asarray(el["alpha"], float)
    nu = np.asarray(el["nu"], float)
    order = np.argsort(alpha)
    alpha, nu = alpha[order], nu[order]
    e = np.asarray(el["E_over_sigma_n"], float)[order]
    if np.any(np.diff(nu) >= 0):
        raise ValueError("calibration table: measured ν(α) is not decreasing; the inverse ν → α is ambiguous")
    s_alpha = np.asarray(st.get("alpha", []), float)
    s_val = np.asarray(st.get("strength_over_sigma_rc", []), float)
    if s_alpha.size == 0:
        raise ValueError("calibration table: no strength measurement")
    o = np.argsort(s_alpha)
    meta = {k: v for k, v in data.items() if k not in ("elastic", "strength")}
    return CalibrationTable(alpha, e, nu, s_alpha[o], s_val[o], meta)


@functools.lru_cache(maxsize=4)
def _load(path: str, mtime: float) -> CalibrationTable:
    with open(path, encoding="utf-8") as fh:
        return table_from_dict(json.load(fh))


def load_table(path: str | os.PathLike[str] | None = None) -> CalibrationTable:
    """The measured calibration table (package data by default), cached per file version."""
    p = Path(path) if path is not None else CALIBRATION_PATH
    if not p.exists():
        raise SetupError(f"calibration table {p} is missing: run `python -m engine.calibration --regenerate`")
    return _load(str(p), p.stat().st_mtime)


def bond_parameters(E: float, nu: float, strength: float,
                    table: CalibrationTable | None = None) -> dict[str, Any]:
    """Bond parameters of one phase from its macroscopic E [Pa], ν [-] and tensile strength Σ [Pa].

    Returns sigma_n, sigma_t, strength (σ_Rc) [Pa] and alpha [-] through the measured table, plus
    the interpolated E_over_sigma_n and strength_over_sigma_rc and the table's provenance.
    Raises CalibrationRangeError (a SetupError) naming the reachable range when ν is outside it.
    """
    t = table if table is not None else load_table()
    for name, v in (("young_modulus", E), ("strength", strength)):
        if not (isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v) and v > 0):
            raise SetupError(f"{name} = {v!r}: must be a finite positive number [Pa]")
    if not (isinstance(nu, numbers.Real) and not isinstance(nu, bool) and math.isfinite(nu)):
        raise SetupError(f"poisson_ratio = {nu!r}: must be a finite number")
    alpha = t.alpha_for_nu(float(nu))
    e_tilde = t.e_over_sigma_n_at(alpha)
    s_tilde = t.strength_over_sigma_rc_at(alpha)
    sigma_n = float(E) / e_tilde
    return {"sigma_n": sigma_n, "sigma_t": alpha * sigma_n, "strength": float(strength) / s_tilde,
            "alpha": alpha, "E_over_sigma_n": e_tilde, "strength_over_sigma_rc": s_tilde,
            "source": "measured", "table_engine_version": t.meta.get("engine_version"),
            "table_Z_b_D": t.meta.get("Z_b_D"), "table_n": (t.meta.get("resolution") or {}).get("n")}


# ---------------------------------------------------------------------------------------------
# Measurements
# ---------------------------------------------------------------------------------------------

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
    _load.cache_clear()
    return data


# ---------------------------------------------------------------------------------------------
# Documentation assets (docs/calibration.md): a hand-written SVG (no plotting library needed)
# ---------------------------------------------------------------------------------------------

def _panel(x0: float, y0: float, w: float, h: float, xr: tuple[float, float], yr: tuple[float, float],
           title: str, xlabel: str, ylabel: str, series: list[dict[str, Any]], logx: bool = False,
           legend_left: bool = False) -> str:
    def X(v: float) -> float:
        f = (math.log(v) - math.log(xr[0])) / (math.log(xr[1]) - math.log(xr[0])) if logx else \
            (v - xr[0]) / (xr[1] - xr[0])
        return x0 + f * w

    def Y(v: float) -> float:
        return y0 + h - (v - yr[0]) / (yr[1] - yr[0]) * h

    out = [f'<rect x="{x0}" y="{y0}" width="{w}" height="{h}" fill="none" stroke="#444"/>',
           f'<text x="{x0 + w / 2}" y="{y0 - 8}" text-anchor="middle" font-size="13">{title}</text>',
           f'<text x="{x0 + w / 2}" y="{y0 + h + 34}" text-anchor="middle" font-size="12">{xlabel}</text>',
           f'<text x="{x0 - 42}" y="{y0 + h / 2}" text-anchor="middle" font-size="12" '
           f'transform="rotate(-90 {x0 - 42} {y0 + h / 2})">{ylabel}</text>']
    xt = [0.002, 0.01, 0.1, 1] if logx else list(np.linspace(xr[0], xr[1], 6))
    for v in xt:
        if xr[0] <= v <= xr[1]:
            out.append(f'<line x1="{X(v):.1f}" y1="{y0 + h}" x2="{X(v):.1f}" y2="{y0 + h + 4}" stroke="#444"/>'
                       f'<text x="{X(v):.1f}" y="{y0 + h + 16}" text-anchor="middle" font-size="10">{v:g}</text>')
    for v in np.linspace(yr[0], yr[1], 6):
        out.append(f'<line x1="{x0 - 4}" y1="{Y(v):.1f}" x2="{x0}" y2="{Y(v):.1f}" stroke="#444"/>'
                   f'<text x="{x0 - 6}" y="{Y(v) + 3:.1f}" text-anchor="end" font-size="10">{v:.3g}</text>')
    ly = y0 + 14
    for sr in series:
        col = sr.get("color", "#000")
        xs, ys = sr["x"], sr["y"]
        if sr.get("kind") == "line":
            pts = " ".join(f"{X(a):.1f},{Y(b):.1f}" for a, b in zip(xs, ys, strict=True))
            dash = ' stroke-dasharray="5,3"' if sr.get("dash") else ""
            out.append(f'<polyline points="{pts}" fill="none" stroke="{col}" stroke-width="1.6"{dash}/>')
        else:
            err = sr.get("err") or [0.0] * len(xs)
            sym = sr.get("symbol", "circle")
            for a, b, e in zip(xs, ys, err, strict=True):
                if e:
                    out.append(f'<line x1="{X(a):.1f}" y1="{Y(b - e):.1f}" x2="{X(a):.1f}" y2="{Y(b + e):.1f}" '
                               f'stroke="{col}"/>')
                if sym == "star":
                    out.append(f'<text x="{X(a):.1f}" y="{Y(b) + 6:.1f}" text-anchor="middle" font-size="18" '
                               f'fill="{col}">&#9733;</text>')
                elif sym == "square":
                    out.append(f'<rect x="{X(a) - 4:.1f}" y="{Y(b) - 4:.1f}" width="8" height="8" fill="{col}"/>')
                elif sym == "circle-open":
                    out.append(f'<circle cx="{X(a):.1f}" cy="{Y(b):.1f}" r="3.5" fill="none" stroke="{col}"/>')
                else:
                    out.append(f'<circle cx="{X(a):.1f}" cy="{Y(b):.1f}" r="3.5" fill="{col}"/>')
        lx, anchor = (x0 + 6, "start") if legend_left else (x0 + w - 6, "end")
        out.append(f'<text x="{lx}" y="{ly}" text-anchor="{anchor}" font-size="10" fill="{col}">'
                   f'{sr["label"]}</text>')
        ly += 13
    return "\n".join(out)


def calibration_svg(data: dict[str, Any]) -> str:
    """Three panels comparing the measured table with Eqs 13-15 and the paper's Table 1 values."""
    from engine import analytic as an

    el, st = data["elastic"], data["strength"]
    alpha = np.asarray(el["alpha"])
    seeds = data["packing_stats"]
    zbd = [p["Z_b_D"] for p in seeds]
    k021 = int(np.argmin(np.abs(alpha - 0.21)))
    e_seed = [r["E_over_sigma_n"][k021] for r in el["per_seed"]]
    zx = list(np.linspace(3.0, 5.5, 26))
    runs = [r for r in st["runs"] if abs(r["alpha"] - 0.21) < 1e-9]
    z_of_seed = {p["seed"]: p["Z_b_D"] for p in seeds}
    a_line = list(np.exp(np.linspace(np.log(alpha.min()), np.log(alpha.max()), 60)))
    pa = _panel(70, 40, 300, 240, (3.0, 5.5), (0.0, 0.9), "(a) E/σ_N at α = 0.21", "Z_b·D", "E/σ_N", [
        {"kind": "line", "x": zx, "y": [an.e_over_sigma_n(z, 0.21) for z in zx], "color": "#1f77b4",
         "label": "Eq 14"},
        {"x": zbd, "y": e_seed, "color": "#d62728", "label": "measured (k_n = 4σ_N R*)"},
        {"x": zbd, "y": [v / 2 for v in e_seed], "color": "#ff9896", "label": "measured / 2 (k_n = 2σ_N R*)"},
        {"x": [an.PAPER_ZB_D], "y": [1 / PAPER_SIGMA_N_OVER_E], "symbol": "star", "color": "#2ca02c",
         "label": "paper σ_N = 3.33 E"}] + ([
        {"x": data["zbd_scan"]["Z_b_D"], "y": data["zbd_scan"]["E_over_sigma_n"], "color": "#ff7f0e",
         "label": "re-bonded at κ = 1 to 1.15"},
        {"x": data["zbd_scan"]["Z_b_D"], "y": [v / 2 for v in data["zbd_scan"]["E_over_sigma_n"]],
         "color": "#ffbb78", "label": "re-bonded, / 2"}] if "zbd_scan" in data else []), legend_left=True)
    pb = _panel(460, 40, 300, 240, (alpha.min(), alpha.max()), (-0.2, 0.35), "(b) ν against α = σ_T/σ_N",
                "α (log scale)", "ν", [
        {"kind": "line", "x": a_line, "y": [an.nu_from_alpha(a) for a in a_line], "color": "#1f77b4",
         "label": "Eq 13"},
        {"x": list(alpha), "y": el["nu"], "err": el["nu_std"], "color": "#d62728", "label": "measured"},
        {"x": [0.21], "y": [0.2], "symbol": "star", "color": "#2ca02c", "label": "paper α = 0.21, ν = 0.2"}],
                logx=True)
    pc = _panel(850, 40, 300, 240, (3.0, 5.5), (0.2, 0.7), "(c) Σ/σ_Rc (tension, α = 0.21)", "Z_b·D",
                "Σ_max/σ_Rc", [
        {"kind": "line", "x": zx, "y": [an.strength_over_sigma_rc(z) for z in zx], "color": "#1f77b4",
         "label": "Eq 15"},
        {"x": [r.get("Z_b_D") or z_of_seed[r["seed"]] for r in runs], "y": [r["strength_over_sigma_rc"] for r in runs],
         "color": "#d62728", "label": "measured Σ_max"},
        {"x": zbd, "y": [r["first_break_over_sigma_rc"][k021] for r in el["per_seed"]], "color": "#9467bd",
         "label": "first bond break (linear)"},
        {"x": [an.PAPER_ZB_D], "y": [1 / PAPER_SIGMA_RC_OVER_STRENGTH], "symbol": "star", "color": "#2ca02c",
         "label": "paper σ_Rc = 2.12 Σ"}])
    return ('<svg xmlns="http://www.w3.org/2000/svg" width="1200" height="330" font-family="sans-serif">\n'
            '<rect width="1200" height="330" fill="white"/>\n' + pa + "\n" + pb + "\n" + pc + "\n</svg>\n")


def markdown_table(data: dict[str, Any]) -> str:
    """The measured table as markdown, with Eqs 13-14 at the packings' mean Z_b·D."""
    from engine import analytic as an

    el, st = data["elastic"], data["strength"]
    z = data["Z_b_D"]
    rows = ["| α = σ_T/σ_N | E/σ_N measured | E/σ_N Eq 14 | ν measured | ν Eq 13 | first break Σ/σ_Rc | "
            "Σ_max/σ_Rc measured |", "|---|---|---|---|---|---|---|"]
    s_map = dict(zip(st["alpha"], zip(st["strength_over_sigma_rc"], st["strength_over_sigma_rc_std"],
                                      strict=True), strict=True))
    for i, a in enumerate(el["alpha"]):
        s = s_map.get(a)
        rows.append(f"| {a:g} | {el['E_over_sigma_n'][i]:.4f} ± {el['E_over_sigma_n_std'][i]:.4f} | "
                    f"{an.e_over_sigma_n(z, a):.4f} | {el['nu'][i]:.4f} ± {el['nu_std'][i]:.4f} | "
                    f"{an.nu_from_alpha(a):.4f} | {el['first_break_over_sigma_rc'][i]:.3f} | "
                    + (f"{s[0]:.3f} ± {s[1]:.3f}" if s else "") + " |")
    return "\n".join(rows) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m engine.calibration", description=__doc__.split("\n")[0])
    ap.add_argument("--regenerate", action="store_true", help="measure the table and write it")
    ap.add_argument("--n", type=int, default=7000, help="particles per packing (paper: 7000)")
    ap.add_argument("--seeds", type=int, default=5, help="packings (seeds 1..N) for the elastic table")
    ap.add_argument("--strength-seeds", type=int, default=None, help="seeds of the strength runs (default --seeds)")
    ap.add_argument("--alphas", type=str, default=None, help="comma-separated α grid of the elastic table")
    ap.add_argument("--strength-alphas", type=str, default=None, help="comma-separated α of the strength runs")
    ap.add_argument("--skip-strength", action="store_true", help="keep the strength section of the current file")
    ap.add_argument("--max-wall-s", type=float, default=1800.0, help="wall-time cap of one strength run [s]")
    ap.add_argument("--strength-n", type=int, default=None, help="particles of the strength packings (default --n)")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes")
    ap.add_argument("--out", type=str, default=str(CALIBRATION_PATH))
    ap.add_argument("--zbd-scan", action="store_true",
                    help="add E/σ_N against Z_b·D (one packing re-bonded at several κ) to the table at --out")
    ap.add_argument("--shear", action="store_true",
                    help="measure Sec. 2.5's pure-shear test (G/σ_N, τ_max/σ_Rc) and add it to the table at --out")
    ap.add_argument("--svg", type=str, default=None, help="write the comparison plot of the table (SVG)")
    ap.add_argument("--markdown", action="store_true", help="print the table as markdown")
    a = ap.parse_args(argv)
    if a.zbd_scan:
        with open(a.out, encoding="utf-8") as fh:
            data = json.load(fh)
        data["zbd_scan"] = measure_zbd_scan(n=int(data["resolution"]["n"]))
        data["zbd_scan"]["command"] = "python -m engine.calibration --zbd-scan"
        Path(a.out).write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
        return 0
    if a.shear:
        with open(a.out, encoding="utf-8") as fh:
            data = json.load(fh)
        sh_alphas = tuple(float(x) for x in a.strength_alphas.split(",")) if a.strength_alphas else STRENGTH_ALPHAS
        data["shear"] = measure_shear_section(a.n, a.seeds, sh_alphas, a.max_wall_s, a.jobs,
                                              log=lambda m: print(m, flush=True))
        Path(a.out).write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
        return 0
    if a.svg or a.markdown:
        with open(a.out, encoding="utf-8") as fh:
            data = json.load(fh)
        if a.svg:
            Path(a.svg).write_text(calibration_svg(data), encoding="utf-8")
        if a.markdown:
            print(markdown_table(data), end="")
        return 0
    if not a.regenerate:
        t = load_table(a.out)
        print(json.dumps({"nu_range": t.nu_range, "Z_b_D": t.meta.get("Z_b_D"),
                          "engine_version": t.meta.get("engine_version"),
                          "at_alpha_0.21": {"E_over_sigma_n": t.e_over_sigma_n_at(0.21), "nu": t.nu_at(0.21),
                                            "strength_over_sigma_rc": t.strength_over_sigma_rc_at(0.21)}}, indent=1))
        return 0

    def floats(s: str | None, default: tuple[float, ...]) -> tuple[float, ...]:
        return default if s is None else tuple(float(x) for x in s.split(","))

    regenerate(a.n, a.seeds, a.strength_seeds, floats(a.alphas, ALPHA_GRID),
               floats(a.strength_alphas, STRENGTH_ALPHAS), a.out, a.skip_strength, a.max_wall_s,
               log=lambda m: print(m, flush=True), strength_n=a.strength_n, jobs=a.jobs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
