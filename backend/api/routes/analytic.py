"""The analytic model values (engine.analytic) for a spec: no simulation, answered at once."""

from __future__ import annotations

import copy
import json
import math
from typing import Annotated, Any

from fastapi import APIRouter, Body, Query

from backend.api.deps import CurrentUser
from backend.api.responses import errors
from backend.errors import input_error
from backend.services import validate_job_body
from backend.summary_schema import AnalyticValues
from engine.analytic import analytic_for_spec
from engine.spec import SpecError

router = APIRouter(prefix="/analytic", tags=["analytic"])


def _clean(values: dict[str, Any]) -> dict[str, Any]:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in values.items()}


def analytic_values(body: Any) -> dict[str, Any]:
    spec = validate_job_body(body)
    return _clean(analytic_for_spec(spec))


def analytic_values_for_point(base: dict[str, Any], params: dict[str, Any]) -> dict[str, Any] | None:
    """Model values for one sweep point of a study (None if that point is not a valid spec)."""
    data = copy.deepcopy(base)
    for path, value in params.items():
        if path == "geometry.type":
            data["geometry"] = {"type": value}
            continue
        d = data
        parts = path.split(".")
        for p in parts[:-1]:
            d = d.setdefault(p, {})
        d[parts[-1]] = value
    try:
        return analytic_values(data)
    except (SpecError, ValueError):
        return None


@router.get("", response_model=AnalyticValues, response_model_exclude_unset=True, operation_id="get_analytic",
            responses=errors(401, 413, 422))
def analytic_get(user: CurrentUser, spec: Annotated[str, Query(max_length=100_000, description="the spec as JSON text")]
                 ) -> dict[str, Any]:
    """Model values (E_x_barthelat, E_x_begley, E_y_bertoldi, sigma_init_uniform, sigma_init_shear_lag, each
    also `_printed`, ...) for the spec given as a JSON query parameter."""
    try:
        data = json.loads(spec)
    except (ValueError, RecursionError) as exc:
        raise input_error("spec", spec, "a JSON object (the spec)", f"spec is not valid JSON: {exc}",
                          "json_invalid", "query") from None
    if not isinstance(data, dict):
        raise input_error("spec", data, "a JSON object (the spec)", "spec must be a JSON object",
                          "dict_type", "query")
    return _clean(analytic_for_spec(validate_job_body(data, root="query")))


@router.post("", response_model=AnalyticValues, response_model_exclude_unset=True, operation_id="compute_analytic",
             responses=errors(401, 413, 422),
             openapi_extra={"requestBody": {"required": True, "content": {"application/json": {
                 "schema": {"$ref": "#/components/schemas/Spec"}}}}})
def analytic_post(user: CurrentUser, spec: Annotated[dict[str, Any], Body()]) -> dict[str, Any]:
    """The same as GET, with the spec as the request body."""
    return analytic_values(spec)
