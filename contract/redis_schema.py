"""What the service keeps in Redis besides Celery's messages: the key names and the progress hash.

Any of it may vanish (a wiped or restarted Redis): the registry and the data directory are the
truth, and each side writes again what it needs at its next step.

- `nacrelab:progress:<job>`: hash written by the worker and read by the API, each field JSON
  (`encode_progress`): status, step, strain, stress, broken_bonds, fraction, eta_s, direction,
  attempt, updated [Unix s], error.
- `nacrelab:heartbeat:<job>`: set with an expiry by the worker while the job runs; the API's reaper
  reads its absence as a dead worker.
- `nacrelab:cancel:<job>`: set by the API; the worker's progress callback then stops the job.
- `nacrelab:lock:<job>`: the token of the worker that runs the job, so two deliveries never run it
  at once (worker only).
- `nacrelab:broker_epoch`: set by the API; it vanishes with Redis' data, so every message sent
  under an older epoch is known to be lost (API only).
- `nacrelab:scheduler_lock`: the one API process that runs the scheduler loop (API only).
- `nacrelab:worker:<node name>`: set with an expiry (`WORKER_TTL_S`) by each running worker every
  `WORKER_BEAT_S`, busy or idle, deleted when it stops (`worker.presence`); the API counts them as
  the live workers (`GET /api/v1/queue`, `/metrics`). JSON: hostname, pid, queues, concurrency, updated.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

from contract.jobfiles import jsonable

EPOCH_KEY = "nacrelab:broker_epoch"
SCHEDULER_LOCK = "nacrelab:scheduler_lock"
WORKER_PREFIX = "nacrelab:worker:"
#: A worker writes its presence key every WORKER_BEAT_S [s], with an expiry of WORKER_TTL_S [s]: three
#: beats, so one late beat (a busy event loop, a Redis pause) does not count a live worker as gone.
WORKER_BEAT_S = 10.0
WORKER_TTL_S = 3 * WORKER_BEAT_S


def progress_key(job_id: str) -> str:
    return f"nacrelab:progress:{job_id}"


def heartbeat_key(job_id: str) -> str:
    return f"nacrelab:heartbeat:{job_id}"


def cancel_key(job_id: str) -> str:
    return f"nacrelab:cancel:{job_id}"


def lock_key(job_id: str) -> str:
    return f"nacrelab:lock:{job_id}"


def worker_key(node_name: str) -> str:
    return f"{WORKER_PREFIX}{node_name}"


def encode_progress(fields: Mapping[str, Any]) -> dict[str, str]:
    """The progress hash's fields: each value as plain JSON (NaN and infinities as null)."""
    return {k: json.dumps(jsonable(v)) for k, v in fields.items()}


def decode_progress(raw: Mapping[str, str]) -> dict[str, Any]:
    """The progress hash read back; a field that does not parse is kept as text."""
    out: dict[str, Any] = {}
    for k, v in raw.items():
        try:
            out[k] = json.loads(v)
        except (TypeError, ValueError):
            out[k] = v
    return out
