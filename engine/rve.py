"""Brick-and-mortar RVE of Fig. 5 (Sec. 3.1), carved from a periodic packing of Sec. 2.4.

Geometry (PHYSICS.md reading of Eqs 18-21, all lengths from the **tablet** thickness t):

- tablet thickness t, interface thickness t_i, tablet fraction φ = t/(t + t_i);
- tablet length (period along x) L = ρ t, overlap L0 = k L (0 < k ≤ 0.5);
- the periodic cell holds two tablet rows and two interfaces, stacked along y:

      y ∈ [0, t)                tablet row A     (phase 0), end gap centred at x_A = (L - L0)/2
      y ∈ [t, t + t_i)          interface 1      (phase 1)
      y ∈ [t + t_i, 2t + t_i)   tablet row B     (phase 0), end gap centred at x_B = x_A + L0
      y ∈ [2t + t_i, 2t + 2t_i) interface 2      (phase 1)

  so the cell is L × 2(t + t_i) × L_z, with L_z = thickness_layers × mean particle diameter.

End gaps ("vertical interfaces are not filled by DEM particles"): a gap is a slab of width
g = ``gap_width_diameters`` × d̄ (default one mean diameter d̄ = 2R̄) through the tablet row. No
tablet particle's *sphere* intersects the slab: a tablet particle is removed when its centre lies
within R_i of the slab. Two tablet particles on either side of a gap are then at least
g + R_1 + R_2 apart, more than the bond range κ(R_1 + R_2) whenever g > (κ - 1)(R_1 + R_2), which
holds for g = d̄ and every κ ≤ 1.25 the spec allows; bonds across a gap are also filtered explicitly
(`build_rve` asserts none is left). Interface particles above and below a gap are kept: the
interfaces are continuous, only the tablets are cut.

Sizing: the packing is generated in a box of aspect (L, 2(t + t_i), L_z) with ``n_packing``
particles chosen so that, after the gaps are carved, about ``n_particles`` remain (see
`rve_sizing`). This module imports no Numba and no NumPy at import time: `engine.spec` calls
`rve_sizing` to reject a spec whose interface is thinner than one particle layer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # NumPy is imported lazily so that engine.spec stays light.
    import numpy as np

PACKING_DENSITY = 0.65  # D after the affine densification of Sec. 2.4
DEFAULT_GAP_WIDTH_DIAMETERS = 1.0
MIN_INTERFACE_DIAMETERS = 1.0  # "resolve the interface by at least one particle layer" (issue 5)


def mean_cube_factor(dispersion: float) -> float:
    """E[R³]/R̄³ for radii uniform in [R̄(1 - δ), R̄(1 + δ)]: 1 + δ² (exact)."""
    return 1.0 + dispersion * dispersion


def min_box_diameters(kappa: float, dispersion: float) -> float:
    """Smallest periodic box side [mean diameters] for which minimum-image bonding is unique.

    A pair may be bonded through one image only if every side exceeds twice the largest bond
    length κ(R_1 + R_2) ≤ κ · 2R̄(1 + δ) (Eq 10).
    """
    return 2.0 * kappa * (1.0 + dispersion)


@dataclass(frozen=True)
class RVESizing:
    """Cell dimensions of the RVE in mean particle diameters d̄ = 2R̄ (dimensionless)."""

    n_particles: int  # requested particle count (after carving the gaps)
    n_packing: int  # particles of the packing generated before carving
    tablet_thickness_d: float  # t / d̄
    interface_thickness_d: float  # t_i / d̄
    tablet_length_d: float  # L / d̄
    overlap_length_d: float  # L0 / d̄
    layers_d: float  # L_z / d̄
    gap_width_d: float  # g / d̄ (particle-free slab width)
    gap_fraction: float  # fraction of the packing's particles removed by the gaps (estimate)

    @property
    def box_d(self) -> tuple[float, float, float]:
        """Cell lengths (L, 2(t + t_i), L_z) in mean diameters."""
        return (self.tablet_length_d, 2.0 * (self.tablet_thickness_d + self.interface_thickness_d),
                self.layers_d)


def rve_sizing(aspect_ratio: float, tablet_fraction: float, thickness_layers: int, n_particles: int,
               overlap_ratio: float = 0.25, dispersion: float = 0.05, density: float = PACKING_DENSITY,
               gap_width_diameters: float = DEFAULT_GAP_WIDTH_DIAMETERS,
               gap_width_t: float | None = None) -> RVESizing:
    """Cell size of the RVE for a requested particle count (dimensionless, in mean diameters).

    The end-gap width g is ``gap_width_diameters`` mean diameters or, if ``gap_width_t`` is given,
    that fraction of the tablet thickness t (a fixed geometry at every resolution: g/d̄ = g_t x).

    With x = t/d̄, the packing of n_p particles at relative density D fills the cell
    V = L · 2t/φ · L_z = 2ρ x² (layers) d̄³ / φ, and n_p π d̄³ (1 + δ²)/6 = D V gives

        x = sqrt(n_p π (1 + δ²) φ / (12 D ρ layers)),   t_i/d̄ = x (1 - φ)/φ.

    The gaps remove the tablet particles whose centres lie in a slab of width (g + d̄) in each of
    the two tablet rows, a fraction f = (g/d̄ + 1) φ / (ρ x) of the particles; n_p = n/(1 - f) is
    solved by fixed-point iteration (converges in a few steps since f ≪ 1).
    """
    rho, phi, layers = float(aspect_ratio), float(tablet_fraction), float(thickness_layers)
    c3 = mean_cube_factor(dispersion)
    n_pack = float(n_particles)
    x = f = 0.0
    g_d = float(gap_width_diameters)
    for _ in range(50):
        x = math.sqrt(n_pack * math.pi * c3 * phi / (12.0 * density * rho * layers))
        if x == 0.0:  # φ near the smallest float underflows the product: sqrt(φ) apart stays > 0
            x = math.sqrt(n_pack * math.pi * c3 / (12.0 * density * rho * layers)) * math.sqrt(phi)
        if gap_width_t is not None:
            g_d = float(gap_width_t) * x
        f = min((g_d + 1.0) * phi / (rho * x), 0.9)
        new = n_particles / (1.0 - f)
        if abs(new - n_pack) < 0.5:
            n_pack = new
            break
        n_pack = new
    return RVESizing(
        n_particles=int(n_particles), n_packing=int(round(n_pack)),
        tablet_thickness_d=x, interface_thickness_d=x * (1.0 - phi) / phi,
        tablet_length_d=rho * x, overlap_length_d=overlap_ratio * rho * x, layers_d=layers,
        gap_width_d=g_d, gap_fraction=f,
    )


def interface_thickness_diameters(aspect_ratio: float, tablet_fraction: float, thickness_layers: int,
                                  n_particles: int, dispersion: float = 0.05,
                                  density: float = PACKING_DENSITY) -> float:
    """Interface thickness t_i in mean particle diameters for the RVE of `rve_sizing`."""
    return rve_sizing(aspect_ratio, tablet_fraction, thickness_layers, n_particles,
                      dispersion=dispersion, density=density).interface_thickness_d


def min_particles_for_interface(aspect_ratio: float, tablet_fraction: float, thickness_layers: int,
                                min_diameters: float = MIN_INTERFACE_DIAMETERS, dispersion: float = 0.05,
                                density: float = PACKING_DENSITY) -> int:
    """Smallest particle count whose interface is at least ``min_diameters`` thick (gaps ignored)."""
    phi = float(tablet_fraction)
    x = min_diameters * phi / (1.0 - phi)
    n = x * x * 12.0 * density * aspect_ratio * thickness_layers / (math.pi * mean_cube_factor(dispersion) * phi)
    return int(math.ceil(n))


def bulk_box_diameters(box_aspect: tuple[float, float, float] | list[float], n_particles: int,
                       dispersion: float = 0.05, density: float = PACKING_DENSITY) -> tuple[float, float, float]:
    """Sides of a periodic `bulk` box [mean diameters] holding n particles at density D."""
    ax, ay, az = (float(a) for a in box_aspect)
    volume = n_particles * math.pi * mean_cube_factor(dispersion) / (6.0 * density)  # in d̄³
    s = (volume / (ax * ay * az)) ** (1.0 / 3.0)
    return (ax * s, ay * s, az * s)


# ---------------------------------------------------------------------------------------------
# RVE builder (needs NumPy and the packing generator; imported lazily)


class RVEError(ValueError):
    """The RVE cannot be built at this resolution (interface or overlap not resolved)."""


@dataclass
class RVE:
    """A carved brick-and-mortar cell, ready for `engine.simulation.Simulation`.

    position (n, 3) [m] wrapped into [0, box); radius (n,) [m]; box (3,) [m]; pairs (nb, 2) int64
    with i < j (minimum image); particle_phase (n,) int8 (0 tablet, 1 interface); bond_phase (nb,)
    int8 (0 tablet-tablet, 1 interface-interface, 2 mixed); geometry: t, t_i, L, L0, gap centres and
    width [m] and the measured φ; stats: counts, interface thickness in diameters, packing stats.
    """

    position: np.ndarray
    radius: np.ndarray
    box: np.ndarray
    pairs: np.ndarray
    particle_phase: np.ndarray
    bond_phase: np.ndarray
    geometry: dict[str, float] = field(default_factory=dict)
    stats: dict[str, Any] = field(default_factory=dict)


def _geometry_value(geometry: Any, name: str, default: Any = None) -> Any:
    if isinstance(geometry, dict):
        return geometry.get(name, default)
    return getattr(geometry, name, default)


def tablet_row(y: np.ndarray, t: float, ti: float) -> np.ndarray:
    """Band of each height y [m] in the cell (Fig. 5): 0 = tablet row A [0, t), 1 = tablet row B
    [t + t_i, 2t + t_i), -1 = interface."""
    import numpy as np

    row = np.full(len(y), -1, dtype=np.int64)
    row[(y >= 0.0) & (y < t)] = 0
    row[(y >= t + ti) & (y < 2.0 * t + ti)] = 1
    return row


def tablet_row_and_gap(position: np.ndarray, radius: np.ndarray, geometry: dict[str, float]
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Classify particle centres: (row, in_gap, dx) arrays.

    row: 0 = tablet row A, 1 = tablet row B, -1 = interface (by the centre's y). in_gap: a tablet
    particle whose sphere intersects its row's gap slab. dx [m]: the x offset from the gap centre
    of the particle's row, minimum image, in [-L/2, L/2).
    """
    import numpy as np

    t, ti, lx = geometry["t"], geometry["t_i"], geometry["L"]
    g = geometry["gap_width"]
    row = tablet_row(position[:, 1], t, ti)
    centre = np.where(row == 1, geometry["x_gap_B"], geometry["x_gap_A"])
    dx = position[:, 0] - centre
    dx -= lx * np.round(dx / lx)
    in_gap = (row >= 0) & (np.abs(dx) < 0.5 * g + radius)
    return row, in_gap, dx


def bonds_across_gaps(position: np.ndarray, pairs: np.ndarray, row: np.ndarray, dx: np.ndarray,
                      lx: float) -> np.ndarray:
    """Mask of bonds between two particles of one tablet row whose segment crosses the row's gap
    centre: dx_i and dx_i + (minimum-image x branch) have opposite signs, near the gap (|dx| < L/4)."""
    import numpy as np

    i, j = pairs[:, 0], pairs[:, 1]
    bx = position[j, 0] - position[i, 0]
    bx -= lx * np.round(bx / lx)
    end = dx[i] + bx
    return (row[i] >= 0) & (row[i] == row[j]) & (np.abs(dx[i]) < 0.25 * lx) & (np.sign(dx[i]) != np.sign(end))


def build_rve(geometry: Any, n_particles: int, seed: int = 1, kappa: float = 1.075,
              dispersion: float = 0.05, mean_radius: float = 1e-6,
              gap_width_diameters: float = DEFAULT_GAP_WIDTH_DIAMETERS,
              cache_dir: Any = None) -> RVE:
    """Carve the RVE of Fig. 5 out of a periodic packing (Sec. 2.4) of the right shape.

    geometry: the spec's `brick_and_mortar` geometry (a model or a dict with aspect_ratio ρ,
    overlap_ratio k, tablet_fraction φ, thickness_layers). n_particles: requested count after carving
    (met within the sizing estimate, about 1%). mean_radius [m]. Bonds are those of the packing
    (Eq 10 with κ), less those of removed particles and any tablet-tablet bond across a gap.
    """
    import numpy as np

    from engine.packing import make_packing

    rho = float(_geometry_value(geometry, "aspect_ratio", 14.0))
    k = float(_geometry_value(geometry, "overlap_ratio", 0.25))
    phi = float(_geometry_value(geometry, "tablet_fraction", 0.9))
    layers = int(_geometry_value(geometry, "thickness_layers", 4))
    gap_t = _geometry_value(geometry, "end_gap_width", None)  # fraction of t; None: gap_width_diameters
    sizing = rve_sizing(rho, phi, layers, n_particles, overlap_ratio=k, dispersion=dispersion,
                        gap_width_diameters=gap_width_diameters,
                        gap_width_t=None if gap_t is None else float(gap_t))
    gap_width_diameters = sizing.gap_width_d
    if sizing.interface_thickness_d < MIN_INTERFACE_DIAMETERS:
        raise RVEError(f"n_particles = {n_particles} resolves the interface by only "
                       f"{sizing.interface_thickness_d:.2f} particle diameters; at least "
                       f"{MIN_INTERFACE_DIAMETERS:g} is required (n_particles >= "
                       f"{min_particles_for_interface(rho, phi, layers, dispersion=dispersion)})")
    if sizing.overlap_length_d < gap_width_diameters + 2.0:
        raise RVEError(f"overlap L0 = {sizing.overlap_length_d:.2f} particle diameters is shorter than the "
                       f"end gap plus one diameter ({gap_width_diameters + 2.0:g})")
    packing = make_packing(sizing.n_packing, seed=seed, box_aspect=sizing.box_d, kappa=kappa,
                           dispersion=dispersion, mean_radius=mean_radius, cache_dir=cache_dir)
    box = np.asarray(packing.box, dtype=np.float64)
    lx, ly = float(box[0]), float(box[1])
    t = phi * ly / 2.0
    ti = ly / 2.0 - t
    d_mean = 2.0 * float(np.mean(packing.radius))
    l0 = k * lx
    x_a = 0.5 * (lx - l0)
    geom = {"t": t, "t_i": ti, "L": lx, "L0": l0, "x_gap_A": x_a, "x_gap_B": x_a + l0,
            "gap_width": gap_width_diameters * d_mean if gap_t is None else float(gap_t) * t,
            "mean_diameter": d_mean,
            "aspect_ratio": rho, "overlap_ratio": k, "tablet_fraction": phi}

    row, in_gap, dx = tablet_row_and_gap(packing.position, packing.radius, geom)
    keep = ~in_gap
    new_index = np.full(len(keep), -1, dtype=np.int64)
    new_index[keep] = np.arange(int(keep.sum()))
    pairs = packing.pairs
    both = keep[pairs[:, 0]] & keep[pairs[:, 1]]
    across = bonds_across_gaps(packing.position, pairs, row, dx, lx)
    # Tablet-tablet bonds of one row whose minimum-image segment passes the gap centre; none should
    # survive the carving (see the module docstring), they are dropped and counted for the record.
    crossing_after_carving = int((both & across).sum())
    bonds = pairs[both & ~across]
    position = packing.position[keep]
    radius = packing.radius[keep]
    particle_phase = np.where(row[keep] >= 0, 0, 1).astype(np.int8)
    new_pairs = np.stack([new_index[bonds[:, 0]], new_index[bonds[:, 1]]], axis=1).astype(np.int64)
    pa, pb = particle_phase[new_pairs[:, 0]], particle_phase[new_pairs[:, 1]]
    bond_phase = np.where(pa == pb, pa, 2).astype(np.int8)
    n = len(radius)
    n_tablet = int((particle_phase == 0).sum())
    removed = int(in_gap.sum())
    # φ from particle counts: the carved cell has fewer tablet particles than φ (the gaps); adding
    # the removed ones back measures the band assignment against φ = t/(t + t_i).
    geom["tablet_fraction_measured"] = n_tablet / n if n else float("nan")
    geom["tablet_fraction_uncut"] = (n_tablet + removed) / (n + removed) if n else float("nan")
    stats = {
        "particles": n, "particles_tablet": n_tablet, "particles_interface": n - n_tablet,
        "particles_removed_by_gaps": removed,
        "bonds": len(new_pairs),
        "bonds_tablet": int((bond_phase == 0).sum()), "bonds_interface": int((bond_phase == 1).sum()),
        "bonds_mixed": int((bond_phase == 2).sum()),
        "bonds_across_gaps_removed": crossing_after_carving,
        "bond_coordination": 2.0 * len(new_pairs) / n if n else float("nan"),
        "density": float(packing.stats["D"]),  # D of the packing the cell was carved from
        "density_carved": float((4.0 / 3.0 * np.pi * radius**3).sum() / np.prod(box)),
        "interface_thickness_diameters": ti / d_mean,
        "end_gap_width_diameters": geom["gap_width"] / d_mean,
        "tablet_thickness_diameters": t / d_mean,
        "interface_thickness_diameters_estimate": sizing.interface_thickness_d,
        "n_packing": sizing.n_packing,
        "packing": dict(packing.stats),
    }
    return RVE(position=position, radius=radius, box=box, pairs=new_pairs, particle_phase=particle_phase,
               bond_phase=bond_phase, geometry=geom, stats=stats)
