"""The sequential-linear route (`solver.mode = "sequential_linear"`): the elastic-brittle part of each
direction by one linear solve per bond break (`engine.sequential_linear`), no time stepping, no
friction or contact. No checkpoint: a restarted run repeats its (deterministic) events."""

from __future__ import annotations

import time
from typing import Any

from engine.routes.base import (
    DIRECTION_AXIS,
    DIRECTION_COL,
    RouteContext,
    RouteOutcome,
    progress_report,
    static_moduli,
)

NAME = "sequential_linear"
NEEDS_COMPILE = False

#: events between two progress reports
PROGRESS_EVERY_EVENTS = 10


def run(ctx: RouteContext) -> RouteOutcome:
    """One `SequentialLinearRun` per direction, to failure or `solver.max_breaks`; the ETA is the
    share of max_breaks done."""
    import numpy as np

    from engine.sequential_linear import SequentialLinearRun

    sd, scene = ctx.sd, ctx.scene
    static = ctx.static if ctx.static is not None else static_moduli(sd, scene, ctx.sn, ctx.st)
    runs: dict[str, Any] = {}
    t_start = time.perf_counter()
    max_breaks = int(sd["solver"]["max_breaks"])
    for k, direction in enumerate(ctx.directions):
        r = SequentialLinearRun(scene.position, scene.radius, scene.box, scene.pairs, ctx.sn, ctx.st, ctx.sr,
                                scene.bond_phase, direction=DIRECTION_AXIS[direction], max_breaks=max_breaks,
                                max_strain=sd["loading"]["max_strain"])
        runs[direction] = r
        while not r.advance(max_events=PROGRESS_EVERY_EVENTS):
            if ctx.progress is not None:
                strain, stress = r.last_point
                frac = (k + r.steps / max_breaks) / len(ctx.directions)
                elapsed = time.perf_counter() - t_start
                ctx.progress(progress_report(direction, r.steps, strain, stress[DIRECTION_COL[direction]], r.steps,
                                             frac, elapsed))
    curves = {d: {key: np.asarray(v) for key, v in r.curve.items()} for d, r in runs.items()}
    extra = {"curves_route": "sequential_linear", "sequential_linear": {
        d: {"events": int(r.steps), "cg_iterations": int(r.iterations), "residual": float(r.residual),
            "end_reason": str(r.reason),
            "first_break_stress": float(curves[d]["stress"][1, DIRECTION_COL[d]]) if r.steps else None}
        for d, r in runs.items()}}
    return RouteOutcome(runs=runs, curves=curves, static=static, extra=extra)
