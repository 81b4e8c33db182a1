"""Job states (DESIGN.md): as the API reports them, as the registry stores them, as outcome files hold them.

A job is `queued` (in the registry, perhaps already sent to the broker), then `running` (a worker's
heartbeat was seen), then one of `TERMINAL`. A terminal state is final: it is written once to the
job's outcome file and a registry row in it never changes again.
"""

from __future__ import annotations

QUEUED, RUNNING, SUCCEEDED, FAILED, CANCELLED = "queued", "running", "succeeded", "failed", "cancelled"
STATUSES = (QUEUED, RUNNING, SUCCEEDED, FAILED, CANCELLED)
TERMINAL = (SUCCEEDED, FAILED, CANCELLED)
ACTIVE = (QUEUED, RUNNING)
