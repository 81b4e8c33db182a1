"""The implicit route (`solver.mode = "implicit"`): each quasi-static state solved by Newton's method
(`engine.implicit.ImplicitRun`), breaks event by event, friction and contact of broken bonds kept;
no time stepping, so a soft interface costs what a stiff one does. Checkpointed between accepted
states (`run`)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from engine.routes.base import (
    DIRECTION_AXIS,
    DIRECTION_COL,
    RouteContext,
    RouteOutcome,
    flatten,
    kernel_lateral,
    progress_report,
    scalar,
    static_moduli,
    unflatten,
)
from engine.snapshots import StateCapture, affine_positions, deformed_box

NAME = "implicit"
NEEDS_COMPILE = False

#: accepted states between two progress reports
PROGRESS_EVERY_STATES = 20


def make_run(ctx: RouteContext, direction: str) -> Any:
    """The `ImplicitRun` of one direction of the spec on the scene."""
    from engine.bond_law import ContactLaw
    from engine.implicit import ImplicitRun

    sd, scene = ctx.sd, ctx.scene
    solver = sd["solver"]
    return ImplicitRun(scene.position, scene.radius, scene.box, scene.pairs, ctx.sn, ctx.st, ctx.sr,
                       scene.bond_phase, direction=DIRECTION_AXIS[direction], lateral=kernel_lateral(sd, "implicit"),
                       friction=float(sd["friction"]), max_strain=sd["loading"]["max_strain"],
                       strain_increment=float(solver["strain_increment"]),
                       breaks_per_solve=int(solver["breaks_per_solve"]),
                       tol=float(solver["equilibrium_tolerance"]), max_solves=solver["max_steps"],
                       arrest_strain_fraction=solver["arrest_strain_fraction"],
                       contact_law=ContactLaw.from_spec(sd))


def run(ctx: RouteContext) -> RouteOutcome:
    """One `ImplicitRun` per direction, to its end; the static solve of the intact network gives the
    moduli (the route's own loading slope is the same network's, checked in the tests).

    Checkpoints as the explicit route's (a flat dict: `runner.done`, `runner.current`, per direction
    the run's state under `<direction>::` and its state capture under `<direction>.capture::`),
    saved between accepted states every `checkpoint.interval_s` seconds or when `checkpoint.save_now`
    is set. A resumed run re-assembles and refactors the tangent: its states equal the uninterrupted
    run's to the equilibrium tolerance, not to the last digit."""
    sd = ctx.sd
    static = ctx.static
    if static is None and sd["solver"]["elastic_check"] == "static":
        t0 = time.perf_counter()
        static = static_moduli(sd, ctx.scene, ctx.sn, ctx.st)
        ctx.timings["static_check"] = time.perf_counter() - t0
    checkpoint = ctx.checkpoint
    saved = checkpoint.load() if checkpoint is not None else None
    interval = float(getattr(checkpoint, "interval_s", 30.0)) if checkpoint is not None else np.inf
    done = [d for d in str(scalar(saved.get("runner.done", ""))).split(",") if d] if saved else []
    current = str(scalar(saved.get("runner.current", ""))) if saved else ""
    runs: dict[str, Any] = {}
    captures: dict[str, StateCapture] = {}
    states: dict[str, Any] = {}
    t_start = t_save = time.perf_counter()
    n_init = int(sd["solver"]["init_broken_bonds"])
    for k, direction in enumerate(ctx.directions):
        r = make_run(ctx, direction)
        runs[direction] = r
        if saved is not None and (direction in done or direction == current):
            r.set_state(unflatten(direction, saved))
            capture = StateCapture.from_state(unflatten(f"{direction}.capture", saved))
        else:
            capture = StateCapture(DIRECTION_COL[direction], n_init)
            _observe(ctx, r, capture)  # the unloaded state, the curve's first point
        captures[direction] = capture
        events = 0
        while not r.finished and not _advance_observed(ctx, r, capture):
            events += 1
            now = time.perf_counter()
            if ctx.progress is not None and events % PROGRESS_EVERY_STATES == 0:
                strain, stress = r.last_point
                frac = (k + r.fraction_done()) / len(ctx.directions)
                ctx.progress(progress_report(direction, r.steps, strain, stress[DIRECTION_COL[direction]],
                                             np.isfinite(r.broken_at_strain).sum(), frac, now - t_start,
                                             equilibrium_residual=float(r.residual)))
            if checkpoint is not None and (now - t_save >= interval or getattr(checkpoint, "save_now", False)):
                state: dict[str, Any] = {"runner.done": ",".join(done), "runner.current": direction}
                for d in [*done, direction]:
                    state.update(flatten(d, runs[d].get_state()))
                    state.update(flatten(f"{d}.capture", captures[d].get_state()))
                checkpoint.save(state)
                t_save = time.perf_counter()
        # the last recorded state: a break after the peak that found no equilibrium is in
        # `broken_at_strain` but not in the curve, and the state is the last equilibrium's
        if "final" not in capture.states:
            strain, stress = r.last_point
            broken = capture.last_broken if capture.last_broken is not None else np.isfinite(r.broken_at_strain)
            capture.finish(strain, stress, broken, positions(ctx, r), box(ctx, r))
        states[direction] = capture.states
        if direction not in done:
            done.append(direction)
    curves = {d: {key: np.asarray(v) for key, v in r.curve.items()} for d, r in runs.items()}
    extra = {"curves_route": "implicit", "implicit": {
        d: {"solves": int(r.steps), "cg_iterations": int(r.iterations), "factorizations": int(r.factorizations),
            "relaxation_iterations": int(r.relax_iterations),
            "equilibrium_residual": float(r.residual), "end_reason": str(r.reason)}
        for d, r in runs.items()}}
    return RouteOutcome(runs=runs, curves=curves, static=static, extra=extra, states=states,
                        resumed=saved is not None)


def positions(ctx: RouteContext, r: Any) -> np.ndarray:
    """(n, 3) [m] particle centres of the run's current state: x = (I + ε) X + w r0, from the
    `ImplicitRun`'s state: `_e` the macroscopic Voigt strain (6,) [-], `_q` the fluctuations, 6 dofs
    per particle [w (3) in units of the mean radius r0 = `_r0`, θ (3)]. (The run has no public
    accessor for its displaced positions; these are its own state variables, read, never written.)"""
    w = np.asarray(r._q, float).reshape(-1, 6)[:, :3] * float(r._r0)
    return affine_positions(ctx.scene.position, np.asarray(r._e, float), w)


def box(ctx: RouteContext, r: Any) -> np.ndarray:
    """(3,) [m] the cell of the run's current macroscopic strain."""
    return deformed_box(ctx.scene.box, np.asarray(r._e, float))


def _observe(ctx: RouteContext, r: Any, capture: StateCapture) -> None:
    strain, stress = r.last_point
    capture.observe(strain, stress, lambda: np.isfinite(r.broken_at_strain), lambda: positions(ctx, r),
                    lambda: box(ctx, r))


def _advance_observed(ctx: RouteContext, r: Any, capture: StateCapture) -> bool:
    """One accepted state (`advance(max_events=1)` records one curve point, or none once the run
    ends), shown to the capture; True once the run is finished. A new point is a new stress array
    in `last_point`."""
    before = r.last_point[1]
    finished = r.advance(max_events=1)
    if r.last_point[1] is not before:
        _observe(ctx, r, capture)
    return finished
