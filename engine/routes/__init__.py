"""The routes of `engine.run`: how a spec's loading is solved, one module each, one dispatch.

A route is a module with `NAME` (the summary's `route`), `NEEDS_COMPILE` (whether the explicit
kernels are warmed before it) and `run(ctx: RouteContext) -> RouteOutcome` (`engine.routes.base`).
`solver.mode` names a route, or is `"auto"` (the default): `choose` picks the cheapest route that
gives what the spec asks and says why (`route_reason`). A new route is a new module here and one
line in `ROUTES`.
"""

from __future__ import annotations

from engine.routes import explicit, implicit, sequential, static
from engine.routes.base import RouteContext, RouteOutcome, choose

#: solver.mode -> route module
ROUTES = {"full": explicit, "moduli": static, "sequential_linear": sequential, "implicit": implicit}

__all__ = ["ROUTES", "RouteContext", "RouteOutcome", "choose"]
