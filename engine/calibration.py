"""The engine's measured calibration (Radi et al. 2019, Sec. 2.5) and its inverse.

Sec. 2.5 relates the macroscopic Young's modulus E, Poisson's ratio ν and tensile strength Σ of a
bonded packing to the bond parameters σ_N, σ_T = α σ_N and σ_Rc. Eqs 11-15 (Kumar et al. 2016;
`engine.analytic`) are approximate fits of another code's packings; PHYSICS.md asks the engine to
measure its own, on its own packings (`engine.packing.make_packing`, κ = 1.075, `bulk` geometry:
periodic box of aspect 10:1:1 as the paper's 165R × 16.5R × 16.5R samples). This module is the
runtime side that every run uses: the measured table (`CalibrationTable`, `load_table`) and its
inverse (`bond_parameters`). The measurement is `engine.calibration_measure` (elastic grid by the
static solve, strength runs to failure, pure shear, Z_b·D scan), the report (plot and markdown
of docs/calibration.md) `engine.calibration_report`.

Ẽ and Σ̃ are independent of the particle size and of the absolute σ values (linear bonds; the
strength is reached at small strain), so one table serves every material.

The table is package data (`engine/data/calibration.json`) with the engine version, the packing
parameters, the seeds and the resolution. Regenerate it with

    python -m engine.calibration --regenerate [--n 7000 --seeds 5]

(`main` below is that command line: it hands the measurement to `engine.calibration_measure` and
the `--svg`/`--markdown` report to `engine.calibration_report`).

The inverse used by every spec is `bond_parameters(E, ν, Σ)`: ν → α (interpolated in the measured
ν(α), monotone decreasing), then σ_N = E/Ẽ(α), σ_T = α σ_N, σ_Rc = Σ/Σ̃(α).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import numbers
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from engine.errors import SetupError

CALIBRATION_PATH = Path(__file__).resolve().parent / "data" / "calibration.json"

#: Packing of the calibration (the `bulk` geometry of DESIGN.md, Sec. 2.4-2.5).
PACKING = {"kappa": 1.075, "dispersion": 0.05, "D_jammed": 0.5, "D_final": 0.65, "box_aspect": [10.0, 1.0, 1.0]}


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


def clear_loaded_tables() -> None:
    """Forget the tables `load_table` has read (after a new table is written)."""
    _load.cache_clear()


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
# The command line (python -m engine.calibration)
# ---------------------------------------------------------------------------------------------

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
    from engine import calibration_measure as cm
    from engine.calibration_report import calibration_svg, markdown_table

    if a.zbd_scan:
        with open(a.out, encoding="utf-8") as fh:
            data = json.load(fh)
        data["zbd_scan"] = cm.measure_zbd_scan(n=int(data["resolution"]["n"]))
        data["zbd_scan"]["command"] = "python -m engine.calibration --zbd-scan"
        Path(a.out).write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
        return 0
    if a.shear:
        with open(a.out, encoding="utf-8") as fh:
            data = json.load(fh)
        sh_alphas = tuple(float(x) for x in a.strength_alphas.split(",")) if a.strength_alphas else cm.STRENGTH_ALPHAS
        data["shear"] = cm.measure_shear_section(a.n, a.seeds, sh_alphas, a.max_wall_s, a.jobs,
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

    cm.regenerate(a.n, a.seeds, a.strength_seeds, floats(a.alphas, cm.ALPHA_GRID),
                  floats(a.strength_alphas, cm.STRENGTH_ALPHAS), a.out, a.skip_strength, a.max_wall_s,
                  log=lambda m: print(m, flush=True), strength_n=a.strength_n, jobs=a.jobs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
