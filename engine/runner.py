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

DIRECTION_AXIS = {"axial": "x", "transverse": "y"}
DIRECTION_COL = {"axial": 0, "transverse": 1}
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

    def write_hdf5(self, path: Any) -> Any:
        """Write the result file; `summary.timings.io` (in the file and here) is the write time."""
        self.summary.setdefault("timings", {})
        return write_result(path, spec=self.spec, summary=self.summary, curves=self.curves,
                            particles=self.particles, bonds=self.bonds, status="succeeded",
                            engine_version=ENGINE_VERSION, created=self.created or None, extra_groups=self.extra)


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


def _make_loading(scene: Scene, sn: np.ndarray, st: np.ndarray, sr: np.ndarray, spec: Mapping[str, Any],
                  direction: str) -> Any:
    from engine.loading import LoadingRun
    from engine.simulation import Simulation

    solver = spec["solver"]
    sim = Simulation(scene.position, scene.radius, scene.box, scene.pairs, sn, st, sr, scene.bond_phase,
                     scene.particle_phase, friction=float(spec["friction"]),
                     density=float(solver["particle_density"]), damping=float(solver["damping"]),
                     dt_safety=float(solver["time_step_factor"]))
    lateral = spec["loading"].get("lateral", "auto")
    if lateral == "auto":
        lateral = "free" if spec["geometry"]["type"] == "bulk" else "fixed"
    max_strain = spec["loading"].get("max_strain")
    return LoadingRun(sim, direction=DIRECTION_AXIS[direction], lateral=lateral,
                      max_strain=None if max_strain is None else float(max_strain),
                      ke_tolerance=float(solver["kinetic_energy_tolerance"]),
                      strain_step_max=float(solver.get("strain_step_max", 2e-6)),
                      arrest_strain_fraction=solver.get("arrest_strain_fraction", 1.0))


def _compile_time() -> float:
    """Wall time of the first call of every compiled kernel on a 2-particle bond.

    After the first run on a machine this is the time to load Numba's on-disk cache; it is kept
    out of `solve` so that solve times measure the physics only.
    """
    from engine.loading import LoadingRun
    from engine.simulation import Simulation

    t0 = time.perf_counter()
    r = 1e-6
    # both kernel variants: the thread-free copy (small scenes) and the threaded kernel (from
    # config.SERIAL_BELOW particles). Warming the first only left a cold compile of the threaded
    # one (~15 s) inside the solve time of the first large run on a machine.
    for serial_below in (config.SERIAL_BELOW, 0):
        sim = Simulation(np.array([[2 * r, 2 * r, 2 * r], [4 * r, 2 * r, 2 * r]]), np.array([r, r]),
                         np.array([6 * r, 4 * r, 4 * r]), np.array([[0, 1]]), np.array([1e11]), np.array([2e10]),
                         np.array([1e9]))
        sim.serial_below = serial_below
        LoadingRun(sim, direction="x", lateral="fixed", max_strain=1e-3).advance(max_steps=3)
    return time.perf_counter() - t0


def _flatten(prefix: str, state: Mapping[str, Any]) -> dict[str, Any]:
    return {f"{prefix}::{k}": v for k, v in state.items()}


def _unflatten(prefix: str, flat: Mapping[str, Any]) -> dict[str, Any]:
    head = f"{prefix}::"
    return {k[len(head):]: v for k, v in flat.items() if k.startswith(head)}


def _scalar(v: Any) -> Any:
    return v.item() if isinstance(v, np.ndarray) and v.ndim == 0 else v


def run(spec: Any, progress: Callable[[dict], None] | None = None, checkpoint: Any = None) -> RunResult:
    """Run one spec (dict or `engine.spec.Spec`) and return its `RunResult`. See module docstring.

    The checkpoint state is a flat dict (str -> array, scalar or str): `runner.*` entries and, per
    direction, the `LoadingRun` state under `<direction>::<key>`. It is saved every
    `checkpoint.interval_s` seconds, and at the next chunk boundary (~1 s) while the optional
    `checkpoint.save_now` is true (a stopping worker asks for it; `save` clears it).
    """
    from engine.loading import LoadingRun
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
    elastic_only = sd["solver"].get("mode") == "moduli"
    sequential = sd["solver"].get("mode") == "sequential_linear"
    saved = checkpoint.load() if checkpoint is not None else None
    resumed = saved is not None
    interval = float(getattr(checkpoint, "interval_s", 30.0)) if checkpoint is not None else np.inf
    # wall time of one compiled chunk between progress reports and checkpoint chances; chunking
    # never changes the trajectory (LoadingRun is step-exact across chunk boundaries)
    chunk_s = min(1.0, max(interval, 0.02))

    timings["compile"] = 0.0 if elastic_only or sequential else _compile_time()
    t_solve = time.perf_counter()
    runs: dict[str, Any] = {}
    static = None
    # solver.elastic_check = 'static': a full run also solves the intact network statically, so its summary
    # reports the explicit moduli's equilibrium error (`elastic_route_error`)
    static_check = sd["solver"].get("elastic_check", "static") == "static" and not (elastic_only or sequential)
    static_check_failed = None
    if elastic_only or sequential:
        static = _static_moduli(sd, scene, sn, st)
    elif static_check:
        t_static = time.perf_counter()
        try:
            static = _static_moduli(sd, scene, sn, st)
        except Exception as exc:  # noqa: BLE001 (a failed check must not fail the explicit run it checks)
            static_check_failed = f"{type(exc).__name__}: {exc}"
        timings["static_check"] = time.perf_counter() - t_static
    if elastic_only or sequential:
        if sequential:  # no checkpoint: a restarted run repeats its (deterministic) events
            runs = _sequential_linear_runs(scene, sn, st, sr, sd, directions, progress)
    else:
        t_start = t_save = time.perf_counter()
        done = [str(d) for d in str(_scalar(saved.get("runner.done", ""))).split(",") if d] if saved else []
        current = str(_scalar(saved.get("runner.current", ""))) if saved else ""
        max_steps = sd["solver"].get("max_steps")
        for k, direction in enumerate(directions):
            if direction in done:
                runs[direction] = LoadingRun.from_state(_unflatten(direction, saved))
                continue
            if saved is not None and current == direction:
                lr = LoadingRun.from_state(_unflatten(direction, saved))
            else:
                lr = _make_loading(scene, sn, st, sr, sd, direction)
            runs[direction] = lr
            finished = lr.finished
            while not finished:
                budget = None if max_steps is None else int(max_steps) - lr.steps
                finished = lr.advance(max_steps=budget, max_wall_s=chunk_s) or (budget is not None and budget <= 0)
                now = time.perf_counter()
                frac = (k + min(max(float(lr.fraction_done()), 0.0), 1.0)) / len(directions)
                if progress is not None:
                    elapsed = now - t_start
                    progress({"direction": direction, "step": int(lr.steps),
                              "strain": float(lr.sim.eps[lr.axis]),
                              "stress": float(lr.sim.stress_voigt()[lr.axis]),
                              "broken_bonds": int(lr.sim.broken_count), "fraction": frac,
                              "eta_s": elapsed * (1 - frac) / frac if frac > 1e-6 else None})
                # `save_now`: the caller asks for a save at this chunk boundary (its worker is stopping)
                if checkpoint is not None and not finished and (
                        now - t_save >= interval or getattr(checkpoint, "save_now", False)):
                    state: dict[str, Any] = {"runner.done": ",".join(done), "runner.current": direction}
                    for d in done:
                        state.update(_flatten(d, runs[d].get_state()))
                    state.update(_flatten(direction, lr.get_state()))
                    checkpoint.save(state)
                    t_save = time.perf_counter()
            if max_steps is not None:
                lr.record_last()  # solver.max_steps may stop a run between two records
            done.append(direction)
    timings["solve"] = time.perf_counter() - t_solve
    curves = {d: {k: np.asarray(v) for k, v in lr.curve.items()} for d, lr in runs.items()}

    summary = _summarize(sd, scene, params, curves, runs, static, timings, wall0, resumed)
    if static_check_failed is not None:  # the explicit results stand; the check's failure is reported
        summary["elastic_route_error"] = None
        summary["elastic_check_failed"] = static_check_failed
    if elastic_only:  # after the summary: the line is no loading run (no Σ_max, no fracture)
        curves = static_curves(static["C"], directions, sd["loading"].get("max_strain"))
        summary["curves_route"] = "static"
    if sequential:  # one curve point per bond-break event; the CG cost and error of each direction
        summary["curves_route"] = "sequential_linear"
        summary["sequential_linear"] = {
            d: {"events": int(r.steps), "cg_iterations": int(r.iterations), "residual": float(r.residual),
                "end_reason": str(r.reason),
                "first_break_stress": float(curves[d]["stress"][1, DIRECTION_COL[d]]) if r.steps else None}
            for d, r in runs.items()}
    particles, bonds = _particle_and_bond_arrays(scene, runs, directions)
    return RunResult(spec=sd, summary=summary, curves=curves, particles=particles, bonds=bonds, created=created)


def _sequential_linear_runs(scene: Scene, sn: np.ndarray, st: np.ndarray, sr: np.ndarray, sd: Mapping[str, Any],
                            directions: list[str], progress: Callable[[dict], None] | None) -> dict[str, Any]:
    """`solver.mode = "sequential_linear"`: one `SequentialLinearRun` per direction, to failure or
    `solver.max_breaks`; progress is reported every 10 events (ETA from the share of max_breaks)."""
    from engine.sequential_linear import SequentialLinearRun

    runs: dict[str, Any] = {}
    t_start = time.perf_counter()
    max_breaks = int(sd["solver"].get("max_breaks", 1000))
    for k, direction in enumerate(directions):
        run = SequentialLinearRun(scene.position, scene.radius, scene.box, scene.pairs, sn, st, sr, scene.bond_phase,
                                  direction=DIRECTION_AXIS[direction], max_breaks=max_breaks,
                                  max_strain=sd["loading"].get("max_strain"))
        runs[direction] = run
        while not run.advance(max_events=10):
            if progress is not None:
                strain, stress = run.last_point
                frac = (k + run.steps / max_breaks) / len(directions)
                elapsed = time.perf_counter() - t_start
                progress({"direction": direction, "step": int(run.steps), "strain": float(strain),
                          "stress": float(stress[DIRECTION_COL[direction]]), "broken_bonds": int(run.steps),
                          "fraction": frac, "eta_s": elapsed * (1 - frac) / frac if frac > 1e-6 else None})
    return runs


#: Strain of the static route's elastic line when the spec sets no max_strain (0.1 %: elastic for
#: the tablets and interfaces of the paper, whose strengths are 0.1-1 % of their moduli or more)
STATIC_CURVE_STRAIN = 1e-3


def static_curves(C: np.ndarray, directions: list[str], max_strain: float | None) -> dict[str, dict[str, np.ndarray]]:
    """`/curves/<direction>` of a moduli-only run: the exact linear response of the intact network
    (two points, strain 0 and max_strain or STATIC_CURVE_STRAIN; stress = C[:, col] ε, the same
    lateral constraint as the loading runs: the other normal strains held at 0), so that every
    loaded direction has its curve group (DESIGN) and the plots show the elastic line."""
    eps = float(max_strain) if max_strain else STATIC_CURVE_STRAIN
    out = {}
    for d in directions:
        col = DIRECTION_COL[d]
        stress = np.zeros((2, 6))
        stress[1] = np.asarray(C, float)[:, col] * eps
        z = np.zeros(2)
        zi = np.zeros(2, np.int64)
        out[d] = {"step": zi.copy(), "strain": np.array([0.0, eps]), "stress": stress,
                  "lateral_strain": np.zeros((2, 2)), "broken_interface": zi.copy(), "broken_tablet": zi.copy(),
                  "broken_mixed": zi.copy(), "kinetic_energy": z.copy(), "ke_normalized": z.copy()}
    return out


def _principal_direction(runs: Mapping[str, Any], directions: list[str]) -> str:
    return "axial" if "axial" in directions else directions[0]


def _static_moduli(sd: Mapping[str, Any], scene: Scene, sn: np.ndarray, st: np.ndarray) -> dict[str, Any]:
    """E_x, E_y [Pa] (Eqs 22-23) of the intact bond network by one static solve (bulk: also E, ν)."""
    from engine.static_solve import BondNetwork, rve_moduli, youngs_modulus_and_poisson

    # the axial and transverse unit strains (columns xx, yy) are all Eqs 22-23 need (bulk: zz too,
    # for E and ν with free lateral faces); the sparse direct solve is ~3x faster than
    # block-Jacobi CG on the long, soft-interface RVE cells, AMG-CG faster from 25,000 particles
    # (static_solve.AMG_ABOVE)
    is_bulk = sd["geometry"]["type"] == "bulk"
    net = BondNetwork(scene.position, scene.radius, scene.box, scene.pairs, sn, st,
                      columns=(0, 1, 2) if is_bulk else (0, 1), solver="auto")
    ex_s, ey_s = rve_moduli(net.C)
    static = {"E_x": ex_s, "E_y": ey_s, "residual": net.residual, "solver": net.solver, "C": net.C}
    if is_bulk:
        static["E"], static["nu"] = youngs_modulus_and_poisson(net.C)
    return static


def _span_share(scene: Scene, run: Any) -> list[float]:
    from engine.metrics import tablet_span_share

    intact = np.isnan(np.asarray(run.broken_at_strain, float)) & (scene.bond_phase == 0)
    return tablet_span_share(scene.tablet_row, scene.gap_offset, scene.pairs, intact, scene.face_depth)


def _summarize(sd: Mapping[str, Any], scene: Scene, params: Mapping[str, Any], curves: Mapping[str, Any],
               runs: Mapping[str, Any], static: Any, timings: dict[str, float], wall0: float,
               resumed: bool) -> dict[str, Any]:
    from engine.analytic import analytic_for_spec
    from engine.metrics import TABLET_CUT_SHARE, elastic_slopes, failure_regime, fracture_metrics, plane_strain_moduli

    is_bulk = sd["geometry"]["type"] == "bulk"
    n_init = int(sd["solver"].get("init_broken_bonds", 50))
    s: dict[str, Any] = {
        "E_x": None, "E_y": None, "sigma_init": None, "sigma_max": None, "strain_at_max": None,
        "dissipated_energy": None, "residual_stress": None, "regime": None,
        "broken_bonds": {"interface": 0, "tablet": 0, "mixed": 0},
    }
    slopes: dict[str, np.ndarray] = {}
    for direction, c in curves.items():
        broken = c["broken_interface"] + c["broken_tablet"] + c.get("broken_mixed", 0 * c["broken_tablet"])
        slope = elastic_slopes(c["strain"], c["stress"], broken, DIRECTION_COL[direction])
        if slope is not None:
            slopes[direction] = slope
    if "axial" in slopes and "transverse" in slopes:
        s["E_x"], s["E_y"] = plane_strain_moduli(slopes["axial"], slopes["transverse"])
    if static is not None:
        s["E_x_static"], s["E_y_static"] = float(static["E_x"]), float(static["E_y"])
        # the static route's error: worst relative residual of its linear solves, and which solver
        s["static_residual"], s["static_solver"] = float(static["residual"]), str(static["solver"])
        if sd["solver"].get("mode") != "full":  # moduli / sequential_linear: the static answer
            if s["E_x"] is None:
                s["E_x"], s["E_y"] = s["E_x_static"], s["E_y_static"]
            if "E" in static:
                s["E"], s["nu"] = float(static["E"]), float(static["nu"])
        else:  # full run, solver.elastic_check 'static': the explicit slopes' error against the static solve
            s["elastic_route_error"] = {
                k: (float(s[k]) / s[f"{k}_static"] - 1.0 if s[k] is not None and s[f"{k}_static"] else None)
                for k in ("E_x", "E_y")}
    if is_bulk:  # E and ν from the axial test (null without one)
        s.setdefault("E", None)
        s.setdefault("nu", None)
    if is_bulk and "axial" in slopes:
        c = curves["axial"]
        s["E"] = float(slopes["axial"][0])
        if "lateral_strain" in c and len(c["strain"]) > 1:
            e = np.asarray(c["strain"], float)
            lat = np.asarray(c["lateral_strain"], float).mean(axis=1)
            use = e != 0
            s["nu"] = float(-(e[use] @ lat[use]) / (e[use] @ e[use])) if use.any() else None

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
        }
    main = _principal_direction(runs, list(curves)) if curves else None
    if main is not None:
        d = per_direction[main]
        for key in ("sigma_init", "sigma_max", "strain_at_max", "dissipated_energy", "residual_stress"):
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
        "route": {"full": "explicit", "moduli": "static", "sequential_linear": "sequential_linear"}[
            sd["solver"].get("mode", "full")],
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
