"""The implicit route (`solver.mode = "implicit"`): each quasi-static state solved by Newton's method
(`engine.implicit.ImplicitRun`), breaks event by event, friction and contact of broken bonds kept;
no time stepping, so a soft interface costs what a stiff one does. No checkpoint: a restarted run
repeats its (deterministic) states."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from engine.routes.base import (
    DIRECTION_AXIS,
    DIRECTION_COL,
    RouteContext,
    RouteOutcome,
    kernel_lateral,
    progress_report,
    static_moduli,
)

NAME = "implicit"
NEEDS_COMPILE = False

#: accepted states between two progress reports
PROGRESS_EVERY_STATES = 20


def make_run(ctx: RouteContext, direction: str) -> Any:
    """The `ImplicitRun` of one direction of the spec on the scene."""
    from engine.implicit import ImplicitRun

    sd, scene = ctx.sd, ctx.scene
    solver = sd["solver"]
    return ImplicitRun(scene.position, scene.radius, scene.box, scene.pairs, ctx.sn, ctx.st, ctx.sr,
                       scene.bond_phase, direction=DIRECTION_AXIS[direction], lateral=kernel_lateral(sd),
                       friction=float(sd["friction"]), max_strain=sd["loading"]["max_strain"],
                       strain_increment=float(solver["strain_increment"]),
                       breaks_per_solve=int(solver["breaks_per_solve"]),
                       tol=float(solver["equilibrium_tolerance"]), max_solves=solver["max_steps"],
                       arrest_strain_fraction=solver["arrest_strain_fraction"])


def run(ctx: RouteContext) -> RouteOutcome:
    """One `ImplicitRun` per direction, to its end; the static solve of the intact network gives the
    moduli (the route's own loading slope is the same network's, checked in the tests)."""
    sd = ctx.sd
    static = ctx.static
    if static is None and sd["solver"]["elastic_check"] == "static":
        t0 = time.perf_counter()
        static = static_moduli(sd, ctx.scene, ctx.sn, ctx.st)
        ctx.timings["static_check"] = time.perf_counter() - t0
    runs: dict[str, Any] = {}
    t_start = time.perf_counter()
    for k, direction in enumerate(ctx.directions):
        r = make_run(ctx, direction)
        runs[direction] = r
        while not r.advance(max_events=PROGRESS_EVERY_STATES):
            if ctx.progress is not None:
                strain, stress = r.last_point
                frac = (k + r.fraction_done()) / len(ctx.directions)
                elapsed = time.perf_counter() - t_start
                ctx.progress(progress_report(direction, r.steps, strain, stress[DIRECTION_COL[direction]],
                                             np.isfinite(r.broken_at_strain).sum(), frac, elapsed,
                                             equilibrium_residual=float(r.residual)))
    curves = {d: {key: np.asarray(v) for key, v in r.curve.items()} for d, r in runs.items()}
    extra = {"curves_route": "implicit", "implicit": {
        d: {"solves": int(r.steps), "cg_iterations": int(r.iterations), "factorizations": int(r.factorizations),
            "equilibrium_residual": float(r.residual), "end_reason": str(r.reason)}
        for d, r in runs.items()}}
    return RouteOutcome(runs=runs, curves=curves, static=static, extra=extra)
