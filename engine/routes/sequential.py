"""The sequential-linear route (`solver.mode = "sequential_linear"`): the elastic-brittle part of each
direction by one linear solve per bond break (`engine.sequential_linear`), no time stepping, no
friction or contact. No checkpoint: a restarted run repeats its (deterministic) events."""

from __future__ import annotations

import functools
import time
from typing import Any

import numpy as np

from engine.routes.base import (
    DIRECTION_AXIS,
    DIRECTION_COL,
    RouteContext,
    RouteOutcome,
    progress_report,
    static_moduli,
)
from engine.snapshots import StateCapture, affine_positions, deformed_box

NAME = "sequential_linear"
NEEDS_COMPILE = False

#: events between two progress reports
PROGRESS_EVERY_EVENTS = 10


def run(ctx: RouteContext) -> RouteOutcome:
    """One `SequentialLinearRun` per direction, to failure or `solver.max_breaks`; the ETA is the
    share of max_breaks done."""
    from engine.sequential_linear import SequentialLinearRun

    sd, scene = ctx.sd, ctx.scene
    static = ctx.static if ctx.static is not None else static_moduli(sd, scene, ctx.sn, ctx.st)
    runs: dict[str, Any] = {}
    t_start = time.perf_counter()
    max_breaks = int(sd["solver"]["max_breaks"])
    states: dict[str, Any] = {}
    for k, direction in enumerate(ctx.directions):
        r = SequentialLinearRun(scene.position, scene.radius, scene.box, scene.pairs, ctx.sn, ctx.st, ctx.sr,
                                scene.bond_phase, direction=DIRECTION_AXIS[direction], max_breaks=max_breaks,
                                max_strain=sd["loading"]["max_strain"])
        runs[direction] = r
        capture = StateCapture(DIRECTION_COL[direction], int(sd["solver"]["init_broken_bonds"]))
        events = 0
        while not _advance_observed(scene, r, capture):
            events += 1
            if ctx.progress is not None and events % PROGRESS_EVERY_EVENTS == 0:
                strain, stress = r.last_point
                frac = (k + r.steps / max_breaks) / len(ctx.directions)
                elapsed = time.perf_counter() - t_start
                ctx.progress(progress_report(direction, r.steps, strain, stress[DIRECTION_COL[direction]], r.steps,
                                             frac, elapsed))
        strain, stress = r.last_point
        capture.finish(strain, stress, ~r._intact, positions(scene, r, r._x, strain),
                       deformed_box(scene.box, _unit(r.axis) * strain), record=len(r.curve["step"]) - 1)
        states[direction] = capture.states
    curves = {d: {key: np.asarray(v) for key, v in r.curve.items()} for d, r in runs.items()}
    extra = {"curves_route": "sequential_linear", "sequential_linear": {
        d: {"events": int(r.steps), "cg_iterations": int(r.iterations), "residual": float(r.residual),
            "end_reason": str(r.reason),
            "first_break_stress": float(curves[d]["stress"][1, DIRECTION_COL[d]]) if r.steps else None}
        for d, r in runs.items()}}
    return RouteOutcome(runs=runs, curves=curves, static=static, extra=extra, states=states)


def _unit(axis: int) -> np.ndarray:
    e = np.zeros(6)
    e[axis] = 1.0
    return e


def positions(scene: Any, r: Any, x: np.ndarray, strain: float) -> np.ndarray:
    """(n, 3) [m] centres at imposed strain `strain` [-] of the network whose fluctuation per unit
    strain is `x` (the run's `_x`: 6 dofs per particle, w (3) in units of the mean radius `_r0`,
    θ (3)): x = (I + ε) X + ε w r0 (the other strains held at 0, as the route loads)."""
    w = np.asarray(x, float).reshape(-1, 6)[:, :3] * (float(r._r0) * strain)
    return affine_positions(scene.position, _unit(r.axis) * strain, w)


def _advance_observed(scene: Any, r: Any, capture: StateCapture) -> bool:
    """One break event (`advance(max_events=1)`), its new curve points shown to the capture; True
    once the run is finished.

    An event's point is the state just before its break: the network before the event's re-solve
    (the solve replaces `_x`, never changes it in place, so the reference taken before the call is
    that network) at the event's strain, the broken bonds counted with the event's own, as the curve
    counts them. A point that ends the run ('failure complete', 'max_strain') is the current network.
    The first event's point is shown twice, as the curve holds it: the intact state at the first
    break's strain, then the event. (`_x`, `_points`, `_intact`, `_r0` are the run's own state,
    read, never written: it has no public accessor for its displacements.)"""
    x_before, n_before, steps_before = r._x, len(r._points), r.steps
    if n_before == 1:  # the unloaded state, the curve's first point
        capture.observe(0.0, np.zeros(6), lambda: np.zeros(len(r.pairs), bool), lambda: scene.position,
                        lambda: scene.box)
    finished = r.advance(max_events=1)
    broken = ~r._intact
    for i, (strain, stress, *_) in enumerate(r._points[n_before:]):
        x = x_before if i == 0 and r.steps > steps_before else r._x
        pos = functools.partial(positions, scene, r, x, strain)
        cell = functools.partial(deformed_box, scene.box, _unit(r.axis) * strain)
        if i == 0 and steps_before == 0 and r.steps == 1:
            capture.observe(strain, stress, lambda: np.zeros(len(r.pairs), bool), pos, cell)
        capture.observe(strain, stress, lambda: broken, pos, cell)
    return finished
