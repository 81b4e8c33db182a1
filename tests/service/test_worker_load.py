"""Load: 200 submissions from 10 concurrent clients while a worker is busy: none lost, none duplicated.

Runs `bench/api_load.py --json` as it is shipped (its own redis-server on a free port, the API, one
worker) and checks its accounting; the latency table of docs/benchmarks.md comes from the same script.
"""

from __future__ import annotations

import json
import subprocess

import pytest
from harness import PY, ROOT

pytestmark = [pytest.mark.e2e]


def test_200_submissions_from_10_clients_none_lost_none_duplicated() -> None:
    r = subprocess.run([PY, str(ROOT / "bench" / "api_load.py"), "--json"], capture_output=True, text=True,
                       timeout=600, cwd=ROOT)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    out = json.loads(r.stdout)
    assert out["accepted_202"] == 200 and out["distinct_ids"] == 200
    assert out["lost"] == 0 and out["unexpected"] == 0
    assert out["duplicated_in_registry"] == 0 and out["duplicated_in_broker"] == 0
    assert out["errors"] == [] and out["worker_busy_throughout"] is True
    print(f"\nPOST /jobs median {out['post']['median_ms']:.1f} ms, p99 {out['post']['p99_ms']:.1f} ms "
          f"(GET median {out['get']['median_ms']:.1f} ms, p99 {out['get']['p99_ms']:.1f} ms)")
