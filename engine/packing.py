"""Packing generator of Sec. 2.4 ("weakly jammed" route of Kumar et al. 2016), cached on disk.

Protocol (version `PROTOCOL`):

1. Gas: radii uniform in [R̄(1 - δ), R̄(1 + δ)] (δ = `dispersion`, 5% by default), placed by random
   sequential addition without overlap in a periodic orthorhombic box of the requested aspect ratio,
   at relative density D = 0.3 (Fig. 3a: no contact).
2. Isostatic compaction: the periodic walls move inwards slowly (an affine shrink of the cell and
   the positions each step), frictionless Hertzian contacts, damped dynamics (`compact` kernel),
   until D = `D_jammed` (0.5); Z (contacts per particle) is recorded there (Fig. 3b: Z ≈ 3.58, a
   weak, protocol-dependent target).
3. Affine densification to D = `D_final` (0.65), exactly (positions and cell scaled together).
4. Bonds between all pairs with |l_12| ≤ κ(R_1 + R_2), κ = 1.075 (Eq 10), minimum image.

Targets (paper, Fig. 3c): D = 0.65, Z_b = 6.65, Z_b·D = 4.34. The compaction rate
(`COMPACTION_STRAIN_PER_STEP`) sets how many near-contacts the D = 0.5 state has, hence Z_b after
the affine step; it was tuned once against those targets (see docs/benchmarks.md).

Packings are cached as .npz files in ``<data dir>/packings/`` keyed by n, seed, box aspect, κ,
dispersion, D_jammed, D_final and `PROTOCOL`; positions are stored for R̄ = 1 and scaled by
`mean_radius` on load, so one packing serves every material and every particle size.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

PROTOCOL = "weakly-jammed-v1"
D_GAS = 0.3
# Compaction in reduced units (R̄ = E* = particle density = 1; time unit sqrt(ρ R̄²/E*)).
COMPACTION_DT = 0.5  # Hertz contact at δ/R = 0.035 has ω ≈ 0.35: ω dt ≈ 0.18, well below 2
COMPACTION_STRAIN_PER_STEP = 5.0e-5  # inward wall strain per step: rate 1e-4 per time unit
COMPACTION_DAMPING = 0.03  # velocity loss per step: damping rate ≈ 0.06 per time unit
NEIGHBOUR_SKIN = 0.3  # Verlet-list skin [R̄]
RELAX_STEPS = 0  # damped steps at D_jammed before the affine step (0: the state under compression)
MAX_RSA_TRIALS = 100000


class PackingError(RuntimeError):
    """The generator could not build the packing (gas too dense, box too thin, ...)."""


@dataclass
class Packing:
    """A bonded periodic packing. SI units.

    position (n, 3) [m], wrapped into [0, box); radius (n,) [m]; box (3,) [m] orthorhombic cell;
    pairs (nb, 2) int64, i < j, sorted, bonded pairs |l_ij| ≤ κ(R_i + R_j) by minimum image;
    stats: n, D, Z (before bonding), Z_b, Z_b_D, seed, kappa, dispersion, box_aspect, protocol,
    D_jammed, D_final, steps, wall times [s] (gas, compaction, bonding, total), cache (hit/miss).
    """

    position: np.ndarray
    radius: np.ndarray
    box: np.ndarray
    pairs: np.ndarray
    stats: dict[str, Any] = field(default_factory=dict)


def _key(n: int, seed: int, box_aspect: tuple[float, ...], kappa: float, dispersion: float,
         D_jammed: float, D_final: float) -> str:
    payload = {"n": int(n), "seed": int(seed), "box_aspect": [round(float(a), 12) for a in box_aspect],
               "kappa": round(float(kappa), 12), "dispersion": round(float(dispersion), 12),
               "D_jammed": round(float(D_jammed), 12), "D_final": round(float(D_final), 12),
               "protocol": PROTOCOL, "strain_per_step": COMPACTION_STRAIN_PER_STEP, "dt": COMPACTION_DT,
               "damping": COMPACTION_DAMPING, "relax": RELAX_STEPS,
               "order": ORDERING}  # skin: speed only, not in the key
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:24]


ORDERING = "morton-v1"  # particle numbering along a Z-order curve (memory locality of the bond loop)


def _morton_order(pos: np.ndarray, box: np.ndarray, cell: float = 2.0) -> np.ndarray:
    """Permutation that numbers particles along a Z-order (Morton) curve of cells of side `cell`.

    Bonded neighbours then sit close in memory, which is what the engine's per-bond gather and
    CSR scatter need to stay in cache (measured: about 20% less CPU time per bond-step at 20k).
    """
    idx = np.floor(pos / cell).astype(np.int64)
    idx = np.clip(idx, 0, np.maximum(np.ceil(box / cell).astype(np.int64) - 1, 0))
    code = np.zeros(len(pos), dtype=np.int64)
    for bit in range(20):
        for axis in range(3):
            code |= ((idx[:, axis] >> bit) & 1) << (3 * bit + axis)
    return np.argsort(code, kind="stable")


def _renumber(order: np.ndarray, pos: np.ndarray, radius: np.ndarray, pairs: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    new_index = np.empty(len(order), dtype=np.int64)
    new_index[order] = np.arange(len(order))
    p = new_index[pairs]
    p = np.sort(p, axis=1)
    p = p[np.lexsort((p[:, 1], p[:, 0]))]
    return pos[order], radius[order], np.ascontiguousarray(p)


def default_cache_dir() -> Path:
    """`<data dir>/packings` (`engine.paths`)."""
    from engine.paths import data_dir

    return data_dir() / "packings"


def _generate(n: int, seed: int, box_aspect: tuple[float, float, float], kappa: float, dispersion: float,
              D_jammed: float, D_final: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
    """Run the protocol in reduced units (R̄ = 1)."""
    from engine import packing_kernels as pk

    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    radius = 1.0 + dispersion * (2.0 * rng.random(n) - 1.0)
    aspect = np.asarray(box_aspect, dtype=np.float64)
    vol_p = float(np.sum(4.0 / 3.0 * np.pi * radius**3))
    box = aspect * (vol_p / D_GAS / np.prod(aspect)) ** (1.0 / 3.0)
    # every side must exceed twice the largest interaction distance (minimum image) at D_final
    final_box = box * (D_GAS / D_final) ** (1.0 / 3.0)
    least = 2.0 * kappa * 2.0 * radius.max()
    if final_box.min() <= least:
        raise PackingError(f"box side {final_box.min() / 2:.2f} mean diameters at D = {D_final} is too thin "
                           f"for minimum-image bonding (needs > {least / 2:.2f}): use more particles")
    pos, ok = pk.random_gas(radius, box.copy(), int(seed) % (2**32 - 1), MAX_RSA_TRIALS)
    if not ok:
        raise PackingError(f"random sequential addition failed at D = {D_GAS}")
    t1 = time.perf_counter()
    vel = np.zeros_like(pos)
    max_steps = int(50.0 / COMPACTION_STRAIN_PER_STEP) + RELAX_STEPS + 10
    steps, dens, z, omax, rebuilds, ok = pk.compact(pos, vel, radius, box, D_jammed,
                                                    COMPACTION_STRAIN_PER_STEP, COMPACTION_DT,
                                                    COMPACTION_DAMPING, max_steps, RELAX_STEPS, NEIGHBOUR_SKIN)
    if not ok:
        raise PackingError("compaction did not reach D_jammed")
    t2 = time.perf_counter()
    # affine densification to D_final, exact
    s = (dens / D_final) ** (1.0 / 3.0)
    box = box * s
    pos = pos * s
    pk.wrap(pos, box)
    pairs = pk.bond_pairs(pos, radius, box, kappa)
    pos, radius, pairs = _renumber(_morton_order(pos, box), pos, radius, pairs)
    t3 = time.perf_counter()
    d_final = vol_p / float(np.prod(box))
    zb = 2.0 * len(pairs) / n
    stats = {"n": int(n), "D": d_final, "Z": float(z), "Z_b": zb, "Z_b_D": zb * d_final,
             "D_jammed_reached": float(dens), "max_overlap_jammed": float(omax), "steps": int(steps),
             "list_rebuilds": int(rebuilds),
             "seed": int(seed), "kappa": float(kappa), "dispersion": float(dispersion),
             "box_aspect": [float(a) for a in box_aspect], "protocol": PROTOCOL,
             "D_jammed": float(D_jammed), "D_final": float(D_final),
             "wall_gas_s": t1 - t0, "wall_compaction_s": t2 - t1, "wall_bonding_s": t3 - t2,
             "wall_total_s": t3 - t0}
    return pos, radius, box, pairs, stats


def make_packing(n: int, seed: int = 1, box_aspect: tuple[float, float, float] | list[float] = (1.0, 1.0, 1.0),
                 kappa: float = 1.075, dispersion: float = 0.05, mean_radius: float = 1e-6,
                 D_jammed: float = 0.5, D_final: float = 0.65, cache_dir: str | os.PathLike[str] | None = None,
                 use_cache: bool = True) -> Packing:
    """A bonded packing of n particles (Sec. 2.4), from the disk cache when it exists.

    n: particle count; seed: generator seed (deterministic); box_aspect: cell side ratios;
    kappa: interaction range κ of Eq 10; dispersion: δ of the uniform radius distribution;
    mean_radius R̄ [m]; D_jammed, D_final: relative densities after compaction and after the
    affine step; cache_dir: default ``<data dir>/packings``; use_cache False regenerates and does
    not write.
    """
    if n < 2:
        raise PackingError("a packing needs at least 2 particles")
    aspect = tuple(float(a) for a in box_aspect)
    if len(aspect) != 3 or min(aspect) <= 0.0:
        raise PackingError(f"box_aspect must be three positive numbers, got {box_aspect!r}")
    if not 0.0 < D_GAS < D_jammed <= D_final < 0.9:
        raise PackingError(f"need {D_GAS} < D_jammed <= D_final < 0.9, got {D_jammed}, {D_final}")
    key = _key(n, seed, aspect, kappa, dispersion, D_jammed, D_final)
    path = None
    hit = False
    if use_cache:
        folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"packing-{key}.npz"
    if path is not None and path.exists():
        try:
            with np.load(path, allow_pickle=False) as f:
                pos, radius, box, pairs = f["position"], f["radius"], f["box"], f["pairs"]
                stats = json.loads(str(f["stats"]))
            hit = len(radius) == n
        except (OSError, ValueError, KeyError):  # a damaged file is regenerated and replaced
            hit = False
    if not hit:
        pos, radius, box, pairs, stats = _generate(n, seed, aspect, kappa, dispersion, D_jammed, D_final)
        if path is not None:
            from engine.atomic import atomic_write

            def fill(tmp: Path) -> None:
                with open(tmp, "wb") as fh:
                    np.savez(fh, position=pos, radius=radius, box=box, pairs=pairs, stats=json.dumps(stats))

            # a concurrent reader sees the old state or the whole file (a cache: no fsync needed)
            atomic_write(path, fill, fsync=False)
    stats = dict(stats)
    stats["cache"] = "hit" if hit else "miss"
    stats["cache_key"] = key
    stats["mean_radius"] = float(mean_radius)
    return Packing(position=pos * mean_radius, radius=radius * mean_radius, box=box * mean_radius,
                   pairs=np.ascontiguousarray(pairs, dtype=np.int64), stats=stats)
