"""Shared test setup.

- The data directory (registry, results, Numba cache) is `.pytest-data/` in the project, so the
  compile cost is paid once per machine, not per test.
- A run in which no test passed is a failure (pytest alone exits 0 when everything is skipped).
"""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("NACRELAB_DATA_DIR", str(ROOT / ".pytest-data"))
Path(os.environ["NACRELAB_DATA_DIR"]).mkdir(parents=True, exist_ok=True)
# at least 2 Numba threads even on a 1-core machine: the serial == parallel test needs them
if int(os.environ.get("NUMBA_NUM_THREADS", "0") or 0) < 2 and (os.cpu_count() or 1) < 2:
    os.environ["NUMBA_NUM_THREADS"] = "2"

_passed = 0


def pytest_runtest_logreport(report):  # noqa: D103
    global _passed
    if report.when == "call" and report.passed:
        _passed += 1


def pytest_sessionfinish(session, exitstatus):  # noqa: D103
    if exitstatus == 0 and _passed == 0:
        session.exitstatus = 5  # no test ran: CI must fail
