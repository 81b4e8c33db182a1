"""The explicit route (`solver.mode = "full"`): the paper's quasi-static loading by time stepping
(Sec. 2.3, `engine.loading.LoadingRun`), with friction and contact after breakage. Each direction
runs in compiled chunks of about a second; between chunks it reports progress and checkpoints, and
a run that finds a checkpoint resumes bit-identically (chunking never changes the trajectory)."""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from engine.routes.base import (
    DIRECTION_AXIS,
    DIRECTION_COL,
    RouteContext,
    RouteOutcome,
    flatten,
    kernel_lateral,
    peak_tolerance_of,
    predictor_of,
    progress_report,
    scalar,
    static_moduli,
    unflatten,
)
from engine.snapshots import StateCapture

NAME = "explicit"
NEEDS_COMPILE = True


def make_loading(scene: Any, sn: np.ndarray, st: np.ndarray, sr: np.ndarray, sd: Mapping[str, Any],
                 direction: str, static: Mapping[str, Any] | None = None) -> Any:
    """The `LoadingRun` of one direction of the spec on the scene (a fresh Simulation); with
    the static predictor (`predictor_of`) the static solve `static` (`static_moduli`; solved here if
    None) gives its quasi-static predictor."""
    from engine.bond_law import ContactLaw
    from engine.loading import LoadingRun
    from engine.simulation import Simulation

    solver = sd["solver"]
    sim = Simulation(scene.position, scene.radius, scene.box, scene.pairs, sn, st, sr, scene.bond_phase,
                     scene.particle_phase, friction=float(sd["friction"]),
                     density=float(solver["particle_density"]), damping=float(solver["damping"]),
                     dt_safety=float(solver["time_step_factor"]), contact_law=ContactLaw.from_spec(sd))
    if predictor_of(sd) == "static":
        from engine.predictor import predictor_field

        if static is None:
            static = static_moduli(sd, scene, sn, st)
        sim.set_predictor(predictor_field(static["network"], sim.n))
    max_strain = sd["loading"]["max_strain"]
    return LoadingRun(sim, direction=DIRECTION_AXIS[direction], lateral=kernel_lateral(sd),
                      max_strain=None if max_strain is None else float(max_strain),
                      ke_tolerance=float(solver["kinetic_energy_tolerance"]),
                      strain_step_max=float(solver["strain_step_max"]),
                      arrest_strain_fraction=solver["arrest_strain_fraction"],
                      peak_ke_tolerance=peak_tolerance_of(sd),
                      tail_stress_fraction=float(solver["tail_stress_fraction"]),
                      init_broken_bonds=int(solver["init_broken_bonds"]))


def _static_check(ctx: RouteContext) -> tuple[dict[str, Any] | None, dict[str, Any]]:
    """solver.elastic_check = 'static': the intact network solved once, so that the summary gives the
    quasi-static moduli beside the explicit slopes. A failed check never fails the run it checks."""
    if ctx.sd["solver"]["elastic_check"] != "static":
        return None, {}
    if ctx.static is not None:
        return ctx.static, {}
    t0 = time.perf_counter()
    try:
        static = static_moduli(ctx.sd, ctx.scene, ctx.sn, ctx.st)
        extra: dict[str, Any] = {}
    except Exception as exc:  # noqa: BLE001 (the explicit results stand; the check's failure is reported)
        static, extra = None, {"elastic_check_failed": f"{type(exc).__name__}: {exc}", "elastic_route_error": None}
    ctx.timings["static_check"] = time.perf_counter() - t0
    return static, extra


def run(ctx: RouteContext) -> RouteOutcome:
    """Load each direction of `ctx` to its end. The checkpoint state is a flat dict (str -> array,
    scalar or str): `runner.*` entries and, per direction, the `LoadingRun` state under
    `<direction>::<key>`, and its state capture (`engine.snapshots`) under `<direction>.capture::<key>`.
    It is saved every `checkpoint.interval_s` seconds, and at the next chunk
    boundary (~1 s) while the optional `checkpoint.save_now` is true (a stopping worker asks for it;
    `save` clears it)."""
    from engine.loading import LoadingRun

    static, extra = _static_check(ctx)
    sd, checkpoint, progress = ctx.sd, ctx.checkpoint, ctx.progress
    predictor_static = ctx.static if static is None else static
    if predictor_of(sd) == "static" and predictor_static is None:
        t0 = time.perf_counter()
        predictor_static = static_moduli(sd, ctx.scene, ctx.sn, ctx.st)  # the predictor's solve
        ctx.timings["static_check"] = ctx.timings.get("static_check", 0.0) + time.perf_counter() - t0
    saved = checkpoint.load() if checkpoint is not None else None
    interval = float(getattr(checkpoint, "interval_s", 30.0)) if checkpoint is not None else np.inf
    # wall time of one compiled chunk between progress reports and checkpoint chances
    chunk_s = min(1.0, max(interval, 0.02))
    runs: dict[str, Any] = {}
    captures: dict[str, StateCapture] = {}
    t_start = t_save = time.perf_counter()
    done = [str(d) for d in str(scalar(saved.get("runner.done", ""))).split(",") if d] if saved else []
    current = str(scalar(saved.get("runner.current", ""))) if saved else ""
    max_steps = sd["solver"]["max_steps"]
    for k, direction in enumerate(ctx.directions):
        if direction in done:
            runs[direction] = LoadingRun.from_state(unflatten(direction, saved))
            captures[direction] = _capture(ctx, direction, saved)
            continue
        if saved is not None and current == direction:
            lr = LoadingRun.from_state(unflatten(direction, saved))
        else:
            lr = make_loading(ctx.scene, ctx.sn, ctx.st, ctx.sr, sd, direction, predictor_static)
        runs[direction] = lr
        capture = captures[direction] = _capture(ctx, direction, saved)
        finished = lr.finished
        while not finished:
            budget = None if max_steps is None else int(max_steps) - lr.steps
            finished = _advance_observed(lr, capture, budget, chunk_s) or (budget is not None and budget <= 0)
            now = time.perf_counter()
            frac = (k + min(max(float(lr.fraction_done()), 0.0), 1.0)) / len(ctx.directions)
            if progress is not None:
                elapsed = now - t_start
                progress(progress_report(direction, lr.steps, lr.sim.eps[lr.axis], lr.sim.stress_voigt()[lr.axis],
                                         lr.sim.broken_count, frac, elapsed))
            if checkpoint is not None and not finished and (
                    now - t_save >= interval or getattr(checkpoint, "save_now", False)):
                state: dict[str, Any] = {"runner.done": ",".join(done), "runner.current": direction}
                for d in done:
                    state.update(flatten(d, runs[d].get_state()))
                    state.update(flatten(f"{d}.capture", captures[d].get_state()))
                state.update(flatten(direction, lr.get_state()))
                state.update(flatten(f"{direction}.capture", capture.get_state()))
                checkpoint.save(state)
                t_save = time.perf_counter()
        if max_steps is not None:
            n_before = len(lr.curve["step"])
            lr.record_last()  # solver.max_steps may stop a run between two records
            if len(lr.curve["step"]) > n_before:
                _observe(lr, capture)
        done.append(direction)
    curves = {d: {key: np.asarray(v) for key, v in lr.curve.items()} for d, lr in runs.items()}
    states = {}
    for d, lr in runs.items():
        if "final" not in captures[d].states:
            sim = lr.sim
            captures[d].finish(float(sim.eps[lr.axis]), sim.stress_voigt(), _broken(lr),
                               sim.particles.position, sim.box, record=len(curves[d]["strain"]) - 1)
        states[d] = captures[d].states
    return RouteOutcome(runs=runs, curves=curves, static=static, extra=extra, resumed=saved is not None,
                        states=states)


def _broken(lr: Any) -> np.ndarray:
    return ~np.isnan(lr.sim.bonds.broken_at_strain)


def _capture(ctx: RouteContext, direction: str, saved: Mapping[str, Any] | None) -> StateCapture:
    """The direction's state capture, resumed from the checkpoint where it holds one."""
    flat = unflatten(f"{direction}.capture", saved) if saved else {}
    if flat:
        return StateCapture.from_state(flat)
    return StateCapture(DIRECTION_COL[direction], int(ctx.sd["solver"]["init_broken_bonds"]))


def _observe(lr: Any, capture: StateCapture) -> None:
    """Show the capture the state `lr` has just recorded (the curve's last point: the same state)."""
    sim = lr.sim
    capture.observe(float(sim.eps[lr.axis]), sim.stress_voigt(), lambda: _broken(lr),
                    lambda: sim.particles.position, lambda: sim.box)


def _advance_observed(lr: Any, capture: StateCapture, budget: int | None, chunk_s: float) -> bool:
    """`lr.advance(max_steps=budget, max_wall_s=chunk_s)` one curve record at a time, so that the
    capture sees every recorded state (the same chunks of steps: the trajectory is unchanged)."""
    t0 = time.perf_counter()
    done = 0
    while not lr.finished:
        n = lr.record_every - lr.steps % lr.record_every
        if budget is not None:
            n = min(n, budget - done)
            if n <= 0:
                break
        if time.perf_counter() - t0 > chunk_s:
            break
        steps0 = lr.steps
        lr.advance(max_steps=n)
        done += lr.steps - steps0
        if lr.steps % lr.record_every == 0 or lr.finished:  # `advance` recorded this state
            _observe(lr, capture)
    return lr.finished
