"""The benchmarks' JSON result caches: merged into the file under a lock, because several bench
processes (one per core) may add rows to the same cache at once."""

from __future__ import annotations

import copy
import fcntl
import json
import os
from pathlib import Path
from typing import Any


def legacy_key_form(spec: dict[str, Any]) -> dict[str, Any]:
    """The spec as the caches key it: ε = 0 across (`loading.lateral` 'fixed') as the spec without a
    lateral key, which is how the rows made while 'auto' meant 'fixed' on brick_and_mortar are keyed
    (since then 'auto' is plane-strain free there, so the benches say 'fixed' explicitly); a
    `solver.peak_kinetic_energy_tolerance` equal to `kinetic_energy_tolerance` (one tolerance) as the
    spec without it, how the rows made before the tolerance schedule are keyed (the benches give the
    schedule explicitly wherever the predictor runs)."""
    out = spec
    solver = spec.get("solver", {})
    if "peak_kinetic_energy_tolerance" in solver and (
            solver["peak_kinetic_energy_tolerance"] == solver.get("kinetic_energy_tolerance")):
        # one tolerance throughout, as every row made before the tolerance schedule (no key) ran
        out = copy.deepcopy(out)
        del out["solver"]["peak_kinetic_energy_tolerance"]
    if out.get("loading", {}).get("lateral") != "fixed":
        return out
    out = copy.deepcopy(out)
    del out["loading"]["lateral"]
    return out


def merge_into(path: Path, rows: dict[str, Any]) -> dict[str, Any]:
    """Write `rows` over the cache file's rows (atomically, under `path`.lock); return the merged dict."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        merged = json.loads(path.read_text()) if path.exists() else {}
        merged.update(rows)
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(json.dumps(merged, indent=1))
        tmp.replace(path)
    return merged
