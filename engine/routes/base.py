"""What every route receives and returns, and the choice of route for `solver.mode = "auto"`."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

DIRECTION_AXIS = {"axial": "x", "transverse": "y"}
DIRECTION_COL = {"axial": 0, "transverse": 1}

#: `auto` takes the static route when every direction's max_strain stays below this share of the strain
#: at which the linear (static) solution first breaks a bond (Eq 7): the explicit route is
#: finite-strain, and its first break lands within 1 % of the linear prediction on small cells
#: (tests/engine/test_static_solve.py, agreement with the explicit engine), so a 10 % margin keeps
#: every bond intact on the loading the static route replaces.
FIRST_BREAK_MARGIN = 0.9


def predictor_of(sd: Mapping[str, Any]) -> str:
    """The explicit route's predictor of a filled-in spec: `solver.predictor`, where 'auto' is
    'static' on `solver.mode = "auto"` (the default route to failure) and 'none' on 'full' (the
    paper's loading, the reference)."""
    solver = sd["solver"]
    asked = solver.get("predictor", "auto")
    if asked != "auto":
        return asked
    return "static" if solver["mode"] == "auto" else "none"


def peak_tolerance_of(sd: Mapping[str, Any]) -> float | None:
    """The explicit route's near-peak Eq 8 tolerance of a filled-in spec (`engine.loading.LoadingRun`'s
    schedule): `solver.peak_kinetic_energy_tolerance`, where null is min(config.PEAK_KE_TOLERANCE,
    kinetic_energy_tolerance) with the static predictor (the default route to failure) and no schedule
    (one tolerance, the paper's loading) without it."""
    from engine import config

    solver = sd["solver"]
    asked = solver.get("peak_kinetic_energy_tolerance")
    if asked is not None:
        return float(asked)
    if predictor_of(sd) != "static":
        return None
    return min(config.PEAK_KE_TOLERANCE, float(solver["kinetic_energy_tolerance"]))


@dataclass
class RouteContext:
    """The inputs of a route: the filled-in spec `sd` (SI), the scene, per-bond σ_N, σ_T, σ_Rc [Pa],
    the loaded directions, the callbacks, and the static solve of the intact network if one was
    already made (by `choose`, or None)."""

    sd: Mapping[str, Any]
    scene: Any
    sn: np.ndarray
    st: np.ndarray
    sr: np.ndarray
    directions: list[str]
    progress: Callable[[dict], None] | None = None
    checkpoint: Any = None
    static: dict[str, Any] | None = None
    timings: dict[str, float] = field(default_factory=dict)


@dataclass
class RouteOutcome:
    """What a route gives back: per-direction run objects (each with `curve`, `steps`, `reason`,
    `broken_at_strain`), the curves, the static moduli (or None), summary entries of the route's
    own (`extra`), whether the run resumed from a checkpoint, and per direction the particle states
    kept for export (`engine.snapshots`: name -> position, box, broken, strain, stress, record)."""

    runs: dict[str, Any]
    curves: dict[str, dict[str, np.ndarray]]
    static: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    resumed: bool = False
    states: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)


def flatten(prefix: str, state: Mapping[str, Any]) -> dict[str, Any]:
    """A part of a route's flat checkpoint state: every key of `state` under `<prefix>::`."""
    return {f"{prefix}::{k}": v for k, v in state.items()}


def unflatten(prefix: str, flat: Mapping[str, Any]) -> dict[str, Any]:
    """The part of a flat checkpoint state stored by `flatten(prefix, ...)`."""
    head = f"{prefix}::"
    return {k[len(head):]: v for k, v in flat.items() if k.startswith(head)}


def scalar(v: Any) -> Any:
    """A number or string as stored in a checkpoint (0-d arrays and bytes from HDF5) as Python's."""
    v = v.item() if isinstance(v, np.ndarray) and v.ndim == 0 else v
    return v.decode() if isinstance(v, bytes) else v


def progress_report(direction: str, step: int, strain: float, stress: float, broken_bonds: int, fraction: float,
                    elapsed_s: float, **extra: Any) -> dict[str, Any]:
    """A progress report of a route: direction, steps (or solves), strain [-], loaded stress [Pa],
    broken bonds, fraction done, and the ETA [s] extrapolated from the fraction (None at the start)."""
    eta = elapsed_s * (1 - fraction) / fraction if fraction > 1e-6 else None
    return {"direction": direction, "step": int(step), "strain": float(strain), "stress": float(stress),
            "broken_bonds": int(broken_bonds), "fraction": fraction, "eta_s": eta, **extra}


def kernel_lateral(sd: Mapping[str, Any], route_mode: str | None = None) -> str:
    """The lateral boundary of the spec as the loading kernel's mode (`engine.loading`) on the route
    of `route_mode` (default: the spec's solver.mode)."""
    from engine.loading import kernel_lateral as mapping

    return mapping(sd["loading"]["lateral"], sd["geometry"]["type"], route_mode or sd["solver"]["mode"])


def static_moduli(sd: Mapping[str, Any], scene: Any, sn: np.ndarray, st: np.ndarray) -> dict[str, Any]:
    """E_x, E_y [Pa] (Eqs 22-23) of the intact bond network by one static solve (bulk: also E, ν),
    with its stiffness C (6, 6) [Pa], worst relative residual and solver."""
    from engine.static_solve import BondNetwork, rve_moduli, youngs_modulus_and_poisson

    # the axial and transverse unit strains (columns xx, yy) are all Eqs 22-23 need (bulk and any
    # free lateral boundary: zz too); the sparse direct solve is ~3x faster than block-Jacobi CG
    # on the long, soft-interface RVE cells, AMG-CG faster from 25,000 particles (AMG_ABOVE; from
    # 10,000 where the softest bond is within 20x of the stiffest, AMG_ABOVE_STIFF)
    is_bulk = sd["geometry"]["type"] == "bulk"
    columns = (0, 1) if kernel_lateral(sd) == "fixed" and not is_bulk else (0, 1, 2)
    net = BondNetwork(scene.position, scene.radius, scene.box, scene.pairs, sn, st, columns=columns,
                      solver="auto")
    ex_s, ey_s = rve_moduli(net.C)
    static = {"E_x": ex_s, "E_y": ey_s, "residual": net.residual, "solver": net.solver, "C": net.C,
              "network": net}
    if is_bulk:
        static["E"], static["nu"] = youngs_modulus_and_poisson(net.C)
    return static


def first_break_strains(sd: Mapping[str, Any], ctx_static: dict[str, Any], sr: np.ndarray,
                        directions: list[str]) -> dict[str, float]:
    """Per direction, the imposed strain at which the linear solution first breaks a bond (Eq 7)."""
    from engine.static_solve import first_break_stress

    net = ctx_static["network"]
    lateral = STATIC_LATERAL[kernel_lateral(sd)]
    strength = np.asarray(sr, float)[net._bond_index]
    return {d: float(first_break_stress(net, strength, DIRECTION_AXIS[d], lateral)["strain"]) for d in directions}


#: the kernel's lateral modes as `engine.static_solve.loading_response` names them
STATIC_LATERAL = {"fixed": "fixed", "free_3d": "free", "free_plane": "free_plane"}


def choose(sd: Mapping[str, Any], scene: Any, sn: np.ndarray, st: np.ndarray, sr: np.ndarray,
           directions: list[str]) -> tuple[str, str, dict[str, Any] | None]:
    """(solver.mode of the route, why, the static solve if one was made) for the spec.

    `auto`: moduli only when every direction has a `max_strain` below `FIRST_BREAK_MARGIN` of its
    linear first-break strain (the static solve decides; no bond breaks, so the static answer is the
    quasi-static limit exactly); loading to failure: the explicit route with the static predictor
    (`_failure_route`), friction and contact after breakage kept.
    """
    mode = sd["solver"]["mode"]
    if mode != "auto":
        return mode, f"solver.mode = {mode!r} (asked for)", None
    max_strain = sd["loading"]["max_strain"]
    if max_strain is None:
        return (*_failure_route(sd, "loading to failure (max_strain null)"), None)
    static = static_moduli(sd, scene, sn, st)
    first = first_break_strains(sd, static, sr, directions)
    limit = min(first.values())
    if float(max_strain) < FIRST_BREAK_MARGIN * limit:
        return "moduli", (f"max_strain {float(max_strain):.3g} is below {FIRST_BREAK_MARGIN:g} of the linear "
                          f"first-break strain {limit:.3g}: no bond breaks, the static solve is exact"), static
    return (*_failure_route(sd, f"max_strain {float(max_strain):.3g} reaches the linear first-break strain "
                                f"{limit:.3g}: bonds break"), static)


def _failure_route(sd: Mapping[str, Any], why: str) -> tuple[str, str]:
    """(mode, reason) of a load with bond breaks: the explicit route with the static predictor
    (`engine.predictor`): an intact network follows its equilibrium at any loading rate, so the
    time stepping relaxes only the breaks and what follows them. On the benchmark cells it is the
    cheapest route to failure at every E_i/E_t measured (bench/time_to_solution.py, docs/benchmarks.md),
    the soft interfaces included, where the implicit route stalls after the peak."""
    pred = predictor_of(sd)
    how = "with the static predictor" if pred == "static" else "without a predictor (solver.predictor 'none')"
    return "full", f"{why}: the explicit route {how}, with friction and contact"
