"""`engine.run`: one validated spec in, one result out (the entry point of the worker and the CLI).

Stages, each timed (`timings`): packing (cached on disk), calibration lookup, compile (the first
call of the compiled kernels, loaded from Numba's cache after the first run on a machine), solve
(quasi-static loading, one run per direction, or the static solve of the intact network when the
spec asks for elastic moduli only), io. The run can be stopped at any chunk boundary: its full state
goes to `checkpoint.save()` and a run that finds `checkpoint.load()` resumes bit-identically.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from engine import ENGINE_VERSION, config
from engine.results_io import write_result
from engine.routes.base import DIRECTION_COL

PHASE_NAMES = {0: "tablet", 1: "interface", 2: "mixed"}


@dataclass
class Scene:
    """Particles and bonds of one sample (SI units), with phases (0 tablet, 1 interface; bonds 2 mixed)."""

    position: np.ndarray
    radius: np.ndarray
    box: np.ndarray
    pairs: np.ndarray
    particle_phase: np.ndarray
    bond_phase: np.ndarray
    stats: dict[str, Any]
    # RVE only (the regime rule's tablet-cut test, engine.metrics.tablet_span_share): tablet row per
    # particle (-1 interface), x offset from the row's end-gap centre [m], face depth [m]
    tablet_row: np.ndarray | None = None
    gap_offset: np.ndarray | None = None
    face_depth: float = float("nan")


@dataclass
class RunResult:
    """What `engine.run` returns: the summary of DESIGN.md and everything the HDF5 file holds."""

    spec: dict[str, Any]
    summary: dict[str, Any]
    curves: dict[str, dict[str, np.ndarray]]
    particles: dict[str, np.ndarray]
    bonds: dict[str, np.ndarray]
    created: str = ""
    extra: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    #: per direction, the particle states kept for export (`engine.snapshots`): /states in the file
    states: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)
    #: (3,) [m] the reference cell: /cell/box
    box: np.ndarray | None = None

    def write_hdf5(self, path: Any, attrs: Mapping[str, Any] | None = None) -> Any:
        """Write the result file (with extra root attributes `attrs`, e.g. the provenance); its
        `summary.timings.io` (in the file and here) is the write time."""
        self.summary.setdefault("timings", {})
        return write_result(path, spec=self.spec, summary=self.summary, curves=self.curves,
                            particles=self.particles, bonds=self.bonds, status="succeeded",
                            engine_version=ENGINE_VERSION, created=self.created or None, extra_groups=self.extra,
                            attrs=attrs, states=self.states, box=self.box)


# ----------------------------------------------------------------------------------------------
# scene and bond parameters


def build_scene(spec: Mapping[str, Any]) -> Scene:
    """The sample of the spec: a bulk periodic packing or the BM RVE of Fig. 5."""
    geo, disc = spec["geometry"], spec["discretization"]
    if geo["type"] == "bulk":
        from engine.packing import make_packing

        p = make_packing(int(disc["particles"]), seed=int(disc["seed"]), box_aspect=tuple(geo["box_aspect"]),
                         kappa=float(disc["interaction_range"]), dispersion=float(disc["radius_dispersion"]))
        n, nb = len(p.radius), len(p.pairs)
        return Scene(p.position, p.radius, p.box, p.pairs, np.zeros(n, np.int8), np.zeros(nb, np.int8),
                     dict(p.stats))
    from engine.metrics import TABLET_FACE_DEPTH_DIAMETERS
    from engine.rve import build_rve, tablet_row_and_gap

    r = build_rve(geo, int(disc["particles"]), seed=int(disc["seed"]), kappa=float(disc["interaction_range"]),
                  dispersion=float(disc["radius_dispersion"]))
    row, _, dx = tablet_row_and_gap(r.position, r.radius, r.geometry)  # row -1: interface (phase 1)
    face = 0.5 * r.geometry["gap_width"] + TABLET_FACE_DEPTH_DIAMETERS * r.geometry["mean_diameter"]
    return Scene(r.position, r.radius, r.box, r.pairs, np.asarray(r.particle_phase, np.int8),
                 np.asarray(r.bond_phase, np.int8), dict(r.stats), tablet_row=row.astype(np.int8), gap_offset=dx,
                 face_depth=face)


def phase_bond_parameters(spec: Mapping[str, Any]) -> dict[str, dict[str, float]]:
    """(σ_N, σ_T, σ_Rc) of each phase from its macroscopic (E, ν, Σ) through the measured calibration."""
    from engine.calibration import bond_parameters

    out = {"tablet": bond_parameters(spec["tablet"]["young_modulus"], spec["tablet"]["poisson_ratio"],
                                     spec["tablet"]["strength"])}
    if spec["geometry"]["type"] == "brick_and_mortar":
        m = spec["interface"]
        out["interface"] = bond_parameters(m["young_modulus"], m["poisson_ratio"], m["strength"])
    return {k: {kk: (float(vv) if isinstance(vv, int | float) else vv) for kk, vv in v.items()}
            for k, v in out.items()}


def per_bond_parameters(bond_phase: np.ndarray, params: Mapping[str, Mapping[str, float]]
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-bond σ_N, σ_T, σ_Rc [Pa]; mixed bonds combine the phases in series (Eq 2) and take the
    smaller strength (Sec. 3.1)."""
    t = params["tablet"]
    i = params.get("interface", t)

    def series(a: float, b: float) -> float:  # Eq 2 in σ form: σ* = 2 σ1 σ2 / (σ1 + σ2)
        return 2.0 * a * b / (a + b)

    table = {
        0: (t["sigma_n"], t["sigma_t"], t["strength"]),
        1: (i["sigma_n"], i["sigma_t"], i["strength"]),
        2: (series(t["sigma_n"], i["sigma_n"]), series(t["sigma_t"], i["sigma_t"]), min(t["strength"], i["strength"])),
    }
    sn = np.empty(len(bond_phase))
    st = np.empty(len(bond_phase))
    sr = np.empty(len(bond_phase))
    for ph, (a, b, c) in table.items():
        m = bond_phase == ph
        sn[m], st[m], sr[m] = a, b, c
    return sn, st, sr


# ----------------------------------------------------------------------------------------------
# the run


def _compile_time() -> float:
    """Wall time of the first call of every compiled kernel on a 2-particle bond.

    After the first run on a machine this is the time to load Numba's on-disk cache; it is kept
    out of `solve` so that solve times measure the physics only. Both kernel variants are warmed:
    the thread-free copy (small scenes) and the threaded kernel (from config.SERIAL_BELOW
    particles), or the first large run would pay the threaded compile (~15 s) inside its solve.
    """
    from engine.loading import LoadingRun
    from engine.simulation import Simulation

    t0 = time.perf_counter()
    r = 1e-6
    for serial_below in (config.SERIAL_BELOW, 0):
        sim = Simulation(np.array([[2 * r, 2 * r, 2 * r], [4 * r, 2 * r, 2 * r]]), np.array([r, r]),
                         np.array([6 * r, 4 * r, 4 * r]), np.array([[0, 1]]), np.array([1e11]), np.array([2e10]),
                         np.array([1e9]))
        sim.serial_below = serial_below
        LoadingRun(sim, direction="x", lateral="fixed", max_strain=1e-3).advance(max_steps=3)
    return time.perf_counter() - t0


def run(spec: Any, progress: Callable[[dict], None] | None = None, checkpoint: Any = None) -> RunResult:
    """Run one spec (dict or `engine.spec.Spec`) and return its `RunResult`. See module docstring.

    The route is `engine.routes.choose`'s (solver.mode, or the cheapest one for `auto`); the
    checkpoint protocol is the route's (`engine.routes.explicit.run`).
    """
    from engine.routes import ROUTES, RouteContext, choose
    from engine.spec import Spec, validate_spec

    model = spec if isinstance(spec, Spec) else validate_spec(spec)
    sd = model.model_dump(mode="json")
    created = time.strftime("%Y-%m-%dT%H:%M:%S+00:00", time.gmtime())
    wall0 = time.perf_counter()
    timings: dict[str, float] = {}

    t0 = time.perf_counter()
    scene = build_scene(sd)
    timings["packing"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    params = phase_bond_parameters(sd)
    sn, st, sr = per_bond_parameters(scene.bond_phase, params)
    timings["calibration"] = time.perf_counter() - t0
    directions = list(sd["loading"]["directions"])

    t0 = time.perf_counter()
    mode, reason, static = choose(sd, scene, sn, st, sr, directions)
    if static is not None:
        timings["route_choice"] = time.perf_counter() - t0
    route = ROUTES[mode]
    timings["compile"] = _compile_time() if route.NEEDS_COMPILE else 0.0
    t_solve = time.perf_counter()
    ctx = RouteContext(sd=sd, scene=scene, sn=sn, st=st, sr=sr, directions=directions, progress=progress,
                       checkpoint=checkpoint, static=static, timings=timings)
    out = route.run(ctx)
    timings["solve"] = time.perf_counter() - t_solve - timings.get("static_check", 0.0)
    # solver.mode = 'moduli' asks for the moduli only: its elastic line is no loading run (no Σ_max, no
    # fracture); a static route chosen by `auto` stands for the loading the spec asked for
    loading_summary = sd["solver"]["mode"] != "moduli"
    summary = _summarize(sd, scene, params, out.curves if loading_summary else {},
                         out.runs if loading_summary else {}, out.static, timings, wall0, out.resumed, route.NAME)
    summary.update(out.extra)
    summary["route"], summary["route_reason"] = route.NAME, reason
    particles, bonds = _particle_and_bond_arrays(scene, out.runs, directions)
    return RunResult(spec=sd, summary=summary, curves=out.curves, particles=particles, bonds=bonds,
                     created=created, states=out.states, box=np.asarray(scene.box, float))


def _principal_direction(runs: Mapping[str, Any], directions: list[str]) -> str:
    return "axial" if "axial" in directions else directions[0]


def _span_share(scene: Scene, run: Any) -> list[float]:
    from engine.metrics import tablet_span_share

    intact = np.isnan(np.asarray(run.broken_at_strain, float)) & (scene.bond_phase == 0)
    return tablet_span_share(scene.tablet_row, scene.gap_offset, scene.pairs, intact, scene.face_depth)


def _summarize(sd: Mapping[str, Any], scene: Scene, params: Mapping[str, Any], curves: Mapping[str, Any],
               runs: Mapping[str, Any], static: Any, timings: dict[str, float], wall0: float,
               resumed: bool, route_name: str) -> dict[str, Any]:
    from engine.analytic import analytic_for_spec
    from engine.metrics import (
        TABLET_CUT_SHARE,
        elastic_slopes,
        failure_regime,
        fracture_metrics,
        friction_work,
        lateral_metrics,
        plane_strain_moduli,
    )

    is_bulk = sd["geometry"]["type"] == "bulk"
    n_init = int(sd["solver"]["init_broken_bonds"])
    s: dict[str, Any] = {
        "E_x": None, "E_y": None, "sigma_init": None, "sigma_max": None, "strain_at_max": None,
        "dissipated_energy": None, "residual_stress": None, "friction_work": None, "regime": None,
        "broken_bonds": {"interface": 0, "tablet": 0, "mixed": 0},
    }
    slopes: dict[str, np.ndarray] = {}
    for direction, c in curves.items():
        broken = c["broken_interface"] + c["broken_tablet"] + c.get("broken_mixed", 0 * c["broken_tablet"])
        slope = elastic_slopes(c["strain"], c["stress"], broken, DIRECTION_COL[direction])
        if slope is not None:
            slopes[direction] = slope
    # the moduli the curves' slopes give (Eqs 22-23; bulk: E and ν of the axial test)
    slope_moduli: dict[str, float | None] = {"E_x": None, "E_y": None}
    if "axial" in slopes and "transverse" in slopes:
        slope_moduli["E_x"], slope_moduli["E_y"] = plane_strain_moduli(slopes["axial"], slopes["transverse"])
    if is_bulk:
        slope_moduli["E"] = slope_moduli["nu"] = None
        if "axial" in slopes:
            c = curves["axial"]
            slope_moduli["E"] = float(slopes["axial"][0])
            if "lateral_strain" in c and len(c["strain"]) > 1:
                e = np.asarray(c["strain"], float)
                lat = np.asarray(c["lateral_strain"], float).mean(axis=1)
                use = e != 0
                slope_moduli["nu"] = float(-(e[use] @ lat[use]) / (e[use] @ e[use])) if use.any() else None
    s.update(slope_moduli)
    explicit = route_name == "explicit" and bool(runs)
    if route_name == "explicit":
        from engine.routes.base import predictor_of

        s["predictor"] = predictor_of(sd)  # 'static' or 'none' (engine/predictor.py)
    if static is not None:
        # E_x, E_y (bulk: E, ν) are the quasi-static values of the network: the static solve's where
        # one was made; an explicit run's own slopes keep their names `<key>_explicit`
        s["E_x_static"], s["E_y_static"] = float(static["E_x"]), float(static["E_y"])
        # the static route's error: worst relative residual of its linear solves, and which solver
        s["static_residual"], s["static_solver"] = float(static["residual"]), str(static["solver"])
        quasi_static = {"E_x": s["E_x_static"], "E_y": s["E_y_static"]}
        if "E" in static and "axial" in sd["loading"]["directions"]:  # E, ν of the axial test (DESIGN)
            quasi_static.update(E=float(static["E"]), nu=float(static["nu"]))
        if explicit:
            for k, v in slope_moduli.items():
                s[f"{k}_explicit"] = v
            s["elastic_route_error"] = {
                k: (float(slope_moduli[k]) / quasi_static[k] - 1.0 if slope_moduli[k] is not None else None)
                for k in ("E_x", "E_y")}
        for k, v in quasi_static.items():
            if is_bulk or k in ("E_x", "E_y"):
                s[k] = v
    s["moduli_source"] = "static" if static is not None else ("slopes" if slopes else None)

    per_direction: dict[str, Any] = {}
    for direction, c in curves.items():
        col = DIRECTION_COL[direction]
        broken = c["broken_interface"] + c["broken_tablet"] + c.get("broken_mixed", 0 * c["broken_tablet"])
        fm = fracture_metrics(c["strain"], c["stress"][:, col], broken, n_init=n_init)
        per_direction[direction] = {
            "sigma_init": fm.sigma_init, "strain_at_init": fm.strain_at_init, "sigma_max": fm.sigma_max,
            "strain_at_max": fm.strain_at_max, "dissipated_energy": fm.dissipated_energy,
            "residual_stress": fm.residual_stress,
            "slope": [float(v) for v in slopes[direction]] if direction in slopes else None,
            "broken_bonds": {"interface": int(c["broken_interface"][-1]), "tablet": int(c["broken_tablet"][-1]),
                             "mixed": int(c["broken_mixed"][-1]) if "broken_mixed" in c else 0},
            "steps": int(runs[direction].steps),
            # per tablet row: share of its gap-face particles still joined end to end (1 whole, 0 cut)
            "tablet_span_share": None if scene.tablet_row is None else _span_share(scene, runs[direction]),
            "end_reason": str(runs[direction].reason),  # "failure complete", "crack arrested", "max_strain"
            # the confining stress (in-plane lateral Σ, tension positive) and the friction work [J/m³]
            **lateral_metrics(c["stress"], col),
            "friction_work": friction_work(c, float(np.prod(scene.box))),
        }
    main = _principal_direction(runs, list(curves)) if curves else None
    if main is not None:
        d = per_direction[main]
        for key in ("sigma_init", "sigma_max", "strain_at_max", "dissipated_energy", "residual_stress",
                    "friction_work"):
            s[key] = d[key]
        s["broken_bonds"] = d["broken_bonds"]
        if not is_bulk and sum(d["broken_bonds"].values()) > 0:  # no regime before any failure
            lr = runs[main]
            at = np.asarray(lr.broken_at_strain, float)
            n_first = min(n_init, int(np.sum(~np.isnan(at))))
            order = np.argsort(np.where(np.isnan(at), np.inf, at), kind="stable")[:n_first]
            s["tablets_cut"] = int(sum(v < TABLET_CUT_SHARE for v in d["tablet_span_share"]))
            s["regime"] = failure_regime(scene.bond_phase[order], s["tablets_cut"])
    steps = int(sum(int(r.steps) for r in runs.values()))
    nb = len(scene.pairs)
    timings = {k: round(float(v), 4) for k, v in timings.items()}
    s.update({
        "directions": per_direction,
        "particles": int(len(scene.radius)),
        "bonds": int(nb),
        "bond_coordination": float(scene.stats.get("Z_b", 2.0 * nb / max(len(scene.radius), 1))),
        # D: the packing density of the sample (a bulk scene's stats say "D", an RVE's "density",
        # the D of the packing its cell was carved from)
        "density": float(scene.stats.get("D", scene.stats.get("density", np.nan))),
        "interface_thickness_diameters": scene.stats.get("interface_thickness_diameters"),
        "end_gap_width_diameters": scene.stats.get("end_gap_width_diameters"),
        "steps": steps,
        "wall_time_s": round(time.perf_counter() - wall0, 4),
        "ns_per_bond_step": (timings["solve"] * 1e9 / (steps * nb)) if steps and nb else None,
        "timings": timings,
        "engine_version": ENGINE_VERSION,
        "analytic": analytic_for_spec(sd),
        "calibration": dict(params),
        "friction": float(sd["friction"]),
        "resumed_from_checkpoint": bool(resumed),
        "energy_balance_error": _energy_error(runs),
        "scene": {k: v for k, v in scene.stats.items() if isinstance(v, int | float | str | bool | None)},
    })
    return s


def _energy_error(runs: Mapping[str, Any]) -> float | None:
    """Largest |energy residual| / |external work| over the loading runs (the balance of the
    bookkeeping: work = stored + kinetic + friction + damping + released + residual)."""
    errs = []
    for r in runs.values():
        c = r.curve
        if "energy_residual" in c and len(c["energy_residual"]):
            w = float(np.max(np.abs(c["work_cell"])))
            if w > 0:
                errs.append(float(np.max(np.abs(c["energy_residual"]))) / w)
    return max(errs) if errs else None


def _particle_and_bond_arrays(scene: Scene, runs: Mapping[str, Any], directions: list[str]
                              ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    n, nb = len(scene.radius), len(scene.pairs)
    at = np.full(nb, np.nan)
    if runs:
        main = _principal_direction(runs, [d for d in directions if d in runs])
        at = np.asarray(runs[main].broken_at_strain, float)
    broken = ~np.isnan(at)
    per_particle = (np.bincount(scene.pairs[broken, 0], minlength=n)
                    + np.bincount(scene.pairs[broken, 1], minlength=n)).astype(np.int32)
    particles = {"position": scene.position, "radius": scene.radius, "phase": scene.particle_phase,
                 "broken_bonds": per_particle}
    bonds = {"pairs": scene.pairs, "phase": scene.bond_phase, "broken_at_strain": at}
    for direction in directions:
        if direction in runs and direction != "axial":
            bonds[f"broken_at_strain_{direction}"] = np.asarray(runs[direction].broken_at_strain, float)
    return particles, bonds
