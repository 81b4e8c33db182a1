"""A study as a table: one row per job, the swept parameters, the seed, the status and the summary
flattened to `outer.inner` columns. One definition, run by the API for `GET /studies/{id}/table.csv`
and `.json`; the Python client's `Study.table()` is `table.json` as a DataFrame, so that a spreadsheet
and a DataFrame agree column for column.

Standard library only: the API imports it without the client, the client without the API.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Mapping
from typing import Any

SEED = "discretization.seed"
#: The columns every row has, before the swept parameters (other than the seed) and the summary.
LEADING = ("point", "job_id")
#: The columns after the swept parameters and before the summary.
MIDDLE = ("seed", "status")
SUMMARY_PREFIX = "summary."  # only for a summary key that would shadow one of the columns above


def flatten(obj: Mapping[str, Any] | None, prefix: str = "", sep: str = ".") -> dict[str, Any]:
    """Nested objects flattened to one level, keys joined with `sep`, at any depth, in key order.

    `{"E_x": 1e11, "broken_bonds": {"tablet": 3}, "directions": {"axial": {"sigma_max": 2e8}}}` gives
    `{"E_x": 1e11, "broken_bonds.tablet": 3, "directions.axial.sigma_max": 2e8}`. Lists and scalars
    are kept as they are; an empty object gives no column.
    """
    out: dict[str, Any] = {}
    for k, v in (obj or {}).items():
        key = f"{prefix}{sep}{k}" if prefix else str(k)
        if isinstance(v, Mapping):
            out.update(flatten(v, key, sep))
        else:
            out[key] = v
    return out


def study_rows(sweep: Mapping[str, Iterable[Any]], points: Iterable[Mapping[str, Any]]
               ) -> tuple[list[str], list[dict[str, Any]]]:
    """The columns and the rows of a study's table.

    `sweep`: the study's sweep (path -> values), for the order of the parameter columns. `points`:
    one mapping per job with `point` (its index in the sweep), `job_id`, `params` (the swept values
    of the point), `seed` (the job's `discretization.seed`, swept or not), `status` and `summary`
    (None until the job succeeded).

    Columns: `point`, `job_id`, each swept path but the seed (its values as submitted), `seed`,
    `status`, then every flattened summary key in the order first met. A summary key equal to one of
    the columns before it is prefixed `summary.`.
    """
    params = [k for k in sweep if k != SEED]
    fixed = [*LEADING, *params, *MIDDLE]
    taken = set(fixed)
    summary_columns: dict[str, None] = {}
    rows = []
    for pt in points:
        given = pt.get("params") or {}
        row: dict[str, Any] = {"point": pt.get("point"), "job_id": pt.get("job_id")}
        row.update({k: given.get(k) for k in params})
        row["seed"] = pt.get("seed", given.get(SEED))
        row["status"] = pt.get("status")
        for k, v in flatten(pt.get("summary")).items():
            key = SUMMARY_PREFIX + k if k in taken else k
            summary_columns.setdefault(key, None)
            row[key] = v
        rows.append(row)
    columns = fixed + list(summary_columns)
    return columns, [{c: r.get(c) for c in columns} for r in rows]


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    if isinstance(v, int | str):
        return str(v)
    return json.dumps(v, default=str)  # a list (or anything else) as JSON in one cell


def to_csv(columns: list[str], rows: Iterable[Mapping[str, Any]]) -> str:
    """The table as CSV: a header, one line per row; empty for None, JSON for a list, floats in full."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in columns])
    return buf.getvalue()
