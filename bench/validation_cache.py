"""The validation's cached runs: `Cache` (one JSON file, rows keyed by the hash of their spec,
merged under a lock through `results_cache`), `run_one` (`engine.run` of one spec reduced to the
numbers the validation needs) and `fe_reference` (the continuum cell's E_x, cached in the same file)."""

from __future__ import annotations

import copy
import hashlib
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from validation_specs import NU, modulus_contrast, strength_contrast

#: Every run's numbers, committed with the repo so that the document can be re-rendered (and extended
#: part by part) in a later session without recomputing.
CACHE = Path(__file__).resolve().parent / "results" / "validation_cache.json"


class Cache:
    def __init__(self, path: Path, refresh_regime: bool = False, progress_every_s: float = 0.0) -> None:
        self.path = Path(path)
        self.refresh_regime = refresh_regime  # --refresh-regime: see run_one
        self.progress_every_s = progress_every_s  # --progress-every: see run_one
        self.data: dict[str, Any] = json.loads(self.path.read_text()) if self.path.exists() else {}

    @staticmethod
    def key(s: dict[str, Any]) -> str:
        """The row's key: the hash of its spec in `results_cache.legacy_key_form`."""
        from results_cache import legacy_key_form

        return hashlib.sha256(json.dumps(legacy_key_form(s), sort_keys=True).encode()).hexdigest()[:20]

    def get(self, s: dict[str, Any]) -> dict[str, Any] | None:
        return self.data.get(self.key(s))

    def put(self, s: dict[str, Any], row: dict[str, Any]) -> None:
        self.data[self.key(s)] = row
        self.put_raw()

    def put_raw(self) -> None:
        """Merge into the file (several validation processes may run at once)."""
        from results_cache import merge_into

        self.data = merge_into(self.path, self.data)


SUMMARY_KEYS = ("E_x", "E_y", "E_x_static", "E_y_static", "sigma_init", "sigma_max", "strain_at_max",
                "dissipated_energy", "residual_stress", "regime", "broken_bonds", "particles", "bonds",
                "interface_thickness_diameters", "steps", "wall_time_s", "timings", "bond_coordination",
                "tablets_cut", "sequential_linear")
ANALYTIC_KEYS = ("E_x_barthelat_normalized", "E_x_barthelat_printed_normalized", "E_x_begley_normalized",
                 "E_y_bertoldi_normalized", "E_y_bertoldi_printed_normalized", "E_y_laminate_normalized",
                 "sigma_init_shear_lag_normalized", "sigma_init_shear_lag_printed_normalized",
                 "sigma_init_uniform_normalized", "rho0", "rho0_critical", "beta")


class _ProgressLog:
    """`--progress-every S`: log the engine's progress (step, strain, stress, broken bonds) every S
    seconds of a run. Long runs (soft interfaces, 80,000 particles) need it."""

    def __init__(self, log: Callable[[str], None], every_s: float) -> None:
        self.log, self.every_s, self.last = log, every_s, time.perf_counter()

    def __call__(self, p: dict[str, Any]) -> None:
        now = time.perf_counter()
        if now - self.last >= self.every_s:
            self.last = now
            self.log(f"    {p.get('direction', '')}: step {p.get('step')}, strain {p.get('strain', 0.0):.4g}, "
                     f"stress {p.get('stress', 0.0):.4g} Pa, broken {p.get('broken_bonds')}")


def run_one(s: dict[str, Any], cache: Cache | None = None, log: Callable[[str], None] = print) -> dict[str, Any]:
    """engine.run(s) reduced to the numbers the validation needs (cached by spec)."""
    if cache is not None and (hit := cache.get(s)) is not None:
        # --refresh-regime: rerun the fracture rows cached before the tablet-cut regime rule
        if not (cache.refresh_regime and hit.get("regime") is not None and "tablets_cut" not in hit):
            return hit
    import engine

    t0 = time.perf_counter()
    every = cache.progress_every_s if cache is not None else 0.0
    res = engine.run(copy.deepcopy(s), progress=_ProgressLog(log, every) if every > 0 else None)
    sm = res.summary
    row = {k: sm.get(k) for k in SUMMARY_KEYS}
    row["analytic"] = {k: sm["analytic"].get(k) for k in ANALYTIC_KEYS}
    row["tablet_calibration"] = {k: sm["calibration"]["tablet"].get(k) for k in ("alpha", "E_over_sigma_n",
                                                                                 "table_n")}
    row["spec"] = s
    row["reason"] = {d: v.get("end_reason") for d, v in sm.get("directions", {}).items()}
    row["tablet_span_share"] = {d: v.get("tablet_span_share") for d, v in sm.get("directions", {}).items()}
    for key in ("friction_work", "lateral_stress_at_max", "lateral_stress_max"):  # issue 20's per-direction numbers
        row[key] = {d: v.get(key) for d, v in sm.get("directions", {}).items()}
    row["wall_s"] = time.perf_counter() - t0
    if cache is not None:
        cache.put(s, row)
    g = s["geometry"]
    log(f"  ran {g['type']} rho={g.get('aspect_ratio', 0):g} k={g.get('overlap_ratio', 0):g} "
        f"phi={g.get('tablet_fraction', 1):g} Ei/Et={modulus_contrast(s):g} Si/St={strength_contrast(s):.4g} "
        f"n={s['discretization']['particles']} seed={s['discretization']['seed']} "
        f"mode={s['solver']['mode']}: {row['wall_s']:.1f} s")
    return row


def fe_reference(cache: Cache, rho: float, k: float, phi: float, e_ratio: float, n: int, layers: int,
                 elements_per_t: int = 24, gap_t: float | None = None) -> float:
    """E_x/E_t of the continuum cell (`engine.continuum`, plane strain, ν = NU) with the DEM's end gap
    (one mean particle diameter, in tablet thicknesses from `engine.rve.rve_sizing` at this n, or
    `gap_t` t when the geometry fixes it): the elastic solution the DEM converges to, independent of
    the shear-lag assumptions. Cached."""
    from engine.continuum import cell_moduli
    from engine.rve import rve_sizing

    key = f"fe:{rho:g}:{k:g}:{phi:g}:{e_ratio:g}:{n}:{layers}:{elements_per_t}"
    if gap_t is not None:
        key = f"fe:{rho:g}:{k:g}:{phi:g}:{e_ratio:g}:gap_t={gap_t:g}:{elements_per_t}"
    if key not in cache.data:
        gap = 1.0 / rve_sizing(rho, phi, layers, n, overlap_ratio=k).tablet_thickness_d if gap_t is None else gap_t
        m = cell_moduli(rho, k, phi, 1.0, NU, e_ratio, NU, gap_width=gap, elements_per_t=elements_per_t)
        cache.data[key] = {"spec": {"geometry": {"type": "fe"}}, "E_x": m.E_x, "E_y": m.E_y, "gap_t": gap,
                           "elements": m.elements}
        cache.put_raw()
    return float(cache.data[key]["E_x"])
