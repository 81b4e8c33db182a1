"""The static route (`solver.mode = "moduli"`, or `auto` below the first break): one linear solve of
the intact bond network (`engine.static_solve`), no time stepping. Its curves are the exact linear
response of the network (two points), with the lateral boundary of the spec."""

from __future__ import annotations

from typing import Any

import numpy as np

from engine.routes.base import (
    DIRECTION_AXIS,
    DIRECTION_COL,
    STATIC_LATERAL,
    RouteContext,
    RouteOutcome,
    kernel_lateral,
    static_moduli,
)
from engine.snapshots import StateCapture, affine_positions, deformed_box

NAME = "static"
NEEDS_COMPILE = False

#: Strain of the static route's elastic line when the spec sets no max_strain (0.1 %: elastic for
#: the tablets and interfaces of the paper, whose strengths are 0.1-1 % of their moduli or more)
STATIC_CURVE_STRAIN = 1e-3


class StaticRun:
    """A direction solved statically: no steps, no break (the run-object interface of a route)."""

    def __init__(self, n_bonds: int, curve: dict[str, np.ndarray]) -> None:
        self.curve = curve
        self.steps = 0
        self.reason = "static solve"
        self.broken_at_strain = np.full(n_bonds, np.nan)


def static_curves(C: np.ndarray, directions: list[str], max_strain: float | None,
                  lateral: str = "fixed") -> dict[str, dict[str, np.ndarray]]:
    """`/curves/<direction>` of a static run: strain 0 and max_strain (or STATIC_CURVE_STRAIN), the
    stress Σ = C e [Pa] of `engine.static_solve.loading_response` under the kernel lateral mode
    (`fixed`: the other normal strains held at 0), and the lateral strains it implies."""
    from engine.static_solve import loading_response

    eps = float(max_strain) if max_strain else STATIC_CURVE_STRAIN
    out = {}
    for d in directions:
        a = DIRECTION_COL[d]
        e, s = loading_response(np.nan_to_num(np.asarray(C, float)), DIRECTION_AXIS[d], STATIC_LATERAL[lateral])
        stress = np.zeros((2, 6))
        stress[1] = s * eps
        lat = np.zeros((2, 2))
        lat[1] = [e[b] * eps for b in range(3) if b != a]
        z = np.zeros(2)
        zi = np.zeros(2, np.int64)
        out[d] = {"step": zi.copy(), "strain": np.array([0.0, eps]), "stress": stress,
                  "lateral_strain": lat, "broken_interface": zi.copy(), "broken_tablet": zi.copy(),
                  "broken_mixed": zi.copy(), "kinetic_energy": z.copy(), "ke_normalized": z.copy()}
    return out


def run(ctx: RouteContext) -> RouteOutcome:
    """Solve the intact network once (or reuse `ctx.static`) and draw each direction's line."""
    static = ctx.static if ctx.static is not None else static_moduli(ctx.sd, ctx.scene, ctx.sn, ctx.st)
    curves = static_curves(static["C"], ctx.directions, ctx.sd["loading"]["max_strain"], kernel_lateral(ctx.sd))
    runs: dict[str, Any] = {d: StaticRun(len(ctx.scene.pairs), curves[d]) for d in ctx.directions}
    states = {d: static_states(ctx, static, d, curves[d]) for d in ctx.directions}
    return RouteOutcome(runs=runs, curves=curves, static=static, extra={"curves_route": "static"}, states=states)


def static_states(ctx: RouteContext, static: dict[str, Any], direction: str,
                  curve: dict[str, np.ndarray]) -> dict[str, dict[str, Any]]:
    """The peak and final states of a static line (both its end: no bond breaks, no init state):
    x = (I + ε) X + w, the strain e of the curve's end and the network's fluctuations w = X_f e
    (`BondNetwork._X`, per unit Voigt strain over its free dofs, lengths in units of its mean radius
    `_r0`: its own solution, read, never written) [m]."""
    from engine.static_solve import loading_response

    scene = ctx.scene
    n = len(scene.radius)
    eps = float(curve["strain"][-1])
    e, _ = loading_response(np.nan_to_num(np.asarray(static["C"], float)), DIRECTION_AXIS[direction],
                            STATIC_LATERAL[kernel_lateral(ctx.sd)])
    e = e * eps
    net = static["network"]
    q = np.zeros(6 + 6 * n)
    q[net._free] = net._X @ e
    w = q[6:].reshape(n, 6)[:, :3] * float(net._r0)
    capture = StateCapture(DIRECTION_COL[direction], int(ctx.sd["solver"]["init_broken_bonds"]))
    capture.observe(0.0, curve["stress"][0], lambda: np.zeros(len(scene.pairs), bool), lambda: scene.position,
                    lambda: scene.box)
    x, cell = affine_positions(scene.position, e, w), deformed_box(scene.box, e)
    capture.observe(eps, curve["stress"][-1], lambda: np.zeros(len(scene.pairs), bool), lambda: x, lambda: cell)
    capture.finish(eps, curve["stress"][-1], np.zeros(len(scene.pairs), bool), x, cell)
    return capture.states
