"""The units every plot axis, hover and table of the dashboard shows: SI with the scale the data need
(GPa for moduli, MPa for strengths, MJ/m³ for energies per volume, % for strains).

A quantity is named by a summary key (`E_x`, `sigma_max`, `dissipated_energy`, ...) or a spec path
(`interface.young_modulus`, ...). `scaled(name, values)` returns the values divided by the scale and
the axis title with its unit, the prefix chosen from the largest magnitude (a study of interface
moduli from 50 MPa to 4 GPa reads in GPa; one of strengths from 5 to 50 MPa in MPa).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

#: (label, SI unit, kind): kind "prefixed" picks k/M/G for the data, "percent" shows ×100 %, "plain"
#: keeps SI (dimensionless quantities and counts: the unit says so).
QUANTITIES: dict[str, tuple[str, str, str]] = {
    "E_x": ("axial modulus E_x", "Pa", "prefixed"),
    "E_y": ("transverse modulus E_y", "Pa", "prefixed"),
    "E": ("Young's modulus E", "Pa", "prefixed"),
    "nu": ("Poisson's ratio ν", "–", "plain"),
    "sigma_init": ("initiation stress Σ_init", "Pa", "prefixed"),
    "sigma_max": ("strength Σ_max", "Pa", "prefixed"),
    "strain_at_max": ("strain at Σ_max", "%", "percent"),
    "dissipated_energy": ("dissipated energy", "J/m³", "prefixed"),
    "friction_work": ("friction work", "J/m³", "prefixed"),
    "broken_bonds.interface": ("broken interface bonds", "count", "plain"),
    "broken_bonds.tablet": ("broken tablet bonds", "count", "plain"),
    "broken_bonds.mixed": ("broken mixed bonds", "count", "plain"),
    "regime": ("failure regime", "1, 2 or 3", "plain"),
    "stress": ("stress", "Pa", "prefixed"),
    "strain": ("strain", "%", "percent"),
    # spec paths (the study's swept parameters)
    "tablet.young_modulus": ("tablet modulus E_t", "Pa", "prefixed"),
    "interface.young_modulus": ("interface modulus E_i", "Pa", "prefixed"),
    "tablet.strength": ("tablet strength Σ_t", "Pa", "prefixed"),
    "interface.strength": ("interface strength Σ_i", "Pa", "prefixed"),
    "tablet.poisson_ratio": ("tablet Poisson's ratio ν_t", "–", "plain"),
    "interface.poisson_ratio": ("interface Poisson's ratio ν_i", "–", "plain"),
    "geometry.aspect_ratio": ("aspect ratio ρ", "–", "plain"),
    "geometry.overlap_ratio": ("overlap ratio k", "–", "plain"),
    "geometry.tablet_fraction": ("tablet fraction φ", "–", "plain"),
    "geometry.thickness_layers": ("layers through z", "count", "plain"),
    "friction": ("friction coefficient μ", "–", "plain"),
    "loading.max_strain": ("strain cap", "%", "percent"),
    "discretization.particles": ("particles", "count", "plain"),
    "discretization.seed": ("seed", "–", "plain"),
    "discretization.interaction_range": ("interaction range", "–", "plain"),
    "discretization.radius_dispersion": ("radius dispersion", "–", "plain"),
}
PREFIXES = ((1e9, "G"), (1e6, "M"), (1e3, "k"), (1.0, ""))
#: The prefix where no value is known yet (a column of nulls: Σ_init of elastic runs): the usual one.
TYPICAL = {"E_x": 1e9, "E_y": 1e9, "E": 1e9, "tablet.young_modulus": 1e9, "interface.young_modulus": 1e9}


def _finite(values: Iterable[Any]) -> list[float]:
    return [float(v) for v in values if isinstance(v, int | float) and not isinstance(v, bool)
            and math.isfinite(v)]


def scale_for(name: str, values: Iterable[Any] = ()) -> tuple[float, str]:
    """(divisor, unit text) for quantity `name` and these SI values."""
    _, unit, kind = QUANTITIES.get(name, (name, "", "plain"))
    if kind == "percent":
        return 0.01, "%"
    if kind != "prefixed":
        return 1.0, unit
    finite = _finite(values)
    big = max((abs(v) for v in finite), default=0.0)
    if not finite:
        big = TYPICAL.get(name, 1e6)  # stresses in MPa, energies in MJ/m³
    for factor, prefix in PREFIXES:
        if big >= factor:
            return factor, prefix + unit
    return 1.0, unit


def label(name: str) -> str:
    return QUANTITIES.get(name, (name, "", "plain"))[0]


def title(name: str, unit: str) -> str:
    """An axis title: 'interface modulus E_i [GPa]'; counts and dimensionless ones say so too."""
    return f"{label(name)} [{unit}]" if unit else label(name)


def scaled(name: str, values: Sequence[Any], like: Iterable[Any] | None = None
           ) -> tuple[list[float | None], float, str]:
    """(the values in the display unit, the divisor, the unit); `like`: the values that choose the
    prefix (default: these), so several traces of one axis share it."""
    factor, unit = scale_for(name, values if like is None else like)
    out = [float(v) / factor if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
           else None for v in values]
    return out, factor, unit
